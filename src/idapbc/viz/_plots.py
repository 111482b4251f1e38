"""Plots of trajectories (Matplotlib, Agg backend outside a Jupyter kernel; files written atomically).

Every axis carries its unit (from the model, see :mod:`idapbc.viz._units`), one axis per
physical quantity (positions, angles, tensions...), targets dashed in the colour of
their signal (one segment per leg), bounds dashed black, legends outside the curves,
the scenario in the title, and the Hd panel titled by what Hd measurably did.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

if not os.environ.get("MPLBACKEND", "").startswith("module://"):  # a Jupyter kernel's inline/widget backend is kept
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from idapbc._io import atomic_write_bytes  # noqa: E402
from idapbc.viz._units import SignalUnits, quantity_label, signal_units  # noqa: E402

if TYPE_CHECKING:
    from idapbc.sim import Trajectory

__all__ = ["PANELS", "hd_behaviour", "plot_overview", "plot_trajectory", "resolve_model", "save_figure", "target_segments", "trajectory_units",
           "trajectory_velocities"]

PANELS = ("q", "u", "Hd", "p", "lengths", "z", "monitors")


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 110) -> Path:
    """Save a figure as PNG atomically and close it."""
    try:
        return atomic_write_bytes(path, lambda fh: fig.savefig(fh, format="png", dpi=dpi))
    finally:
        plt.close(fig)


def resolve_model(traj: Trajectory, model: Any = None) -> Any:
    """``model`` if given, else the catalog model the trajectory names (with its controller parameters), else None."""
    if model is not None:
        return model
    from idapbc.model import get_model, list_models

    name = traj.meta.get("model")
    if name in list_models() and traj.meta.get("model_kind") != "port-hamiltonian":
        params = traj.meta.get("controller_params") or None
        try:
            return get_model(name, params)
        except Exception:  # noqa: BLE001 - parameters of another version of the model: draw with the defaults
            return get_model(name)
    return None


def trajectory_units(traj: Trajectory, model: Any = None) -> SignalUnits:
    """Units of ``traj``'s signals (see :func:`idapbc.viz._units.signal_units`)."""
    kind = "tension" if "min_tension" in traj.metrics else "force"
    return signal_units(traj.shown[0], traj.input_names, model, input_kind=kind)


def target_segments(traj: Trajectory) -> list[tuple[float, float, np.ndarray]]:
    """``(t_start, t_end, q*)`` per leg (one segment without legs)."""
    legs = traj.metrics.get("legs") or []
    if not legs:
        return [(float(traj.t[0]), float(traj.t[-1]), np.asarray(traj.target, dtype=float))]
    out = []
    for i, leg in enumerate(legs):
        t0 = float(leg["t_start"])
        t1 = float(legs[i + 1]["t_start"]) if i + 1 < len(legs) else float(traj.t[-1])
        out.append((t0, t1, np.array([np.nan if v is None else v for v in leg["target"]], dtype=float)))
    return out


def hd_behaviour(traj: Trajectory, rtol: float = 1e-6) -> dict[str, Any]:
    """What Hd did: the largest rise between samples within a leg (Hd changes at a leg switch), measured.

    ``non_increasing`` is True when no rise exceeds ``rtol * max(1, range of Hd)`` (integration error).
    """
    Hd = np.asarray(traj.Hd, dtype=float)
    t = np.asarray(traj.t, dtype=float)
    finite = np.isfinite(Hd)
    if Hd.size < 2 or not finite.any():
        return {"non_increasing": None, "max_rise": None, "t_max_rise": None, "tolerance": None, "reason": "no Hd samples"}
    starts = [seg[0] for seg in target_segments(traj)]
    leg = np.searchsorted(np.asarray(starts), t, side="right") - 1
    d = np.diff(Hd)
    same_leg = leg[1:] == leg[:-1]
    d = np.where(same_leg & np.isfinite(d), d, -np.inf)
    k = int(np.argmax(d))
    rise = float(max(d[k], 0.0))
    span = float(np.nanmax(Hd) - np.nanmin(Hd))
    tol = rtol * max(1.0, span)
    reasons = []
    if traj.u_unsat.size and not np.allclose(traj.u, traj.u_unsat):
        reasons.append("saturation active")
    dist = traj.meta.get("disturbance") or {}
    if isinstance(dist, dict) and (dist.get("matched") or dist.get("unmatched")):
        reasons.append("disturbance acting")
    if traj.meta.get("control_rate"):
        reasons.append("sampled-data control")
    pp = traj.meta.get("plant_params") or {}
    cp = traj.meta.get("controller_params") or {}
    if any(not np.isclose(float(pp[k_]), float(cp.get(k_, pp[k_]))) for k_ in pp):
        reasons.append("plant differs from the model")
    return {"non_increasing": rise <= tol, "max_rise": rise, "t_max_rise": float(t[k + 1]) if rise > 0 else None,
            "tolerance": tol, "reason": ", ".join(reasons)}


