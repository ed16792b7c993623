"""Beams: the light through each specular triangle of the surface mesh (Watt 1990).

Every cell of the surface's node grid is split into two specular triangles along its
(0,0)-(1,1) diagonal: T1 = 00 -> 01 -> 11 and T2 = 00 -> 11 -> 10 (x + 1 is axis 1, y + 1
axis 0). The beam through a triangle carries the flux ``E_perp * (area vector . -d)``
(Watt's ``I (N.L) AreaSpec``), with the triangle's own (flat) slopes and the mean over its
vertices of the light's per-node terms, times the mean transmittance of its vertices.
"""

from __future__ import annotations

import jax.numpy as jnp

from . import _raster


def cell_corners(a):
    """``(a00, a01, a11, a10)``: values at the cell's corners (x+1 is axis 1, y+1 axis 0)."""
    a01 = _raster.roll(a, -1, 1)
    return a, a01, _raster.roll(a01, -1, 0), _raster.roll(a, -1, 0)


def bounded_cells(n: int):
    """``(valid, cells)``: the nodes ``< n - 1`` along one axis ``(n,)``, and the cells
    ``(n, n)`` of a bounded mesh of ``n x n`` nodes (its last row and column start no cell)."""
    valid = jnp.arange(n) < n - 1
    return valid, valid[:, None] & valid[None, :]


def beam_energies(mesh, d, e_perp, trans):
    """The power (W) delivered by the beams of T1 and T2 of every cell, ``(e1, e2)`` of the
    mesh's node shape, and ``back``: some facet is lit from behind (``N.L < 0``, a slope
    along the light's azimuth steeper than its elevation). On a bounded mesh only its own
    cells count: the others' energies are 0.

    ``d`` (the light's unit direction, a list of components) and ``e_perp`` (irradiance normal
    to it, W/m²) are per node (:func:`jaxcaustics._optics.trace_rays`); ``trans`` is the
    per-node transmittance to the receiver.
    """
    sp = mesh.spacing
    h00, h01, h11, h10 = cell_corners(mesh.h)
    g1 = ((h01 - h00) / sp, (h11 - h01) / sp)
    g2 = ((h11 - h10) / sp, (h10 - h00) / sp)
    # per-node light terms E_perp * d (components x, y, z), at the four cell corners
    wc = [cell_corners(e_perp * d[k]) for k in range(3)]
    t00, t01, t11, t10 = cell_corners(trans)

    def flux(g, corners):
        mean = [sum(wc[k][c] for c in corners) / 3.0 for k in range(3)]
        return (g[0] * mean[0] + g[1] * mean[1] - mean[2]) * (0.5 * sp * sp)

    f1 = flux(g1, (0, 1, 2))  # corners 00, 01, 11
    f2 = flux(g2, (0, 2, 3))  # corners 00, 11, 10
    back = (f1 < 0) | (f2 < 0)
    e1 = f1 * (t00 + t01 + t11) / 3.0
    e2 = f2 * (t00 + t11 + t10) / 3.0
    if not mesh.periodic:
        _, cells = bounded_cells(mesh.n)
        back = back & cells
        e1, e2 = jnp.where(cells, e1, 0.0), jnp.where(cells, e2, 0.0)
    return e1, e2, jnp.any(back)
