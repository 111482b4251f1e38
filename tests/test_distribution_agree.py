"""One tension distribution, :func:`idapbc.model._distribution.distribute`, and everything that runs it: the function
run as Python, the kernel's ``dist`` (numba's compilation of the function), :func:`idapbc.model.distribute_tensions`
(the designs' wrapper) and the C export's ``idapbc_distribute`` (printed from the function's source by
:mod:`idapbc.numeric._pyfunc` and the C printer, compiled with ``cc -std=c99 -O2``) give the same tensions, bit for
bit, on seeded problems with clamping and with rank loss; the exported C of planar-point-3 gives
``Controller.evaluate``'s inputs bit for bit; a construct outside the printed subset is refused at export time.
"""

import ctypes
import inspect
import math

import numpy as np
import pytest

import idapbc.model
from idapbc.model import distribute_tensions, work_layout
from idapbc.model._distribution import W_MARGIN, distribute
from idapbc.numeric import W_MARGIN as NUMERIC_W_MARGIN
from idapbc.numeric._c_printer import CExpr, c_function
from idapbc.numeric._export_c import distribution_c
from idapbc.numeric._ir import python_lines
from idapbc.numeric._llvm import Unsupported
from idapbc.numeric._pyfunc import function_ir
from idapbc.sim import _kernel as K
from test_export import build_library, call, compiler, sample_points

SHAPES = [(2, 3), (2, 4), (3, 4), (3, 6), (3, 8)]
TRIALS = 40
_P = ctypes.POINTER(ctypes.c_double)

_WRAPPER = """#include <math.h>
static double idapbc_lower[{m}];
static double idapbc_upper[{m}];
static double idapbc_margin;
{helpers}
{body}
void idapbc_test_distribute(const double *G, const double *f, const double *lo, const double *hi, double margin,
                            double *u)
{{
    int a;
    for (a = 0; a < {m}; ++a) {{
        idapbc_lower[a] = lo[a];
        idapbc_upper[a] = hi[a];
    }}
    idapbc_margin = margin;
    idapbc_distribute(G, f, u);
}}
"""


def problems(n, m, seed):
    """Seeded problems: bounds finite, one-sided or absent; forces inside and outside what the bounds allow; some
    G of rank n - 1 (NaN), and one whose free columns lose rank after a clamp (the last solution stays)."""
    rng = np.random.default_rng(seed)
    for trial in range(TRIALS):
        G = rng.normal(size=(n, m))
        lo, hi = rng.uniform(0.2, 2.0, m), rng.uniform(20.0, 60.0, m)
        if trial % 5 == 1:
            hi[trial % m] = np.inf
        if trial % 5 == 2:
            lo[(trial + 1) % m] = -np.inf
        if trial % 7 == 3:
            lo[:], hi[:] = -np.inf, np.inf
        scale = 5.0 if trial % 3 else 80.0  # some forces need tensions beyond the upper bounds
        f = G @ rng.uniform(0.0, scale, m)
        if trial % 11 == 6:  # rank loss: the last row a combination of the others
            G[-1] = G[:-1].T @ rng.normal(size=n - 1)
        yield G, f, lo, hi, float(rng.uniform(0.1, 3.0))
    G = np.zeros((n, m))  # cable n - 1 alone pulls coordinate n - 1: fixing it leaves the free columns of rank n - 1
    G[: n - 1, : m - 1] = rng.normal(size=(n - 1, m - 1))
    G[n - 1, m - 1] = 1.0
    yield G, np.concatenate([np.ones(n - 1), [100.0]]), np.zeros(m), np.full(m, 50.0), 1.0


