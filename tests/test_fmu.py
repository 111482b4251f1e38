"""``idapbc export --lang fmu``: FMI 2.0 Co-Simulation FMUs of a controller and of a closed loop, checked with FMPy.

* Controller FMU: FMPy's validator finds no problem; its outputs are bit for bit those of the C export (the same
  generated C, compiled with the same flags) and within the C export's bound of ``Controller.evaluate``
  (tests/test_export.py: ``|fmu - python| <= 1e-12 * max(|python|, 1)``) at seeded random states.
* Closed-loop FMU: its trajectory (fixed-step RK4 in fmi2DoStep) equals ``Scenario.run()``'s (DOP853 with the
  scenario's rtol/atol) within a tolerance derived from both integrators' errors, per output column:
  ``e_fmu = d(h, h/2) * 16/15`` (Richardson: RK4's global error is C h^4, so ``x_h - x = (x_h - x_{h/2}) * 16/15``;
  the order is checked from a third run at h/4: ``d(h, h/2) / d(h/2, h/4)`` within [12, 20], 16 for order 4) plus
  ``e_run = |run() - run(rtol, atol * 1e-4)|`` (the tighter run's own error is checked to be small beside it:
  the FMU agrees with the tight run within ``e_fmu + e_run / 10``), plus 1e-12 * max(|x|, 1) of rounding.
"""

import ctypes
import json
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from idapbc.cli import main
from idapbc.interop import export_c, export_fmu
from idapbc.scenarios import load_scenario
from test_export import RTOL, build_library, call, sample_points

H = 2e-3  # rk4_h_max of the closed-loop runs (and h/2, h/4; at smaller h the differences reach rounding)


