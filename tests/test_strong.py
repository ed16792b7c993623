"""The strong regime (folds on the floor) with default settings: one surface of the bench's sweep.

``jaxcaustics bench --inverse`` fits 10 random surfaces with the floor at 1.6 times their first
focal depth (``inverse._regimes.case("strong", seed)``, 128^2); this fits one of them at 64^2
(the ``--quick`` size), the one whose fit the old default of 3 coarse-to-fine levels left
unconverged there (misfit 2.6 %, heights 3.1 %).
"""

import jax
import numpy as np

import inverse as inv
from inverse._fit import COARSEST_BAND, default_levels
from inverse._regimes import case


def test_default_levels_start_at_a_few_cycles_per_side():
    assert [default_levels(g) for g in (8, 16, 32, 64, 128, 256)] == [1, 2, 3, 4, 5, 6]
    for grid in (16, 48, 64, 96, 128, 200):
        plan = inv._driver.level_plan(grid, grid, default_levels(grid))
        first = plan[0][2] if len(plan) > 1 else grid // 2
        assert COARSEST_BAND <= first < 2 * COARSEST_BAND, (grid, first)


def test_a_strong_sweep_surface_fits_with_the_defaults():
    with jax.enable_x64(True):
        _, depth, img, h = case("strong", 7, n=64, mesh=512)
    assert img.max() > 10 * img.mean()  # focused: folds on the floor
    r = inv.fit_heights(img, size=1.0, depth=depth)
    err = inv.relative_rmse(r.heights, h)
    lin = inv.relative_rmse(inv.linear_heights(img, size=1.0, depth=depth), h)
    print("strong seed 7 at 64^2: linear", lin, "fit", err, r.misfit, r.steps, r.message)
    assert r.converged, r.message  # measured: misfit 1.7 %, 42 steps
    assert err < 0.05 and err < 0.2 * lin  # measured 2.8 % (linear 27 %)
    assert len({e["level"] for e in r.history}) == default_levels(64)
    assert np.isfinite(r.height_std).all()
