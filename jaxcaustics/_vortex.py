"""Free-surface vortices (Berry & Hajnal 1983) and the analytic shadow of a Rankine vortex.

Conventions (docs/design.md): metres, z up, mean level z = 0; seconds; circulation ``Γ`` in m²/s;
gravity ``g`` in m/s². The free surface of a steady axisymmetric vortex with azimuthal
velocity ``v(r)`` obeys the cyclostrophic balance ``g dη/dr = v²/r`` with ``η → 0`` far away:

- Rankine (solid-body core of radius ``a``, potential vortex outside):
  ``v = Γ r / (2π a²)`` (r ≤ a), ``Γ / (2π r)`` (r > a), so
  ``η = -Γ²/(4π² g a²) (1 - r²/(2a²))`` inside and ``η = -Γ²/(8π² g r²)`` outside
  (value and slope match at r = a: the surface is C¹, its curvature jumps there).
- Lamb–Oseen (Gaussian vorticity; also the Burgers vortex with ``a² = 4ν/α``):
  ``v = Γ/(2π r) (1 - exp(-x))`` with ``x = r²/a²``, so
  ``η = -Γ²/(8π² g a²) F(x)``, ``F(x) = (1 - e^{-x})²/x + 2 (E1(x) - E1(2x))``,
  from ``η(r) = -∫_r^∞ v²/(g s) ds`` (substitute ``u = s²/a²``, then integrate by parts).
  ``F(0) = 2 ln 2``: the centre lies ``Γ² ln2 / (4π² g a²)`` below the mean level, ln 4 / 2
  times as deep as a Rankine vortex of the same ``a, Γ``; far away both are ``-Γ²/(8π² g r²)``.

Several vortices in one scene: their heights add (exact when they are far apart compared
with their cores; the cross term of the velocities is neglected). ``η`` depends on ``Γ²``
only, so the sense of rotation is invisible in a caustic image.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp

from . import _checks
from ._optics import refract
from ._bases import AbstractSurface
from ._surfaces import _analytic_mesh

GRAVITY = 9.81  # m/s²
MODELS = ("rankine", "lamb_oseen")
_LN2 = math.log(2.0)


def dissipating_core_radius(a0, viscosity, t):
    """Core radius ``a(t) = sqrt(a0² + 4 ν t)`` (m) of a vortex spreading by viscosity ``ν``
    (m²/s) for ``t`` seconds (exact for the Lamb–Oseen vortex; the usual model for Rankine)."""
    return jnp.sqrt(jnp.asarray(a0) ** 2 + 4.0 * jnp.asarray(viscosity) * jnp.asarray(t))


def _q(x):
    """``(1 - e^{-x}) / x`` for ``x ≥ 0``, with its Taylor series below 1e-2 (finite gradient at 0)."""
    small = x < 1e-2
    xs = jnp.where(small, 1.0, x)
    series = 1.0 - x / 2 * (1.0 - x / 3 * (1.0 - x / 4 * (1.0 - x / 5)))
    return jnp.where(small, series, -jnp.expm1(-xs) / xs)


def _e1_cf(x, terms: int = 40):
    """``E1(x)`` for ``x >= 2`` from its continued fraction
    ``e^{-x} / (x + 1 - 1²/(x + 3 - 2²/(x + 5 - ...)))``, ``terms`` levels, bottom-up."""
    d = x + (2 * terms + 1)
    for k in range(terms, 0, -1):
        d = x + (2 * k - 1) - k * k / d
    return jnp.exp(-x) / d


@jax.custom_jvp
def _e1_difference(x):
    """``E1(x) - E1(2x)`` for ``x ≥ 0``: ``ln 2 + Σ_k (-1)^k (2^k - 1) x^k / (k k!)`` below 2
    (36 terms; the alternating sum loses at most e^4 ≈ 55 ulp), the continued fraction above.
    Within 4e-15 of F(x) (scipy.special.exp1). jax.scipy.special.exp1 (a per-element series/
    while loop) took 130 µs per float64 value (34 s for 512² nodes); this takes 0.1 µs."""
    small = x < 2.0
    xm = jnp.where(small, x, 0.0)
    xs = jnp.where(small, 2.0, x)
    series = jnp.full_like(x, _LN2)
    term = jnp.ones_like(x)
    for k in range(1, 37):
        term = term * (-xm) / k  # (-x)^k / k!
        series = series + term * (2.0**k - 1.0) / k
    return jnp.where(small, series, _e1_cf(xs) - _e1_cf(2.0 * xs))


@_e1_difference.defjvp
def _e1_difference_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    # d/dx (E1(x) - E1(2x)) = -(e^{-x} - e^{-2x}) / x = -e^{-x} (1 - e^{-x}) / x  (-1 at 0)
    tiny = x < 1e-8
    xs = jnp.where(tiny, 1.0, x)
    der = jnp.where(tiny, -1.0 + 1.5 * x, -jnp.exp(-xs) * -jnp.expm1(-xs) / xs)
    return _e1_difference(x), der * dx


def lamb_oseen_profile(x):
    """``F(x) = (1 - e^{-x})²/x + 2 (E1(x) - E1(2x))`` with ``x = r²/a²`` (dimensionless):
    ``η = -Γ²/(8π² g a²) F``; ``F(0) = 2 ln 2``, ``F'(x) = -((1 - e^{-x})/x)²``."""
    q = _q(x)
    return x * q * q + 2.0 * _e1_difference(x)


