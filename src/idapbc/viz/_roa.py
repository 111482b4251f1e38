"""Plot of a region of attraction: simulated outcome per grid point and the Hd level-set estimate (2.7)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from idapbc.viz._plots import save_figure  # noqa: E402

__all__ = ["plot_roa"]


def plot_roa(roa: Any, path: str | os.PathLike[str] | None = None) -> Any:
    """Two swept coordinates: converged points (filled), others (crosses), the estimate's boundary.

    Returns the figure, or the written PNG's path when ``path`` is given.
    """
    if len(roa.axes) != 2:
        raise ValueError(f"the plot needs a grid over exactly 2 coordinates, got {len(roa.axes)} ({list(roa.names)})")
    ax0, ax1 = roa.axes
    X, Y = np.meshgrid(ax0, ax1, indexing="ij")
    fig, ax = plt.subplots(figsize=(6.5, 5))
    ok = roa.converged
    ax.scatter(X[ok], Y[ok], s=14, c="tab:green", label="converges, inputs in bounds")
    ax.scatter(X[~ok], Y[~ok], s=14, c="tab:red", marker="x", label="does not")
    if roa.estimate.any() and ax0.size > 1 and ax1.size > 1:
        ax.contour(X, Y, roa.estimate.astype(float), levels=[0.5], colors="tab:blue")
        ax.plot([], [], color="tab:blue", label=f"estimate (2.7): Hd < c = {roa.level:.4g}")
    ax.set_xlabel(roa.names[0])
    ax.set_ylabel(roa.names[1])
    ax.set_title("region of attraction (p0 = 0)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    if path is None:
        return fig
    return save_figure(fig, Path(path))
