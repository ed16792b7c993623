"""Dispersion in caustics: water's index falls from 1.343 at 400 nm to 1.330 at 700 nm
(:func:`jaxcaustics.water_index`, 20 °C), so blue light refracts more: it focuses at a
shallower depth, and under an oblique sun it lands nearer the point below where it entered.

Left: the crest of a sine wave h = A cos kx (A k = 0.1, period 10 cm; a bounded 6 cm patch
around the crest) under the overhead sun: the floor's colour across x against the floor depth,
each depth normalised to its own brightest pixel (so the picture shows hues, not intensities).
The crest focuses near the paraxial depth 1 / ((1 - 1/n) A k²), blue (dashed, 400 nm) 3 %
before red (700 nm): above the focus the crest's line is bluish (blue is nearer its focus), and
past it each colour's caustic opens into two folds, blue's the widest (violet outer edges).

Right: six waves (max slope 0.12) on a 30 cm square under a sun 30° above the horizon
travelling +x, the floor 80 cm down, beyond the first foci. Every colour's pattern is the same
shifted along x, red the furthest (its refracted ray is the least steep): bright lines have a
blue edge on their -x side and a red one on their +x side. The script measures that shift
(cross-correlation of the 400 and 700 nm maps) against Snell's law for flat water.

Tone map: linear sRGB (16 wavelengths 400-700 nm, equal-energy light, :func:`jaxcaustics.srgb_weights`:
flat water is grey) divided by a white level (left: each row's largest channel; right: the
99.5th percentile of the channels), clipped to [0, 1] (out-of-gamut negative channels to 0),
then sRGB-encoded (IEC 61966-2-1 transfer curve). No absorption.

    python examples/dispersion_rgb.py           # writes docs/dispersion_rgb.png
"""

import pathlib
import time

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxcaustics as jc

WL = np.linspace(400.0, 700.0, 16)
WEIGHTS = jc.srgb_weights(WL)
OUT = pathlib.Path(__file__).resolve().parents[1] / "docs" / "dispersion_rgb.png"


def encode(rgb, white):
    """Linear sRGB -> display values in [0, 1]: clip(rgb / white) and the sRGB transfer curve."""
    v = np.clip(np.asarray(rgb, np.float64) / white, 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)


