"""Overlay plots of several runs (``idapbc compare``): q(t) per coordinate and u(t) per input, one colour per run.

Each coordinate (and each input) has its own axis, labelled with its quantity and unit from the run's model
(as :func:`idapbc.viz.plot_trajectory` labels them); every run is one line on each axis it has, in the same
colour on every axis, named in a legend outside the axes.  Targets are dashed grey (one line per distinct
target, the runs named when they differ), input bounds dashed black.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from idapbc.viz._plots import _bounds, _legend, plt, resolve_model, save_figure, target_segments, trajectory_units
from idapbc.viz._units import quantity_label

if TYPE_CHECKING:
    from idapbc.sim import Trajectory

__all__ = ["plot_comparison"]


def _axis_keys(trajs: Sequence[Trajectory], which: str, units: list[Any]) -> list[tuple[str, str]]:
    """``(signal name, unit)`` of every axis, first-seen order over the runs (a name in two units: two axes)."""
    keys: dict[tuple[str, str], None] = {}
    for tr, su in zip(trajs, units, strict=True):
        names = tr.shown[0] if which == "q" else tr.input_names
        for i, name in enumerate(names):
            keys.setdefault((name, getattr(su, which)[i]), None)
    return list(keys)


def _figure(n: int, title: str) -> tuple[Any, list[Any]]:
    fig, axes = plt.subplots(max(n, 1), 1, figsize=(9.0, 1.2 + 2.1 * max(n, 1)), sharex=True, squeeze=False,
                             layout="constrained")
    fig.suptitle(title, fontsize=11)
    axes[-1, 0].set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.grid(True, alpha=0.3)
    return fig, list(axes[:, 0])


def plot_comparison(trajs: Sequence[Trajectory], labels: Sequence[str] | None = None,
                    out: str | os.PathLike[str] | None = None, *, models: Sequence[Any] | None = None,
                    title: str | None = None) -> dict[str, Any]:
    """Overlay the runs ``trajs``: q(t) per coordinate (``"q"``) and u(t) per input (``"u"``), one colour per run.

    Parameters
    ----------
    trajs : trajectories, one per run (at least one)
    labels : legend name of each run (default: each trajectory's scenario)
    out : directory, optional
        Write ``compare_q.png`` and ``compare_u.png`` there and return their paths; otherwise return the figures.
    models : the MechanicalModel of each run, optional
        Gives the units (default: the catalog model each trajectory names).
    title : str, optional
        Title prefix (default: the runs' scenarios, e.g. ``"planar-ucdr vs planar-ucdr-smc"``).

    Returns
    -------
    dict
        ``{"q": Figure, "u": Figure}``, or ``{"q": Path, "u": Path}`` with ``out``.  A figure's axes follow the
        coordinates (inputs) in first-seen order over the runs; on each axis the lines labelled with a run's
        label are that run's signal (exactly one per run having the signal).
    """
    trajs = list(trajs)
    if not trajs:
        raise ValueError("plot_comparison needs at least one trajectory")
    labels = [str(tr.meta.get("scenario") or f"run {k}") for k, tr in enumerate(trajs)] if labels is None else [str(s) for s in labels]
    if len(labels) != len(trajs):
        raise ValueError(f"{len(labels)} labels for {len(trajs)} trajectories")
    if len(set(labels)) != len(labels):
        labels = [f"run {k}: {s}" for k, s in enumerate(labels)]  # the legend must tell the runs apart
    models = [None] * len(trajs) if models is None else list(models)
    units = [trajectory_units(tr, resolve_model(tr, m)) for tr, m in zip(trajs, models, strict=True)]
    colours = [f"C{k % 10}" for k in range(len(trajs))]
    if title is None:
        names = list(dict.fromkeys(str(tr.meta.get("scenario") or tr.meta.get("model") or "run") for tr in trajs))
        title = " vs ".join(names)
    figs: dict[str, Any] = {}

    keys = _axis_keys(trajs, "q", units)
    fig, axes = _figure(len(keys), f"{title}: configuration q(t) per run (dashed: target)")
    for ax, (name, unit) in zip(axes, keys, strict=True):
        targets: dict[float, list[str]] = {}
        for tr, su, label, colour in zip(trajs, units, labels, colours, strict=True):
            names, values = tr.shown
            hits = [i for i, c in enumerate(names) if c == name and su.q[i] == unit]
            if not hits:
                continue
            i = hits[0]
            ax.plot(tr.t, values[:, i], color=colour, label=label)
            for _t0, _t1, tgt in target_segments(tr):
                if np.isfinite(tgt[i]):
                    targets.setdefault(float(tgt[i]), []).append(label)
        for v, who in targets.items():
            runs = "" if len(targets) == 1 else f" ({', '.join(dict.fromkeys(who))})"
            ax.axhline(v, color="0.35", ls="--", lw=0.9, label=f"{name}* = {v:.4g}{runs}")
        ax.set_ylabel(f"{name}: {quantity_label(unit)}")
        _legend(ax)
    figs["q"] = fig

    keys = _axis_keys(trajs, "u", units)
    fig, axes = _figure(len(keys), f"{title}: inputs u(t) per run (dashed black: bounds)")
    for ax, (name, unit) in zip(axes, keys, strict=True):
        bounds: dict[tuple[str, float], None] = {}
        kind = ""
        for tr, su, label, colour in zip(trajs, units, labels, colours, strict=True):
            hits = [i for i, c in enumerate(tr.input_names) if c == name and su.u[i] == unit]
            if not hits:
                continue
            i = hits[0]
            kind = kind or (su.input_quantity if unit == "N" else "")
            ax.plot(tr.t, tr.u[:, i], color=colour, label=label)
            lower, upper = _bounds(tr)
            for key, vals in (("lower", lower), ("upper", upper)):
                if vals[i] is not None:
                    bounds.setdefault((key, vals[i]), None)
        for key, v in bounds:  # after the runs: the legend lists the runs first
            ax.axhline(v, color="k", ls="--", lw=0.9, label=f"{key} bound {v:g}")
        ax.set_ylabel(f"{name}: {quantity_label(unit, kind)}")
        _legend(ax)
    if not keys:
        axes[0].text(0.5, 0.5, "no inputs", ha="center", va="center", transform=axes[0].transAxes)
    figs["u"] = fig

    if out is None:
        return figs
    out = Path(out)
    return {k: save_figure(f, out / f"compare_{k}.png") for k, f in figs.items()}
