"""Plots of trajectories (Matplotlib, Agg backend; files written atomically)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from idapbc._io import atomic_write_bytes  # noqa: E402

if TYPE_CHECKING:
    from idapbc.sim import Trajectory

__all__ = ["plot_trajectory", "save_figure"]


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 120) -> Path:
    """Save a figure as PNG atomically and close it."""
    try:
        return atomic_write_bytes(path, lambda fh: fig.savefig(fh, format="png", dpi=dpi))
    finally:
        plt.close(fig)


def _panel_q(traj: Trajectory) -> Any:
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, name in enumerate(traj.coordinate_names):
        (line,) = ax.plot(traj.t, traj.q[:, i], label=name)
        ax.axhline(traj.target[i], color=line.get_color(), ls="--", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q")
    ax.set_title("configuration q(t) (dashed: target q*)")
    ax.legend(loc="best")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def _panel_u(traj: Trajectory) -> Any:
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, name in enumerate(traj.input_names):
        (line,) = ax.plot(traj.t, traj.u[:, i], label=name)
        if not np.allclose(traj.u[:, i], traj.u_unsat[:, i]):
            ax.plot(traj.t, traj.u_unsat[:, i], color=line.get_color(), ls=":", lw=0.8, label=f"{name} (unsaturated)")
    bounds = traj.meta.get("bounds") or {}
    for key in ("lower", "upper"):
        for val in set(v for v in bounds.get(key, []) or [] if v is not None):
            ax.axhline(val, color="k", ls="--", lw=0.6)
    ax.axhline(0.0, color="grey", lw=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("u")
    ax.set_title("inputs u(t) (dashed: bounds)")
    ax.legend(loc="best")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def _panel_Hd(traj: Trajectory) -> Any:
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(traj.t, traj.Hd - traj.Hd.min(), color="C3")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("Hd - min Hd")
    ax.set_yscale("symlog", linthresh=1e-6)
    ax.set_title("desired energy Hd(t) (non-increasing along the closed loop)")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def plot_trajectory(traj: Trajectory, out: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Plot q(t), u(t) and Hd(t).

    With ``out`` (a directory), write ``q.png``, ``u.png``, ``Hd.png`` there and
    return their paths; otherwise return the open figures.
    """
    figs = {"q": _panel_q(traj), "u": _panel_u(traj), "Hd": _panel_Hd(traj)}
    if out is None:
        return figs
    out = Path(out)
    return {k: save_figure(f, out / f"{k}.png") for k, f in figs.items()}