def c_distribution(tmp_path, n, m):
    import subprocess

    expr = CExpr()
    body = distribution_c(n, m, expr)
    src = tmp_path / f"dist_{n}_{m}.c"
    src.write_text(_WRAPPER.format(m=m, helpers="\n".join(expr.helpers()), body=body))
    lib = tmp_path / f"libdist_{n}_{m}.so"
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
    res = subprocess.run([compiler(), *flags, "-fPIC", "-shared", str(src), "-o", str(lib), "-lm"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    fn = ctypes.CDLL(str(lib)).idapbc_test_distribute
    fn.argtypes = [_P, _P, _P, _P, ctypes.c_double, _P]
    fn.restype = None

    def run(G, f, lo, hi, margin):
        arrays = [np.ascontiguousarray(a, dtype=float) for a in (G.reshape(-1), f, lo, hi)]
        u = np.zeros(m)
        fn(*[a.ctypes.data_as(_P) for a in arrays], margin, u.ctypes.data_as(_P))
        return u

    return run


def work_vector(G, f, lo, hi, margin):
    """An independent packing (scratch filled with garbage: the function must not read it before writing it)."""
    n, m = G.shape
    size, args = work_layout(n, m)
    oG, of, olo, ohi, ouu, os_ = args
    w = np.full(size, 7.25)
    w[W_MARGIN] = margin
    w[oG:of], w[of:olo], w[olo:ohi], w[ohi:ouu] = G.reshape(-1), f, lo, hi
    return w, (n, m, *args)


def kernel_distribution(G, f, lo, hi, margin):
    w, args = work_vector(G, f, lo, hi, margin)
    K.distribute(w, *args)
    return w[args[6] : args[6] + args[1]].copy()


def python_distribution(G, f, lo, hi, margin):
    w, args = work_vector(G, f, lo, hi, margin)
    w = w.tolist()
    distribute(w, *args)
    return np.array(w[args[6] : args[6] + args[1]])


def reprinted_python():
    """``distribute`` read into the IR and printed back as Python by the IR's printer (executed here): a check of
    the reader independent of the C printer."""
    fn = function_ir(distribute, ["w"])
    text = "\n".join([f"def {fn.name}({', '.join(p for p, _ in fn.params)}):", *python_lines(fn.body)])
    space = {"math": math}
    exec(compile(text, "<reprinted distribute>", "exec"), space)  # noqa: S102 - our own printed text
    return space[fn.name]


def test_the_work_vector_entry_of_the_margin_is_the_generated_codes():
    assert W_MARGIN == NUMERIC_W_MARGIN


def test_the_kernel_compiles_the_models_function():
    # the package's function (a doctest run may import a second copy of the module: compare with the package's)
    assert K.distribute_cfunc().__wrapped__ is idapbc.model.distribute
    assert idapbc.model.distribute.__code__.co_code == distribute.__code__.co_code
    assert K.distribute_value().__wrapper_address__() == K.distribute_cfunc().address


@pytest.mark.parametrize("n, m", SHAPES)
def test_python_kernel_wrapper_and_printed_c_agree_bit_for_bit(tmp_path, n, m):
    c_run = c_distribution(tmp_path, n, m)
    again = reprinted_python()
    clamped = nan = kept = 0
    for k, (G, f, lo, hi, margin) in enumerate(problems(n, m, 100 * n + m)):
        python = python_distribution(G, f, lo, hi, margin)
        w, args = work_vector(G, f, lo, hi, margin)
        w = w.tolist()
        again(w, *args)
        for name, other in (
            ("kernel", kernel_distribution(G, f, lo, hi, margin)),
            ("distribute_tensions", distribute_tensions(G, f, lo, hi, margin)),
            ("printed C", c_run(G, f, lo, hi, margin)),
            ("reprinted Python", np.array(w[args[6] : args[6] + m])),
        ):
            assert python.tobytes() == other.tobytes(), (k, name, python, other)
        if np.isnan(python).all():
            nan += 1
            continue
        assert np.allclose(G @ python, f, rtol=1e-9, atol=1e-9 * max(1.0, float(np.max(np.abs(f))))), k
        at_bound = np.isclose(python, lo, rtol=0, atol=0) | np.isclose(python, hi, rtol=0, atol=0)
        clamped += bool(np.any(at_bound))
        kept += bool(np.any(python > hi))  # the clamp sequence met no bounds (or lost rank): the last solution
    assert clamped > 0 and nan > 0 and kept > 0, (clamped, nan, kept)  # every branch was exercised


def test_a_rank_lost_g_gives_nan_everywhere(tmp_path):
    G = np.array([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]])
    f, lo, hi = np.array([1.0, 2.0]), np.zeros(3), np.full(3, 10.0)
    for u in (
        distribute_tensions(G, f, lo, hi, 1.0),
        python_distribution(G, f, lo, hi, 1.0),
        kernel_distribution(G, f, lo, hi, 1.0),
        c_distribution(tmp_path, 2, 3)(G, f, lo, hi, 1.0),
    ):
        assert np.isnan(u).all()


def test_reference_values_of_a_hand_solved_problem():
    """G = [[1, -1, 0], [0, 0, 1]], f = (0, 2): u = u_ref + G^T (G G^T)^-1 (f - G u_ref) by hand."""
    G = np.array([[1.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
    assert distribute_tensions(G, np.array([0.0, 2.0]), np.zeros(3), np.full(3, np.inf), 1.0).tolist() == [1.0, 1.0, 2.0]
    # bounds [0, 10], u_ref = 5: f = (8, 2) gives u = (9, 1, 2), inside; f = (12, 2) gives (11, -1, 2), u1 and u2 one
    # outside each, the first fixed at 10, then u2 = 5 - 7 = -2 (m - n = 1 clamp done: it stays, the saturation's)
    u = distribute_tensions(G, np.array([8.0, 2.0]), np.zeros(3), np.full(3, 10.0), 1.0)
    assert u.tolist() == [9.0, 1.0, 2.0]
    u = distribute_tensions(G, np.array([12.0, 2.0]), np.zeros(3), np.full(3, 10.0), 1.0)
    assert u.tolist() == [10.0, -2.0, 2.0]


def test_planar_point_3_export_is_evaluate_bit_for_bit(tmp_path, monkeypatch):
    from idapbc.interop import export_c
    from idapbc.scenarios import load_scenario

    scenario = load_scenario("planar-point-3")
    controller = scenario.controller
    model = scenario.model
    assert model.m > model.n
    export_c(scenario, tmp_path)
    assert "printed from its Python source" in (tmp_path / "idapbc_law.c").read_text()
    fn, _ = build_library(tmp_path)
    points = list(sample_points(controller, scenario.config["simulation"]["q0"], 24, 1.0, 2.0, count=50))
    clamped = 0
    for t, q, p, _z in points:
        u, _ = controller.evaluate(t, q, p)
        uc, _ = call(fn, t, q, p, None, model.m, 0)
        assert u.tobytes() == uc.tobytes(), (t, q.tolist(), p.tolist(), u.tolist(), uc.tolist())
        un = controller.unsaturated(q, p, None, t)
        lo, hi = controller.bounds.lower, controller.bounds.upper
        clamped += bool(np.any((un == lo) | (un == hi)) and np.any((un > lo) & (un < hi)))
    assert clamped > 0, "no point clamped a tension"
    monkeypatch.setattr(idapbc.model, "distribute", _while)  # the export refuses what it cannot print, in one line
    with pytest.raises(
        ValueError,
        match=r"^cannot export to C: the tension distribution: .*_while, line \d+: the "
        r"statement While",
    ):
        export_c(scenario, tmp_path / "refused")


# ------------------------------------------------------------------------------------------ the printed subset
def _while(w, n):  # noqa: ANN001, ANN202
    i = 0
    while i < n:
        w[i] = 0.0
        i += 1


def _tuple(w, n):  # noqa: ANN001, ANN202
    a, b = 0.0, 1.0
    w[n] = a + b


def _after_loop(w, n):  # noqa: ANN001, ANN202
    for i in range(n):
        w[i] = 1.0
    w[0] = w[i]  # noqa: B023 - the loop variable after its loop (C's is one step further)


def _two_types(w, n):  # noqa: ANN001, ANN202
    x = 0
    x = w[n]
    w[0] = x


def _int_division(w, n):  # noqa: ANN001, ANN202
    w[0] = n / 2


def _call(w, n):  # noqa: ANN001, ANN202
    w[0] = np.sqrt(w[n])


def _range_clash(w, n):  # noqa: ANN001, ANN202
    for i in range(n):
        n = 0
        w[i] = 1.0


REFUSED = [
    (_while, "the statement While"),
    (_tuple, "an assignment to '(a, b)'"),
    (_after_loop, "reading the loop variable 'i' outside its loop"),
    (_two_types, "holds values of the types"),
    (_int_division, "a division of two integers"),
    (_call, "the call 'np.sqrt(w[n])'"),
    (_range_clash, "assigns ['n'], which its range reads"),
]


@pytest.mark.parametrize(("fn", "message"), REFUSED, ids=[f.__name__ for f, _ in REFUSED])
def test_a_construct_outside_the_subset_is_refused_with_its_line(fn, message):
    with pytest.raises(Unsupported) as info:
        c_function(function_ir(fn, ["w"]), CExpr())
    text = str(info.value)
    assert message in text and fn.__name__ in text, text
    if fn is _while:  # the line of the statement, in the file
        assert f"line {inspect.getsourcelines(_while)[1] + 2}:" in text, text


def test_the_export_refuses_a_distribution_it_cannot_print(monkeypatch):
    assert "idapbc_distribute_w" in distribution_c(2, 3, CExpr())
    monkeypatch.setattr(idapbc.model, "distribute", _while)
    with pytest.raises(Unsupported, match=r"_while, line \d+: the statement While \('while i < n:'\) is outside the subset"):
        distribution_c(2, 3, CExpr())
