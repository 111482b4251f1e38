"""Batches in lanes (SIMD across runs): the generated code translated for LANES runs at once computes, lane for
lane, exactly what the scalar translation computes, and a batch run in lanes gives every run the scalar driver's
numbers (metrics and kept samples bit for bit), events and limits included."""

import hashlib
import math

import numba as nb
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numba import types as nt

from idapbc.scenarios import load_scenario
from idapbc.sim import _kernel as K
from idapbc.sim import _llvm, _native
from idapbc.sim._native import _LLVM_FUNCTIONS, _LLVM_LANES
from test_llvm import _exprs, _pw, _source

L = K.LANES
_LEN_LANES_SIG = nt.void(K._A, K._A, K._A)


@nb.njit
def _call3(f, a, b, c):
    f(a, b, c)


@nb.njit
def _call_lanes(f, t, x, w, dx, d):
    f(t, x, w, dx, d)


@nb.njit
def _call_rhs(f, t, x, w, dx, d):
    f(t, x, w, dx, d)


def _interleave(rows):
    """Lane l of entry k at k * L + l."""
    return np.ascontiguousarray(np.stack(rows, axis=1).reshape(-1))


def _lane(v, lane):
    return v.reshape(-1, L)[:, lane]


@settings(max_examples=60, deadline=None)
@given(_exprs(), st.lists(st.floats(-3, 3, allow_nan=False), min_size=4 * L, max_size=4 * L),
       st.lists(st.booleans(), min_size=L, max_size=L))
def test_every_lane_computes_what_the_scalar_translation_computes(pair, values, flags):
    """Random expressions with branches that differ between lanes (a store in one side only, a name bound in one
    side only, nested ifs), min/max, libm calls: bit for bit, NaN where the scalar code gives NaN."""
    expr, ref = pair
    ns = {"math": math, "_pw": lambda a, c: _pw(float(a), float(c))}
    src = _source(expr)
    try:
        exec(_source(ref), ns)
    except (ArithmeticError, ValueError, TypeError):
        assume(False)
    fns = {"_lengths": _LLVM_FUNCTIONS["_lengths"]}
    scalar = _llvm.Address(_llvm.load_object(_llvm.compile_ir(_llvm.translate(src, fns)), ["idapbc_lengths"])
                           ["idapbc_lengths"], K.LEN_SIG, "", "idapbc_lengths")
    lanes = _llvm.Address(_llvm.load_object(_llvm.compile_ir(_llvm.translate(src, fns, lanes=L)), ["idapbc_lengths"])
                          ["idapbc_lengths"], _LEN_LANES_SIG, "", "idapbc_lengths")
    xs = [np.array(values[4 * k:4 * k + 3]) for k in range(L)]
    ws = [np.array([values[4 * k + 3], float(flags[k])]) for k in range(L)]
    outs = [np.full(2, 7.0) for _ in range(L)]
    X, W, OUT = _interleave(xs), _interleave(ws), _interleave(outs)
    _call3(lanes, X, W, OUT)
    for k in range(L):
        _call3(scalar, xs[k], ws[k], outs[k])
        assert np.array_equal(_lane(OUT, k), outs[k], equal_nan=True), (expr, k, _lane(OUT, k), outs[k])


@pytest.mark.parametrize("name", ["planar-ucdr", "aras-ucdr-adaptive", "spidercam"])
def test_lane_right_hand_sides_equal_the_scalar_ones_at_random_states(name):
    """Lean and general (plant parameters that differ in some lanes only): dx and the work vector, bit for bit."""
    loop = load_scenario(name).native
    lanes = _native._lane_functions(loop.path, loop.backend)
    assert lanes is not None
    rng = np.random.default_rng(3)
    opts = loop._options(5.0, None, None, None, None, None, True, 1e-8, 1e-10, "dop853")
    theta = np.array(loop.model.param_values(), dtype=float)
    nx = loop.layout.size
    x_ref = np.r_[np.asarray(load_scenario(name).config["simulation"]["q0"], dtype=float), np.zeros(nx - loop.model.n)]
    for general, fv in ((False, lanes[0]), (True, lanes[1])):
        rhs, dist = loop._functions(general)[0], loop._functions(general)[3]
        ws = [loop.work(opts, theta * (1 + 0.03 * rng.normal(size=theta.size)) if general and k % 3 else theta)
              for k in range(L)]
        xs = [x_ref + 0.1 * rng.normal(size=nx) for _ in range(L)]
        ts = rng.uniform(0.0, 5.0, L)
        W, X, DX = _interleave(ws), _interleave(xs), np.zeros(nx * L)
        _call_lanes(fv, ts, X, W, DX, dist)
        for k in range(L):
            w, dx = ws[k].copy(), np.zeros(nx)
            _call_rhs(rhs, ts[k], xs[k].copy(), w, dx, dist)
            assert np.array_equal(_lane(DX, k), dx) and np.array_equal(_lane(W, k), w), (name, general, k)


