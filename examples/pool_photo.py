"""A caustic "photo" made by another program: a ray-histogram pool simulation in plain NumPy.

Makes the kind of image issue 11 (item 2) saw a fit die on: 600 x 600 RGB, tone-mapped, a
2 m pool 1.2 m deep under an overhead sun, strongly focused (the waves' caustics form near
the floor), with photon noise. Nothing here uses jaxcaustics: the surface is a sum of sine
waves evaluated exactly at random photon positions (no mesh), each photon is refracted by
Snell's law and dropped on the floor, and the floor is a 2-D histogram (periodic, like a
pool much larger than the picture's square).

    python examples/pool_photo.py --out pool.png      # about 20 s on 2 cores
    jaxcaustics fit pool.png --size 2 --depth 1.2 --gamma 2.2 -o h.npy --report fit.png

Picture convention: rows run top-down, so the picture's top row is the square's +y edge
(``inverse.load_observation`` flips it back; docs/design.md).
"""

from __future__ import annotations

import argparse

import numpy as np

SIZE, DEPTH, IOR = 2.0, 1.2, 1.333
# (amplitude m, wavelength m, direction deg, phase): slopes up to ~0.3, curvatures up to
# ~4 /m, so the caustic lines focus at n / ((n - 1) kappa) ~ 1 m, near the floor
WAVES = [(0.010, 0.5, 20.0, 0.3), (0.008, 0.4, 75.0, 1.1), (0.006, 2.0 / 3, 130.0, 2.0),
         (0.005, 0.25, 200.0, 0.7), (0.004, 1.0, 310.0, 2.9)]


def _waves():
    """Wave vectors snapped to the 2 m square's lattice (periodic), amplitudes and phases."""
    out = []
    for a, lam, deg, ph in WAVES:
        m = np.round(SIZE / lam * np.array([np.cos(np.radians(deg)), np.sin(np.radians(deg))]))
        out.append((a, 2 * np.pi * m / SIZE, ph))
    return out


def slopes(x, y, waves):
    """Exact (dh/dx, dh/dy) of h = sum a sin(k . p + phase)."""
    hx, hy = np.zeros_like(x), np.zeros_like(x)
    for a, k, ph in waves:
        c = a * np.cos(k[0] * x + k[1] * y + ph)
        hx += c * k[0]
        hy += c * k[1]
    return hx, hy


def heights(x, y, waves):
    return sum(a * np.sin(k[0] * x + k[1] * y + ph) for a, k, ph in waves)


def simulate(pixels=600, photons_per_pixel=40, seed=0, chunk=2_000_000):
    """Irradiance histogram (pixels, pixels), mean ~1, rows along +y (not yet a picture)."""
    rng = np.random.default_rng(seed)
    waves = _waves()
    hist = np.zeros(pixels * pixels)
    left = photons_per_pixel * pixels * pixels
    eta = 1.0 / IOR
    while left > 0:
        n = min(chunk, left)
        left -= n
        x, y = rng.uniform(-SIZE / 2, SIZE / 2, (2, n))
        hx, hy = slopes(x, y, waves)
        h = heights(x, y, waves)
        inv = 1.0 / np.sqrt(1 + hx * hx + hy * hy)
        nx, ny, nz = -hx * inv, -hy * inv, inv  # unit normal, up
        cos_i = nz  # sun straight down: d = (0, 0, -1), cos_i = -d . n
        root = np.sqrt(1 - eta * eta * (1 - cos_i * cos_i))
        a = eta * cos_i - root
        tx, ty, tz = a * nx, a * ny, -eta + a * nz  # refracted direction (Snell, vector form)
        s = (-DEPTH - h) / tz
        fx, fy = x + s * tx, y + s * ty
        # Fresnel transmittance (unpolarised), so the image is an irradiance
        ct = -(tx * nx + ty * ny + tz * nz)
        rs = ((eta * cos_i - ct) / (eta * cos_i + ct)) ** 2
        rp = ((eta * ct - cos_i) / (eta * ct + cos_i)) ** 2
        w = 1 - 0.5 * (rs + rp)
        i = np.floor((fx / SIZE + 0.5) * pixels).astype(np.int64) % pixels
        j = np.floor((fy / SIZE + 0.5) * pixels).astype(np.int64) % pixels
        hist += np.bincount(j * pixels + i, weights=w, minlength=pixels * pixels)
    hist = hist.reshape(pixels, pixels)
    return hist / hist.mean()


def tone_map(e, seed=1, read_noise=0.01):
    """A camera's picture of irradiance ``e``: exposure, read noise, Reinhard curve, sRGB-like
    gamma 2.2, a blue-green water tint; uint8 RGB with rows top-down."""
    rng = np.random.default_rng(seed)
    v = 0.8 * e + rng.normal(0.0, read_noise, e.shape)
    v = np.clip(v, 0.0, None)
    v = v / (1 + v / 4)  # highlights compressed (the bright lines saturate gently)
    v = (v / v.max()) ** (1 / 2.2)
    rgb = np.stack([0.75 * v, 0.95 * v, v], axis=-1)
    return np.round(255 * rgb[::-1]).astype(np.uint8)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="pool.png", help="PNG to write (default pool.png)")
    p.add_argument("--pixels", type=int, default=600)
    p.add_argument("--photons", type=int, default=40, help="photons per pixel (default 40)")
    p.add_argument("--heights", help="also save the true heights (m, (N, N) .npy on the docs/design.md grid)")
    p.add_argument("--grid", type=int, default=256, help="side of the saved true heights grid (default 256)")
    a = p.parse_args(argv)
    from skimage import io

    e = simulate(a.pixels, a.photons)
    io.imsave(a.out, tone_map(e), check_contrast=False)
    print(f"{a.out}: {a.pixels}x{a.pixels} RGB, irradiance max/mean {e.max():.1f}, "
          f"{a.photons} photons per pixel")
    if a.heights:
        t = SIZE * (-0.5 + np.arange(a.grid) / a.grid)
        x, y = np.meshgrid(t, t)
        np.save(a.heights, heights(x, y, _waves()))
        print(f"{a.heights}: true heights on a {a.grid}^2 grid")


if __name__ == "__main__":
    main()
