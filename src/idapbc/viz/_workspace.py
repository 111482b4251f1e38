"""Plots of the static workspace and the equilibrium manifold (Fig. 3.2)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from idapbc.model import WorkspaceMap
from idapbc.viz._plots import plt, save_figure
from idapbc.viz._units import quantity_label, signal_units

__all__ = ["plot_equilibrium_manifold", "plot_workspace"]


def _label(name: str) -> str:
    return f"{name}: " + quantity_label(signal_units([name], []).q[0])


def _extent(wm: WorkspaceMap) -> list[float]:
    g0, g1 = wm.grid
    return [float(g0[0]), float(g0[-1]), float(g1[0]), float(g1[-1])]


def plot_workspace(wm: WorkspaceMap, path: str | os.PathLike[str] | None = None, title: str = "") -> Any:
    """Feasible static poses (tensions inside the bounds) on the grid; saved as PNG if ``path``."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    status = np.where(np.isnan(wm.tensions[..., 0]), 0, np.where(wm.feasible, 2, 1)).astype(float)
    ax.imshow(status.T, origin="lower", extent=_extent(wm), aspect="auto", cmap="RdYlGn", vmin=0, vmax=2,
              interpolation="nearest")
    lo, hi = wm.bounds
    ax.set_xlabel(_label(wm.axes[0]))
    ax.set_ylabel(_label(wm.axes[1]))
    ax.set_title(title or f"static workspace: green = equilibrium with tensions in [{lo.min():g}, {hi.max():g}]\n"
                 "yellow = equilibrium outside the bounds, red = no equilibrium")
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_equilibrium_manifold(wm: WorkspaceMap, path: str | os.PathLike[str] | None = None, title: str = "") -> Any:
    """The solved coordinate(s) of (3.12) over the grid (Fig. 3.2 for the planar robot)."""
    k = max(len(wm.solved_names), 1)
    fig, axes = plt.subplots(1, k, figsize=(6 * k, 4.5), squeeze=False)
    for j in range(k):
        ax = axes[0, j]
        if wm.solved_names:
            data = np.where(wm.feasible | ~np.isnan(wm.tensions[..., 0]), wm.solved[..., j], np.nan)
            im = ax.imshow(data.T, origin="lower", extent=_extent(wm), aspect="auto", cmap="viridis")
            fig.colorbar(im, ax=ax, label=_label(wm.solved_names[j]))
            ax.set_title(title or f"equilibrium manifold (3.12): {wm.solved_names[j]}({wm.axes[0]}, {wm.axes[1]})")
        else:
            ax.set_title("fully actuated: every pose is an equilibrium")
        ax.set_xlabel(_label(wm.axes[0]))
        ax.set_ylabel(_label(wm.axes[1]))
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig
