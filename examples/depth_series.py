"""Caustic maps of the default wave field at several floor depths (before, at, past the folds).

    python examples/depth_series.py            # writes depth_series.png
"""

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxcaustics as jc
from jaxcaustics.internal import default_waves

surface = default_waves(256, jnp.float32)
depths = [0.3, 0.6, 1.0, 2.0]
fig, axes = plt.subplots(1, len(depths), figsize=(4 * len(depths), 4.2))
for ax, depth in zip(axes, depths):
    res = jc.render(surface, jc.Sun(), jc.Water(), jc.Floor(depth, 256))
    e = np.asarray(res.irradiance)
    ax.imshow(e, origin="lower", extent=[-0.5, 0.5, -0.5, 0.5], cmap="gray", vmin=0, vmax=np.percentile(e, 99.5))
    ax.set_title(f"depth {depth} m: max {e.max():.1f}, mean {e.mean():.3f} W/m²")
    ax.set_xlabel("x (m)")
axes[0].set_ylabel("y (m)")
fig.tight_layout()
fig.savefig("depth_series.png", dpi=80)
print("wrote depth_series.png")