def _one_vortex(model, dx, dy, a, gam, g):
    """Height and slopes of one vortex at offsets ``dx, dy`` from its centre."""
    c = gam * gam / (4 * math.pi**2 * g)  # Γ²/(4π² g), m³... times 1/m² below gives metres
    r2 = dx * dx + dy * dy
    a2 = a * a
    if model == "rankine":
        inside = r2 <= a2
        r2s = jnp.where(inside, a2, r2)
        h = jnp.where(inside, -(c / a2) * (1.0 - r2 / (2 * a2)), -c / (2 * r2s))
        s = jnp.where(inside, c / (a2 * a2), c / (r2s * r2s))  # (dη/dr) / r
    else:
        x = r2 / a2
        h = -(c / (2 * a2)) * lamb_oseen_profile(x)
        q = _q(x)
        s = (c / (a2 * a2)) * q * q  # g η' = v²/r  =>  η'/r = Γ² q² / (4π² g a⁴)
    return h, s * dx, s * dy


class Vortices(AbstractSurface):
    """Any number of free-surface vortices on one bounded square (heights add).

    **Arguments:**

    - `center`: ``(k, 2)`` vortex centres ``(x, y)`` in metres (a ``(2,)`` array means one).
    - `core_radius`: ``(k,)`` core radii ``a`` in metres.
    - `circulation`: ``(k,)`` circulations ``Γ`` in m²/s (only ``Γ²`` matters).
    - `size`: side of the square ``[-size/2, size/2]²`` in metres.
    - `resolution`: nodes per side of the mesh (static).
    - `model`: ``"rankine"`` or ``"lamb_oseen"`` (static; see the module docstring).
    - `gravity`: ``g`` in m/s² (static, default 9.81).

    Bounded: the mesh spans the closed square and only its light reaches the floor. The
    ``1/r²`` tail is not flat at the border, but under an overhead sun the dip deflects light
    outward (by ``K / r³``, ``K`` of :func:`rankine_shadow`): the floor square is lit only from
    inside the patch, so the missing surface beyond it changes nothing there.
    """

    center: jnp.ndarray
    core_radius: jnp.ndarray
    circulation: jnp.ndarray
    size: float = eqx.field(static=True)
    resolution: int = eqx.field(static=True, default=256)
    model: str = eqx.field(static=True, default="rankine")
    gravity: float = eqx.field(static=True, default=GRAVITY)
    periodic: bool = eqx.field(static=True, default=False)

    def __init__(self, center, core_radius, circulation, size, resolution=256, model="rankine", gravity=GRAVITY):
        center, core_radius, circulation = (jnp.asarray(a) for a in (center, core_radius, circulation))
        dtype = jnp.result_type(core_radius, circulation, center, float)
        center = center.astype(dtype)
        self.center = center[None] if center.ndim == 1 else center
        self.core_radius = jnp.atleast_1d(jnp.asarray(core_radius, dtype))
        self.circulation = jnp.atleast_1d(jnp.asarray(circulation, dtype))
        self.size = size
        self.resolution = resolution
        self.model = model
        self.gravity = gravity
        self.periodic = False

    def __check_init__(self):
        _checks.positive_number("size", self.size)
        _checks.length("size", self.size)
        _checks.integer("resolution", self.resolution, 2)
        _checks.positive_number("gravity", self.gravity)
        _checks.choice("model", self.model, MODELS)
        k = self.core_radius.shape[0]
        if self.center.shape != (k, 2) or self.core_radius.shape != (k,) or self.circulation.shape != (k,) or k < 1:
            raise ValueError(
                "center must be (k, 2), core_radius and circulation (k,) with k >= 1; got shapes "
                f"{self.center.shape}, {self.core_radius.shape}, {self.circulation.shape}"
            )
        _checks.positive("core_radius", self.core_radius, scalar=False)
        for name, v in (("center", self.center), ("circulation", self.circulation)):
            _checks.array(name, v)

    @property
    def count(self) -> int:
        return self.core_radius.shape[0]

    @property
    def amplitude(self):
        """Height ``η(0)`` (m, negative) of each vortex's own centre."""
        c = self.circulation**2 / (4 * math.pi**2 * self.gravity * self.core_radius**2)
        return -c if self.model == "rankine" else -c * _LN2

    def evaluate(self, x, y):
        """Heights and exact slopes ``(h, hx, hy)`` at points ``x, y`` (metres, equal shapes)."""
        h = hx = hy = jnp.zeros_like(x)
        for i in range(self.count):
            hi, hxi, hyi = _one_vortex(
                self.model, x - self.center[i, 0], y - self.center[i, 1], self.core_radius[i],
                self.circulation[i], self.gravity,
            )
            h, hx, hy = h + hi, hx + hxi, hy + hyi
        return h, hx, hy

    def mesh(self, oversample: int = 1):
        return _analytic_mesh(self, oversample)


