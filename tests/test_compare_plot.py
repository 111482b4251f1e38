"""``idapbc compare --out DIR`` writes overlay plots of its runs (issue 23): compare_q.png (q(t) per coordinate) and
compare_u.png (u(t) per input), one colour per run, a legend naming each run outside the axes, units from the model,
the scenarios in the title.  The figures are inspected through the Figure objects, not the pixels."""

import json

import numpy as np
import pytest
from PIL import Image

from idapbc.cli import main
from idapbc.sim import Trajectory
from idapbc.viz import plot_comparison
from idapbc.viz._plots import plt

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def _traj(scenario, model, coords, inputs, shift=0.0, bounds=None, n=40):
    t = np.linspace(0.0, 5.0, n)
    q = np.stack([(1.0 + k + shift) * np.exp(-t) for k in range(len(coords))], axis=1)
    u = np.stack([(2.0 + k + shift) * np.exp(-t) for k in range(len(inputs))], axis=1)
    return Trajectory(t=t, q=q, p=np.zeros_like(q), u=u, u_unsat=u, Hd=np.exp(-t), lengths=np.zeros((n, 0)),
                      target=[0.0] * len(coords), coordinate_names=tuple(coords), input_names=tuple(inputs), metrics={},
                      meta={"scenario": scenario, "model": model, "bounds": bounds})


def _run_lines(ax, labels):
    """The run label of each line on ``ax`` that carries one, in drawing order."""
    return [ln.get_label() for ln in ax.lines if ln.get_label() in labels]


def test_compare_out_writes_overlay_plots_of_every_run(tmp_path, capsys):
    out = tmp_path / "cmp"
    args = ["compare", "planar-ucdr", "planar-ucdr-observer", "--set", "simulation.t_final=1", "--out", str(out)]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "compare_q.png" in printed and "compare_u.png" in printed and "compare.json" in printed
    for name in ("compare_q.png", "compare_u.png"):
        path = out / name
        assert path.read_bytes()[:8] == PNG
        with Image.open(path) as im:
            im.verify()
            assert im.format == "PNG"
    with Image.open(out / "compare_q.png") as im:
        assert im.size[0] > 600 and im.size[1] > 400  # three stacked axes, not an empty canvas

    rows = json.loads((out / "compare.json").read_text())
    labels = [r["run"] for r in rows]
    assert labels == ["planar-ucdr", "planar-ucdr-observer"]
    trajs = [Trajectory.load(out / f"run{k}.npz") for k in range(2)]
    figs = plot_comparison(trajs, labels, title="planar-ucdr")
    q_axes, u_axes = figs["q"].axes, figs["u"].axes
    assert [a.get_ylabel() for a in q_axes] == ["x: position [m]", "y: position [m]", "theta: angle [rad]"]
    assert [a.get_ylabel() for a in u_axes] == ["T1: tension [N]", "T2: tension [N]"]
    assert q_axes[-1].get_xlabel() == "t [s]" and u_axes[-1].get_xlabel() == "t [s]"
    assert "planar-ucdr" in figs["q"].get_suptitle() and "q(t)" in figs["q"].get_suptitle()
    assert "planar-ucdr" in figs["u"].get_suptitle() and "u(t)" in figs["u"].get_suptitle()
    for k, ax in enumerate(q_axes):  # one line per run per axis, the run's own data, same colour on every axis
        assert _run_lines(ax, labels) == labels
        lines = [ln for ln in ax.lines if ln.get_label() in labels]
        for ln, tr in zip(lines, trajs, strict=True):
            assert np.array_equal(ln.get_ydata(), tr.q[:, k]) and np.array_equal(ln.get_xdata(), tr.t)
        assert [ln.get_color() for ln in lines] == ["C0", "C1"]
        assert any(ln.get_label().startswith(("x*", "y*", "theta*")) for ln in ax.lines)  # the target
    for k, ax in enumerate(u_axes):
        lines = [ln for ln in ax.lines if ln.get_label() in labels]
        assert [ln.get_label() for ln in lines] == labels
        for ln, tr in zip(lines, trajs, strict=True):
            assert np.array_equal(ln.get_ydata(), tr.u[:, k])
    figs["q"].canvas.draw()
    for ax in q_axes:  # the legend is right of the axes: it hides no curve
        legend = ax.get_legend()
        assert [t.get_text() for t in legend.get_texts()][:2] == labels
        assert legend.get_window_extent().x0 >= ax.get_window_extent().x1


def test_cli_title_names_the_scenarios_and_the_common_overrides(tmp_path, capsys, monkeypatch):
    import idapbc.viz as viz

    seen = {}
    real = viz.plot_comparison

    def spy(trajs, labels, out, **kw):
        seen.update(labels=labels, title=kw.get("title"), n=len(trajs))
        return real(trajs, labels, out, **kw)

    monkeypatch.setattr(viz, "plot_comparison", spy)
    assert main(["compare", "planar-ucdr", "planar-ucdr-smc", "--set", "simulation.t_final=0.5",
                 "--out", str(tmp_path)]) == 0
    assert seen == {"labels": ["planar-ucdr", "planar-ucdr-smc"], "n": 2,
                    "title": "planar-ucdr vs planar-ucdr-smc (--set simulation.t_final=0.5)"}
    assert f"wrote {tmp_path}/: run0.npz, run1.npz, compare.json, compare_q.png, compare_u.png" in capsys.readouterr().out


def test_runs_on_different_models_get_their_own_axes_and_units():
    a = _traj("cart", "cart-pole", ["x", "theta"], ["F"])
    b = _traj("bar", "planar-ucdr", ["x", "y", "theta"], ["T1", "T2"], shift=0.5, bounds={"lower": 1.0, "upper": 60.0})
    figs = plot_comparison([a, b])
    labels = ["cart", "bar"]
    q = figs["q"].axes
    assert [a.get_ylabel() for a in q] == ["x: position [m]", "theta: angle [rad]", "y: position [m]"]  # first seen
    assert [_run_lines(ax, labels) for ax in q] == [labels, labels, ["bar"]]
    assert figs["q"].get_suptitle().startswith("cart vs bar")
    u = figs["u"].axes
    assert [_run_lines(ax, labels) for ax in u] == [["cart"], ["bar"], ["bar"]]
    bound_labels = [ln.get_label() for ln in u[1].lines if "bound" in ln.get_label()]
    assert bound_labels == ["lower bound 1", "upper bound 60"]
    assert [a.get_ylabel() for a in u] == ["F: value (no unit given)", "T1: tension [N]", "T2: tension [N]"]


def test_same_labels_are_told_apart_and_bad_arguments_are_refused(tmp_path):
    a = _traj("demo", "planar-ucdr", ["x", "y", "theta"], ["T1", "T2"])
    b = _traj("demo", "planar-ucdr", ["x", "y", "theta"], ["T1", "T2"], shift=1.0)
    figs = plot_comparison([a, b])
    texts = [ln.get_label() for ln in figs["q"].axes[0].lines]
    assert "run 0: demo" in texts and "run 1: demo" in texts
    with pytest.raises(ValueError, match="at least one"):
        plot_comparison([])
    with pytest.raises(ValueError, match="1 labels for 2"):
        plot_comparison([a, b], ["only one"])
    paths = plot_comparison([a, b], ["a", "b"], tmp_path)
    assert sorted(p.name for p in paths.values()) == ["compare_q.png", "compare_u.png"]
    assert all(p.read_bytes()[:8] == PNG for p in paths.values())