def _title(traj: Trajectory, what: str, title: str | None) -> str:
    name = title or traj.meta.get("scenario") or traj.meta.get("model") or "trajectory"
    return f"{name}: {what}"


def _legend(ax: Any) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8, frameon=False)


def _group_figure(n: int, traj: Trajectory, what: str, title: str | None) -> tuple[Any, np.ndarray]:
    fig, axes = plt.subplots(n, 1, figsize=(8.0, 1.2 + 2.3 * n), sharex=True, squeeze=False, layout="constrained")
    fig.suptitle(_title(traj, what, title), fontsize=11)
    axes[-1, 0].set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.grid(True, alpha=0.3)
    return fig, axes[:, 0]


def _leg_lines(ax: Any, traj: Trajectory) -> None:
    for t0, _t1, _ in target_segments(traj)[1:]:
        ax.axvline(t0, color="0.5", ls=":", lw=0.8)


def _panel_q(traj: Trajectory, su: SignalUnits, title: str | None) -> Any:
    groups = su.groups("q")
    ph = not traj.mechanical
    what = "state x(t) (dashed: target x*)" if ph else "configuration q(t) (dashed: target q*)"
    fig, axes = _group_figure(len(groups), traj, what, title)
    segs = target_segments(traj)
    names, values = traj.shown
    for ax, (unit, idx) in zip(axes, groups, strict=True):
        for i in idx:
            name = names[i]
            (line,) = ax.plot(traj.t, values[:, i], label=name)
            for j, (t0, t1, tgt) in enumerate(segs):
                if np.isfinite(tgt[i]):
                    ax.plot([t0, t1], [tgt[i], tgt[i]], color=line.get_color(), ls="--", lw=1.0,
                            label=f"{name}* = {tgt[i]:.4g}" + (f" (leg {j + 1})" if len(segs) > 1 else ""))
        ax.set_ylabel(quantity_label(unit))
        _leg_lines(ax, traj)
        _legend(ax)
    return fig


def _bounds(traj: Trajectory) -> tuple[list[float | None], list[float | None]]:
    b = traj.meta.get("bounds") or {}
    m = len(traj.input_names)

    def vec(key: str) -> list[float | None]:
        v = b.get(key)
        if v is None:
            return [None] * m
        v = list(v) if isinstance(v, (list, tuple)) else [v] * m
        return [None if x is None or not np.isfinite(float(x)) else float(x) for x in v]

    return vec("lower"), vec("upper")


def _panel_u(traj: Trajectory, su: SignalUnits, title: str | None, bounds: Any = None) -> Any:
    groups = su.groups("u")
    fig, axes = _group_figure(len(groups), traj, "inputs u(t) (dashed: bounds; dotted: before saturation)", title)
    lower, upper = _bounds(traj) if bounds is None else ([None if v is None else float(v) for v in bounds[0]],
                                                          [None if v is None else float(v) for v in bounds[1]])
    for ax, (unit, idx) in zip(axes, groups, strict=True):
        drawn: set[tuple[str, float]] = set()
        for i in idx:
            name = traj.input_names[i]
            (line,) = ax.plot(traj.t, traj.u[:, i], label=name)
            if traj.u_unsat.size and not np.allclose(traj.u[:, i], traj.u_unsat[:, i]):
                ax.plot(traj.t, traj.u_unsat[:, i], color=line.get_color(), ls=":", lw=0.9, label=f"{name} before saturation")
            for key, vals in (("lower", lower), ("upper", upper)):
                v = vals[i]
                if v is not None and (key, v) not in drawn:
                    drawn.add((key, v))
                    ax.axhline(v, color="k", ls="--", lw=0.9, label=f"{key} bound {v:g}")
        if 0.0 not in {v for _, v in drawn}:
            ax.axhline(0.0, color="0.6", lw=0.5)
        ax.set_ylabel(quantity_label(unit, su.input_quantity if unit == "N" and su.input_quantity else ""))
        _leg_lines(ax, traj)
        _legend(ax)
    return fig


