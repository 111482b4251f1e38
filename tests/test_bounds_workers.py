"""The branch and bound on 1 or 2 worker processes gives the same enclosures, and they hold a dense sample."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from idapbc.expr import Budget, Region, ScalarQuantity, VectorQuantity, bound_all, maximize, minimize

x, y = sp.symbols("x y", real=True)


def _fields(e):
    return (e.bound, e.estimate, e.argbest, e.evaluations, e.boxes, e.converged, e.stopped_by)


@pytest.fixture(scope="module")
def problem():
    # a ring-shaped sublevel set (boxes inside, outside and across its boundary) and a wiggly objective
    reg = Region((x, y), [(-2.0, 2.0), (-2.0, 2.0)], (x**2 + y**2 - 1) ** 2, 0.25)
    f = sp.sin(3 * x) * y + x**2 - sp.cos(x * y)
    return reg, f


def test_one_and_two_workers_give_the_same_enclosure(problem):
    reg, f = problem
    q = ScalarQuantity(f, (x, y))
    budget = Budget(rel_tol=1e-6, max_evaluations=12_000, batch=512)
    one = [maximize(q, reg, budget, workers=1), minimize(q, reg, budget, workers=1)]
    two = [maximize(q, reg, budget, workers=2), minimize(q, reg, budget, workers=2)]
    assert [_fields(e) for e in one] == [_fields(e) for e in two]
    assert one[0].evaluations >= 12_000  # rounds large enough to be split among the workers

    from idapbc.expr._interval import IntervalProgram

    prog = IntervalProgram([f, -f, x * y], (x, y))
    vq = VectorQuantity(lambda lo, hi: prog(lo, hi), lambda c: prog(c, c)[0], (x, y), ["f", "-f", "xy"])
    objs = [(0, "sup"), (1, "sup"), (2, "inf"), (2, "sup")]
    a = bound_all(vq, objs, reg, budget, workers=1)
    b = bound_all(vq, objs, reg, budget, workers=2)
    assert [_fields(e) for e in a] == [_fields(e) for e in b]


def test_the_enclosures_hold_a_dense_sample_of_the_set(problem):
    reg, f = problem
    q = ScalarQuantity(f, (x, y))
    budget = Budget(rel_tol=1e-4, max_evaluations=20_000)
    hi, lo = maximize(q, reg, budget, workers=2), minimize(q, reg, budget, workers=2)
    pts = np.random.default_rng(3).uniform(-2, 2, (200_000, 2))
    r2 = (pts**2).sum(axis=1)
    pts = pts[(r2 - 1) ** 2 <= 0.25]
    vals = sp.lambdify((x, y), f, "numpy")(pts[:, 0], pts[:, 1])
    assert lo.bound <= vals.min() and vals.max() <= hi.bound
    # and the attained estimates are values at points of the set, close to the sampled extremes
    assert vals.max() - 1e-3 <= hi.estimate <= hi.bound and lo.bound <= lo.estimate <= vals.min() + 1e-3
    assert hi.converged and lo.converged and hi.bound - hi.estimate <= 1e-4 * abs(hi.bound) + 1e-9


def test_bad_worker_setting_is_one_clear_line(monkeypatch):
    from idapbc.expr import RegionError
    from idapbc.expr._bnb import default_workers

    monkeypatch.setenv("IDAPBC_WORKERS", "two")
    with pytest.raises(RegionError, match="IDAPBC_WORKERS = 'two': expected a positive integer"):
        default_workers()
    monkeypatch.setenv("IDAPBC_WORKERS", "1")
    assert default_workers() == 1


def test_the_chain_is_skipped_with_a_reason_when_gtg_depends_on_q(monkeypatch):
    """Cable robots: Theorem 2's constants bound the symbolic (G^T G)^-1 (10-100x wider than the direct range on
    the built-ins); they are computed only when asked, and the result says why they are missing."""
    import idapbc.bounds._guaranteed as gmod
    from idapbc.bounds import BoundsBudget, InputEnclosure, guaranteed_inputs
    from idapbc.design import benchmark_design
    from idapbc.model import get_model
    from idapbc.scenarios import run_target

    assert not gmod._varying_GtG(benchmark_design(get_model("ball-beam"), gains={"kp": 5.0}, Kv=5.0))
    sc = run_target("planar-ucdr", None)
    assert gmod._varying_GtG(sc.design)
    calls = []

    def no_direct(design, region, **kw):  # the direct search is not what this test is about
        return InputEnclosure(("T1", "T2"), (-np.inf,) * 2, (np.inf,) * 2, {}, ("law",), 0, False)

    def chain(*a, **kw):
        calls.append(1)
        raise gmod.IdapbcError("stop here")

    monkeypatch.setattr(gmod, "enclose_inputs", no_direct)
    monkeypatch.setattr(gmod, "theorem2_bounds", chain)
    q0 = [float(v) for v in sc.config["simulation"]["q0"]]
    g = guaranteed_inputs(sc.design, [(q0, [0.0] * 3)])
    assert g.chain is None and not calls
    assert any("chain of constants (5.9)/(5.15)/(5.16) was not computed: G^T G depends on q" in n for n in g.notes)
    guaranteed_inputs(sc.design, [(q0, [0.0] * 3)], budget=BoundsBudget(chain_varying_GtG=True))
    assert calls == [1]  # asked for: computed