class Slave:
    """An instantiated, initialized FMU2Slave of an FMU file, with its variables by name."""

    def __init__(self, path, tmp_path, start=None):
        self.md = read_model_description(path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(path, unzipdir=str(tmp_path / "x")),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="test")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        if start:
            self.fmu.setReal([self.vr[k] for k in start], list(start.values()))
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def get(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def set(self, names, values):
        self.fmu.setReal([self.vr[n] for n in names], [float(v) for v in values])

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def ulps(got, ref):
    """Distance in units in the last place of the reference (per entry)."""
    return np.abs(got - ref) / np.spacing(np.maximum(np.abs(ref), np.finfo(float).tiny))


CONTROLLERS = [("planar-ucdr", 1.0, 1.0), ("ball-beam", 1.0, 0.5), ("planar-point-3", 1.0, 2.0),
               ("planar-ucdr-observer", 1.0, 1.0)]


@pytest.mark.parametrize(("name", "q_spread", "p_scale"), CONTROLLERS, ids=[c[0] for c in CONTROLLERS])
def test_controller_fmu_matches_evaluate(name, q_spread, p_scale, tmp_path, capsys):
    scenario = load_scenario(name)
    controller = scenario.controller
    model, nz = scenario.model, controller.program.nz
    assert main(["export", name, "--lang", "fmu", "--out", str(tmp_path / "fmu"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    path = info["file"]
    assert validate_fmu(path) == []
    qn = list(model.coordinate_names)
    assert info["inputs"] == qn + [f"p_{c}" for c in qn] and info["outputs"] == list(model.input_names)
    assert "Kv[0][0]" in info["parameters"]
    # the sources are the C export's: the header byte for byte, the law's source up to the writable arrays
    c_info = export_c(scenario, tmp_path / "c")
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        law_c = zf.read("sources/idapbc_law.c").decode()
        assert zf.read("sources/idapbc_law.h") == (tmp_path / "c" / "idapbc_law.h").read_bytes()
    assert f"binaries/linux64/{info['model_identifier']}.so" in names and "modelDescription.xml" in names
    restored = law_c
    for arr in ("idapbc_law_params", "idapbc_lower", "idapbc_upper"):
        restored = restored.replace(f"static double {arr}[", f"static const double {arr}[")
    assert restored == (tmp_path / "c" / "idapbc_law.c").read_text() and c_info["nu"] == model.m
    fn, _ = build_library(tmp_path / "c")
    slave = Slave(path, tmp_path)
    points = sorted(sample_points(controller, scenario.config["simulation"]["q0"], 11, q_spread, p_scale, count=400),
                    key=lambda pt: pt[0])
    t_prev, worst_rel, worst_ulp, saturated = 0.0, 0.0, 0.0, 0
    u_names, z_names = list(model.input_names), list(controller.program.z_names)
    for t, q, p, _z in points:  # in time order: fmi2DoStep to t (z integrated with the inputs held), then u at t
        slave.fmu.doStep(t_prev, t - t_prev)
        t_prev = t
        slave.set(qn + [f"p_{c}" for c in qn], np.concatenate([q, p]))
        u_fmu = slave.get(u_names)
        z = slave.get(z_names) if nz else np.zeros(0)
        u_ref, _ = controller.evaluate(t, q, p, z if nz else None)
        u_c, _ = call(fn, t, q, p, z, model.m, nz)
        np.testing.assert_array_equal(u_fmu, u_c)  # the same C, the same compiler and flags: the same bits
        err = np.abs(u_fmu - u_ref) / np.maximum(np.abs(u_ref), 1.0)
        assert np.all(err <= RTOL), (t, q, p, u_fmu, u_ref)
        worst_rel = max(worst_rel, float(err.max()))
        worst_ulp = max(worst_ulp, float(ulps(u_fmu, u_ref).max()))
        saturated += bool(np.any((u_ref == controller.bounds.lower) | (u_ref == controller.bounds.upper)))
    slave.close()
    print(f"{name}: max scaled error {worst_rel:.3g}, max {worst_ulp:.0f} ulp, {saturated} of {len(points)} saturated")
    if np.any(np.isfinite(controller.bounds.lower)):
        assert saturated > 0  # the saturation's branches are exercised


def test_controller_fmu_parameters_are_tunable(tmp_path):
    """Kv and the bounds set through FMI: the outputs of the law with those values (evaluate of a controller
    exported with them would give the same; here the limits are checked directly)."""
    scenario = load_scenario("planar-ucdr")
    info = export_fmu(scenario, tmp_path)
    slave = Slave(info["file"], tmp_path, start={"Kv[0][0]": 6.0, "Kv[1][1]": 6.0, "T1.upper": 20.0})
    q, p = np.array([3.7, -2.4, 0.1]), np.array([0.3, -0.2, 0.05])
    slave.set(["x", "y", "theta", "p_x", "p_y", "p_theta"], np.concatenate([q, p]))
    other = load_scenario("planar-ucdr", ["controller.Kv=6.0", "bounds.upper=[20.0, 60.0]"]).controller
    np.testing.assert_allclose(slave.get(["T1", "T2"]), other.evaluate(0.0, q, p)[0], rtol=RTOL, atol=RTOL)
    assert slave.get(["T1"])[0] <= 20.0
    slave.close()


def _closed_loop(path, names, traj, h):
    res = simulate_fmu(path, stop_time=float(traj.t[-1]), output_interval=float(traj.t[1] - traj.t[0]),
                       start_values={"rk4_h_max": h}, output=names)
    np.testing.assert_allclose(res["time"], traj.t, rtol=0, atol=1e-9)
    return np.column_stack([res[n] for n in names])


# (scenario, overrides): cables = DOF, a non-cable system with natural damping, more cables than DOF, a law with
# its own state (the observer), a plant whose parameters differ from the controller's (the law measures p^)
CLOSED = [("planar-ucdr", []), ("ball-beam", []), ("planar-point-3", []), ("planar-ucdr-observer", []),
          ("planar-ucdr", ["plant.params.m=2.2"])]


@pytest.mark.parametrize(("name", "overrides"), CLOSED, ids=["planar-ucdr", "ball-beam", "planar-point-3",
                                                               "planar-ucdr-observer", "planar-ucdr-mismatch"])
def test_closed_loop_fmu_matches_run(name, overrides, tmp_path):
    scenario = load_scenario(name, overrides)
    info = export_fmu(scenario, tmp_path, closed_loop=True)
    assert validate_fmu(info["file"]) == []
    model = scenario.model
    qn = list(model.coordinate_names)
    names = qn + [f"p_{c}" for c in qn] + list(model.input_names)
    assert info["outputs"] == names and info["inputs"] == []
    traj = scenario.run()
    sim = scenario.config["simulation"]
    tight = load_scenario(name, [*overrides, f"simulation.rtol={sim['rtol'] * 1e-4!r}",
                                 f"simulation.atol={sim['atol'] * 1e-4!r}"]).run()
    ref, ref_tight = (np.column_stack([tr.q, tr.p, tr.u]) for tr in (traj, tight))
    x1, x2, x4 = (_closed_loop(info["file"], names, traj, h) for h in (H, H / 2, H / 4))
    d12, d24 = np.abs(x1 - x2).max(axis=0), np.abs(x2 - x4).max(axis=0)
    order = d12.max() / d24.max()
    assert 12.0 <= order <= 20.0, f"RK4's error ratio at h, h/2, h/4 is {order:.3g}, not ~16 (order 4)"
    e_fmu = d12 * 16.0 / 15.0
    e_run = np.abs(ref - ref_tight).max(axis=0)
    scale = 1e-12 * np.maximum(np.abs(ref).max(axis=0), 1.0)
    tol = e_fmu + e_run + scale
    err = np.abs(x1 - ref).max(axis=0)
    err_tight = np.abs(x1 - ref_tight).max(axis=0)
    print(f"{name} {overrides}: |fmu - run| max {err.max():.3g}, tolerance {tol.min():.3g}..{tol.max():.3g} "
          f"(e_fmu {e_fmu.max():.3g}, e_run {e_run.max():.3g}, order ratio {order:.3g}); "
          f"|fmu - tight run| {err_tight.max():.3g}")
    bad = [f"{n}: {e:.3g} > {t:.3g}" for n, e, t in zip(names, err, tol, strict=True) if not e <= t]
    assert not bad, f"the FMU's trajectory differs from run()'s: {bad}"
    assert np.all(err_tight <= e_fmu + e_run / 10 + scale), (err_tight, e_fmu, e_run)


def test_closed_loop_fmu_is_deterministic_and_atomic(tmp_path):
    scenario = load_scenario("ball-beam")
    a = export_fmu(scenario, tmp_path / "a", closed_loop=True)
    b = export_fmu(scenario, tmp_path / "b", closed_loop=True)
    with open(a["file"], "rb") as fa, open(b["file"], "rb") as fb:
        assert fa.read() == fb.read()
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["idapbc_ball_beam_closed_loop.fmu"]


def test_fmu_step_errors_are_reported(tmp_path):
    """A diverging state makes fmi2DoStep fail (fmi2Error), it does not return NaN outputs."""
    info = export_fmu(load_scenario("ball-beam"), tmp_path, closed_loop=True)
    slave = Slave(info["file"], tmp_path, start={"p_q1": 1e300})
    with pytest.raises(Exception, match="fmi2DoStep"):
        slave.fmu.doStep(0.0, 0.01)


def test_cli_errors(tmp_path, capsys, monkeypatch):
    out = str(tmp_path / "x")
    assert main(["export", "planar-ucdr", "--lang", "c", "--closed-loop", "--out", out]) == 2
    assert "needs --lang fmu" in capsys.readouterr().err
    assert main(["export", "food-chain", "--lang", "fmu", "--out", out]) == 2
    assert "only mechanical scenarios" in capsys.readouterr().err
    assert main(["export", "planar-ucdr", "--lang", "fmu", "--closed-loop", "--out", out,
                 "--set", "simulation.control_rate=100"]) == 2
    err = capsys.readouterr().err
    assert "simulation.control_rate" in err and len(err.strip().splitlines()) == 1
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    assert main(["export", "planar-ucdr", "--lang", "fmu", "--out", out]) == 2
    err = capsys.readouterr().err
    assert "C compiler" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists() or not any((tmp_path / "x").iterdir())


def test_sources_compile_strictly(tmp_path):
    """The FMU's glue (with the law and plant it includes) compiles with the C export's strict flags."""
    import subprocess

    from test_export import CFLAGS, compiler

    info = export_fmu(load_scenario("planar-ucdr-observer"), tmp_path, closed_loop=True)
    with zipfile.ZipFile(info["file"]) as zf:
        zf.extractall(tmp_path / "u")
    res = subprocess.run([compiler(), *CFLAGS, "-fPIC", "-shared", str(tmp_path / "u" / "sources" / "idapbc_fmu.c"),
                          "-o", str(tmp_path / "t.so"), "-lm"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    lib = ctypes.CDLL(str(tmp_path / "t.so"))
    assert lib.fmi2GetVersion  # the FMI entry points are exported