_VELOCITY = {"m": "m/s", "rad": "rad/s"}


def trajectory_velocities(traj: Trajectory, model: Any = None) -> np.ndarray | None:
    """The velocities ``q' = M(q)^-1 p`` at the samples (N, n), with the plant's parameter values
    (``meta["plant_params"]``, else the model's); None when no model is known (or the plant is not mechanical).

    Parameters
    ----------
    traj : Trajectory
    model : MechanicalModel, optional
        Gives M(q) (default: the catalog model the trajectory names).
    """
    model = resolve_model(traj, model)
    if model is None or not traj.mechanical or not hasattr(model, "M") or not traj.q.size:
        return None
    import sympy as sp

    plant = {k: v for k, v in (traj.meta.get("plant_params") or {}).items() if k in model.params}
    values = dict(zip(model.parameter_symbols, model.param_values(plant).tolist(), strict=True))
    M = sp.Matrix(model.M).xreplace(values)
    n, rows = model.n, len(traj.t)
    Mq = np.empty((rows, n, n))
    for i in range(n):
        for j in range(n):
            f = sp.lambdify(list(model.coordinates), M[i, j], modules="numpy")
            Mq[:, i, j] = np.broadcast_to(np.asarray(f(*traj.q.T), dtype=float), (rows,))
    return np.linalg.solve(Mq, np.asarray(traj.p, dtype=float)[:, :, None])[:, :, 0]


def _panel_p(traj: Trajectory, su: SignalUnits, title: str | None, model: Any = None) -> Any:
    """Momenta p(t) per unit, and beside them the velocities q' = M^-1 p in m/s, rad/s (when the model is known)."""
    groups = su.groups("p")
    v = trajectory_velocities(traj, model)
    what = "momenta p(t) and velocities q'(t) = M(q)^-1 p (target 0)" if v is not None else "momenta p(t) (target 0)"
    if v is None:
        fig, axes = _group_figure(len(groups), traj, what, title)
        pairs = [(ax, None) for ax in axes]
    else:
        fig, grid = plt.subplots(len(groups), 2, figsize=(12.0, 1.2 + 2.3 * len(groups)), sharex=True, squeeze=False,
                                 layout="constrained")
        fig.suptitle(_title(traj, what, title), fontsize=11)
        for ax in grid.ravel():
            ax.grid(True, alpha=0.3)
        for ax in grid[-1]:
            ax.set_xlabel("t [s]")
        pairs = [(row[0], row[1]) for row in grid]
    for (ax, vax), (unit, idx) in zip(pairs, groups, strict=True):
        for i in idx:
            ax.plot(traj.t, traj.p[:, i], label=f"p_{traj.coordinate_names[i]}")
        ax.axhline(0.0, color="0.4", ls="--", lw=0.8)
        ax.set_ylabel(quantity_label(unit, "momentum"))
        _leg_lines(ax, traj)
        _legend(ax)
        if vax is not None:
            units = {_VELOCITY.get(su.q[i], "") for i in idx}
            for i in idx:
                vax.plot(traj.t, v[:, i], label=f"{traj.coordinate_names[i]}'")
            vax.axhline(0.0, color="0.4", ls="--", lw=0.8)
            vunit = units.pop() if len(units) == 1 else ""
            vax.set_ylabel(quantity_label(vunit, "velocity" if vunit != "rad/s" else "angular velocity"))
            _leg_lines(vax, traj)
            _legend(vax)
    return fig


def _panel_Hd(traj: Trajectory, su: SignalUnits, title: str | None) -> Any:
    beh = hd_behaviour(traj)
    if beh["non_increasing"] is None:
        what = "desired energy Hd(t): not available"
    elif beh["non_increasing"]:
        what = f"Hd(t) non-increasing (largest rise {beh['max_rise']:.1e} <= tolerance {beh['tolerance']:.0e})"
    else:
        why = f"; {beh['reason']}" if beh["reason"] else ""
        what = f"Hd(t) ROSE: by {beh['max_rise']:.3g} at t = {beh['t_max_rise']:.3g} s{why}"
    fig, axes = _group_figure(1, traj, what, title)
    ax = axes[0]
    segs = target_segments(traj)
    for j, (t0, t1, _) in enumerate(segs):
        sel = (traj.t >= t0) & (traj.t <= t1)
        if sel.any():
            h = traj.Hd[sel]
            label = ("Hd - min Hd" + (" (per leg)" if len(segs) > 1 else "")) if j == 0 else None
            ax.plot(traj.t[sel], h - np.nanmin(h), color="C3", label=label)
    ax.set_yscale("symlog", linthresh=1e-6)
    ax.set_ylabel(f"Hd - min Hd [{su.energy}]" if su.energy else "Hd - min Hd (no unit given)")
    _leg_lines(ax, traj)
    _legend(ax)
    return fig


