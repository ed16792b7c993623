"""An independent reference image of free-surface vortices: a stratified photon histogram.

NumPy only, sharing nothing with the rasteriser or with ``jaxcaustics._vortex``: the surface is
built from the azimuthal speed ``v(r)`` alone (slopes ``∇η = v²/(g r) r̂`` exactly, heights
``η(r) = -∫_r^∞ v²/(g s) ds`` by the trapezoid rule on a fine radial grid with a knot at
``r = a``), and the light by exact vector Snell from the surface point to the floor. One photon
per cell of a jittered ``(M·per_px)²`` grid over the bounded square carries the flux of its
cell's horizontal area (overhead sun, ``E0 = 1``, no Fresnel); photons landing off the floor
square are dropped (the patch is bounded, as for :class:`jaxcaustics.Vortices`).

Not biased by any mesh, pixel or curvature jump; the price is a per-pixel noise of about
``1.3 % × 16 / per_px`` (stratified sampling: only cells cut by a pixel's preimage boundary
contribute variance), which averages out in a fit over thousands of pixels.
"""

import math

import numpy as np


def speed(model, r, a, gam):
    """Azimuthal speed ``v(r)`` (m/s) of a Rankine or Lamb–Oseen vortex; ``v(0) = 0``."""
    r = np.asarray(r, float)
    rs = np.where(r > 0, r, 1.0)
    if model == "rankine":
        return np.where(r <= a, gam * r / (2 * np.pi * a * a), gam / (2 * np.pi * rs))
    if model == "lamb_oseen":
        return np.where(r > 0, gam / (2 * np.pi * rs) * -np.expm1(-((rs / a) ** 2)), 0.0)
    raise ValueError(f"model must be 'rankine' or 'lamb_oseen', got {model!r}")


class _Profile:
    """``η(r)`` and ``(dη/dr)/r`` of one vortex (trapezoid table inside ``20 a``, ``-Γ²/(8π² g r²)``
    beyond, where both profiles are the potential vortex to ``e^{-400}``)."""

    def __init__(self, model, a, gam, g, intervals=200_000):
        self.model, self.a, self.gam, self.g = model, float(a), float(gam), float(g)
        self.rmax = 20 * self.a
        r = np.linspace(0.0, self.rmax, intervals + 1)  # r = a is the knot intervals/20
        f = self.slope_over_r(r) * r  # dη/dr = v²/(g r)
        seg = 0.5 * (f[1:] + f[:-1]) * np.diff(r)
        tail = -(self.gam**2) / (8 * math.pi**2 * self.g * self.rmax**2)
        self.r = r
        self.eta = tail - np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])

    def slope_over_r(self, r):
        rs = np.where(r > 0, r, 1.0)
        if self.model == "rankine":  # v²/(g r²) is constant in the core
            inner = (self.gam / (2 * math.pi * self.a**2)) ** 2 / self.g
            return np.where(r <= self.a, inner, speed(self.model, rs, self.a, self.gam) ** 2 / (self.g * rs**2))
        small = r < 1e-6 * self.a  # v ~ Γ r / (2π a²) at the centre (as Rankine's core)
        return np.where(small, (self.gam / (2 * math.pi * self.a**2)) ** 2 / self.g,
                        speed(self.model, rs, self.a, self.gam) ** 2 / (self.g * rs**2))

    def height(self, r):
        rs = np.maximum(r, self.rmax)
        far = -(self.gam**2) / (8 * math.pi**2 * self.g * rs**2)
        return np.where(r < self.rmax, np.interp(r, self.r, self.eta), far)


def photon_image(model, center, core_radius, circulation, *, size, depth, resolution, ior=1.333, gravity=9.81,
                 per_px=16, seed=0, rows=64):
    """``(M, M)`` floor irradiance (E0 = 1) of the vortices under an overhead sun (row = y,
    column = x over ``[-size/2, size/2]²``; heights of several vortices add)."""
    center = np.atleast_2d(np.asarray(center, float))
    a = np.atleast_1d(np.asarray(core_radius, float))
    gam = np.atleast_1d(np.asarray(circulation, float))
    profiles = [_Profile(model, ai, gi, gravity) for ai, gi in zip(a, gam)]
    m = int(resolution)
    n = m * int(per_px)
    cell = size / n
    eta = 1.0 / ior
    rng = np.random.default_rng(seed)
    counts = np.zeros(m * m)
    base = -size / 2 + cell * np.arange(n)
    for r0 in range(0, n, rows):
        k = min(rows, n - r0)
        x = base[None, :] + cell * rng.random((k, n))
        y = base[r0:r0 + k, None] + cell * rng.random((k, n))
        h = np.zeros_like(x)
        hx = np.zeros_like(x)
        hy = np.zeros_like(x)
        for c, prof in zip(center, profiles):
            dx, dy = x - c[0], y - c[1]
            r = np.hypot(dx, dy)
            s = prof.slope_over_r(r)
            h += prof.height(r)
            hx += s * dx
            hy += s * dy
        # unit normal (-hx, -hy, 1)/|.|, incident d = (0, 0, -1): cos_i = n_z
        norm = np.sqrt(1 + hx * hx + hy * hy)
        nx, ny, nz = -hx / norm, -hy / norm, 1 / norm
        ci = nz
        coef = eta * ci - np.sqrt(1 - eta**2 * (1 - ci**2))
        tx, ty, tz = coef * nx, coef * ny, -eta + coef * nz
        t = (-depth - h) / tz
        ix = np.floor(((x + t * tx) / size + 0.5) * m).astype(np.int64)
        iy = np.floor(((y + t * ty) / size + 0.5) * m).astype(np.int64)
        ok = (ix >= 0) & (ix < m) & (iy >= 0) & (iy < m)
        counts += np.bincount((iy * m + ix)[ok], minlength=m * m)
    return counts.reshape(m, m) / per_px**2
