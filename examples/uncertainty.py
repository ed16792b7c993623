"""What the image determines: predicted against actual height errors per wave-number band.

A ripple field with a continuous spectrum (height amplitude ~ k^-2 per Fourier mode, 2.5 to
120 rad/m) on a 2 m square, the floor 1.2 m down, the sun 27 degrees from vertical; its
128^2 caustic map rendered by the fit's own forward model (so the errors are what the noise and
the prior make of it), plus 1 % and 3 % white noise. For each noise level, ``fit_heights`` with
the minimum-norm term (the default with a noise level) and without it (``min_norm=0``), and per
band of |k|: the true heights' RMS per mode, the fit's actual error, its predicted posterior
spread (``mode_std``) and expected error (``mode_error``), and the resolved band shaded. The
third panel: long waves only (0.03 mm at 3.1-4.4 rad/m) under 1 % noise, which the image cannot
lift above its noise: the minimum-norm term holds them at 0 (without it, the noise amplified as
1 / k² makes them worse than leaving them out).

Run: ``python examples/uncertainty.py [out.png]`` (default ``docs/uncertainty.png``; about a
minute on 2 CPU cores, most of it compiling the solver step once).
"""

import sys

import jax.numpy as jnp
import numpy as np

import inverse as inv
from inverse._regimes import RIPPLES, ripple_field
from inverse._uncertainty import band_rms

N = 128
SIZE, DEPTH, IOR, SUN = (RIPPLES[k] for k in ("size", "depth", "ior", "sun"))
NOISES = (0.01, 0.03)


def long_waves(amplitude=3e-5):
    """Heights (m): three waves at 3.1-4.4 rad/m, `amplitude` (m) each, nothing else."""
    x = -SIZE / 2 + np.arange(N) * SIZE / N
    xx, yy = np.meshgrid(x, x)
    h = amplitude * (np.cos(np.pi * xx + 0.3) + 0.7 * np.sin(np.pi * yy + 1.1) + 0.5 * np.cos(np.pi * (xx + yy) + 2.0))
    return h - h.mean()


def panel(ax, h, noise, edges, label):
    """Fit the noisy image of `h` with and without the minimum-norm term; plot per band of |k|."""
    clean = np.asarray(inv.Scene(SIZE, DEPTH, N, IOR, SUN).render(jnp.asarray(h)).irradiance, np.float64)
    img = clean + noise * clean.mean() * np.random.default_rng(1).standard_normal(clean.shape)
    r = inv.fit_heights(img, size=SIZE, depth=DEPTH, ior=IOR, sun=SUN, noise=noise)
    old = inv.fit_heights(img, size=SIZE, depth=DEPTH, ior=IOR, sun=SUN, noise=noise, min_norm=0.0)
    def rms(x):
        return float(np.sqrt(np.mean(x**2)))

    def modes(x):  # orthonormal coefficients, as mode_std
        return np.fft.fft2(x) / N

    err, err_old = rms(r.heights - h), rms(old.heights - h)
    print(f"{label}, noise {noise:.0%}: {r.message}; heights {err / rms(h):.1%} off ({err_old / rms(h):.1%} without the "
          f"minimum-norm term); RMS error {1e3 * err:.4f} mm, height_std {1e3 * r.height_std[0, 0]:.4f} mm, "
          f"mode_error RMS {1e3 * rms(r.mode_error):.4f} mm")
    print("  " + r.uncertainty_summary())
    truth, got, std, exp, got_old = (band_rms(x, SIZE, edges) for x in (modes(h), modes(r.heights - h), r.mode_std,
                                                                         r.mode_error, modes(old.heights - h)))
    for k0, k1, t, g, s, e, o in zip(edges[:-1], edges[1:], truth, got, std, exp, got_old):
        print(f"    {k0:6.1f}-{k1:6.1f} rad/m: true {1e3 * t:.4f} mm, actual {1e3 * g:.4f} mm, mode_std {1e3 * s:.4f} "
              f"({g / s:.2f}x), mode_error {1e3 * e:.4f} ({g / e:.2f}x); min_norm=0: {1e3 * o:.4f} mm")
    mid = np.sqrt(edges[:-1] * edges[1:])
    if r.resolved_band is not None:
        ax.axvspan(*r.resolved_band, color="0.92", zorder=0, label="resolved band")
    some = truth > 1e-6 * truth.max()
    ax.plot(mid[some], 1e3 * truth[some], color="0.55", lw=1, marker="s", ms=3, label="true heights")
    ax.plot(mid, 1e3 * std, color="C0", lw=1.8, label="predicted: mode_std (posterior)")
    ax.plot(mid, 1e3 * exp, color="C1", lw=1.8, ls="--", label="predicted: mode_error (+ prior bias)")
    ax.plot(mid, 1e3 * got, "ko", ms=4, label="actual error")
    ax.plot(mid, 1e3 * got_old, "o", mfc="none", mec="C3", ms=6, label="actual error, min_norm=0")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("|k| (rad/m)")
    band = "no resolved band" if r.resolved_band is None else f"resolved {r.resolved_band[0]:.3g}-{r.resolved_band[1]:.3g} rad/m"
    ax.set_title(f"{label}, noise {noise:.0%}\nheights {err / rms(h):.0%} off ({err_old / rms(h):.0%} with min_norm=0)\n"
                 f"RMS error {1e3 * err:.3f} mm, height_std {1e3 * r.height_std[0, 0]:.3f} mm; {band}", fontsize=8)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)


def main(out="docs/uncertainty.png"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dk = 2 * np.pi / SIZE
    edges = dk * np.unique(np.round(np.geomspace(0.5, N / 2 + 0.5, 15) - 0.5) + 0.5)  # ring boundaries up to Nyquist, ~log
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), constrained_layout=True)
    ripples = ripple_field(N, SIZE, DEPTH, IOR)  # amplitude ~ k^-2, 2.5-120 rad/m, RMS contrast 0.03
    for ax, noise in zip(axes, NOISES):
        panel(ax, ripples, noise, edges, "ripples")
    panel(axes[2], long_waves(), 0.01, edges, "long waves only (0.03 mm)")
    axes[1].set_ylim(axes[0].get_ylim())
    axes[0].set_ylabel("RMS per orthonormal Fourier mode (mm)")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"{N}² image, {SIZE:g} m square, floor {DEPTH:g} m, sun 27° from vertical, images from the fit's own "
                 "forward model plus white noise", fontsize=10)
    fig.savefig(out, dpi=80)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
