"""Photon splatting baseline (Arvo-style backward ray tracing): the method beams improve on.

Photons start at uniformly random points of the surface, carry the flux of their share of the
surface (``E0 * (N.L)`` per horizontal area, the same beam flux as the beam tracer), are
refracted by the same optics with the surface's exact normal at that point, and are binned
into the pixel they hit. Unbiased, but with Poisson noise ~ 1/sqrt(photons per pixel).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._optics import fresnel_transmittance, refract, surface_normals


def photon_map(surface, light, water, floor, photons: int, key, batch: int = 2**20):
    """Photon-splatted caustic map of an analytic periodic ``surface`` (needs ``evaluate``).

    ``photons`` is rounded up to a multiple of ``batch``. Returns ``(M, M)`` W/m².
    """
    m = floor.resolution
    size = surface.size
    dtype = jnp.result_type(surface.amplitude)
    nb = -(-photons // batch)
    depth = floor.depth.astype(dtype)

    def one(img, k):
        u = jax.random.uniform(k, (batch, 2), dtype, -0.5 * size, 0.5 * size)
        h, hx, hy = surface.evaluate(u[:, 0], u[:, 1])
        p = jnp.stack([u[:, 0], u[:, 1], h], -1)
        d, e = light.rays(p)
        d, e = d.astype(dtype), e.astype(dtype)
        n = surface_normals(hx, hy)
        eta = 1.0 / water.ior.astype(dtype)
        t, tir = refract(d, n, eta)
        s = (-depth - h) / jnp.minimum(t[:, 2], -1e-12)
        X = u[:, 0] + s * t[:, 0]
        Y = u[:, 1] + s * t[:, 1]
        w = e * (hx * d[:, 0] + hy * d[:, 1] - d[:, 2]) * jnp.where(tir, 0.0, 1.0)
        if water.fresnel:
            w = w * fresnel_transmittance(d, n, t, eta, tir)
        ix = jnp.floor((X / size + 0.5) * m).astype(jnp.int32) % m
        iy = jnp.floor((Y / size + 0.5) * m).astype(jnp.int32) % m
        return img.at[iy * m + ix].add(w), None

    img, _ = jax.lax.scan(one, jnp.zeros(m * m, dtype), jax.random.split(key, nb))
    # each photon represents size^2 / (nb*batch) m^2 of surface; divide by the pixel area
    return img.reshape(m, m) * (m * m) / (nb * batch)
