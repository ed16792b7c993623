"""Plane sections of the caustic sheets: the surface -> floor map, its Jacobian, folds and cusps.

The floor point of a ray is ``X = P + sigma r`` with ``sigma = (-depth - P_z) / r_z``. Since
``X_u = p_u(sigma) + sigma_u r`` and the ``r`` terms drop out of ``det[., ., r]``,
``det[X_u, X_v, r] = a sigma^2 + b sigma + c``, while ``det[X_u, X_v, r] = det2(X_u, X_v) r_z``
(both in the floor plane). So the Jacobian determinant of ``(u, v) -> (X, Y)`` is

    J = (a sigma^2 + b sigma + c) / r_z,

zero exactly where ``sigma`` is a focal distance: the caustic curves on the floor are the
images of the zero set of ``J`` (the map's critical curves). The irradiance of one preimage
is ``flux * T / |J|`` (flux = E0 |N·L| per unit ``du dv``).

The contour and cusp search (:func:`critical_curves`) is NumPy / scikit-image, for plots and
analysis, not for gradients.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
from skimage import measure

from ._optics import beer_lambert


def _floor_sigma(field, depth):
    rz = field.r[..., 2]
    down = rz < 0
    sigma = jnp.where(down, (-depth - field.p[..., 2]) / jnp.where(down, rz, -1.0), 0.0)
    return sigma, rz, down


def plane_map(field, depth):
    """Floor points and Jacobian of the map ``(u, v) -> (X, Y)`` onto the plane ``z = -depth``.

    **Returns:** ``(X, jac, valid)``: ``X`` ``(..., 2)`` floor coordinates (m, not wrapped);
    ``jac`` ``(..., 2, 2)`` with ``jac[..., k, 0] = dX_k/du``, ``jac[..., k, 1] = dX_k/dv``;
    ``valid`` where the ray goes down (elsewhere ``X`` is the surface point, ``jac`` zero).
    """
    sigma, rz, down = _floor_sigma(field, depth)
    safe_rz = jnp.where(down, rz, -1.0)
    cols = []
    for pd, rd in ((field.p_u, field.r_u), (field.p_v, field.r_v)):
        q = pd + sigma[..., None] * rd
        sig_d = jnp.where(down, -q[..., 2] / safe_rz, 0.0)
        cols.append((q + sig_d[..., None] * field.r)[..., :2])
    x = (field.p + sigma[..., None] * field.r)[..., :2]
    jac = jnp.where(down[..., None, None], jnp.stack(cols, axis=-1), 0.0)
    return x, jac, down


def plane_jacobian(field, depth):
    """``J = (a sigma^2 + b sigma + c) / r_z``: the determinant of :func:`plane_map`'s Jacobian
    (floor area per unit ``du dv``, signed; 0 for rays that do not reach the floor)."""
    a, b, c = field.coefficients()
    sigma, rz, down = _floor_sigma(field, depth)
    return jnp.where(down, (a * sigma**2 + b * sigma + c) / jnp.where(down, rz, -1.0), 0.0)


def plane_irradiance(field, depth):
    """Floor irradiance carried by each ray: ``E = flux * T / |J|`` (W/m² for E0 in W/m²).

    The irradiance at a floor point is the sum of ``E`` over all its preimages. ``+inf``
    on a caustic (``J = 0``), 0 for rays that do not reach the floor. Absorption, when the
    field has it, acts along the in-water path ``sigma``.
    """
    jac = plane_jacobian(field, depth)
    sigma, _, down = _floor_sigma(field, depth)
    t = field.trans if field.absorption is None else field.trans * beer_lambert(sigma, field.absorption)
    ok = jac != 0
    e = jnp.where(ok, field.flux * t / jnp.abs(jnp.where(ok, jac, 1.0)), jnp.inf)
    return jnp.where(down, e, 0.0)


@dataclasses.dataclass(frozen=True)
class CausticCurve:
    """One piece of a caustic section. ``points`` ``(m, 2)`` floor coordinates (m);
    ``params`` ``(m, 2)`` the preimages as fractional grid indices ``(row, column)``;
    ``tangency`` ``(m,)`` the cosine between the map's kernel direction and the normal of
    the critical curve (±1: a clean fold, 0: a cusp); ``sheet`` 1 or 2 (which focal sheet
    crosses the plane there, when known, else 0)."""

    points: np.ndarray
    params: np.ndarray
    tangency: np.ndarray
    sheet: int = 0


@dataclasses.dataclass(frozen=True)
class Section:
    """Caustic curves of a plane section: fold curves (``curves``) and cusp points.

    ``cusps`` ``(k, 2)`` floor coordinates and ``cusp_params`` ``(k, 2)`` fractional grid
    indices ``(row, column)`` of the cusps; every other point of ``curves`` is a fold point.
    """

    curves: list
    cusps: np.ndarray
    cusp_params: np.ndarray


def _bilinear(a, rows, cols):
    """Bilinear interpolation of ``a`` (``(R, C, ...)``) at fractional indices inside the grid."""
    r0 = np.clip(np.floor(rows).astype(int), 0, a.shape[0] - 2)
    c0 = np.clip(np.floor(cols).astype(int), 0, a.shape[1] - 2)
    fr = (rows - r0).reshape((-1,) + (1,) * (a.ndim - 2))
    fc = (cols - c0).reshape((-1,) + (1,) * (a.ndim - 2))
    return (
        a[r0, c0] * (1 - fr) * (1 - fc) + a[r0, c0 + 1] * (1 - fr) * fc + a[r0 + 1, c0] * fr * (1 - fc)
        + a[r0 + 1, c0 + 1] * fr * fc
    )


def _wrap(a):
    """Append the first column after the last, then the first row after the last."""
    a = np.concatenate([a, a[:, :1]], 1)
    return np.concatenate([a, a[:1]], 0)


def _wrap_points(x, period):
    """:func:`_wrap` for image points: the appended copies are shifted by one period."""
    xp = _wrap(x)
    xp[:, -1, 0] += period
    xp[-1, :, 1] += period
    return xp


def _split_jumps(curve: CausticCurve, period):
    """Wrap points into ``[-period/2, period/2)`` and split where the wrapped curve jumps."""
    pts = np.mod(curve.points + 0.5 * period, period) - 0.5 * period
    jump = np.nonzero(np.any(np.abs(np.diff(pts, axis=0)) > 0.5 * period, axis=1))[0] + 1
    out = []
    for sl in np.split(np.arange(len(pts)), jump):
        if len(sl) > 1:
            out.append(CausticCurve(pts[sl], curve.params[sl], curve.tangency[sl], curve.sheet))
    return out


def _sign_changes(t):
    """``(i, f)``: ``t`` crosses zero at ``i + f`` (linear interpolation), a sample exactly at zero
    counting when its neighbours have opposite signs."""
    i = np.nonzero(t[:-1] * t[1:] < 0)[0]
    out = [(k, t[k] / (t[k] - t[k + 1])) for k in i]
    z = np.nonzero(t[1:-1] == 0)[0] + 1
    return out + [(k, 0.0) for k in z if t[k - 1] * t[k + 1] < 0]


def critical_curves(points, jacobian, *, valid=None, period=None, sheet_of=None) -> Section:
    """Critical curves of a 2-D map on a grid and their images, with folds and cusps.

    **Arguments:**

    - `points`: ``(R, C, 2)`` image of every grid node (e.g. floor points, metres).
    - `jacobian`: ``(R, C, 2, 2)`` derivatives per unit *grid index*: ``[..., k, 0]`` along
      columns, ``[..., k, 1]`` along rows.
    - `valid`: ``(R, C)`` mask of usable nodes (default all).
    - `period`: the map is periodic with this period in both parameter and image (a periodic
      height field): contours cross the seam and points are wrapped into the square.
    - `sheet_of`: optional ``(R, C)`` function of the node whose rounding labels a curve's sheet.

    The critical curves are the zero contours of ``det`` (marching squares, linear
    interpolation). On them the Jacobian has rank one; its kernel ``k`` (an adjugate column,
    oriented continuously along the contour) is transverse to the contour at a fold and
    tangent at a cusp (Whitney). Cusps are the sign changes of
    ``tangency = (grad det · k) / (|grad det| |k|)`` along each contour, refined by linear
    interpolation. A degenerate critical curve mapped to one point (the axis sheet of a
    sphere) has tangency ≈ 0 everywhere and is not classified meaningfully.
    """
    x = np.asarray(points, float)
    jac = np.asarray(jacobian, float)
    valid = np.ones(x.shape[:2], bool) if valid is None else np.asarray(valid, bool)
    det = jac[..., 0, 0] * jac[..., 1, 1] - jac[..., 0, 1] * jac[..., 1, 0]
    lab = None if sheet_of is None else np.asarray(sheet_of, float)
    if period is not None:  # contours cross the seam
        x, jac, det, valid = _wrap_points(x, period), _wrap(jac), _wrap(det), _wrap(valid)
        lab = None if lab is None else _wrap(lab)
    grad = np.stack(np.gradient(det)[::-1], axis=-1)  # (d/dcolumn, d/drow), index units
    curves, cusps, cusp_params = [], [], []
    for c in measure.find_contours(np.where(valid, det, np.nan), 0.0):
        if len(c) < 2:
            continue
        rows, cols = c[:, 0], c[:, 1]
        j = _bilinear(jac, rows, cols)
        k1 = np.stack([-j[:, 0, 1], j[:, 0, 0]], -1)  # adjugate columns: both span ker J
        k2 = np.stack([j[:, 1, 1], -j[:, 1, 0]], -1)
        k = np.where((np.sum(k1 * k1, -1) >= np.sum(k2 * k2, -1))[:, None], k1, k2)
        for i in range(1, len(k)):  # orient continuously along the contour
            if np.dot(k[i], k[i - 1]) < 0:
                k[i] = -k[i]
        g = _bilinear(grad, rows, cols)
        norm = np.linalg.norm(g, axis=-1) * np.linalg.norm(k, axis=-1)
        tan = np.sum(g * k, -1) / np.where(norm > 0, norm, 1.0)
        pts = _bilinear(x, rows, cols)
        for i, f in _sign_changes(tan):
            cusps.append(pts[i] + f * (pts[i + 1] - pts[i]))
            cusp_params.append(c[i] + f * (c[i + 1] - c[i]))
        sheet = 0 if lab is None else int(np.round(np.median(_bilinear(lab, rows, cols))))
        curve = CausticCurve(pts, c, tan, sheet)
        curves.extend([curve] if period is None else _split_jumps(curve, period))
    cusps = np.reshape(np.array(cusps, float), (-1, 2))
    if period is not None and len(cusps):
        cusps = np.mod(cusps + 0.5 * period, period) - 0.5 * period
    return Section(curves, cusps, np.reshape(np.array(cusp_params, float), (-1, 2)))


def caustic_section(field, depth) -> Section:
    """The caustic curves of ``field`` (a :class:`RayField` on a grid) on the floor
    ``z = -depth``: folds and cusps, see :func:`critical_curves`. Each curve is labelled with
    the focal sheet (1 or 2) that crosses the floor there."""
    if field.spacing is None:
        raise ValueError("field must live on a regular grid (spacing is None)")
    x, jac, valid = plane_map(field, depth)
    du, dv = field.spacing
    jac_idx = np.asarray(jac) * np.array([du, dv])
    sigma = np.asarray(_floor_sigma(field, depth)[0])
    s1, s2 = (np.asarray(s) for s in field.foci())
    label = np.where(np.abs(sigma - s1) <= np.abs(sigma - s2), 1.0, 2.0)
    return critical_curves(x, jac_idx, valid=np.asarray(valid), period=field.period, sheet_of=label)
