"""Water surfaces: sampled height fields and analytic surfaces with exact gradients.

Conventions (docs/design.md): metres, z up, mean level z = 0. A periodic field of ``N x N``
samples over a square of side ``size`` has ``heights[i, j]`` at
``x = -size/2 + j*size/N``, ``y = -size/2 + i*size/N`` (row = y, column = x).

Every surface turns into a *mesh sample* on a regular node grid: heights and the two slopes
``dh/dx, dh/dy`` at the nodes, plus ``divisions`` (node ``j`` lies at
``x = -size/2 + j*size/divisions``) and whether the grid wraps.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from . import _checks
from ._bases import AbstractSurface


class MeshSample(eqx.Module):
    """Heights and slopes on a node grid (row = y, column = x).

    A *tile* (``tile=True``, :func:`jaxcaustics.render_tiled`) is a block of ``(t + 1)^2``
    nodes of a periodic mesh of ``divisions`` nodes per side whose first node is node
    ``origin = (row, col)`` (an integer array, may be traced) of that mesh: its ``t^2`` cells
    are rendered as a bounded patch onto the periodic floor, and the maps of all tiles add up
    to the whole mesh's."""

    h: jnp.ndarray
    hx: jnp.ndarray
    hy: jnp.ndarray
    size: float = eqx.field(static=True)
    divisions: int = eqx.field(static=True)
    periodic: bool = eqx.field(static=True)
    origin: jnp.ndarray | None = None
    tile: bool = eqx.field(static=True, default=False)

    @property
    def n(self) -> int:
        return self.h.shape[0]

    @property
    def spacing(self) -> float:
        return self.size / self.divisions

    def coords(self):
        """Node coordinates ``(x, y)`` in metres, each of shape ``(n, n)``."""
        row, col = self.node_index()
        tx = -0.5 * self.size + col.astype(self.h.dtype) * self.spacing
        ty = -0.5 * self.size + row.astype(self.h.dtype) * self.spacing
        return jnp.broadcast_to(tx[None, :], self.h.shape), jnp.broadcast_to(ty[:, None], self.h.shape)

    def node_index(self, extra: int = 0):
        """Indices ``(rows, cols)`` (each ``(n + extra,)``) of this sample's node rows and
        columns in the whole mesh (``origin`` + 0, 1, ...)."""
        i = jnp.arange(self.n + extra)
        if self.origin is None:
            return i, i
        return self.origin[0] + i, self.origin[1] + i


def _check_size(size):
    _checks.positive_number("size", size)
    _checks.length("size", size)


def _check_oversample(oversample):
    _checks.integer("oversample", oversample, 1)


# --- periodic spectral sampling -------------------------------------------------------------


def _pad_spectrum_axis(f, s: int, axis: int):
    """Zero-pad a centred-FFT axis from N to s*N, splitting the Nyquist bin symmetrically."""
    if s == 1:
        return f
    n = f.shape[axis]
    f = jnp.moveaxis(f, axis, 0)
    if n % 2 == 0:
        half = n // 2
        pos = f[:half]
        nyq = 0.5 * f[half : half + 1]
        neg = f[half + 1 :]
        zeros = jnp.zeros((s * n - n - 1,) + f.shape[1:], f.dtype)
        out = jnp.concatenate([pos, nyq, zeros, nyq, neg], axis=0)
    else:
        half = (n + 1) // 2
        zeros = jnp.zeros((s * n - n,) + f.shape[1:], f.dtype)
        out = jnp.concatenate([f[:half], zeros, f[half:]], axis=0)
    return jnp.moveaxis(out, 0, axis)


