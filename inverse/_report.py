"""PNG report of a fit: observed, re-rendered, residual, recovered heights."""

from __future__ import annotations

import os

import numpy as np

from ._uncertainty import summary


def write_report(path, observed, result, *, size: float, truth=None, title=None) -> None:
    """Four panels (matplotlib, y up, extent in metres): the observation, the forward map of
    the recovered heights (same gain/offset), their difference, and the heights in mm (plus
    the true heights when `truth` is given); the title adds the fit's uncertainty summary
    (:meth:`inverse.FitResult.uncertainty_summary`) when the result has one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obs = np.asarray(observed, np.float64)
    panels = [("observed", obs, "gray"), ("re-rendered", result.rendered, "gray"), ("residual", result.rendered - obs, "RdBu_r")]
    panels.append(("recovered heights (mm)", 1e3 * result.heights, "viridis"))
    if truth is not None:
        panels.append(("true heights (mm)", 1e3 * (np.asarray(truth) - np.mean(truth)), "viridis"))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.6), constrained_layout=True)
    ext = (-size / 2, size / 2, -size / 2, size / 2)
    lo, hi = np.percentile(obs, [0.5, 99.5])
    for ax, (name, img, cmap) in zip(axes, panels):
        if name == "residual":
            v = float(np.max(np.abs(img))) or 1.0
            im = ax.imshow(img, origin="lower", extent=ext, cmap=cmap, vmin=-v, vmax=v)
        elif cmap == "gray":
            im = ax.imshow(img, origin="lower", extent=ext, cmap=cmap, vmin=lo, vmax=hi)
        else:
            im = ax.imshow(img, origin="lower", extent=ext, cmap=cmap)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("x (m)")
        fig.colorbar(im, ax=ax, shrink=0.8)
    axes[0].set_ylabel("y (m)")
    status = "converged" if result.converged else "NOT converged"
    head = title or f"{status}: misfit {result.misfit:.4f} of mean, {result.steps} steps, {result.seconds:.1f} s"
    if getattr(result, "height_std", None) is not None:  # what the image determines: one line, and its warning
        head += "\n" + summary(result, warning=False) + (f"\nWARNING: {result.warning}" if result.warning else "")
    fig.suptitle(head, fontsize=9)
    fig.savefig(path, dpi=90, format=None if isinstance(path, (str, os.PathLike)) else "png")  # a file object: PNG
    plt.close(fig)
