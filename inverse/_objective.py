"""Pieces of the image misfit shared by every fit: unknown gain and offset in closed form.

The camera is modelled as ``observed ≈ gain * rendered + offset`` per pixel. For a given
render the least-squares ``gain, offset`` are a 2x2 linear solve, so they are eliminated
(variable projection, Golub & Pereyra 1973): the residual below is the misfit that remains
after the best gain and offset, and its derivatives are those of the projected problem.
"""

from __future__ import annotations

import jax.numpy as jnp


def _safe_div(a, b):
    ok = b > 0
    return jnp.where(ok, a / jnp.where(ok, b, 1.0), 0.0)


def gain_offset(rendered, observed, mask=None, *, offset: bool = True):
    """Least-squares ``(gain, offset)`` with ``observed ≈ gain * rendered + offset``.

    **Arguments:**

    - `rendered`, `observed`: arrays of the same shape (any units).
    - `mask`: optional weights of the same shape (1 = valid pixel, 0 = ignored).
    - `offset`: if False the offset is fixed at 0 and only the gain is fitted.

    **Returns:** scalars ``(gain, offset)``. A constant render (no contrast) gives
    ``gain = mean(observed) / mean(rendered)`` with ``offset = 0`` when ``offset=False``,
    and ``gain = 0, offset = mean(observed)`` otherwise; never NaN.
    """
    w = jnp.ones_like(rendered) if mask is None else jnp.asarray(mask, rendered.dtype)
    sw = jnp.sum(w)
    if not offset:
        return _safe_div(jnp.sum(w * rendered * observed), jnp.sum(w * rendered * rendered)), jnp.zeros((), rendered.dtype)
    mr = _safe_div(jnp.sum(w * rendered), sw)
    mo = _safe_div(jnp.sum(w * observed), sw)
    dr = rendered - mr
    g = _safe_div(jnp.sum(w * dr * (observed - mo)), jnp.sum(w * dr * dr))
    return g, mo - g * mr


def projected_residual(rendered, observed, mask=None, *, offset: bool = True):
    """Residual ``gain * rendered + offset - observed`` (times ``mask``) at the best gain and
    offset of :func:`gain_offset`; same shape as the inputs."""
    g, c = gain_offset(rendered, observed, mask, offset=offset)
    r = g * rendered + c - observed
    return r if mask is None else r * jnp.asarray(mask, r.dtype)