def crest_versus_depth(n=384, m=512, period=0.1, patch=0.06, ak=0.1, rows=128):
    """``(depths, (rows, L, m) floor profiles across x, A, k)`` under the overhead sun of the
    crest of h = A cos(2 pi x / period): a bounded ``patch``-wide square around the crest (the
    edges of its light stay outside |x| < 0.8 cm down to 1.4 x the focal depth)."""
    k = 2 * np.pi / period
    x = -patch / 2 + np.arange(n) * patch / (n - 1)  # a bounded field's nodes span the closed square
    h = jnp.asarray(np.broadcast_to((ak / k) * np.cos(k * x)[None, :], (n, n)), jnp.float32)
    f_mid = 1 / ((1 - 1 / float(jc.water_index(550.0))) * (ak / k) * k * k)
    depths = np.linspace(0.9 * f_mid, 1.4 * f_mid, rows)
    prof = np.stack([np.asarray(jc.caustic_map_spectral(h, wavelengths_nm=WL, size=patch, depth=float(d),
                                                        resolution=m, periodic=False)[:, m // 2, :]) for d in depths])
    return depths, prof, ak / k, k, patch


def oblique_waves(n=256, size=0.3, depth=0.8, elevation=30.0, slope=0.12):
    """Spectral maps ``(L, n, n)`` of six random waves (max slope ``slope``) under a sun
    ``elevation`` degrees high travelling +x, and the sun's direction."""
    rng = np.random.default_rng(3)
    x = -size / 2 + np.arange(n) * size / n
    xx, yy = np.meshgrid(x, x)
    h = np.zeros((n, n))
    for _ in range(6):
        kx, ky = rng.integers(-6, 7, 2) * 2 * np.pi / size
        h += np.cos(kx * xx + ky * yy + rng.uniform(0, 2 * np.pi)) / max(np.hypot(kx, ky), 1.0)
    hx = np.gradient(h, x, axis=1)
    h *= slope / np.abs(hx).max()
    e = np.radians(elevation)
    sun = np.array([np.cos(e), 0.0, -np.sin(e)])
    maps = jc.caustic_map_spectral(jnp.asarray(h, jnp.float32), size=size, depth=depth, resolution=n, sun=sun,
                                   wavelengths_nm=WL)
    return np.asarray(maps), sun, size, depth


def shift_x(a, b):
    """Shift (pixels, along x) of periodic image ``b`` against ``a``: the peak of their circular
    cross-correlation, refined by a parabola through its neighbours."""
    c = np.fft.ifft2(np.conj(np.fft.fft2(a - a.mean())) * np.fft.fft2(b - b.mean())).real.sum(axis=0)
    i = int(np.argmax(c))
    lo, mid, hi = c[i - 1], c[i], c[(i + 1) % c.size]
    s = i + 0.5 * (lo - hi) / (lo - 2 * mid + hi)
    return s if s < c.size / 2 else s - c.size


t0 = time.perf_counter()
depths, prof, amp, k, patch = crest_versus_depth()
t1 = time.perf_counter()
maps_obl, sun, size_obl, depth_obl = oblique_waves()
t2 = time.perf_counter()

n_of = {lam: float(jc.water_index(lam)) for lam in (400.0, 550.0, 700.0)}
paraxial = {lam: 1 / ((1 - 1 / n) * amp * k * k) for lam, n in n_of.items()}
crest = prof[:, :, prof.shape[2] // 2]  # the crest is at x = 0 (pixel m/2 starts there)
measured = {lam: depths[np.argmax(crest[:, list(WL).index(lam)])] for lam in (400.0, 700.0)}
print(f"crest focus (brightest crest pixel): 400 nm {measured[400.0]:.4f} m, 700 nm {measured[700.0]:.4f} m, "
      f"ratio {measured[700.0] / measured[400.0]:.4f}; paraxial {paraxial[400.0]:.4f} / {paraxial[700.0]:.4f} m, "
      f"ratio {paraxial[700.0] / paraxial[400.0]:.4f}")
# oblique sun: the whole red pattern lands further along +x than the blue one, by
# depth * (tan t_red - tan t_blue) for flat water (Snell: sin t = sin i / n)
sin_i = np.hypot(sun[0], sun[1])
tan_t = {lam: np.tan(np.arcsin(sin_i / n_of[lam])) for lam in (400.0, 700.0)}
snell_mm = 1000 * depth_obl * (tan_t[700.0] - tan_t[400.0])
px_mm = 1000 * size_obl / maps_obl.shape[-1]
got_mm = px_mm * shift_x(maps_obl[0], maps_obl[-1])
print(f"oblique sun: 700 nm pattern shifted {got_mm:+.2f} mm along x from 400 nm "
      f"(Snell, flat water: {snell_mm:+.2f} mm)")
print(f"times: crest sweep {len(depths)} depths x {len(WL)} wavelengths (512^2 maps) {t1 - t0:.1f} s, "
      f"oblique 256^2 x {len(WL)} wavelengths {t2 - t1:.1f} s")

rgb_crest = np.tensordot(prof, WEIGHTS, axes=((1,), (0,)))  # (rows, m, 3)
rgb_obl = np.tensordot(maps_obl, WEIGHTS, axes=((0,), (0,)))  # (n, n, 3)
fig, (a, b) = plt.subplots(1, 2, figsize=(11, 5.2), gridspec_kw={"width_ratios": [1.05, 1]})
half = 100 * patch / 2  # cm
row_white = rgb_crest.max(axis=(1, 2), keepdims=True)  # each depth's own white: hues, not intensities
a.imshow(encode(rgb_crest, row_white), origin="upper", aspect="auto",
         extent=[-half, half, depths[-1] * 100, depths[0] * 100], interpolation="nearest")
for lam, colour in ((400.0, "tab:blue"), (700.0, "tab:red")):
    a.axhline(paraxial[lam] * 100, color=colour, ls="--", lw=0.8,
              label=f"paraxial focus {lam:.0f} nm (n = {n_of[lam]:.4f})")
a.set_xlim(-0.4, 0.4)
a.set_xlabel("x (cm), crest at 0")
a.set_ylabel("floor depth (cm)")
a.set_title("sine crest, overhead sun: blue focuses first (rows normalised)", fontsize=10)
a.legend(loc="lower left", fontsize=7)
b.imshow(encode(rgb_obl, np.percentile(rgb_obl, 99.5)), origin="lower",
         extent=[-size_obl / 2 * 100, size_obl / 2 * 100] * 2)
b.set_xlabel("x (cm)")
b.set_ylabel("y (cm)")
b.set_title(f"six waves, sun 30° high travelling +x, floor {100 * depth_obl:.0f} cm down", fontsize=10)
fig.tight_layout()
fig.savefig(OUT, dpi=80)
print(f"wrote {OUT} ({OUT.stat().st_size / 1024:.0f} KB)")
