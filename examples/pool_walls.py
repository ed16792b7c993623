"""A pool's floor and four walls under an oblique sun, unfolded into one picture.

    python examples/pool_walls.py            # writes docs/pool.png

A 2 m pool, 1.2 m deep, six waves on its opening (zero at the rim), the sun 50° from the
zenith travelling towards +x and a little +y: the floor has a dark strip along wall_x0, the
light from the strip near wall_x1 (and a little of wall_y1) lands on those walls. Each wall is
folded out around the floor (its floor edge against the floor's), as if the pool were a box
opened flat; all maps share one grey scale (W/m² for E0 = 1).
"""

import argparse

import jax
import jax.numpy as jnp
import numpy as np

import jaxcaustics as jc

S, H = 2.0, 1.2
THETA = np.radians(50.0)  # the sun's angle from the zenith; it travels towards +x and a little +y
SUN = (np.sin(THETA) * np.cos(0.3), np.sin(THETA) * np.sin(0.3), -np.cos(THETA))


def power(maps):
    """The power (W) on the floor and walls of a pool's maps."""
    return sum(v.sum() * (S / v.shape[1]) * ((S if k == "floor" else H) / v.shape[0]) for k, v in maps.items())


def waves(n, dtype=jnp.float32):
    """Products of sines, zero all round the rim, as plane waves for jc.SineWaves."""
    rng = np.random.default_rng(7)
    amp, kx, ky, ph = [], [], [], []
    for a, m, q in zip(rng.uniform(0.002, 0.004, 6), rng.integers(3, 9, 6), rng.integers(3, 9, 6)):
        ax, ay = m * np.pi / S, q * np.pi / S
        base = np.pi / 2 + ax * S / 2
        amp += [a / 2, -a / 2]
        kx += [ax, ax]
        ky += [-ay, ay]
        ph += [base - ay * S / 2, base + ay * S / 2]
    return jc.SineWaves(*(jnp.asarray(v, dtype) for v in (amp, kx, ky, ph)), S, resolution=n, periodic=False)


def unfold(maps):
    """The floor in the middle, each wall folded out beside its floor edge (rows = y up)."""
    f = maps["floor"]
    m = f.shape[0]
    r = maps["wall_x0"].shape[0]
    out = np.full((m + 2 * r, m + 2 * r), np.nan)
    out[r:r + m, r:r + m] = f
    out[r:r + m, :r] = maps["wall_x0"].T[:, ::-1]  # z up = away from the floor: leftwards
    out[r:r + m, r + m:] = maps["wall_x1"].T
    out[:r, r:r + m] = maps["wall_y0"][::-1, :]
    out[r + m:, r:r + m] = maps["wall_y1"]
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=192, help="mesh nodes and floor pixels per side")
    p.add_argument("--out", default="docs/pool.png")
    a = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scene = jc.Scene(waves(a.n), jc.Sun(SUN), jc.Water(1.333), jc.pool(S, H, a.n))
    maps = {k: np.asarray(v) for k, v in jax.jit(jc.caustic_maps)(scene).items()}
    print(f"power on floor + walls {power(maps):.6f} W, "
          f"into the water {np.cos(THETA) * S * S:.6f} W (flat-water value)")
    img = unfold(maps)
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    ax.imshow(img, origin="lower", cmap="gray", vmin=0, vmax=np.nanpercentile(img, 99.5))
    ax.set_title("pool 2 m x 1.2 m deep, sun 50° from zenith: floor and unfolded walls", fontsize=9)
    ax.set_xticks([]), ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(a.out, dpi=100)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
