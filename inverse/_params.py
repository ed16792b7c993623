"""Parameterisations of the unknown height field: ``heights(y)`` maps solver unknowns to metres.

Each fixes the invisible constant offset (the mean height is 0) and works in scaled units:
``heights = scale * (...)`` with ``scale`` chosen by the fit so that ``y`` is of order one
(solver tolerances are then meaningful). All are linear, so ``to_params(heights(y)) = y``
holds on their range.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxcaustics.internal import spectral_sample


class Grid(eqx.Module):
    """Every sample of an ``n x n`` grid is an unknown (mean removed)."""

    n: int = eqx.field(static=True)
    scale: jnp.ndarray = eqx.field(converter=jnp.asarray)

    def heights(self, y):
        return self.scale * (y - jnp.mean(y))

    def to_params(self, heights):
        if isinstance(heights, np.ndarray):  # host side (no device op to compile)
            return (heights / np.asarray(self.scale)).astype(heights.dtype)
        return jnp.asarray(heights) / self.scale


class Upsampled(eqx.Module):
    """A ``coarse x coarse`` grid of unknowns, band-limited (trigonometric) interpolation to
    ``n x n`` samples (periodic fields; ``n`` a multiple of ``coarse``)."""

    coarse: int = eqx.field(static=True)
    n: int = eqx.field(static=True)
    scale: jnp.ndarray = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        if self.n % self.coarse:
            raise ValueError(f"n ({self.n}) must be a multiple of coarse ({self.coarse})")

    def heights(self, y):
        h = spectral_sample(y - jnp.mean(y), 1.0, self.n // self.coarse)[0]  # size only scales slopes
        return self.scale * h

    def to_params(self, heights):
        from ._linear import resample_periodic

        return jnp.asarray(resample_periodic(np.asarray(heights), self.coarse) / self.scale)


def _modes(kmax: int):
    """Integer wave vectors ``(ix, iy)`` with ``0 < |k| <= kmax`` on a half plane."""
    out = []
    for iy in range(-kmax, kmax + 1):
        for ix in range(kmax + 1):
            if ix * ix + iy * iy == 0 or ix * ix + iy * iy > kmax * kmax:
                continue
            if ix == 0 and iy < 0:
                continue
            out.append((ix, iy))
    return np.array(out, int)


class Fourier(eqx.Module):
    """Periodic field as ``sum_k a_k cos(k.x') + b_k sin(k.x')`` over the wave vectors
    ``2 pi (ix, iy) / size`` with ``0 < |(ix, iy)| <= kmax`` (``x'`` measured from the grid's
    first sample); ``y`` holds ``(a, b)``, shape ``(2, modes)``, sampled on ``n x n``."""

    n: int = eqx.field(static=True)
    kmax: int = eqx.field(static=True)
    scale: jnp.ndarray = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        if not 0 < self.kmax < self.n // 2:
            raise ValueError(f"kmax must be in [1, n/2), got {self.kmax} for n = {self.n}")

    def _index(self):
        m = _modes(self.kmax)
        return m[:, 0], m[:, 1] % self.n, np.where(m[:, 0] == 0, 2.0, 1.0)

    def heights(self, y):
        ix, iy, mult = self._index()
        coef = (y[0] - 1j * y[1]) * (0.5 * mult)  # a cos + b sin = Re((a - i b) e^{i k.x'})
        spec = jnp.zeros((self.n, self.n // 2 + 1), coef.dtype).at[iy, ix].add(coef)
        return self.scale * jnp.fft.irfft2(spec, s=(self.n, self.n), norm="forward")

    def to_params(self, heights):
        ix, iy, _ = self._index()
        f = jnp.fft.rfft2(jnp.asarray(heights), norm="forward")[iy, ix] * 2.0
        return jnp.stack([f.real, -f.imag]) / self.scale


class PoissonGrid(eqx.Module):
    """A full periodic ``n x n`` grid whose unknowns are the linear-model contrast
    ``y = -D lap h`` (spectral Laplacian, ``D = depth (1 - 1/n_water)``) instead of the heights.

    The same set of fields as :class:`Grid` (every zero-mean field), reached through an
    FFT Poisson solve: a right preconditioner. The Jacobian of the image with respect to
    ``y`` is the identity in the weak-refraction limit, so truncated Gauss-Newton inner solves
    converge in a few iterations instead of fighting the Laplacian's ``(k dx)^2`` spread.
    ``scale`` is ``dx^2 / D`` (m per unit contrast at the pixel scale).
    """

    n: int = eqx.field(static=True)
    scale: jnp.ndarray = eqx.field(converter=jnp.asarray)

    def _inverse_symbol(self):
        k = 2 * np.pi * np.fft.fftfreq(self.n)  # k dx
        k2 = k[None, :] ** 2 + k[:, None] ** 2
        return np.where(k2 > 0, 1.0 / np.where(k2 > 0, k2, 1.0), 0.0)

    def heights(self, y):
        w = jnp.asarray(self._inverse_symbol(), y.dtype)
        return self.scale * jnp.fft.ifft2(jnp.fft.fft2(y) * w).real

    def to_params(self, heights):
        k = 2 * np.pi * np.fft.fftfreq(self.n)
        k2 = k[None, :] ** 2 + k[:, None] ** 2
        if isinstance(heights, np.ndarray):  # host side (no device op to compile)
            h = heights
            return (np.fft.ifft2(np.fft.fft2(h) * k2.astype(h.dtype)).real / np.asarray(self.scale)).astype(h.dtype)
        h = jnp.asarray(heights)
        return (jnp.fft.ifft2(jnp.fft.fft2(h) * jnp.asarray(k2).astype(h.dtype)).real / self.scale).astype(h.dtype)