# --- the analytic shadow of a Rankine vortex (Berry & Hajnal 1983) --------------------------


class RankineShadow(eqx.Module):
    """Paraxial shadow of a Rankine vortex under an overhead sun (see :func:`rankine_shadow`).

    - `K`: ``(1 - 1/n) depth Γ² / (4π² g)`` (m⁴): a ray through radius r moves out by ``K/r³``
      (outside the core) or ``K r / a⁴`` (inside).
    - `core_disk_radius`: ``a + K/a³`` (m), the floor disk lit by the core's light.
    - `core_intensity`: ``1 / (1 + K/a⁴)²`` (E0 = 1), uniform over that disk.
    - `caustic_radius`: ``(4/3) (3K)^(1/4)`` (m), where the outer rays fold (fold at
      ``r = (3K)^(1/4)`` on the surface); a real caustic only when `has_caustic`.
    - `critical_depth`: ``D* = 4π² g a⁴ / (3 (1 - 1/n) Γ²)`` (m): the caustic exists only for a
      floor deeper than ``D*`` (where the fold point leaves the core).
    - `has_caustic`: ``depth > D*``.
    """

    K: jnp.ndarray
    core_disk_radius: jnp.ndarray
    core_intensity: jnp.ndarray
    caustic_radius: jnp.ndarray
    critical_depth: jnp.ndarray
    has_caustic: jnp.ndarray