def _panel_lengths(traj: Trajectory, su: SignalUnits, title: str | None, model: Any) -> Any:
    fig, axes = _group_figure(1, traj, "cable lengths l(t) (dashed: l(q*))", title)
    ax = axes[0]
    mech = None
    if model is not None:
        from idapbc.viz._mechanism import mechanism_for

        try:
            mech = mechanism_for(model)
        except Exception:  # noqa: BLE001 - no geometry: lengths without targets
            mech = None
    segs = target_segments(traj)
    for i in range(traj.lengths.shape[1]):
        (line,) = ax.plot(traj.t, traj.lengths[:, i], label=f"l{i + 1}")
        if mech is not None and mech.cable_lengths is not None:
            for j, (t0, t1, tgt) in enumerate(segs):
                if np.all(np.isfinite(tgt)):
                    li = float(mech.cable_lengths(tgt)[i])
                    ax.plot([t0, t1], [li, li], color=line.get_color(), ls="--", lw=1.0,
                            label=f"l{i + 1}(q*) = {li:.4g}" + (f" (leg {j + 1})" if len(segs) > 1 else ""))
    ax.set_ylabel(quantity_label("m", "cable length"))
    _leg_lines(ax, traj)
    _legend(ax)
    return fig


def _available(traj: Trajectory, panel: str) -> bool:
    if panel == "lengths":
        return bool(traj.lengths.size)
    if panel == "p":
        return bool(np.asarray(traj.p).size)
    if panel in ("z", "monitors"):
        z = getattr(traj, panel, None)
        return z is not None and bool(np.asarray(z).size)
    return True


def _panel_monitors(traj: Trajectory, title: str | None) -> Any:
    """The law's monitor signals (k-bar, sigma*, ...), one axis each (their scales differ)."""
    mon = np.asarray(traj.monitors, dtype=float).reshape(len(traj.t), -1)
    names = list(getattr(traj, "monitor_names", None) or [f"monitor {i + 1}" for i in range(mon.shape[1])])
    fig, axes = _group_figure(mon.shape[1], traj, "monitor signals of the law", title)
    for i, ax in enumerate(axes):
        ax.plot(traj.t, mon[:, i], color=f"C{i % 10}", label=names[i] if i < len(names) else f"monitor {i + 1}")
        ax.set_ylabel(names[i] if i < len(names) else f"monitor {i + 1}")
        _leg_lines(ax, traj)
        _legend(ax)
    return fig


def _panel_z(traj: Trajectory, title: str | None) -> Any:
    """The controller's own state z(t) (observer, estimates...), one axis, named as the law names it."""
    z = np.asarray(traj.z, dtype=float).reshape(len(traj.t), -1)
    names = list(getattr(traj, "z_names", None) or [f"z{i + 1}" for i in range(z.shape[1])])
    fig, axes = _group_figure(1, traj, "controller state z(t)", title)
    for i in range(z.shape[1]):
        axes[0].plot(traj.t, z[:, i], label=names[i] if i < len(names) else f"z{i + 1}")
    axes[0].set_ylabel("controller state (units of the law)")
    _leg_lines(axes[0], traj)
    _legend(axes[0])
    return fig


