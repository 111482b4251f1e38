"""The geometry picture of a robot (anchors, cables, body, workspace) and animations of trajectories.

Animations are rendered frame by frame with Matplotlib (Agg) and written as GIF by
Pillow, within a frame budget (default 60 frames) so that a long run stays fast.
"""

from __future__ import annotations

import hashlib
import inspect
import io
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from PIL import Image

from idapbc._io import atomic_write_bytes, cache_dir
from idapbc.viz._mechanism import Mechanism, mechanism_for
from idapbc.viz._plots import _bounds, plt, resolve_model, save_figure, target_segments

if TYPE_CHECKING:
    from idapbc.sim import Trajectory

__all__ = ["animate", "plot_geometry"]


def _axes(mech: Mechanism, fig: Any) -> Any:
    if mech.dim == 3:
        ax = fig.add_subplot(111, projection="3d")
        ax.set_xlabel(mech.axis_names[0])
        ax.set_ylabel(mech.axis_names[1])
        ax.set_zlabel(mech.axis_names[2])
    else:
        ax = fig.add_subplot(111)
        ax.set_xlabel(mech.axis_names[0])
        ax.set_ylabel(mech.axis_names[1])
        ax.set_aspect("equal", adjustable="datalim")  # the axes fill their space: no empty bands
        ax.grid(True, alpha=0.3)
    return ax


def _plot(ax: Any, pts: np.ndarray, style: dict[str, Any], **extra: Any) -> Any:
    st = dict(style, **extra)
    if pts.shape[1] == 3:
        return ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], **st)[0]
    return ax.plot(pts[:, 0], pts[:, 1], **st)[0]


def _limits(ax: Any, mech: Mechanism, ext: np.ndarray) -> None:
    if mech.dim == 3:
        c = ext.mean(axis=1)
        r = float(np.max(ext[:, 1] - ext[:, 0])) / 2
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
    else:  # auto=None: the equal aspect may widen one range (adjustable="datalim") without a warning
        ax.set_xlim(*ext[0], auto=None)
        ax.set_ylim(*ext[1], auto=None)


