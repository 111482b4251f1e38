"""``idapbc export --lang c``: the generated C99 pair, compiled with the system C compiler, gives the numbers of
``Controller.evaluate`` (the Python code generated from the same program statements).

Tolerance: every output entry (u in the inputs' units, zdot in the controller state's) must satisfy
``|c - python| <= 1e-12 * max(|python|, 1)``: relative for magnitudes above 1, absolute 1e-12 below (near zero a
relative error is meaningless).  The C is the same arithmetic as the Python code; the differences that remain
(glibc's ``pow(x, 2)`` is not always ``x * x``, which the C compiler uses) are a few ulps, amplified by the
conditioning of the law's solves.
"""

import ctypes
import dataclasses
import json
import os
import shutil
import subprocess
import time

import numpy as np
import pytest
import sympy as sp

from idapbc.cli import main
from idapbc.control import Controller, IDAPBCController
from idapbc.interop import export_c
from idapbc.numeric import ControllerProgram, Switch, default_storage
from idapbc.scenarios import load_scenario

CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
POINTS = 1000
RTOL = 1e-12
_P = ctypes.POINTER(ctypes.c_double)


def compiler() -> str:
    """The system C compiler; its absence fails the test (CI has gcc), it does not skip it."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        pytest.fail("no C compiler (cc or gcc) on PATH: the export tests need one")
    return cc


def build_library(directory, name="libidapbc_law.so"):
    """Compile DIR/idapbc_law.c into a shared library with the strict flags; (library, seconds)."""
    lib = directory / name
    start = time.perf_counter()
    res = subprocess.run([compiler(), *CFLAGS, "-fPIC", "-shared", str(directory / "idapbc_law.c"), "-o", str(lib), "-lm"],
                         capture_output=True, text=True)
    seconds = time.perf_counter() - start
    assert res.returncode == 0, f"the generated C does not compile:\n{res.stderr}"
    dll = ctypes.CDLL(str(lib))
    fn = dll.idapbc_law
    fn.argtypes = [ctypes.c_double, _P, _P, _P, _P, _P]
    fn.restype = None
    return fn, seconds


def call(fn, t, q, p, z, m, nz):
    q, p = np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(p, dtype=float)
    u, zd = np.zeros(m), np.zeros(nz)
    if nz:
        z = np.ascontiguousarray(z, dtype=float)
        fn(float(t), q.ctypes.data_as(_P), p.ctypes.data_as(_P), z.ctypes.data_as(_P), u.ctypes.data_as(_P),
           zd.ctypes.data_as(_P))
    else:
        fn(float(t), q.ctypes.data_as(_P), p.ctypes.data_as(_P), None, u.ctypes.data_as(_P), None)
    return u, zd


def sample_points(controller, q0, seed, q_spread, p_scale, z_scale=1.0, count=POINTS):
    """Seeded (t, q, p, z): q in a box around q* reaching q0 (times q_spread), p and z normal, their scale
    1/3, 1 or 3 times p_scale, z_scale (both sides of the saturation and the law's interior)."""
    rng = np.random.default_rng(seed)
    n, nz = controller.model.n, controller.program.nz
    target = controller.target
    half = q_spread * (np.abs(np.asarray(q0, dtype=float) - target) + 0.05)
    for _ in range(count):
        k = rng.choice([1.0 / 3.0, 1.0, 3.0])
        yield (rng.uniform(0.0, 20.0), target + rng.uniform(-1.0, 1.0, n) * half, rng.normal(0.0, k * p_scale, n),
               rng.normal(0.0, k * z_scale, nz))


def compare(controller, fn, points):
    """Max scaled error, the numbers of points with an input at its lower / upper bound, all inputs inside."""
    m, nz = controller.model.m, controller.program.nz
    lo, hi = controller.bounds.lower, controller.bounds.upper
    worst, at_lo, at_hi, inside = 0.0, 0, 0, 0
    for t, q, p, z in points:
        u, zd = controller.evaluate(t, q, p, z if nz else None)
        uc, zc = call(fn, t, q, p, z, m, nz)
        ref, got = np.concatenate([u, zd]), np.concatenate([uc, zc])
        assert np.all(np.isfinite(ref)), (t, q, p, z)
        err = np.abs(got - ref) / np.maximum(np.abs(ref), 1.0)
        assert np.all(err <= RTOL), f"C differs from evaluate at t={t}, q={q.tolist()}, p={p.tolist()}, z={z.tolist()}: " \
                                    f"{got.tolist()} vs {ref.tolist()}"
        worst = max(worst, float(err.max()))
        at_lo += bool(np.any(u == lo))
        at_hi += bool(np.any(u == hi))
        inside += bool(np.all((u > lo) & (u < hi)))
    return worst, at_lo, at_hi, inside


# (scenario, q spread, momentum scale, z scale): points where the saturation acts and where it does not (the
# observer's input sees p only through its state nu)
CASES = [("planar-ucdr", 1.0, 1.0, 0.0), ("spidercam", 0.3, 1.0, 0.0), ("planar-ucdr-observer", 1.0, 1.0, 3.0),
         ("planar-point-3", 1.0, 2.0, 0.0)]


@pytest.mark.parametrize(("name", "q_spread", "p_scale", "z_scale"), CASES, ids=[c[0] for c in CASES])
def test_c_matches_evaluate(name, q_spread, p_scale, z_scale, tmp_path, capsys):
    scenario = load_scenario(name)
    controller = scenario.controller
    out = tmp_path / "c"
    assert main(["export", name, "--lang", "c", "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    model = scenario.model
    assert (info["nq"], info["nu"], info["nz"]) == (model.n, model.m, controller.program.nz)
    assert sorted(os.path.basename(f) for f in info["files"]) == ["idapbc_law.c", "idapbc_law.h"]
    assert sorted(os.listdir(out)) == ["idapbc_law.c", "idapbc_law.h"]  # atomic writes leave no temporary files
    header = (out / "idapbc_law.h").read_text()
    for macro, value in (("NQ", model.n), ("NU", model.m), ("NZ", controller.program.nz)):
        assert f"#define IDAPBC_{macro} {value} " in header
    assert "void idapbc_law(double t, const double *q, const double *p, const double *z, double *u, double *zdot);" in header
    source = (out / "idapbc_law.c").read_text()
    assert "#include <math.h>" in source and "#include <stdio.h>" not in source and "static const double" in source
    fn, _ = build_library(out)
    points = list(sample_points(controller, scenario.config["simulation"]["q0"], 10, q_spread, p_scale, z_scale))
    worst, at_lo, at_hi, inside = compare(controller, fn, points)
    assert worst <= RTOL
    # every branch of the saturation is exercised
    assert min(at_lo, at_hi, inside) >= POINTS // 100, (at_lo, at_hi, inside)
    if model.m > model.n:  # the distribution fixed a tension at its bound and recomputed the others somewhere
        lo, hi = controller.bounds.lower, controller.bounds.upper
        clamped = 0
        for t, q, p, _z in points:
            u = controller.unsaturated(q, p, None, t)
            clamped += bool(np.any((u == lo) | (u == hi)) and np.any((u > lo) & (u < hi)))
        assert clamped >= POINTS // 50, clamped


def test_harness_includes_the_header_and_links_with_libm(tmp_path):
    """A C program that includes idapbc_law.h, uses its macros (IDAPBC_Z0 for the observer) and passes NULL for z
    and zdot when IDAPBC_NZ is 0, built from the two files and libm only."""
    harness = r"""#include <stdio.h>
#include <stdlib.h>
#include "idapbc_law.h"
int main(int argc, char **argv)
{
    double q[IDAPBC_NQ], p[IDAPBC_NQ], u[IDAPBC_NU];
    int i;
#if IDAPBC_NZ > 0
    double z[IDAPBC_NZ] = IDAPBC_Z0;
    double zdot[IDAPBC_NZ];
#endif
    if (argc != 2 + 2 * IDAPBC_NQ)
        return 2;
    for (i = 0; i < IDAPBC_NQ; ++i) {
        q[i] = strtod(argv[2 + i], NULL);
        p[i] = strtod(argv[2 + IDAPBC_NQ + i], NULL);
    }
#if IDAPBC_NZ > 0
    idapbc_law(strtod(argv[1], NULL), q, p, z, u, zdot);
#else
    idapbc_law(strtod(argv[1], NULL), q, p, NULL, u, NULL);
#endif
    printf("%d %d %d\n", IDAPBC_NQ, IDAPBC_NU, IDAPBC_NZ);
    for (i = 0; i < IDAPBC_NU; ++i)
        printf("%.17g\n", u[i]);
#if IDAPBC_NZ > 0
    for (i = 0; i < IDAPBC_NZ; ++i)
        printf("%.17g\n", zdot[i]);
#endif
    return 0;
}
"""
    for name in ("planar-ucdr", "planar-ucdr-observer"):
        scenario = load_scenario(name)
        controller = scenario.controller
        out = tmp_path / name
        export_c(scenario, out)
        (out / "main.c").write_text(harness)
        exe = out / "harness"
        res = subprocess.run([compiler(), *CFLAGS, "-I", str(out), str(out / "main.c"), str(out / "idapbc_law.c"), "-o",
                              str(exe), "-lm"], capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        q, p, t = np.array([3.7, -2.4, 0.1]), np.array([0.3, -0.2, 0.05]), 1.5
        run = subprocess.run([str(exe), repr(t), *map(repr, q.tolist()), *map(repr, p.tolist())], capture_output=True,
                             text=True, check=True)
        lines = run.stdout.split()
        nz = controller.program.nz
        assert [int(v) for v in lines[:3]] == [3, 2, nz]
        u, zd = controller.evaluate(t, q, p)  # z = z0, as IDAPBC_Z0
        got = np.array([float(v) for v in lines[3:]])
        ref = np.concatenate([u, zd])
        assert got.shape == ref.shape
        assert np.all(np.abs(got - ref) <= RTOL * np.maximum(np.abs(ref), 1.0)), (got, ref)


def test_projection_and_a_law_that_is_not_ida_pbc(tmp_path):
    """The observer with a box on nu (z clamped, outward rate zeroed at the boundary) and PD with gravity
    compensation, exported from Controller values, match evaluate (points inside and outside the box)."""
    scenario = load_scenario("planar-ucdr-observer")
    obs = scenario.controller
    boxed = dataclasses.replace(obs.program, z_box=np.array([[-0.5, 0.5], [-np.inf, 0.2], [-0.3, np.inf]]))
    pd = IDAPBCController(scenario.compiled, scenario.bounds, law="pd-gravity", params={"Kp": 5.0, "Kd": 3.0})
    for label, controller in (("boxed", Controller(boxed, obs.bounds, obs.margin)), ("pd", pd)):
        out = tmp_path / label
        export_c(controller, out)
        fn, _ = build_library(out)
        points = list(sample_points(controller, scenario.config["simulation"]["q0"], 3, 1.0, 3.0, 3.0, count=300))
        worst, at_lo, at_hi, inside = compare(controller, fn, points)
        assert worst <= RTOL and inside > 0
        assert label == "boxed" or at_lo + at_hi > 0  # (the clamped nu keeps the observer inside the bounds)
        if label == "boxed":  # the projection acted: z clamped, and outward rates at the boundary zeroed
            box = boxed.z_box
            zeroed = 0
            for t, q, p, z in points:
                raw = obs.evaluate(t, q, p, np.clip(z, box[:, 0], box[:, 1]))[1]  # the law at the clamped z, no box
                outward = ((z <= box[:, 0]) & (raw < 0.0)) | ((z >= box[:, 1]) & (raw > 0.0))
                np.testing.assert_array_equal(controller.evaluate(t, q, p, z)[1], np.where(outward, 0.0, raw))
                zeroed += int(outward.sum())
            assert zeroed >= 10, zeroed

def test_unsaturated_scenario(tmp_path):
    """simulation.saturate = false: the loop applies the law unsaturated, and so does the export."""
    scenario = load_scenario("planar-ucdr", ["simulation.saturate=false"])
    controller = scenario.controller
    out = tmp_path / "c"
    export_c(scenario, out)
    assert "idapbc_lower" not in (out / "idapbc_law.c").read_text()
    fn, _ = build_library(out)
    outside = 0
    for t, q, p, _z in sample_points(controller, scenario.config["simulation"]["q0"], 5, 1.0, 1.0, count=200):
        u = controller.evaluate(t, q, p, saturate=False)[0]
        uc, _ = call(fn, t, q, p, None, 2, 0)
        assert np.all(np.abs(uc - u) <= RTOL * np.maximum(np.abs(u), 1.0))
        outside += bool(np.any((u < controller.bounds.lower) | (u > controller.bounds.upper)))
    assert outside > 0


def boost_law(ctx):
    """IDA-PBC with the damping tripled in mode z = 1, entered when Hd drops below params['Hth'] (a test law)."""
    from idapbc.control._laws import _damping, _es_force, _shaped

    r, w, _, shared = _es_force(ctx)
    damp = _damping(ctx, ctx.param("Kv"), w)
    out = _shaped(ctx, r, [(1 + 2 * ctx.z[0]) * d for d in damp])
    out.zdot = [sp.Integer(0)]
    out.shared = shared
    out.switches = [Switch(default_storage(ctx) - ctx.param("Hth")[0, 0], {0: sp.Integer(1)})]
    return out


def test_mode_switches(tmp_path):
    """A law with a discrete mode: idapbc_switch_margins and idapbc_jump are Controller.switch_margins and jump."""
    scenario = load_scenario("planar-ucdr")
    d = scenario.design
    prog = ControllerProgram("boost", d.model, scenario.compiled.target, boost_law, design=d, z_names=("mode",),
                             z0=[0.0], params={"Kv": 3.0 * np.eye(2), "Hth": -66.0}, switches=1)
    ctrl = Controller(prog, scenario.bounds, compiled=scenario.compiled)
    out = tmp_path / "c"
    export_c(ctrl, out)
    assert "#define IDAPBC_NSW 1 " in (out / "idapbc_law.h").read_text()
    fn, _ = build_library(out)
    dll = ctypes.CDLL(str(out / "libidapbc_law.so"))
    margins, jump = dll.idapbc_switch_margins, dll.idapbc_jump
    margins.argtypes, margins.restype = [ctypes.c_double, _P, _P, _P, _P], None
    jump.argtypes, jump.restype = [ctypes.c_double, _P, _P, _P, ctypes.POINTER(ctypes.c_int)], None
    signs = set()
    for t, q, p, _z in sample_points(ctrl, scenario.config["simulation"]["q0"], 7, 1.0, 1.0, count=200):
        for mode in (0.0, 1.0):
            z = np.array([mode])
            x = np.concatenate([q, p, z])
            g_c = np.zeros(1)
            margins(t, q.ctypes.data_as(_P), p.ctypes.data_as(_P), z.ctypes.data_as(_P), g_c.ctypes.data_as(_P))
            g_py = ctrl.switch_margins(t, x)
            assert abs(g_c[0] - g_py[0]) <= RTOL * max(abs(g_py[0]), 1.0)
            signs.add(bool(g_py[0] >= 0))
            for fired in (0, 1):
                zz = z.copy()
                flags = (ctypes.c_int * 1)(fired)
                jump(t, q.ctypes.data_as(_P), p.ctypes.data_as(_P), zz.ctypes.data_as(_P), flags)
                np.testing.assert_array_equal(zz, ctrl.jump(t, x, [float(fired)])[6:])
    assert signs == {True, False}  # points on both sides of the switch
    worst, *_ = compare(ctrl, fn, list(sample_points(ctrl, scenario.config["simulation"]["q0"], 8, 1.0, 1.0, count=200)))
    assert worst <= RTOL


def test_export_is_deterministic_and_takes_a_file(tmp_path, capsys):
    scenario = load_scenario("planar-point-3")
    a, b = export_c(scenario, tmp_path / "a"), export_c(scenario, tmp_path / "b")
    for fa, fb in zip(a["files"], b["files"], strict=True):
        with open(fa, "rb") as ha, open(fb, "rb") as hb:
            assert ha.read() == hb.read()
    # a scenario file (its robot file beside it): the same law, only the head comment names the file
    from importlib import resources

    data = resources.files("idapbc.scenarios.data")
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "planar-point-3.toml").write_text((data / "robots" / "planar-point-3.toml").read_text())
    path = tmp_path / "mine.toml"
    path.write_text((data / "planar-point-3.toml").read_text())
    assert main(["export", str(path), "--lang", "c", "--out", str(tmp_path / "f")]) == 0
    assert "IDAPBC_NQ = 2, IDAPBC_NU = 3, IDAPBC_NZ = 0" in capsys.readouterr().out
    mine = (tmp_path / "f" / "idapbc_law.c").read_text().splitlines()
    builtin = (tmp_path / "a" / "idapbc_law.c").read_text().splitlines()
    assert str(path) in mine[1] and mine[2:] == builtin[2:]


def test_cli_errors(tmp_path, capsys):
    assert main(["export", "no-such-scenario", "--lang", "c", "--out", str(tmp_path / "x")]) == 2
    assert "no scenario named 'no-such-scenario'" in capsys.readouterr().err
    assert main(["export", "planar-ucdr", "--lang", "rust", "--out", str(tmp_path / "x")]) == 2
    assert "invalid choice: 'rust'" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("")
    # the directory is checked before anything is built: an unknown name is not even looked up
    assert main(["export", "no-such-scenario", "--lang", "c", "--out", str(blocker)]) == 2
    err = capsys.readouterr().err
    assert "not a directory" in err and "no scenario" not in err
    assert main(["export", "food-chain", "--lang", "c", "--out", str(tmp_path / "ph")]) == 2
    assert "only mechanical scenarios" in capsys.readouterr().err