def spectral_sample(heights, size: float, oversample: int = 1):
    """Band-limited (trigonometric) interpolation of a periodic field and its exact slopes.

    Returns ``(h, hx, hy)`` on the ``(s*N) x (s*N)`` grid that refines the sample grid
    (the original samples are reproduced exactly). Slopes are spectral derivatives of the
    trigonometric interpolant, exact for any field band-limited below the Nyquist frequency.
    """
    n = heights.shape[0]
    s = oversample
    m = s * n
    f = jnp.fft.fft2(heights)
    if s == 1:
        # The slopes as one transform: hx + i hy = ifft2(F (i kx - ky)). Both i kx F and i ky F
        # are Hermitian (a real field) once the Nyquist wave number is zeroed, which taking the
        # real part of each inverse separately (the oversampled path) does implicitly. Two FFTs
        # instead of four (the gradient's ~1 ms at 256^2; real transforms, rfft2 + 2 irfft2,
        # measured 2 ms slower in the gradient). The cost: the two slopes share their rounding,
        # so a slope that vanishes exactly (a field constant along y) comes out ~1e-18.
        k = 2 * jnp.pi * jnp.fft.fftfreq(n, d=size / n).astype(heights.dtype)
        if n % 2 == 0:
            k = k.at[n // 2].set(0.0)
        g = jnp.fft.ifft2(f * (1j * k[None, :] - k[:, None]))
        return heights, g.real, g.imag
    f = _pad_spectrum_axis(_pad_spectrum_axis(f, s, 0), s, 1)
    k = 2 * jnp.pi * jnp.fft.fftfreq(m, d=size / m).astype(heights.dtype)
    scale = s * s
    h = jnp.fft.ifft2(f).real * scale
    hx = jnp.fft.ifft2(f * (1j * k)[None, :]).real * scale
    hy = jnp.fft.ifft2(f * (1j * k)[:, None]).real * scale
    return h, hx, hy


# --- bounded sampling: 4th-order differences + cubic convolution ----------------------------


def _diff4(h, axis: int, dx: float):
    """d/dx along ``axis``: 4th-order central differences, 2nd-order one-sided at the edges."""
    h = jnp.moveaxis(h, axis, 0)
    c = (8 * (h[3:-1] - h[1:-3]) - (h[4:] - h[:-4])) / (12 * dx)
    e0 = (-3 * h[0] + 4 * h[1] - h[2]) / (2 * dx)
    e1 = (h[2] - h[0]) / (2 * dx)
    f1 = (h[-1] - h[-3]) / (2 * dx)
    f0 = (3 * h[-1] - 4 * h[-2] + h[-3]) / (2 * dx)
    d = jnp.concatenate([e0[None], e1[None], c, f1[None], f0[None]], axis=0)
    return jnp.moveaxis(d, 0, axis)


def _keys_matrix(n: int, s: int) -> np.ndarray:
    """Dense ``((n-1)*s+1, n)`` matrix of Keys cubic convolution (a = -1/2), replicated edges."""
    m = (n - 1) * s + 1
    t = np.arange(m) / s
    i0 = np.floor(t).astype(int)
    mat = np.zeros((m, n))
    for off in (-1, 0, 1, 2):
        idx = i0 + off
        d = np.abs(t - idx)
        w = np.where(d <= 1, 1.5 * d**3 - 2.5 * d**2 + 1, np.where(d < 2, -0.5 * d**3 + 2.5 * d**2 - 4 * d + 2, 0.0))
        np.add.at(mat, (np.arange(m), np.clip(idx, 0, n - 1)), w)
    return mat


def bounded_sample(heights, size: float, oversample: int = 1):
    """Heights and slopes of a non-periodic field on its node grid, refined ``oversample`` times.

    Slopes: 4th-order central differences (2nd order at the two outer rows/columns); refinement:
    Keys cubic convolution of heights and slopes. Exact for cubics in the interior.
    """
    n = heights.shape[0]
    dx = size / n
    hx = _diff4(heights, 1, dx)
    hy = _diff4(heights, 0, dx)
    if oversample == 1:
        return heights, hx, hy
    k = jnp.asarray(_keys_matrix(n, oversample), heights.dtype)
    up = lambda a: k @ a @ k.T  # noqa: E731
    return up(heights), up(hx), up(hy)


def _analytic_mesh(surface, oversample: int) -> MeshSample:
    """Exact heights and slopes of an analytic surface on its node grid.

    Periodic: ``resolution * oversample`` nodes per side on the grid of docs/design.md; bounded: as many
    nodes spanning the closed square ``[-size/2, size/2]``.
    """
    _check_oversample(oversample)
    n = surface.resolution * oversample
    div = n if surface.periodic else n - 1
    dtype = jnp.result_type(surface.amplitude, float)
    t = -0.5 * surface.size + jnp.arange(n, dtype=dtype) * (surface.size / div)
    h, hx, hy = surface.evaluate(*jnp.meshgrid(t, t, indexing="xy"))
    return MeshSample(h, hx, hy, surface.size, div, surface.periodic)


# --- surfaces -------------------------------------------------------------------------------


class HeightField(AbstractSurface):
    """A sampled height field on the docs/design.md grid convention.

    **Arguments:**

    - `heights`: ``(N, N)`` heights in metres, ``heights[i, j]`` at
      ``x = -size/2 + j*size/N``, ``y = -size/2 + i*size/N``.
    - `size`: side of the square in metres.
    - `periodic`: if True the field tiles the plane (spectral slopes and interpolation); if
      False the surface is the patch spanned by the samples (4th-order differences, cubic
      interpolation) and no light enters from outside it.
    """

    heights: jnp.ndarray
    size: float = eqx.field(static=True)
    periodic: bool = eqx.field(static=True, default=True)

    def __check_init__(self):
        _check_size(self.size)
        h = _checks.array("heights", self.heights)  # a real dtype, finite (when concrete)
        if h.ndim != 2 or h.shape[0] != h.shape[1]:
            raise ValueError(f"heights must be a square (N, N) array, got shape {tuple(h.shape)}")
        if h.shape[0] < 4:
            raise ValueError(f"heights must have at least 4 x 4 samples, got {tuple(h.shape)}")

    @property
    def resolution(self) -> int:
        return self.heights.shape[0]

    def mesh(self, oversample: int = 1) -> MeshSample:
        _check_oversample(oversample)
        n = self.resolution
        if self.periodic:
            h, hx, hy = spectral_sample(self.heights, self.size, oversample)
            return MeshSample(h, hx, hy, self.size, n * oversample, True)
        h, hx, hy = bounded_sample(self.heights, self.size, oversample)
        return MeshSample(h, hx, hy, self.size, n * oversample, False)


class SineWaves(AbstractSurface):
    """A sum of plane waves ``sum_k A_k sin(kx_k x + ky_k y + phase_k)`` (metres, rad/m).

    Exact heights and slopes everywhere. Periodic over the square of side ``size`` when every
    wave vector is a multiple of ``2*pi/size`` (checked when ``periodic=True``). ``resolution``
    is the base node count per side of its mesh.
    """

    amplitude: jnp.ndarray
    kx: jnp.ndarray
    ky: jnp.ndarray
    phase: jnp.ndarray
    size: float = eqx.field(static=True)
    resolution: int = eqx.field(static=True, default=256)
    periodic: bool = eqx.field(static=True, default=True)

    def __check_init__(self):
        _check_size(self.size)
        _checks.integer("resolution", self.resolution, 2)
        shapes = {jnp.shape(a) for a in (self.amplitude, self.kx, self.ky, self.phase)}
        if len(shapes) != 1 or len(next(iter(shapes))) != 1:
            raise ValueError("amplitude, kx, ky and phase must be 1-D arrays of the same length")
        if self.periodic:
            try:
                kk = np.concatenate([np.asarray(self.kx), np.asarray(self.ky)]) * self.size / (2 * np.pi)
            except Exception:  # traced values: cannot check
                return
            if np.any(np.abs(kk - np.round(kk)) > 1e-6):
                raise ValueError("kx, ky must be multiples of 2*pi/size for a periodic SineWaves")

    def evaluate(self, x, y):
        """Heights and slopes ``(h, hx, hy)`` at points ``x, y`` (metres, any equal shapes)."""
        lift = lambda a: jnp.reshape(a, (1,) * jnp.ndim(x) + (-1,))  # noqa: E731
        amp, kx, ky = lift(self.amplitude), lift(self.kx), lift(self.ky)
        ph = kx * x[..., None] + ky * y[..., None] + lift(self.phase)
        s, c = jnp.sin(ph), jnp.cos(ph)
        return jnp.sum(amp * s, -1), jnp.sum(amp * kx * c, -1), jnp.sum(amp * ky * c, -1)

    def mesh(self, oversample: int = 1) -> MeshSample:
        """Exact heights and slopes on the node grid (see :func:`_analytic_mesh`), separably:
        ``sin(a + b) = sin a cos b + cos a sin b`` with ``a = kx x`` along the columns and
        ``b = ky y + phase`` along the rows, so the sum over waves is six ``(n, W) @ (W, n)``
        products of 1-D sines (a 256^2 render of 6 waves: 8.0 ms, against 11.4 ms with sines
        on the whole grid; the same values to rounding)."""
        _check_oversample(oversample)
        n = self.resolution * oversample
        div = n if self.periodic else n - 1
        dtype = jnp.result_type(self.amplitude, float)
        t = -0.5 * self.size + jnp.arange(n, dtype=dtype) * (self.size / div)
        amp, kx, ky = (jnp.asarray(v, dtype)[:, None] for v in (self.amplitude, self.kx, self.ky))
        a = kx * t[None, :]
        b = ky * t[None, :] + jnp.asarray(self.phase, dtype)[:, None]
        sa, ca, sb, cb = jnp.sin(a), jnp.cos(a), jnp.sin(b), jnp.cos(b)

        def cos_sum(w):  # sum_k w_k cos(a_k + b_k) on the grid (row = y, column = x)
            return (w * cb).T @ ca - (w * sb).T @ sa

        h = (amp * sb).T @ ca + (amp * cb).T @ sa
        return MeshSample(h, cos_sum(amp * kx), cos_sum(amp * ky), self.size, div, self.periodic)

    def sample(self, n: int, dtype=None):
        """Heights on the ``n x n`` sample grid of docs/design.md (for :class:`HeightField`)."""
        dtype = dtype or jnp.result_type(self.amplitude, float)
        t = -0.5 * self.size + jnp.arange(n, dtype=dtype) * (self.size / n)
        return self.evaluate(*jnp.meshgrid(t, t, indexing="xy"))[0]


class GaussianBump(AbstractSurface):
    """``h = amplitude * exp(-|p - center|^2 / (2 sigma^2))`` (a dip when amplitude < 0).

    Bounded by default: the mesh spans the closed square ``[-size/2, size/2]^2`` with
    ``resolution`` nodes per side.
    """

    amplitude: jnp.ndarray
    sigma: jnp.ndarray
    center: jnp.ndarray
    size: float = eqx.field(static=True)
    resolution: int = eqx.field(static=True, default=256)
    periodic: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        _check_size(self.size)
        _checks.integer("resolution", self.resolution, 2)
        if jnp.shape(self.center) != (2,):
            raise ValueError(f"center must have shape (2,), got {jnp.shape(self.center)}")

    def evaluate(self, x, y):
        dx = x - self.center[0]
        dy = y - self.center[1]
        g = self.amplitude * jnp.exp(-(dx * dx + dy * dy) / (2 * self.sigma**2))
        return g, -g * dx / self.sigma**2, -g * dy / self.sigma**2

    def mesh(self, oversample: int = 1) -> MeshSample:
        return _analytic_mesh(self, oversample)