def _box_edges(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    edges = []
    for i in range(8):
        for j in range(i + 1, 8):
            if np.sum(corners[i] != corners[j]) == 1:
                edges.append(corners[[i, j]])
    return edges


WORKSPACE_RESOLUTION = 31  # grid points per axis of the shaded static workspace (a picture: 31 x 31 is smooth enough)


def _snap(lo: float, hi: float) -> tuple[float, float]:
    """``[lo, hi]`` widened to multiples of a round step (a quarter of a power of ten below the span), so that
    pictures of nearby runs of one robot share their workspace grid (computed once per process)."""
    span = max(hi - lo, 1e-9)
    step = 10.0 ** math.floor(math.log10(span)) / 4
    return math.floor(lo / step) * step, math.ceil(hi / step) * step


_WORKSPACES: dict[Any, tuple[Any, np.ndarray]] = {}


def _static_workspace(model: Any, names: Sequence[str], ranges: Sequence[tuple[float, float]], lo: Sequence[float],
                      hi: Sequence[float]) -> tuple[Any, np.ndarray]:
    """``(grid, feasible)`` of the static workspace (``statics(model).workspace``) for the picture, cached in this
    process and on disk (``cache_dir()/workspace``, keyed by the model's name, parameters and G, the statics code,
    the grid and the bounds: the same picture is never solved twice)."""
    from idapbc.model import statics

    params = tuple(sorted((str(k), repr(v)) for k, v in (getattr(model, "params", None) or {}).items()))
    key = (model.name, params, tuple(names), tuple(ranges), tuple(lo), tuple(hi), WORKSPACE_RESOLUTION)
    if key in _WORKSPACES:
        return _WORKSPACES[key]
    path = None
    try:
        source = Path(inspect.getfile(statics)).read_bytes()  # the statics code is part of the cache key
        digest = hashlib.sha256(repr((key, str(getattr(model, "G", "")), source)).encode())
        path = cache_dir() / "workspace" / f"{digest.hexdigest()[:32]}.npz"
        with np.load(path) as data:
            found = ((data["g0"], data["g1"]), data["feasible"])
    except (OSError, ValueError, KeyError, AttributeError, TypeError):
        found = None
    if found is None:
        wm = statics(model).workspace(list(names), ranges=list(ranges), resolution=WORKSPACE_RESOLUTION,
                                      lower=list(lo), upper=list(hi))
        found = ((np.asarray(wm.grid[0]), np.asarray(wm.grid[1])), np.asarray(wm.feasible, dtype=bool))
        if path is not None:
            try:
                buf = io.BytesIO()
                np.savez(buf, g0=found[0][0], g1=found[0][1], feasible=found[1])
                atomic_write_bytes(path, lambda fh: fh.write(buf.getvalue()))
            except OSError:
                pass  # a read-only cache: solved again next time
    if len(_WORKSPACES) > 16:
        _WORKSPACES.clear()
    _WORKSPACES[key] = found
    return found


def _workspace(ax: Any, model: Any, mech: Mechanism, bounds: tuple[Any, Any], ext: np.ndarray) -> str:
    """Shade the static workspace (planar cable robots) or outline the model's domain box (spatial); say which."""
    if mech.anchors is None:
        return ""
    names = list(model.coordinate_names)
    if mech.dim == 2:
        lo = [0.0 if v is None else v for v in bounds[0]]
        hi = [np.inf if v is None else v for v in bounds[1]]
        try:
            (g0, g1), feasible = _static_workspace(model, names[:2], [_snap(*ext[0]), _snap(*ext[1])], lo, hi)
        except Exception as exc:  # noqa: BLE001 - the picture stays useful without the workspace
            return f"static workspace not computed ({exc})"
        ax.contourf(g0, g1, feasible.T.astype(float), levels=[0.5, 1.5], colors=["tab:green"], alpha=0.18)
        ax.plot([], [], color="tab:green", alpha=0.4, lw=8, label="static workspace (tensions in bounds)")
        return "green: static workspace, equilibria with tensions in the bounds"
    dom = np.array(model.domain[:3], dtype=float)[list(mech.perm or (0, 1, 2))]
    for k, e in enumerate(_box_edges(dom[:, 0], dom[:, 1])):
        ax.plot(e[:, 0], e[:, 1], e[:, 2], color="tab:green", ls="--", lw=0.8, label="workspace box (model domain)" if k == 0 else None)
    return "green box: the model's workspace domain"


def _geometry_size(mech: Mechanism, ext: np.ndarray) -> tuple[float, float]:
    """Figure size: a 3-D view is about square; a 2-D one (equal aspect) follows the extent's aspect ratio, so the
    axes fill the figure (no empty bands), plus the legend's column."""
    if mech.dim == 3:
        return (9.0, 6.4)
    dx, dy = float(ext[0][1] - ext[0][0]), float(ext[1][1] - ext[1][0])
    aspect = dx / dy if dy > 0 else 1.0
    height = 5.2
    width = min(max(height * aspect, 3.6), 8.5)
    if width == 8.5:  # a wide extent: lower the figure instead
        height = max(8.5 / max(aspect, 1e-9), 2.8)
    return (width + 3.0, height + 0.9)


def plot_geometry(model: Any, traj: Trajectory | None = None, path: str | os.PathLike[str] | None = None, *,
                  q0: Sequence[float] | None = None, target: Sequence[float] | None = None, title: str | None = None,
                  bounds: tuple[Any, Any] | None = None) -> Any:
    """Picture of the robot: anchors, cables and body at the start (faded) and at the target, the path, the workspace.

    Parameters
    ----------
    model : MechanicalModel (cable robot or benchmark system)
    traj : Trajectory, optional
        Gives q0, the target(s), the path and the tension bounds.
    path : PNG file, optional
        Write there (atomically) and return the path; otherwise return the figure.
    q0, target : configurations, optional
        Used when there is no trajectory.
    title : str, optional
    bounds : (lower, upper) tension bounds, optional (default: the trajectory's)
    """
    mech = mechanism_for(model)
    if traj is not None:
        q0 = traj.q[0] if q0 is None else q0
        targets = [seg[2] for seg in target_segments(traj)]
        bounds = bounds or _bounds(traj)
    else:
        targets = [np.asarray(target, dtype=float)] if target is not None else []
        bounds = bounds or ([None] * model.m, [None] * model.m)
    q0 = np.asarray(q0 if q0 is not None else (targets[0] if targets else np.zeros(model.n)), dtype=float)
    shown = [q0] + [t for t in targets if np.all(np.isfinite(t))]
    ext = mech.extent(np.vstack(shown + ([traj.q] if traj is not None else [])) if traj is not None else np.vstack(shown))
    fig = plt.figure(figsize=_geometry_size(mech, ext), layout="constrained")
    ax = _axes(mech, fig)
    note = _workspace(ax, model, mech, bounds, ext)
    for name, pts, style in mech.fixed:
        _plot(ax, pts, style, label=name)
    for _, pts, style in mech.draw(q0):
        _plot(ax, pts, style, alpha=0.35, ls="--" if style.get("ls") != "none" else "none")
    for tgt in shown[1:]:
        for _, pts, style in mech.draw(tgt):
            _plot(ax, pts, style)
    # legend entries by role (the drawn lines carry the colours of their cables or links)
    proxy = np.full((1, mech.dim), np.nan)
    _plot(ax, proxy, {"color": "0.3", "lw": 1.6, "alpha": 0.35, "ls": "--"}, label="start q0 (faded)")
    _plot(ax, proxy, {"color": "0.3", "lw": 1.6}, label="target q*" + (f" ({len(shown) - 1} legs)" if len(shown) > 2 else ""))
    if traj is not None:
        ref = np.array([mech.reference(q) for q in traj.q])
        _plot(ax, ref, {"color": "0.35", "lw": 0.8}, label="path")
    _limits(ax, mech, ext)
    name = title or (traj.meta.get("scenario") if traj is not None else None) or model.name
    fig.suptitle(f"{name}: geometry" + (f"\n{note}" if note else "") + (f"\n{mech.note}" if mech.note else ""), fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    # a figure legend outside the axes: the constrained layout makes room for it (an axes legend of a 3-D plot is
    # clipped by the canvas)
    fig.legend(handles, labels, loc="outside right upper", fontsize=8, frameon=False)
    if mech.dim == 3:
        ax.set_box_aspect(None, zoom=0.92)
    if path is None:
        return fig
    return save_figure(fig, path)


def animate(traj: Trajectory, path: str | os.PathLike[str], *, model: Any = None, max_frames: int = 60, fps: float = 15.0,
            dpi: int = 80, title: str | None = None) -> Path:
    """Write an animated GIF of ``traj`` drawn as its mechanism (cable robot or benchmark system).

    Parameters
    ----------
    traj : Trajectory
    path : GIF file (written atomically)
    model : MechanicalModel, optional (default: the catalog model the trajectory names)
    max_frames : frame budget; frames are evenly spaced in time (the GIF plays in ``frames / fps`` seconds)
    fps : frames per second of the GIF
    dpi : resolution of the frames (the frame is 8 x 6.4 in: 640 x 512 pixels at the default 80)
    title : str, optional (default: the scenario's name)
    """
    if max_frames < 2:
        raise ValueError(f"max_frames must be at least 2, got {max_frames}")
    if Path(path).suffix.lower() != ".gif":
        raise ValueError(f"animate writes a GIF: {str(path)!r} should end in .gif")
    model = resolve_model(traj, model)
    mech = mechanism_for(model)
    t = np.asarray(traj.t, dtype=float)
    times = np.linspace(t[0], t[-1], min(max_frames, len(t)))
    qs = np.stack([np.interp(times, t, traj.q[:, i]) for i in range(traj.q.shape[1])], axis=1)
    ext = mech.extent(np.vstack([traj.q[:: max(1, len(t) // 200)], traj.q[-1:]]))
    fig = plt.figure(figsize=(8.0, 6.4), dpi=dpi)
    ax = _axes(mech, fig)
    if mech.dim == 3:  # the 3-D box fills the frame (its default leaves wide empty margins)
        fig.subplots_adjust(left=0.0, right=0.95, bottom=0.02, top=0.93)
        ax.set_box_aspect(None, zoom=1.08)
    else:
        fig.subplots_adjust(left=0.1, right=0.97, bottom=0.1, top=0.91)
    for _, pts, style in mech.fixed:
        _plot(ax, pts, style)
    segs = target_segments(traj)
    ghost = {}
    for tgt in [s[2] for s in segs]:
        if np.all(np.isfinite(tgt)):
            for name, pts, style in mech.draw(tgt):
                ghost[name] = _plot(ax, pts, style, alpha=0.18)
    lines = {name: _plot(ax, pts, style) for name, pts, style in mech.draw(qs[0])}
    ref = np.array([mech.reference(q) for q in qs])
    (trace,) = ax.plot(*([ref[:1, k] for k in range(mech.dim)]), color="0.4", lw=0.8)
    _limits(ax, mech, ext)
    name = title or traj.meta.get("scenario") or model.name
    stamp = fig.suptitle("", fontsize=13)
    # blitting: the axes, anchors and targets are drawn once; each frame restores them and draws the moving parts
    moving = [*lines.values(), trace, stamp]
    for a in moving:
        a.set_animated(True)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    frames: list[Image.Image] = []
    for k, (tk, q) in enumerate(zip(times, qs, strict=True)):
        for lname, pts, _ in mech.draw(q):
            ln = lines[lname]
            if mech.dim == 3:
                ln.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
            else:
                ln.set_data(pts[:, 0], pts[:, 1])
        if mech.dim == 3:
            trace.set_data_3d(ref[: k + 1, 0], ref[: k + 1, 1], ref[: k + 1, 2])
        else:
            trace.set_data(ref[: k + 1, 0], ref[: k + 1, 1])
        stamp.set_text(f"{name}   t = {tk:6.2f} s   (faded: target)")
        fig.canvas.restore_region(background)
        for a in moving:
            fig.draw_artist(a)
        rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3]
        frames.append(Image.fromarray(rgb).convert("P", palette=Image.Palette.ADAPTIVE, colors=48))
    plt.close(fig)
    duration = int(round(1000.0 / fps))

    def write(fh: Any) -> None:
        frames[0].save(fh, format="GIF", save_all=True, append_images=frames[1:], duration=duration, loop=0, optimize=True)

    return atomic_write_bytes(path, write)
