"""Shared test helpers: reference data, relative errors, finite-difference checks."""

import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

DATA = pathlib.Path(__file__).parent / "data"


def load_reference(name):
    d = np.load(DATA / f"{name}.npz")
    return d["heights"], d["irradiance"], json.loads(str(d["meta"]))


def rel_l2(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def fd_directional(f, x, v, eps=1e-6):
    """Central finite difference of scalar f along v (float64)."""
    return (f(x + eps * v) - f(x - eps * v)) / (2 * eps)


def check_grad(f, x, key, eps=1e-6, rtol=1e-5, n_dirs=2):
    """Compare jax.grad(f)(x) . v with a central difference along random directions v."""
    g = jax.jit(jax.grad(f))(x)
    assert np.all(np.isfinite(np.asarray(g)))
    fj = jax.jit(f)
    for k in jax.random.split(key, n_dirs):
        v = jax.random.normal(k, jnp.shape(x), dtype=jnp.float64)
        ad = float(jnp.vdot(g, v))
        fd = float(fd_directional(fj, x, v, eps))
        assert abs(ad - fd) <= rtol * max(abs(fd), 1e-12) + 1e-9, (ad, fd)
    return g


def sine_field(n, size, waves, dtype=np.float64):
    """Heights of sum A sin(kx x + ky y + phase) on the DESIGN grid."""
    t = -size / 2 + np.arange(n) * size / n
    x, y = np.meshgrid(t, t, indexing="xy")
    h = np.zeros((n, n), dtype)
    for a, kx, ky, ph in waves:
        h += a * np.sin(kx * x + ky * y + ph)
    return h
