"""Independent (NumPy) computations the tests compare with."""

import numpy as np


def snell(d, n, eta):
    """Refract unit direction d at unit normal n (both (..., 3)), eta = n1/n2."""
    ci = -np.sum(d * n, -1, keepdims=True)
    k = 1 - eta**2 * (1 - ci**2)
    return eta * d + (eta * ci - np.sqrt(k)) * n


def fresnel_T(cos_i, eta):
    """Unpolarised Fresnel transmittance, angles from Snell (air -> water: eta = 1/n)."""
    sin_t = eta * np.sqrt(1 - cos_i**2)
    cos_t = np.sqrt(1 - sin_t**2)
    n1, n2 = 1.0, 1.0 / eta
    rs = ((n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t)) ** 2
    rp = ((n1 * cos_t - n2 * cos_i) / (n1 * cos_t + n2 * cos_i)) ** 2
    return 1 - 0.5 * (rs + rp)


def sine_1d_pixel_means(amplitude, k, depth, ior, size, m, samples=2**22):
    """Exact 1-D ray map of h = A sin(k x) under a vertical sun, as pixel means.

    Every surface element dx sends flux E0 dx (vertical sun) to X(x) = x + s t_x; the pixel
    mean is the total dx landing in the pixel over the pixel width (sum over preimages of
    |dx/dX|, integrated), by dense sampling of x with midpoint weights.
    """
    x = -size / 2 + (np.arange(samples) + 0.5) * size / samples
    h = amplitude * np.sin(k * x)
    hx = amplitude * k * np.cos(k * x)
    n = np.stack([-hx, np.zeros_like(hx), np.ones_like(hx)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    d = np.broadcast_to([0.0, 0.0, -1.0], n.shape)
    t = snell(d, n, 1 / ior)
    s = (-depth - h) / t[:, 2]
    X = x + s * t[:, 0]
    u = np.mod(X + size / 2, size) / size * m
    hist = np.bincount(np.floor(u).astype(int) % m, minlength=m) / samples * m
    return hist
