"""Levenberg-Marquardt and Gauss-Newton steps whose traced program holds each derivative once.

The fits' least-squares solves follow optimistix's ``LevenbergMarquardt`` and ``GaussNewton``
step for step (trust-region update, acceptance, Cauchy termination, ``RESULTS``) with a
truncated LSMR inner solve like ``lineax.LSMR(rtol=0, atol=0, max_steps=inner)``, but build
the Jacobian products themselves:

- ``J^T u`` is the VJP of the residual function, i.e. the renderer's hand-written backward
  pass (optimistix linearises with ``jax.linearize`` and gets ``J^T`` by transposing the
  forward-mode rule, itself the VJP of the VJP: a third pass over the rasteriser);
- ``J v`` is the VJP of that VJP (the "double VJP" of :mod:`inverse._forward`), taken once
  per step outside the inner loop;
- each appears once in the compiled step: LSMR's initialisation is folded into its first
  iteration (lineax applies ``A`` and ``A^T`` once more before its loop), and the predicted
  reduction ``|r - J p|^2`` of the trust region comes from recurrences that LSMR carries
  beside ``p`` (optimistix applies ``J`` once more).

The linearisation at the last accepted point is kept between steps as the leaves of its
``jax.vjp`` closure, so a rejected step re-solves from it without re-rendering.

Measured (128^2 weak-regime fit, float32, the shared 2-core machine, CPU seconds): this step
traces in 2.4 s and compiles in 18 s; optimistix's step took 12.8 s and 44.9 s (and cannot
transpose the chunked rasteriser's backward pass at all). The steps themselves are
optimistix's (``tests/test_inverse.py`` runs both side by side: the same accepted points to
~1e-11 in float64).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax import lax

_HIGH_CUTOFF, _LOW_CUTOFF, _HIGH_CONSTANT, _LOW_CONSTANT = 0.99, 0.01, 3.5, 0.25  # optimistix.ClassicalTrustRegion


def _leaves(t):
    return jax.tree_util.tree_leaves(t)


def _map(f, *ts):
    return jax.tree_util.tree_map(f, *ts)


def _dot(a, b):
    return sum(jnp.dot(x.reshape(-1), y.reshape(-1)) for x, y in zip(_leaves(a), _leaves(b)))


def _norm(a):
    return jnp.sqrt(_dot(a, a))


def _scale(c, a):
    return _map(lambda x: (c * x).astype(x.dtype), a)


def _axpy(c, a, b):  # c a + b
    return _map(lambda x, y: (c * x + y).astype(y.dtype), a, b)


def _where(pred, a, b):
    return _map(lambda x, y: jnp.where(pred, x, y), a, b)


def _safe(d):
    return jnp.where(d == 0, jnp.ones_like(d), d)


def _givens(a, b):
    """``(c, s, r)`` with ``[[c, -s], [s, c]] [a, b] = [r, 0]``: lineax's stable form (Choi
    2006), its branches as selects (a ``lax.cond`` inside the solver's loop costs more than
    the whole rotation)."""
    one = jnp.ones_like(a)
    # |b| > |a|
    tau_b = a / _safe(b)
    s_b = jnp.sign(b) / jnp.sqrt(1 + tau_b**2)
    c_b = s_b * tau_b
    r_b = b / _safe(s_b)
    # |a| >= |b|
    tau_a = b / _safe(a)
    c_a = jnp.sign(a) / jnp.sqrt(1 + tau_a**2)
    s_a = c_a * tau_a
    r_a = a / _safe(c_a)
    bigger_b = jnp.abs(b) > jnp.abs(a)
    c, s, r = (jnp.where(bigger_b, u, v) for u, v in ((c_b, c_a), (s_b, s_a), (r_b, r_a)))
    # one of them zero
    bz, az = b == 0, a == 0
    c = jnp.where(bz, jnp.sign(a), jnp.where(az, 0 * one, c))
    s = jnp.where(bz, 0 * one, jnp.where(az, jnp.sign(b), s))
    r = jnp.where(bz, jnp.abs(a), jnp.where(az, jnp.abs(b), r))
    return c, s, r


def lsmr(mv, rmv, b, x_like, steps: int):
    """Truncated LSMR (Fong & Saunders 2011): ``x`` minimising ``|A x - b|`` after `steps`
    iterations, and ``A x``.

    ``mv(v) = A v`` and ``rmv(u) = A^T u`` act on pytrees shaped like `x_like` and `b`. The
    iterates are those of ``lineax.LSMR(rtol=0, atol=0, max_steps=steps, conlim=inf)`` (the
    same recurrences, from SciPy's ``lsmr``; it stops early only on an exact breakdown), but
    each of ``mv`` and ``rmv`` is traced once: the initialisation ``v1 = A^T b / |A^T b|`` is
    the first pass of the loop (its ``A v``, of ``v = 0``, is wasted: a ``lax.cond`` around it
    made every iteration ~2x slower on CPU). The loop has no conds (branches are selects). ``A x`` is accumulated from the
    ``A v`` of every iteration by the recurrences of ``x`` (exact in exact arithmetic).

    Returns ``(x, Ax, iterations)``.
    """
    dtype = _leaves(x_like)[0].dtype
    zx = _map(jnp.zeros_like, x_like)
    zu = _map(jnp.zeros_like, b)
    f = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    beta1 = _norm(b)
    st = dict(
        x=zx, Ax=zu, u=_scale(1 / _safe(beta1), b), v=zx, h=zx, hbar=zx, Ah_rest=zu, Ahbar=zu,
        itn=jnp.int32(0), alpha=f(0), beta=beta1, zetabar=f(0), alphabar=f(0), rho=f(1), rhobar=f(1),
        cbar=f(1), sbar=f(0), betadd=f(0), betad=f(0), rhodold=f(1), tautildeold=f(0), thetatilde=f(0),
        zeta=f(0), delta=f(0), normA2=f(0), maxrbar=f(0), minrbar=f(jnp.finfo(dtype).max), condA=f(1),
        istop=jnp.int32(0), normr=beta1, normAr=f(0),
    )

    def body(k, st):
        st = dict(st)
        first = k == 0
        # bidiagonalisation: beta u = A v - alpha u, alpha v = A^T u - beta v (at k = 0: u = b / |b|, v = A^T u)
        av = mv(st["v"])  # at k = 0, A 0: one product wasted per solve, against a cond (~2x per iteration on CPU)
        u_raw = _where(first, st["u"], _axpy(-st["alpha"], st["u"], av))
        beta = jnp.where(first, st["beta"], _norm(u_raw))
        u = _where(first, u_raw, _scale(1 / _safe(beta), u_raw))
        v_raw = _axpy(jnp.where(first, 0, -beta), st["v"], rmv(u))
        alpha_new = _norm(v_raw)
        v_new = _scale(1 / _safe(alpha_new), v_raw)
        ok = beta != 0  # lineax keeps alpha, u, v when beta vanishes
        alpha = jnp.where(ok, alpha_new, st["alpha"])
        u = _where(ok, u, u_raw)
        v = _where(ok, v_new, st["v"])

        def start(st):
            st.update(u=u, v=v, h=v, alpha=alpha, beta=beta, zetabar=alpha * beta, alphabar=alpha, betadd=beta, normA2=alpha**2, normr=beta, normAr=alpha * beta)
            st["istop"] = jnp.where(beta == 0, 1, jnp.where(alpha == 0, 2, 0)).astype(jnp.int32)
            return st

        def iterate(st):
            st["itn"] = st["itn"] + 1
            ah = _axpy(1, av, st["Ah_rest"])  # A h for the h of this iteration
            chat, shat, alphahat = _givens(st["alphabar"], f(0))
            rhoold = st["rho"]
            c, s, rho = _givens(alphahat, beta)
            thetanew = s * alpha
            alphabar = c * alpha
            rhobarold, zetaold = st["rhobar"], st["zeta"]
            thetabar = st["sbar"] * rho
            rhotemp = st["cbar"] * rho
            cbar, sbar, rhobar = _givens(st["cbar"] * rho, thetanew)
            zeta = cbar * st["zetabar"]
            zetabar = -sbar * st["zetabar"]
            c1 = -(thetabar * rho / (rhoold * rhobarold))
            hbar = _axpy(c1, st["hbar"], st["h"])
            ahbar = _axpy(c1, st["Ahbar"], ah)
            c2 = zeta / (rho * rhobar)
            x = _axpy(c2, hbar, st["x"])
            ax = _axpy(c2, ahbar, st["Ax"])
            c3 = -(thetanew / rho)
            h = _axpy(c3, st["h"], v)
            ah_rest = _scale(c3, ah)
            # estimate of |r|
            betaacute = chat * st["betadd"]
            betacheck = -shat * st["betadd"]
            betahat = c * betaacute
            betadd = -s * betaacute
            thetatildeold = st["thetatilde"]
            ctildeold, stildeold, rhotildeold = _givens(st["rhodold"], thetabar)
            thetatilde = stildeold * rhobar
            rhodold = ctildeold * rhobar
            betad = -stildeold * st["betad"] + ctildeold * betahat
            tautildeold = (zetaold - thetatildeold * st["tautildeold"]) / rhotildeold
            taud = (zeta - thetatilde * tautildeold) / rhodold
            delta = st["delta"] + betacheck**2
            normr = jnp.sqrt(delta + (betad - taud) ** 2 + betadd**2)
            normA2 = st["normA2"] + beta**2 + alpha**2
            maxrbar = jnp.maximum(st["maxrbar"], rhobarold)
            minrbar = jnp.where(st["itn"] > 1, jnp.minimum(st["minrbar"], rhobarold), st["minrbar"])
            condA = jnp.maximum(maxrbar, rhotemp) / jnp.minimum(minrbar, rhotemp)
            st.update(
                x=x, Ax=ax, u=u, v=v, h=h, hbar=hbar, Ah_rest=ah_rest, Ahbar=ahbar, alpha=alpha, beta=beta, zetabar=zetabar,
                alphabar=alphabar, rho=rho, rhobar=rhobar, cbar=cbar, sbar=sbar, betadd=betadd, betad=betad, rhodold=rhodold,
                tautildeold=tautildeold, thetatilde=thetatilde, zeta=zeta, delta=delta, normA2=normA2, maxrbar=maxrbar,
                minrbar=minrbar, condA=condA, normr=normr, normAr=jnp.abs(zetabar),
            )
            return st

        new = _where(first, start(dict(st)), iterate(dict(st)))
        # lineax's loop runs while istop == 0 (the iteration cap is `steps`)
        return _where(first | (st["istop"] == 0), new, st)

    st = lax.fori_loop(0, steps + 1, body, st)
    return st["x"], st["Ax"], st["itn"]


def _sum_squares(t):
    return _dot(t, t)


def _cauchy(rtol, atol, y, y_diff, f, f_diff):
    """optimistix's ``cauchy_termination`` with its ``rms_norm``."""
    y_ok = optx.rms_norm(_map(lambda d, v: jnp.abs(d) / (atol + rtol * jnp.abs(v)), y_diff, y)) < 1
    f_ok = optx.rms_norm(_map(lambda d, v: jnp.abs(d) / (atol + rtol * jnp.abs(v)), f_diff, f)) < 1
    return y_ok & f_ok


class State(eqx.Module):
    """Solver state between steps (all arrays: one compiled step serves every step).

    - `y`, `residual`, `aux`, `lin`: the last accepted point (an array or a pytree of arrays:
      the height fit with a free camera exponent has ``(heights' unknowns, log gamma)``), its
      residuals, the residual function's auxiliary output there, and the leaves of its
      ``jax.vjp`` closure.
    - `y_eval`: the point the next step evaluates; `pred`: its predicted change of the loss.
    - `step_size`: the trust region's step size (LM damping ``1 / step_size``).
    - `first`: no point evaluated yet; `terminate`: the Cauchy test passed on the last step.
    - `eval_aux`: ``fn``'s aux at the point the last step evaluated, accepted or not.
    """

    y: jnp.ndarray
    residual: tuple
    aux: object
    lin: list
    y_eval: jnp.ndarray
    pred: jnp.ndarray
    step_size: jnp.ndarray
    first: jnp.ndarray
    terminate: jnp.ndarray
    eval_aux: object


def _linearised(fn, y, args):
    return jax.vjp(lambda y: fn(y, args), y, has_aux=True)


_SHAPES: dict = {}  # (fn, structure, shapes, x64) -> shapes of the residual, aux and linearisation


def init(fn, y0, args) -> State:
    """Initial :class:`State` at ``y0`` for the residual function ``fn(y, args) -> (residual,
    aux)`` (reverse-mode differentiable in ``y``). Traces ``fn`` once per configuration for
    the shapes (a fit's levels share them)."""

    def shapes(y):
        out, vjp, aux = _linearised(fn, y, args)
        return out, aux, _leaves(vjp)

    leaves, tdef = jax.tree_util.tree_flatten((y0, args))
    key = (fn, tdef, tuple((np.shape(a), str(a.dtype if hasattr(a, "dtype") else np.asarray(a).dtype)) for a in leaves), bool(jax.config.jax_enable_x64))
    if key not in _SHAPES:
        _SHAPES[key] = jax.eval_shape(shapes, y0)
    out, aux, lin = _SHAPES[key]
    zeros = lambda t: _map(lambda s: np.zeros(s.shape, s.dtype), t)  # noqa: E731  (host arrays: nothing to compile)
    dtype = _leaves(y0)[0].dtype
    return State(y0, zeros(out), zeros(aux), zeros(lin), y0, np.zeros((), dtype), np.ones((), dtype), np.array(True), np.array(False),
                 zeros(aux))


def restart(fn, state: State, args) -> State:
    """A :class:`State` for ``fn``/``args`` (which may compile to another program, with other
    linearisation leaves) that re-evaluates the accepted point ``state.y`` with the same step
    size: its step accepts that point and solves for the same next trial point as ``state``
    would, so the solve's path goes on as if it had used ``fn``/``args`` throughout."""
    new = init(fn, state.y, args)
    return eqx.tree_at(lambda s: s.step_size, new, np.asarray(state.step_size))


@eqx.filter_jit
def step(fn, state: State, args, damped: bool, inner: int, rtol: float, atol: float):
    """One step of Levenberg-Marquardt (``damped``) or Gauss-Newton on ``fn(y, args)``.

    Evaluates and linearises ``fn`` at ``state.y_eval``, accepts or rejects it (LM: optimistix's
    ``ClassicalTrustRegion``; Gauss-Newton: always), tests Cauchy termination on acceptance,
    and solves the damped linear least-squares problem at the accepted point with `inner`
    LSMR iterations for the next ``y_eval``.

    **Returns:** ``(state, done, loss)``: `done` the termination test and `loss`
    ``|residual|^2 / 2`` at the accepted point ``state.y`` (whose ``fn`` aux is
    ``state.aux``). The step's ``optimistix.RESULTS`` is always ``successful`` (the inner
    solve, as lineax's LSMR with zero tolerances, cannot fail; non-finite values are the
    caller's test).
    """
    out, vjp, aux = _linearised(fn, state.y_eval, args)
    lin, tdef = jax.tree_util.tree_flatten(vjp)
    shapes = [(a.shape, a.dtype) for a in lin]
    if shapes != [(a.shape, a.dtype) for a in state.lin]:
        raise ValueError("step: the linearisation's leaves changed shape between steps")
    dtype = _leaves(state.y)[0].dtype
    f0 = 0.5 * _sum_squares(state.residual)
    f1 = 0.5 * _sum_squares(out)
    if damped:
        change = f1 - f0
        accept = (change <= _LOW_CUTOFF * state.pred) | state.first
        good = (change < _HIGH_CUTOFF * state.pred) & (state.pred < 0) & ~state.first
        mul = jnp.where(accept, jnp.where(good, _HIGH_CONSTANT, 1.0), _LOW_CONSTANT).astype(dtype)
        step_size = mul * state.step_size
    else:
        accept, step_size = jnp.array(True), state.step_size
    y_diff = _map(lambda a, b: a - b, state.y_eval, state.y)
    f_diff = _axpy(-1, state.residual, out)
    terminate = accept & _cauchy(rtol, atol, state.y_eval, y_diff, out, f_diff)

    y = _where(accept, state.y_eval, state.y)
    residual = _where(accept, out, state.residual)
    eval_aux = aux
    aux = _where(accept, aux, state.aux)
    # one cond, not a select per leaf (~200 leaves: the selects cost ~3 s of the step's compile)
    lin = lax.cond(accept, lambda: lin, lambda: state.lin)
    vjp = jax.tree_util.tree_unflatten(tdef, lin)  # the linearisation at y

    def jtu(u):  # J^T u: the renderer's hand-written VJP
        return vjp(u)[0]

    _, vjp2 = jax.vjp(jtu, _map(jnp.zeros_like, residual))  # its VJP: v -> J v

    def jv(v):
        return vjp2(v)[0]

    if damped:  # optimistix's damped_newton_step: [J; sqrt(lambda) I] p = [r; 0]
        big = step_size > jnp.finfo(dtype).eps
        lam = jnp.where(big, 1 / jnp.where(big, step_size, 1), jnp.finfo(dtype).max)
        root = jnp.sqrt(lam)
        b = (residual, _map(jnp.zeros_like, y))
        p, ap, _ = lsmr(lambda v: (jv(v), _map(lambda x: root * x, v)),
                        lambda u: _map(lambda a, b: a + root * b, jtu(u[0]), u[1]), b, y, inner)
        jp = ap[0]
    else:
        p, jp, _ = lsmr(jv, jtu, residual, y, inner)
    # predicted change of the loss at y - p under the model |r - J p|^2 / 2
    pred = 0.5 * (_sum_squares(_axpy(-1, jp, residual)) - _sum_squares(residual))
    new = State(y, residual, aux, lin, _map(lambda a, b: a - b, y, p), pred.astype(dtype), step_size, jnp.array(False), terminate, eval_aux)
    return new, terminate, 0.5 * _sum_squares(residual)