def plot_overview(traj: Trajectory, *, model: Any = None, title: str | None = None) -> Any:
    """One Matplotlib figure of a run for a notebook: q(t) (or x(t)) per unit with its target dashed, the inputs
    u(t) per unit with the run's bounds dashed, and Hd(t) - min Hd.  :meth:`Trajectory.plot` without a path.

    Parameters
    ----------
    traj : Trajectory
    model : MechanicalModel, optional
        Gives the units (default: the catalog model the trajectory names).
    title : str, optional
        Title prefix (default: the scenario's name).

    Returns
    -------
    matplotlib.figure.Figure
        Returned open (a notebook shows it; ``plt.close(fig)`` or :func:`save_figure` ends it).
    """
    model = resolve_model(traj, model)
    su = trajectory_units(traj, model)
    names, values = traj.shown
    q_groups, u_groups = su.groups("q"), su.groups("u") if traj.input_names else []
    rows = len(q_groups) + len(u_groups) + 1
    fig, axes = plt.subplots(rows, 1, figsize=(8.0, 1.0 + 1.9 * rows), sharex=True, squeeze=False, layout="constrained")
    axes = axes[:, 0]
    fig.suptitle(_title(traj, "overview (dashed: targets and bounds)", title), fontsize=11)
    target = np.asarray(traj.target, dtype=float)
    for ax, (unit, idx) in zip(axes, q_groups, strict=False):
        for i in idx:
            (line,) = ax.plot(traj.t, values[:, i], label=names[i])
            if i < target.size and np.isfinite(target[i]):
                ax.axhline(target[i], color=line.get_color(), ls="--", lw=0.9)
        ax.set_ylabel(quantity_label(unit))
    lower, upper = _bounds(traj)
    for ax, (unit, idx) in zip(axes[len(q_groups):], u_groups, strict=False):
        for i in idx:
            ax.plot(traj.t, traj.u[:, i], label=traj.input_names[i])
            for v in {lower[i], upper[i]} - {None}:
                ax.axhline(v, color="k", ls="--", lw=0.8)
        ax.set_ylabel(quantity_label(unit, su.input_quantity if unit == "N" and su.input_quantity else ""))
    ax = axes[-1]
    Hd = np.asarray(traj.Hd, dtype=float)
    if Hd.size and np.isfinite(Hd).any():
        ax.plot(traj.t, Hd - np.nanmin(Hd), color="C3", label="Hd - min Hd")
        ax.set_yscale("symlog", linthresh=1e-6)
    ax.set_ylabel(f"Hd - min Hd [{su.energy}]" if su.energy else "Hd - min Hd")
    ax.set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        _legend(ax)
    return fig


def plot_trajectory(traj: Trajectory, out: str | os.PathLike[str] | None = None, *, model: Any = None,
                    panels: Sequence[str] | None = None, title: str | None = None,
                    bounds: tuple[Sequence[float | None], Sequence[float | None]] | None = None) -> dict[str, Any]:
    """Plot q(t), u(t), Hd(t), p(t) (with the velocities q'(t) = M^-1 p beside the momenta) and, where they exist, cable lengths l(t), controller state z(t) and monitors.

    Parameters
    ----------
    traj : Trajectory
    out : directory, optional
        Write ``q.png``, ``u.png``, ``Hd.png``, ``p.png`` (and ``lengths.png``, ``z.png``, ``monitors.png``) there and
        return their paths;
        otherwise return the open figures.
    model : MechanicalModel, optional
        Gives the units and the cable geometry (default: the catalog model the trajectory names).
    panels : subset of ``PANELS``, optional
    title : str, optional
        Title prefix (default: the scenario's name).
    bounds : (lower, upper), optional
        Input bounds to draw instead of the run's (e.g. a study's limits that the law does not enforce).
    """
    model = resolve_model(traj, model)
    su = trajectory_units(traj, model)
    wanted = list(panels) if panels is not None else [p for p in PANELS if _available(traj, p)]
    unknown = sorted(set(wanted) - set(PANELS))
    if unknown:
        raise ValueError(f"unknown panel(s) {unknown}; panels are {list(PANELS)}")
    figs: dict[str, Any] = {}
    for name in wanted:
        if not _available(traj, name):
            continue
        if name == "lengths":
            figs[name] = _panel_lengths(traj, su, title, model)
        elif name == "z":
            figs[name] = _panel_z(traj, title)
        elif name == "monitors":
            figs[name] = _panel_monitors(traj, title)
        elif name == "u":
            figs[name] = _panel_u(traj, su, title, bounds)
        elif name == "p":
            figs[name] = _panel_p(traj, su, title, model)
        else:
            figs[name] = {"q": _panel_q, "Hd": _panel_Hd}[name](traj, su, title)
    if out is None:
        return figs
    out = Path(out)
    return {k: save_figure(f, out / f"{k}.png") for k, f in figs.items()}