def rankine_shadow(core_radius, circulation, depth, ior=1.333, gravity=GRAVITY) -> RankineShadow:
    """Paraxial shadow geometry of one Rankine vortex (metres; E0 = 1, sun overhead).

    Paraxially a ray through surface slope ``∇η`` lands ``(1 - 1/n) depth ∇η`` from where it
    entered; with ``η`` above this gives the radii of :class:`RankineShadow`.
    """
    for name, v in (("core_radius", core_radius), ("depth", depth), ("ior", ior), ("gravity", gravity)):
        _checks.positive(name, v)
    a = jnp.asarray(core_radius, float)
    gam2 = jnp.asarray(circulation, a.dtype) ** 2
    f = (1.0 - 1.0 / jnp.asarray(ior, a.dtype)) * depth
    k = f * gam2 / (4 * math.pi**2 * gravity)
    u = k / a**4
    d_star = depth / (3 * u)  # D* = 4π² g a⁴ / (3 (1 - 1/n) Γ²)
    return RankineShadow(k, a * (1 + u), 1 / (1 + u) ** 2, (4 / 3) * (3 * k) ** 0.25, d_star, depth > d_star)


def rankine_ray_radius(r, core_radius, circulation, depth, ior=1.333, gravity=GRAVITY):
    """Exact (vector Snell) floor radius ``R(r)`` (m) of the overhead ray entering a Rankine
    vortex's surface at radius ``r`` (m): refracted with the true normal at height ``η(r)`` and
    followed to ``z = -depth``."""
    r = jnp.asarray(r, float)
    h, s, _ = _one_vortex("rankine", r, jnp.zeros_like(r), jnp.asarray(core_radius, r.dtype),
                          jnp.asarray(circulation, r.dtype), gravity)
    zero = jnp.zeros_like(r)
    n = jnp.stack([-s, zero, jnp.ones_like(r)], -1) / jnp.sqrt(1 + s * s)[..., None]
    d = jnp.broadcast_to(jnp.asarray([0.0, 0.0, -1.0], r.dtype), n.shape)
    t, _ = refract(d, n, 1.0 / jnp.asarray(ior, r.dtype))
    return r + (-depth - h) / t[..., 2] * t[..., 0]


def rankine_shadow_exact(core_radius, circulation, depth, ior=1.333, gravity=GRAVITY, samples=20001):
    """Exact-Snell counterparts ``(core_disk_radius, caustic_radius, core_intensity)`` of
    :func:`rankine_shadow` (m, m, E0 = 1).

    ``R(a)``; the minimum of ``R(r)`` over ``r > a`` (``R(a)`` when there is no fold), found on
    ``samples`` radii up to 4 paraxial fold radii and refined by one parabolic step; and the centre's
    irradiance ``r dr / (R dR) = (r / R)²`` as ``r → 0`` (the core maps ``r`` to ``R ∝ r``).
    Beyond the slopes, the path ``depth + η`` is shorter than ``depth`` over the dip, which
    lowers the core's spread: the main non-paraxial correction when ``|η(0)|/depth`` is not small.
    """
    a = float(core_radius)
    par = rankine_shadow(core_radius, circulation, depth, ior, gravity)
    r_fold = float((3 * par.K) ** 0.25)
    r = jnp.linspace(a, max(4 * r_fold, 2 * a), samples)
    big = rankine_ray_radius(r, a, circulation, depth, ior, gravity)
    i = int(jnp.argmin(big))
    rmin = float(big[i])
    if 0 < i < samples - 1:  # an interior minimum: a fold
        y0, y1, y2 = (float(big[j]) for j in (i - 1, i, i + 1))
        den = y0 - 2 * y1 + y2
        rmin = y1 - (y2 - y0) ** 2 / (8 * den) if den > 0 else y1
    r0 = 1e-6 * a
    centre = (r0 / float(rankine_ray_radius(jnp.asarray(r0), a, circulation, depth, ior, gravity))) ** 2
    return float(big[0]), min(rmin, float(big[0])), centre