def _batch(name, B, T, seed=1, **kw):
    sc = load_scenario(name)
    loop = sc.native
    rng = np.random.default_rng(seed)
    n = loop.model.n
    q0 = np.asarray(sc.config["simulation"]["q0"], dtype=float) + rng.normal(0.0, 0.1, (B, n))
    x0 = np.concatenate([q0, np.zeros((B, n))], axis=1)
    theta = np.tile(np.array(loop.model.param_values(), dtype=float), (B, 1))
    theta[::2] *= rng.uniform(0.96, 1.04, theta[::2].shape)  # half the runs with the lean rhs' parameters
    return loop, x0, theta, T, kw


@pytest.mark.parametrize("name, B, T, kw", [
    ("planar-ucdr", 37, 5.0, {"keep": 6}),  # not a multiple of the lanes
    ("planar-ucdr", 29, 20.0, {"keep": 3, "box": [[2.0, 5.0], [-5.0, -1.0], [-0.3, 0.3]]}),  # some leave the box
    ("planar-ucdr", 16, 5.0, {"keep": 2, "max_steps": 40}),  # some stop at the step limit
    ("planar-ucdr-observer", 20, 5.0, {"keep": 4}),  # a controller state
    ("aras-ucdr-adaptive", 12, 3.0, {"keep": 3}),  # a projected controller state
])
def test_a_batch_in_lanes_gives_every_run_the_scalar_drivers_numbers(name, B, T, kw):
    loop, x0, theta, T, kw = _batch(name, B, T, **kw)
    m_lanes, tr_lanes = loop.run_batch(x0, theta, T, lanes=True, **kw)
    m_one, tr_one = loop.run_batch(x0, theta, T, lanes=False, **kw)
    assert _native._LANES[str(loop.path)] is not None  # the lanes ran
    assert np.array_equal(m_lanes, m_one, equal_nan=True)
    assert np.array_equal(tr_lanes, tr_one, equal_nan=True)
    if "box" in kw:  # the case is what it says: both ends
        assert {0.0, 3.0} <= set(m_one[:, 0].tolist()), m_one[:, 0]
    if "max_steps" in kw:
        assert {5.0} <= set(m_one[:, 0].tolist()), m_one[:, 0]


def test_a_law_with_the_tension_distribution_runs_without_lanes_with_the_same_results():
    loop, x0, theta, T, kw = _batch("planar-point-3", 16, 3.0, keep=2)
    assert _native._lane_functions(loop.path, loop.backend) is None  # the distribution is not translated in lanes
    m1, _ = loop.run_batch(x0, theta, T, lanes=True, **kw)
    m2, _ = loop.run_batch(x0, theta, T, lanes=False, **kw)
    assert np.array_equal(m1, m2, equal_nan=True) and np.all(m1[:, 0] == 0.0)


def test_lanes_can_be_switched_off_by_the_environment(monkeypatch):
    loop = load_scenario("planar-ucdr").native
    monkeypatch.setenv("IDAPBC_BATCH_LANES", "0")
    assert _native._lane_functions(loop.path, loop.backend) is None
    monkeypatch.delenv("IDAPBC_BATCH_LANES")
    assert _native._lane_functions(loop.path, loop.backend) is not None


def test_the_lane_object_code_is_cached_beside_the_module():
    loop = load_scenario("planar-ucdr").native
    assert _native._lane_functions(loop.path, loop.backend) is not None
    host = hashlib.sha256(_llvm.target_id().encode()).hexdigest()[:12]  # named by the host and the translator
    obj = loop.path.with_name(f"{loop.path.stem}.lanes{L}.{host}.o")
    assert obj.is_file() and obj.stat().st_size > 0
    assert set(_LLVM_LANES) == {"_rhs", "_rhs_full", "_observe"}


def test_an_unwritable_cache_still_runs_in_lanes(tmp_path, monkeypatch):
    loop = load_scenario("planar-ucdr").native
    copy = tmp_path / loop.path.name  # the same module in a directory with no object code yet
    copy.write_text(loop.path.read_text())

    def refuse(*args, **kwargs):
        raise OSError("read-only file system")

    monkeypatch.setattr(_native, "atomic_write_bytes", refuse)
    assert _native._lane_functions(copy, loop.backend) is not None
    assert not list(tmp_path.glob("*.o"))
