"""The kernel's one driver on two fields (idapbc.sim._kernel._fields: the hooks of the loop's own field and of the
Filippov field) and DOP853's stages written out from the tableau (_dop853._stages_source), checked as plain Python
against SciPy's DOP853 (``rk_step``, ``_estimate_error_norm``, ``_dense_output_impl``: dot products, so to rounding)."""

import numpy as np
import pytest
from scipy.integrate._ivp import dop853_coefficients as sc
from scipy.integrate._ivp.rk import rk_step

from idapbc.sim import _warmup
from idapbc.sim._kernel import _dop853, _fields
from idapbc.sim._kernel._filippov import FilippovField
from idapbc.sim._kernel._scalar import Plain
from idapbc.sim._kernel._types import LANES

HOOKS = (
    "stage",
    "field",
    "start",
    "margins",
    "event_law",
    "accepted",
    "crossing",
    "prepare",
    "prepare_row",
    "metrics_at",
    "metrics_point",
    "jump",
)


class _Raw(np.ndarray):
    """An array whose ``.ctypes`` is itself, so the generated code runs in Python with a Python right-hand side."""

    @property
    def ctypes(self):  # noqa: D102
        return self


def _raw(a):
    return np.array(a, dtype=float).view(_Raw)


def _run(source, *args):
    namespace = {"np": np, "LANES": LANES}
    exec(compile(source, "<test>", "exec"), namespace)  # the generated source, as the kernel compiles it
    return namespace["impl"](*args)


@pytest.fixture(scope="module")
def linear():
    rng = np.random.default_rng(24)
    M = rng.normal(size=(5, 5))
    c = rng.normal(size=5)

    def fun(t, x):
        return M @ x + np.sin(t) * c

    def rhs(t, x, w, out, dist):
        out[:] = fun(t, np.asarray(x))

    return fun, rhs, rng


def test_the_written_dop853_step_is_scipys(linear):
    fun, rhs, rng = linear
    y, t, h = rng.normal(size=5), 0.3, 0.07
    K, y_new, ytmp, w = _raw(np.zeros((16, 5))), _raw(np.zeros(5)), _raw(np.zeros(5)), _raw(np.zeros(1))
    _run(_dop853._stages_source(False), rhs, None, t, _raw(y), _raw(fun(t, y)), h, K, y_new, ytmp, w)
    Ks = np.zeros((sc.N_STAGES + 1, 5))
    y_ref, f_ref = rk_step(fun, t, y, fun(t, y), h, sc.A[: sc.N_STAGES, : sc.N_STAGES], sc.B, sc.C[: sc.N_STAGES], Ks)
    assert np.allclose(np.asarray(K[:13]), Ks, rtol=1e-13, atol=1e-13)
    assert np.allclose(np.asarray(y_new), y_ref, rtol=1e-14, atol=1e-14) and np.allclose(np.asarray(K[12]), f_ref)
    # the error combinations and the dense output's extra stages and rows, as SciPy's DOP853 forms them
    for i in range(5):
        a5, a3 = _run(_dop853._error_source(), np.asarray(K), i)
        assert a5 == pytest.approx(Ks[:, i] @ sc.E5, rel=1e-12, abs=1e-14)
        assert a3 == pytest.approx(Ks[:, i] @ sc.E3, rel=1e-12, abs=1e-14)
    F = _raw(np.zeros((7, 5)))
    _run(_dop853._dense_source(), rhs, None, t, _raw(y), y_new, h, K, F, ytmp, w)
    Ke = np.zeros((16, 5))
    Ke[:13] = Ks
    for s in range(13, 16):
        Ke[s] = fun(t + sc.C[s] * h, y + Ke[:s].T @ sc.A[s, :s] * h)
    dy = y_ref - y
    F_ref = np.vstack([dy, h * Ke[0] - dy, 2 * dy - h * (Ke[12] + Ke[0]), h * (sc.D @ Ke)])
    assert np.allclose(np.asarray(F), F_ref, rtol=1e-12, atol=1e-12)


def test_the_written_lane_stages_are_the_scalar_ones_operation_for_operation(linear):
    fun, rhs, rng = linear
    nx = 5
    Y = rng.normal(size=(LANES, nx))
    TS, H = rng.uniform(0.0, 1.0, LANES), rng.uniform(0.01, 0.1, LANES)

    def rhsv(TV, X, W, DX, dist):  # entry k of lane l at k * LANES + l
        X, DX = np.asarray(X).reshape(nx, LANES), np.asarray(DX).reshape(nx, LANES)
        for lane in range(LANES):
            DX[:, lane] = fun(TV[lane], X[:, lane])

    flat = _raw(Y.T.reshape(-1))
    F0 = _raw(np.stack([fun(TS[l], Y[l]) for l in range(LANES)]).T.reshape(-1))
    KL, YNEW, YTMP, TV, HJ = (
        _raw(np.zeros((16, nx * LANES))),
        _raw(np.zeros(nx * LANES)),
        _raw(np.zeros(nx * LANES)),
        _raw(np.zeros(LANES)),
        _raw(np.zeros(nx * LANES)),
    )
    _run(_dop853._stages_source(True), rhsv, None, _raw(TS), flat, F0, _raw(H), KL, YNEW, YTMP, _raw(np.zeros(1)), TV, HJ)
    for lane in range(LANES):
        K, y_new = _raw(np.zeros((16, nx))), _raw(np.zeros(nx))
        _run(
            _dop853._stages_source(False),
            rhs,
            None,
            TS[lane],
            _raw(Y[lane]),
            _raw(fun(TS[lane], Y[lane])),
            H[lane],
            K,
            y_new,
            _raw(np.zeros(nx)),
            _raw(np.zeros(1)),
        )
        assert np.array_equal(np.asarray(YNEW).reshape(nx, LANES)[:, lane], np.asarray(y_new))  # bit for bit
        assert np.array_equal(np.asarray(KL[:13]).reshape(13, nx, LANES)[:, :, lane], np.asarray(K[:13]))


def test_the_written_sums_leave_out_exactly_the_tableaus_zeros():
    source = _dop853._stages_source(False)
    for s in range(1, sc.N_STAGES):
        line = next(ln for ln in source.splitlines() if f"K[{s}].ctypes" in ln)
        body = source.splitlines()[source.splitlines().index(line) - 1]
        used = [int(part.split("[")[1].split(",")[0]) for part in body.split("*")[1:-1] if "K[" in part]
        assert used == [r for r in range(s) if sc.A[s, r] != 0.0], s


def test_every_field_kind_implements_every_hook():
    for name in HOOKS:
        kinds = [kind for kind, _ in getattr(_fields, name).impls]
        assert Plain in kinds and FilippovField in kinds, name
        assert len(kinds) == len(set(kinds)), name


def test_the_warmup_graph_follows_each_driver_into_its_own_fields_hooks_only():
    graph = _warmup.kernel_graph()
    name = {k.rsplit(":", 1)[1]: k for k in graph}
    scalar = {c.rsplit(":", 1)[1] for c in _warmup._closure(graph, graph[name["run_one"]])}
    filippov = {c.rsplit(":", 1)[1] for c in _warmup._closure(graph, graph[name["run_filippov"]])}
    assert {"_stage", "law_at", "accumulate_point", "crossings", "stages853", "record"} <= scalar
    assert not scalar & {"settle", "_frhs", "_margins", "init_modes", "_try_slide", "_effect"}
    assert {"settle", "_frhs", "_margins", "init_modes", "_try_slide", "_effect", "record", "accumulate"} <= filippov
