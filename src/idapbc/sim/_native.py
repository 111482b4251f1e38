"""Native closed loops: SymPy -> Python source -> machine code (llvmlite, or numba), cached on disk.

:func:`compile_closed_loop` prints the model terms (M, dM/dq, grad V, G, R),
the design terms (Md, dMd/dq, grad Vd, J2(q, p), Vd), the cable lengths and the
disturbances of t as straight-line Python (``sympy.cse`` + SymPy's Python code
printer) in four functions with fixed signatures, ``_rhs``, ``_observe`` (Hd),
``_lengths`` and ``_rhs_full`` (held input, plant parameters that differ): the
generic IDA-PBC law (2.15)/(2.19), the plant (2.18), saturation (5.48) and,
for m > n, the tension distribution of control/_redundant.py.  The module is
written to ``<cache>/idapbc_native_<hash>.py``; :mod:`idapbc.sim._llvm`
translates the four functions to machine code, cached beside it (numba
compiles them instead for a construct the translator does not handle, or with
``IDAPBC_NATIVE_BACKEND=numba``).  The integrators (:mod:`idapbc.sim._kernel`)
take the functions as first-class function values and are compiled by numba
once per installation, not per model.  The cache directory is ``$IDAPBC_CACHE_DIR`` or
``~/.cache/idapbc/native``.

The integrators reproduce SciPy's step-size control: ``method="dopri5"`` (the
default of single runs) takes the same steps as ``solve_ivp(method="RK45")``,
``method="dop853"`` (the default of batches) those of ``method="DOP853"``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
import os
import re
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache, cached_property, lru_cache
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from idapbc.control import IDAPBCController
from idapbc.errors import SimulationError, check_memory
from idapbc.sim._metrics import compute_metrics
from idapbc.sim._options import BATCH_METHOD, RUN_METHOD
from idapbc.sim._realism import STOP_REASONS, realism_problems
from idapbc.sim._trajectory import Trajectory, atomic_write_bytes

__all__ = ["METRICS", "STATUS", "NativeLoop", "cache_dir", "compile_closed_loop"]

STATUS = STOP_REASONS
METRICS = ("status", "t_end", "final_error", "settling_time", "min_input", "max_input", "max_abs_input", "Hd_initial",
           "Hd_final", "Hd_max_increase", "bounds_violation", "rhs_evaluations", "samples")
_TIME = sp.Symbol("t", real=True)
_NO_ACC = np.zeros(1)  # single runs keep their metrics from the samples (sim/_metrics.py)
_METHOD_NAMES = {"dopri5": "DOP5(4) numba", "dop853": "DOP8(5,3) numba"}


class _LazyKernel:
    """:mod:`idapbc.sim._kernel`, imported at first use: ``import idapbc`` does not load numba, and the first
    import after an install (when numba compiles the kernel, ~10 s) happens only when a native loop is built."""

    def __getattr__(self, name: str) -> Any:
        import idapbc.sim._kernel as kernel

        return getattr(kernel, name)


_kernel = _LazyKernel()


@cache
def _entries() -> tuple[Any, Any]:
    """Compiled entry points of the single-run and batch drivers (:func:`idapbc.sim._kernel.entry`)."""
    return _kernel.entry(_kernel.run_one), _kernel.entry(_kernel.run_batch)


_SCRATCH: list[Path] = []


def _writable(folder: Path) -> Path:
    """``folder`` if the generated files can be written there, else a per-process temporary directory
    (a read-only cache costs a compile per process, not the run)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".idapbc-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return folder
    except OSError:
        if not _SCRATCH:
            import tempfile

            _SCRATCH.append(Path(tempfile.mkdtemp(prefix="idapbc-native-")))
        return _SCRATCH[0]


def cache_dir() -> Path:
    """``$IDAPBC_CACHE_DIR`` or ``~/.cache/idapbc/native``."""
    env = os.environ.get("IDAPBC_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "idapbc" / "native"


class _Printer(PythonCodePrinter):
    """SymPy's Python printer; ``tanh(a)`` is printed as ``1 - 2/(exp(2a) + 1)`` (one ``exp``, about three times
    cheaper than libm's ``tanh``; absolute error below 3e-16, exact limits +-1 for large |a|)."""

    fast_tanh = True

    def __init__(self) -> None:
        super().__init__({"fully_qualified_modules": True, "standard": "python3"})

    def _print_tanh(self, expr: sp.Expr) -> str:
        arg = self._print(expr.args[0])
        if not self.fast_tanh:
            return f"math.tanh({arg})"
        return f"(1.0 - 2.0/(math.exp(2.0*({arg})) + 1.0))"


class _Program:
    """A straight-line program: named scalar temporaries, constants folded, zeros dropped.

    The generic linear algebra of the closed loop (Cholesky solves with M, Md
    and G^T G, products, quadratic forms) is written on SymPy placeholders, so
    every structural zero of the model (a constant diagonal M, a zero R, ...)
    vanishes from the generated code.
    """

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self.lines: list[str] = []
        self.count = 0
        self.printer = _Printer()

    def let(self, expr: Any, hint: str = "t") -> sp.Expr:
        e = sp.sympify(expr)
        if e.is_Number or e.is_Symbol:
            return e
        name = sp.Symbol(f"{self.prefix}{hint}{self.count}", real=True)
        self.count += 1
        self.lines.append(f"{name} = {self.printer.doprint(e)}")
        return name

    def exprs(self, exprs: Sequence[Any], hint: str) -> list[sp.Expr]:
        """Assign a list of model expressions through one CSE pass."""
        exprs = [sp.sympify(e) for e in exprs]
        idx = [k for k, e in enumerate(exprs) if not (e.is_Number or e.is_Symbol)]
        out = list(exprs)
        if idx:
            with sp.evaluate(False):
                repl, red = sp.cse([exprs[k] for k in idx], symbols=sp.numbered_symbols(f"{self.prefix}c{hint}_"))
            self.lines += [f"{a} = {self.printer.doprint(b)}" for a, b in repl]
            for k, e in zip(idx, red, strict=True):
                out[k] = self.let(e, hint)
        return [sp.Float(float(e)) if e.is_Number else e for e in out]

    def chol_solve(self, A: sp.Matrix, b: Sequence[sp.Expr]) -> list[sp.Expr]:
        """x with A x = b for symmetric positive definite A (unrolled L D L^T, no square roots)."""
        n = A.shape[0]
        L = [[sp.Integer(1) if i == j else sp.Integer(0) for j in range(n)] for i in range(n)]
        D: list[sp.Expr] = []
        for j in range(n):
            D.append(self.let(A[j, j] - sum(L[j][k] ** 2 * D[k] for k in range(j)), "d"))
            for i in range(j + 1, n):
                L[i][j] = self.let((A[i, j] - sum(L[i][k] * L[j][k] * D[k] for k in range(j))) / D[j], "l")
        y: list[sp.Expr] = []
        for i in range(n):
            y.append(self.let(b[i] - sum(L[i][k] * y[k] for k in range(i)), "y"))
        x: list[sp.Expr] = [sp.Integer(0)] * n
        for i in range(n - 1, -1, -1):
            x[i] = self.let(y[i] / D[i] - sum(L[k][i] * x[k] for k in range(i + 1, n)), "x")
        return x


def _rename(expr: Any, sub: Mapping[sp.Symbol, sp.Symbol]) -> sp.Expr:
    """``expr`` with symbols renamed, not re-evaluated: renaming leaves an evaluated expression evaluated, and
    SymPy's re-evaluation of every function node (assumption queries on cosh, exp, ...) is most of the cost
    of code generation on large models (spidercam: 0.6 s)."""
    with sp.evaluate(False):
        return sp.sympify(expr).xreplace(sub)


def _tanh(expr: sp.Expr) -> sp.Expr:
    """``sinh(a) / cosh(a) -> tanh(a)`` (gradients of ln cosh): one transcendental instead of two."""

    def fix(e: sp.Expr) -> sp.Expr:
        if not e.is_Mul:
            return e
        factors = list(e.args)
        sinhs = {f.args[0]: f for f in factors if isinstance(f, sp.sinh)}
        for f in factors:
            if f.is_Pow and f.exp == -1 and isinstance(f.base, sp.cosh) and f.base.args[0] in sinhs:
                a = f.base.args[0]
                rest = [g for g in factors if g is not f and g is not sinhs[a]]
                return sp.Mul(sp.tanh(a, evaluate=False), *rest, evaluate=False)
        return e

    expr = sp.sympify(expr)
    if not (expr.has(sp.sinh) and expr.has(sp.cosh)):
        return expr
    with sp.evaluate(False):  # not re-evaluated: SymPy's assumption queries on large tanh arguments dominate codegen
        return expr.replace(lambda e: e.is_Mul, fix)


def _terms(prog: _Program, model: Any, design: Any, sub: Mapping[sp.Symbol, sp.Symbol], with_design: bool,
           hint: str, extra: Sequence[Any] = ()) -> dict[str, Any]:
    """Model (and design) entries as program values."""
    n, m = model.n, model.m
    q = model.coordinates
    M = sp.Matrix(model.M)
    ex: list[Any] = list(M) + [sp.diff(M[i, j], q[k]) for k in range(n) for i in range(n) for j in range(n)]
    ex += list(model.grad_V) + list(sp.Matrix(model.G)) + list(sp.Matrix(model.R))
    if with_design:
        Md = sp.Matrix(design.Md)
        ex += list(Md) + [sp.diff(Md[i, j], q[k]) for k in range(n) for i in range(n) for j in range(n)]
        ex += list(design.grad_Vd) + list(sp.Matrix(design.J2))
    ex += list(extra)
    vals = prog.exprs([_tanh(_rename(e, sub)) for e in ex], hint)
    it = iter(vals)

    def take(rows: int, cols: int) -> sp.Matrix:
        return sp.Matrix(rows, cols, [next(it) for _ in range(rows * cols)])

    out: dict[str, Any] = {"M": take(n, n), "dM": [take(n, n) for _ in range(n)], "gV": take(n, 1), "G": take(n, m),
                           "R": take(n, n)}
    if with_design:
        out.update(Md=take(n, n), dMd=[take(n, n) for _ in range(n)], gVd=take(n, 1), J2=take(n, n))
    out["extra"] = [next(it) for _ in extra]
    return out


def _controller_lines(prog: _Program, model: Any, design: Any, md_eq_m: bool, sub: Mapping[sp.Symbol, sp.Symbol],
                      p: Sequence[sp.Expr], off: Mapping[str, int], with_hd: bool = False,
                      kv_diagonal: bool = False) -> tuple[list[sp.Expr], dict[str, Any]]:
    """The law (2.15)/(2.19) on program values: returns (unsaturated u, the model terms with v, grad_q H
    and, with ``with_hd``, the desired Hamiltonian (2.10) ``Hd``).  With more inputs than coordinates the
    force is handed to the kernel's tension distribution (``distribute``, as control/_redundant.py)."""
    n, m = model.n, model.m
    T = _terms(prog, model, design, sub, True, "k", [_rename(design.Vd, sub)] if with_hd else ())
    M, dM, gV, G, R, Md, dMd, gVd, J2 = (T[k] for k in ("M", "dM", "gV", "G", "R", "Md", "dMd", "gVd", "J2"))
    v = prog.chol_solve(M, p)
    gH = [prog.let(gV[k] - sp.Rational(1, 2) * sum(v[i] * dM[k][i, j] * v[j] for i in range(n) for j in range(n)), "g")
          for k in range(n)]
    w = v if md_eq_m else prog.chol_solve(Md, p)
    gHd = [prog.let(gVd[k] - sp.Rational(1, 2) * sum(w[i] * dMd[k][i, j] * w[j] for i in range(n) for j in range(n)), "g")
           for k in range(n)]
    J2w = [sum(J2[i, j] * w[j] for j in range(n)) for i in range(n)]
    if md_eq_m:
        r = [prog.let(gH[i] - gHd[i] + J2w[i], "r") for i in range(n)]
    else:
        t1 = [prog.let(gHd[i] + sp.Rational(1, 2) * sum(R[i, j] * w[j] for j in range(n)), "r") for i in range(n)]
        t2 = prog.chol_solve(M, t1)
        r = [prog.let(gH[i] + sp.Rational(1, 2) * sum(R[i, j] * v[j] for j in range(n))
                      - sum(Md[i, j] * t2[j] for j in range(n)) + J2w[i], "r") for i in range(n)]
    Gtw = [prog.let(sum(G[i, a] * w[i] for i in range(n)), "G") for a in range(m)]
    # a diagonal Kv (the usual choice) keeps the damping injection O(m), not O(m^2), in the number of inputs
    Kv = [[sp.Symbol(f"Kv_{a}_{b}") if (a == b or not kv_diagonal) else sp.Integer(0) for b in range(m)]
          for a in range(m)]
    KvGtw = [prog.let(sum(Kv[a][b] * Gtw[b] for b in range(m)), "u") for a in range(m)]
    if m <= n:
        GtG = sp.Matrix(m, m, lambda a, b: sum(G[i, a] * G[i, b] for i in range(n)))
        GtG = sp.Matrix(m, m, lambda a, b: prog.let(GtG[a, b], "G") if a <= b else 0)
        GtG = sp.Matrix(m, m, lambda a, b: GtG[min(a, b), max(a, b)])
        Gtr = [prog.let(sum(G[i, a] * r[i] for i in range(n)), "G") for a in range(m)]
        ues = prog.chol_solve(GtG, Gtr)
        uu = [prog.let(ues[a] - KvGtw[a], "u") for a in range(m)]
    else:  # f = r - G Kv G^T w, distributed over the m > n inputs (written to w[uu])
        printer = prog.printer
        for i in range(n):
            for a in range(m):
                prog.lines.append(f"w[{off['G'] + i * m + a}] = {printer.doprint(G[i, a])}")
            f_i = r[i] - sum(G[i, a] * KvGtw[a] for a in range(m))
            prog.lines.append(f"w[{off['f'] + i}] = {printer.doprint(f_i)}")
        prog.lines.append(f"dist(w, {n}, {m}, {off['G']}, {off['f']}, {off['lo']}, {off['hi']}, {off['uu']}, "
                          f"{off['scratch']})")
        uu = [sp.Symbol(f"{prog.prefix}dist{a}", real=True) for a in range(m)]
        prog.lines += [f"{uu[a]} = w[{off['uu'] + a}]" for a in range(m)]
    hd = prog.let(sp.Rational(1, 2) * sum(p[i] * w[i] for i in range(n)) + T["extra"][0], "H") if with_hd else None
    return uu, dict(T, v=v, gH=gH, Hd=hd)


_FLOAT_SREPR = re.compile(r"Float\('[^']*', precision=\d+\)")


class _Lifted:
    """A design's Md, Vd, J2 with every Float constant replaced by a symbol ``kc_i``.

    The constants (target-dependent terms, gains, ...) become run-time inputs
    appended to the controller's parameter vector, so designs that differ only
    in their numbers share one generated module (and numba's cache).
    """

    def __init__(self, design: Any) -> None:
        exprs = (sp.ImmutableMatrix(design.Md), sp.sympify(design.Vd), sp.ImmutableMatrix(design.J2))
        # Name constants by their structural role (the sub-term they sit in, all constants masked), not by
        # traversal order, which SymPy's canonical argument order makes depend on the values themselves.  Each
        # occurrence gets the symbol of its (role, value): two gains that happen to be equal stay two constants,
        # so designs whose numbers coincide share the module of those whose numbers differ.
        masks: dict[sp.Basic, str] = {}

        def mask(node: sp.Basic) -> str:
            if node not in masks:
                masks[node] = _FLOAT_SREPR.sub("K", sp.srepr(node))
            return masks[node]

        slots: set[tuple[str, float]] = set()
        for expr in exprs:
            for node in sp.preorder_traversal(expr):
                for arg in getattr(node, "args", ()):
                    if isinstance(arg, sp.Float):
                        slots.add((mask(node), float(arg)))
        order = sorted(slots)
        symbol = {slot: sp.Symbol(f"kc_{i}", real=True) for i, slot in enumerate(order)}

        def lift(node: sp.Basic) -> sp.Basic:
            args = getattr(node, "args", ())
            if not args or not any(a.has(sp.Float) for a in args):
                return node
            new = [symbol[(mask(node), float(a))] if isinstance(a, sp.Float) else lift(a) for a in args]
            return node.func(*new)

        self.symbols = tuple(symbol.values())
        self.values = np.array([value for _, value in order], dtype=float)
        self.Md = sp.ImmutableMatrix(sp.Matrix(exprs[0]).applyfunc(lift))
        self.Vd = lift(exprs[1])
        self.J2 = sp.ImmutableMatrix(sp.Matrix(exprs[2]).applyfunc(lift))
        self.model = design.model

    @cached_property
    def grad_Vd(self) -> sp.ImmutableMatrix:
        # differentiated with the constants symbolic (not lifted from the design's grad Vd): differentiation can
        # merge constants into new value-dependent ones, and the key (of Md, Vd, J2) must fix the generated code
        return sp.ImmutableMatrix([sp.diff(self.Vd, c) for c in self.model.coordinates])


@lru_cache(maxsize=64)
def _lifted(design: Any) -> _Lifted:
    """:class:`_Lifted` of a design, computed once per design object (designs are frozen, hashed by identity)."""
    return _Lifted(design)


def controller_theta(controller: IDAPBCController, lifted_values: np.ndarray | None = None) -> np.ndarray:
    """Run-time controller vector: model parameters, then the design's lifted constants."""
    values = _lifted(controller.compiled.design).values if lifted_values is None else lifted_values
    return np.ascontiguousarray(np.concatenate([controller.compiled.theta, values]), dtype=float)



def _kv_diagonal(controller: IDAPBCController) -> bool:
    Kv = np.asarray(controller.compiled.Kv, dtype=float)
    return bool(np.all(Kv == np.diag(np.diag(Kv))))


def generate_source(controller: IDAPBCController, matched: Sequence[sp.Expr] | None = None,
                    unmatched: Sequence[sp.Expr] | None = None) -> str:
    """Python source of the native closed loop of ``controller`` (see the module docstring)."""
    cd = controller.compiled
    design = _lifted(cd.design)
    model = design.model
    n, m = model.n, model.m
    md_eq_m = bool(cd.Md_equals_M)
    kv_diagonal = _kv_diagonal(controller)
    n_plant = len(model.parameter_symbols)
    off = _kernel.layout(n, m, n_plant, n_plant + len(design.symbols))
    qn = [f"q_{i}" for i in range(n)]
    pn = [f"p_{i}" for i in range(n)]
    qs = [sp.Symbol(a, real=True) for a in qn]
    ps = [sp.Symbol(a, real=True) for a in pn]
    thc = [sp.Symbol(f"thc_{i}", real=True) for i in range(n_plant + len(design.symbols))]
    thp = [sp.Symbol(f"thp_{i}", real=True) for i in range(n_plant)]
    base = dict(zip(model.coordinates, qs, strict=True)) | dict(zip(model.momenta, ps, strict=True))
    sub_c = base | dict(zip((*model.parameter_symbols, *design.symbols), thc, strict=True))
    sub_p = base | dict(zip(model.parameter_symbols, thp, strict=True))
    state = [f"{qn[i]} = x[{i}]" for i in range(n)] + [f"{pn[i]} = x[{n + i}]" for i in range(n)]
    load_c = ([f"thc_{i} = w[{off['thc'] + i}]" for i in range(len(thc))]
              + [f"Kv_{a}_{b} = w[{off['Kv'] + a * m + b}]" for a in range(m) for b in range(m)
                 if a == b or not kv_diagonal])
    load_p = [f"thp_{i} = w[{off['thp'] + i}]" for i in range(len(thp))]
    printer = _Printer()

    def ind(lines: Sequence[str], k: int = 1) -> list[str]:
        return ["    " * k + ln for ln in lines]

    def saturation(uu: Sequence[sp.Expr]) -> list[str]:
        out = ["sat = w[1] != 0.0"]
        for a in range(m):
            out += [f"ua = {printer.doprint(uu[a])}", f"w[{off['uu'] + a}] = ua", "if sat:",
                    f"    ua = min(max(ua, w[{off['lo'] + a}]), w[{off['hi'] + a}])", f"w[{off['u'] + a}] = ua",
                    f"ua_{a} = ua"]
        return out

    # the desired Hamiltonian (2.10) at x: observe(x, w, dist) -> 1/2 p^T Md^-1 p + Vd(q) (the kernel gets the law
    # at x from rhs, so the law is compiled once)
    ph = _Program("h_")
    Mh = sp.Matrix(model.M) if md_eq_m else sp.Matrix(design.Md)
    vals = ph.exprs([_tanh(_rename(e, sub_c)) for e in [*Mh, design.Vd]], "h")
    wp = ph.chol_solve(sp.Matrix(n, n, vals[:n * n]), ps)
    vd = vals[n * n]
    hd = ph.let(sp.Rational(1, 2) * sum(ps[i] * wp[i] for i in range(n)) + vd, "H")
    observe = ["def _observe(x, w, dist):",
               *ind(state + [f"thc_{i} = w[{off['thc'] + i}]" for i in range(len(thc))] + ph.lines
                    + [f"return {printer.doprint(hd)}"]), "", ""]
    # closed loop: rhs(t, x, w, dx, dist)
    pk = _Program("k_")
    uu2, CT = _controller_lines(pk, model, design, md_eq_m, sub_c, ps, off, kv_diagonal=kv_diagonal)
    pp = _Program("r_")
    P = _terms(pp, model, design, sub_p, False, "p")
    v = pp.chol_solve(P["M"], ps)
    gH = [pp.let(P["gV"][k] - sp.Rational(1, 2) * sum(v[i] * P["dM"][k][i, j] * v[j] for i in range(n) for j in range(n)), "g")
          for k in range(n)]
    plant_lines = list(pp.lines)
    del pp.lines[:]
    # with the controller's parameter values the plant terms are the controller's: alias them
    alias = []
    for pv, cv in zip([*P["G"], *P["R"], *v, *gH], [*CT["G"], *CT["R"], *CT["v"], *CT["gH"]], strict=True):
        if isinstance(pv, sp.Symbol) and pv != cv:
            alias.append(f"{pv} = {printer.doprint(cv)}")
    assert off["thc"] == off["thp"] + n_plant  # the kernel's run_batch relies on it when it sets w[same]
    same = [f"same = (not held) and w[{off['same']}] != 0.0"]
    ua = [sp.Symbol(f"ua_{a}") for a in range(m)]
    ins = [ua[a] + (sp.Symbol(f"dm_{a}") if matched is not None else 0) for a in range(m)]
    tsym = sp.Symbol("t")
    dist = []
    if matched is not None:
        dist += [f"dm_{a} = {printer.doprint(sp.sympify(e).xreplace({s: tsym for s in sp.sympify(e).free_symbols}))}"
                 for a, e in enumerate(matched)]
    if unmatched is not None:
        dist += [f"df_{i} = {printer.doprint(sp.sympify(e).xreplace({s: tsym for s in sp.sympify(e).free_symbols}))}"
                 for i, e in enumerate(unmatched)]
    pdot = [pp.let(-gH[i] - sum(P["R"][i, j] * v[j] for j in range(n)) + sum(P["G"][i, a] * ins[a] for a in range(m))
                   + (sp.Symbol(f"df_{i}") if unmatched is not None else 0), "d") for i in range(n)]
    tail = [*ind(dist + pp.lines), *ind([f"dx[{i}] = {printer.doprint(v[i])}" for i in range(n)]
                                         + [f"dx[{n + i}] = {printer.doprint(pdot[i])}" for i in range(n)]), "", ""]
    # rhs: continuous control of a plant with the controller's parameters (the common case): the law, then the
    # plant from the law's terms
    rhs = ["def _rhs(t, x, w, dx, dist):", *ind(state + load_c + pk.lines + saturation(uu2)),
           *ind(alias), *tail]
    # the general closed loop (held input, plant parameters that differ)
    rhs_full = ["def _rhs_full(t, x, w, dx, dist):",
                *ind(state + load_p), "    held = w[0] != 0.0", "    if held:",
                *ind([f"ua_{a} = w[{off['uheld'] + a}]" for a in range(m)]
                     + [f"w[{off['u'] + a}] = ua_{a}" for a in range(m)], 2),
                "    else:", *ind(load_c + pk.lines + saturation(uu2), 2),
                *ind(same), "    if same:", *ind(alias or ["pass"], 2), "    else:", *ind(plant_lines or ["pass"], 2),
                *tail,
                "_RHS_FULL = []", "", "",
                "def rhs_full():",
                '    """The general right-hand side, compiled (or loaded from numba\'s cache) at the first call."""',
                "    if not _RHS_FULL:",
                f"        _RHS_FULL.append({_jit('RHS_SIG')[1:]}(_rhs_full))",
                "    return _RHS_FULL[0]", "", ""]
    lens = model.outputs.get("cable_lengths")
    nl = 0 if lens is None else len(lens)
    pl = _Program("l_")
    lv = pl.exprs([_rename(e, sub_p) for e in (lens or [])], "o")
    lenf = ["def _lengths(x, w, out):",
            *ind(state + load_p + pl.lines + [f"out[{i}] = {printer.doprint(lv[i])}" for i in range(nl)] + ["return"]),
            "", "",
            "_NUMBA = []", "", "",
            "def numba_functions():",
            '    """rhs, observe, lengths compiled by numba (or loaded from its cache): the fallback of llvmlite."""',
            "    if not _NUMBA:",
            f"        _NUMBA.extend([{_jit('RHS_SIG')[1:]}(_rhs), {_jit('OBS_SIG')[1:]}(_observe),",
            f"                       {_jit('LEN_SIG')[1:]}(_lengths)])",
            "    return tuple(_NUMBA)", "", ""]
    head = [
        "# generated by idapbc.sim._native: do not edit (the file name is the hash of this text)",
        "import math", "", "import numba as nb", "",
        "from idapbc.sim._kernel import LEN_SIG, OBS_SIG, RHS_SIG", "",
        f"N = {n}", f"NM = {m}", f"NL = {nl}",
        f"HAS_MATCHED = {matched is not None}", f"HAS_UNMATCHED = {unmatched is not None}",
        f"LAYOUT = {off!r}", "", "",
    ]
    return "\n".join(head + observe + rhs + rhs_full + lenf)


def _jit(sig: str) -> str:
    return f'@nb.njit({sig}, cache=True, error_model="numpy")'


_KERNEL_SOURCE = Path(__file__).with_name("_kernel.py").read_text()
_GENERATOR_SOURCE = Path(__file__).read_text()  # this file: a change of the generator changes every key


def _key(controller: IDAPBCController, matched: Sequence[sp.Expr] | None, unmatched: Sequence[sp.Expr] | None,
         common: Sequence[str] | None = None) -> str:
    """Hash of everything the generated source depends on (no code generation): :func:`_common_parts` (pass
    them as ``common`` when already computed) and the design's lifted expressions."""
    d = _lifted(controller.compiled.design)
    parts = [*(common if common is not None else _common_parts(controller, matched, unmatched)), sp.srepr(d.Md),
             sp.srepr(d.Vd), sp.srepr(d.J2)]
    return hashlib.sha256("\x00".join(parts).encode()).hexdigest()[:20]


def _common_parts(controller: IDAPBCController, matched: Sequence[sp.Expr] | None,
                  unmatched: Sequence[sp.Expr] | None) -> list[str]:
    import numba  # a declared dependency: fail loudly if missing

    cd = controller.compiled
    mdl = cd.design.model
    return [numba.__version__, sys.version, _KERNEL_SOURCE, _GENERATOR_SOURCE,
            str(bool(cd.Md_equals_M)), str(_kv_diagonal(controller)),
            sp.srepr(tuple(mdl.coordinates)), sp.srepr(tuple(mdl.parameter_symbols)), sp.srepr(mdl.M), sp.srepr(mdl.V),
            sp.srepr(mdl.G), sp.srepr(mdl.R), sp.srepr(mdl.outputs.get("cable_lengths")),
            sp.srepr(None if matched is None else tuple(matched)), sp.srepr(None if unmatched is None else tuple(unmatched))]


def _resolve(controller: IDAPBCController, matched: Sequence[sp.Expr] | None, unmatched: Sequence[sp.Expr] | None,
             directory: Path) -> tuple[str, np.ndarray]:
    """``(module key, lifted constant values)`` of a closed loop.

    Lifting the design's constants (:class:`_Lifted`) and hashing the lifted expressions cost more than the
    cached load itself on large models, so the result is kept in a small index file named by a hash of the
    design's raw expressions: a cached run reads it instead of lifting again.
    """
    design = controller.compiled.design
    common = _common_parts(controller, matched, unmatched)
    parts = [*common, sp.srepr(design.Md), sp.srepr(design.Vd), sp.srepr(design.J2)]
    raw = hashlib.sha256("\x00".join(parts).encode()).hexdigest()[:20]
    index = directory / f"idapbc_index_{raw}.json"
    try:
        data = json.loads(index.read_text())
        key, values = str(data["key"]), np.array([float.fromhex(v) for v in data["values"]], dtype=float)
        if re.fullmatch(r"[0-9a-f]{20}", key) and values.ndim == 1:
            return key, values
    except (OSError, ValueError, KeyError, TypeError):
        pass  # no index yet (or an unreadable one): lift, and write it
    key, values = _key(controller, matched, unmatched, common), _lifted(design).values
    text = json.dumps({"key": key, "values": [float.hex(float(v)) for v in values]})
    atomic_write_bytes(index, lambda fh: fh.write(text.encode()))
    return key, values


def _load(key: str, make_source: Any, directory: Path | None) -> tuple[ModuleType, Path]:
    name = f"idapbc_native_{key}"
    if name in sys.modules:
        return sys.modules[name], Path(sys.modules[name].__file__ or "")
    path = (directory or cache_dir()) / f"{name}.py"
    if not path.is_file():  # never rewrite an existing file: numba's cache index is keyed by its time stamp
        source = make_source()
        atomic_write_bytes(path, lambda fh: fh.write(source.encode()))
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module, path


BACKENDS = ("llvm", "numba")
_LLVM_FUNCTIONS = {
    "_rhs": ("idapbc_rhs", {"t": "double", "x": "array", "w": "array", "dx": "array", "dist": "function"}, "void"),
    "_observe": ("idapbc_observe", {"x": "array", "w": "array", "dist": "function"}, "double"),
    "_lengths": ("idapbc_lengths", {"x": "array", "w": "array", "out": "array"}, "void"),
    "_rhs_full": ("idapbc_rhs_full", {"t": "double", "x": "array", "w": "array", "dx": "array", "dist": "function"}, "void"),
}


def native_backend() -> str:
    """``$IDAPBC_NATIVE_BACKEND``: ``"llvm"`` (default: llvmlite compiles the straight-line functions) or
    ``"numba"`` (numba compiles them, as it compiles the kernel)."""
    name = os.environ.get("IDAPBC_NATIVE_BACKEND", "llvm").strip().lower()
    if name not in BACKENDS:
        raise SimulationError(f"IDAPBC_NATIVE_BACKEND must be one of {list(BACKENDS)}, got {name!r}")
    return name


def _numba_functions(module: ModuleType) -> tuple[Any, ...]:
    rhs, observe, lengths = module.numba_functions()
    k = _kernel
    return (k.function_value(rhs, k.RHS_SIG), k.function_value(observe, k.OBS_SIG), k.function_value(lengths, k.LEN_SIG),
            None)  # the general rhs: numba compiles it at its first use (module.rhs_full())


def _compiled_functions(module: ModuleType, path: Path) -> tuple[str, str, tuple[Any, ...]]:
    """``(backend, note, (rhs, observe, lengths, general rhs or None))`` of a generated module.

    llvmlite translates the module's straight-line functions to LLVM IR (:mod:`idapbc.sim._llvm`); the object
    code is cached beside the module, named by the host (CPU, features, llvmlite version).  A construct the
    translator does not handle falls back to numba, and ``note`` says which.
    """
    if native_backend() == "numba":
        return "numba", "", _numba_functions(module)
    done = _LOADED.get(str(path))
    if done is not None:  # already loaded in this process (sweeps build a loop per chunk): no second copy
        return done[0], "loaded" if done[0] == "llvm" else done[1], done[2]
    result = _llvm_functions(module, path)
    _LOADED[str(path)] = result
    return result


_LOADED: dict[str, tuple[str, str, tuple[Any, ...]]] = {}


def _llvm_functions(module: ModuleType, path: Path) -> tuple[str, str, tuple[Any, ...]]:
    from idapbc.sim import _llvm

    k = _kernel
    sigs = {"_rhs": k.RHS_SIG, "_observe": k.OBS_SIG, "_lengths": k.LEN_SIG, "_rhs_full": k.RHS_SIG}
    host = hashlib.sha256(_llvm.target_id().encode()).hexdigest()[:12]
    obj_path = path.with_name(f"{path.stem}.{host}.o")
    try:
        note = "cached"
        if obj_path.is_file():
            obj = obj_path.read_bytes()
        else:
            note = ""
            obj = _llvm.compile_ir(_llvm.translate(path.read_text(), _LLVM_FUNCTIONS))
            atomic_write_bytes(obj_path, lambda fh: fh.write(obj))
        addresses = _llvm.load_object(obj, [sym for sym, _, _ in _LLVM_FUNCTIONS.values()])
    except _llvm.Unsupported as exc:
        return "numba", f"llvm: {exc}", _numba_functions(module)
    except (AttributeError, RuntimeError, OSError) as exc:  # an llvmlite without the API used here, an unwritable cache
        return "numba", f"llvm failed ({type(exc).__name__}: {exc})", _numba_functions(module)
    values = tuple(_llvm.Address(addresses[sym], sigs[name], obj_path, sym) for name, (sym, _, _) in _LLVM_FUNCTIONS.items())
    return "llvm", note, values


def plant_theta(model: Any, plant_params: Mapping[str, float] | None) -> np.ndarray:
    """Plant parameter values in ``model.parameter_symbols`` order (no model rebuild)."""
    params = dict(plant_params or {})
    unknown = sorted(set(params) - set(model.params))
    if unknown:
        raise SimulationError(f"plant parameter(s) {unknown} are not parameters of {model.name!r}; "
                              f"its parameters are {sorted(model.params)}")
    return np.array([float(params.get(s.name, v)) for s, v in model.parameters.items()])


@dataclass(frozen=True, eq=False)
class NativeLoop:
    """A compiled closed loop (plant + IDA-PBC controller + saturation + disturbances).

    Build with :func:`compile_closed_loop`; run with :meth:`run` (one
    trajectory) or :meth:`run_batch` (many, in parallel).  The plant is the
    controller's model with its own parameter values.
    """

    controller: IDAPBCController
    module: ModuleType
    path: Path
    source_hash: str
    seconds: float
    thc: np.ndarray | None = None  # controller parameters + lifted design constants (set by compile_closed_loop)
    functions: tuple[Any, ...] | None = None  # rhs, observe, lengths, general rhs as function values (compile_closed_loop)
    backend: str = "numba"  # what compiled them: "llvm" (sim/_llvm.py) or "numba"
    backend_note: str = ""  # why numba when llvm was asked for; llvm: "cached" (object code from disk), "loaded" (in this process)

    @property
    def model(self):  # noqa: ANN201
        return self.controller.compiled.design.model

    def _functions(self, general: bool = False) -> tuple[Any, ...]:
        """rhs, observe, lengths, distribute as first-class function values for the kernel (made once each).

        ``general``: the right-hand side for a held input or plant parameters that differ from the controller's
        (``module.rhs_full()``, compiled at its first use); else the lean one (``module.rhs``).
        """
        cache = self.__dict__.setdefault("_fns", {})
        if general not in cache:
            k = _kernel
            if self.functions is None:  # built by hand, not by compile_closed_loop: numba
                object.__setattr__(self, "functions", _numba_functions(self.module))
            assert self.functions is not None
            rhs, observe, lengths, full = self.functions
            if general:
                rhs = full if full is not None else k.function_value(self.module.rhs_full(), k.RHS_SIG)
            cache[general] = (rhs, observe, lengths, k.function_value(k.distribute, k.DIST_SIG))
        return cache[general]

    def _general(self, opts: Mapping[str, Any], thp: np.ndarray) -> bool:
        """Whether a run needs the general right-hand side (zero-order hold, or a plant that differs)."""
        assert self.thc is not None
        rows = np.atleast_2d(thp)
        return bool(opts["period"] > 0.0 or not np.all(rows == self.thc[:rows.shape[1]]))

    def _options(self, t_final: float, samples: int | None, control_rate: float | None, noise: Any, seed: int | None,
                 box: Any, saturate: bool, rtol: float, atol: float, method: str = "dopri5") -> dict[str, Any]:
        model = self.model
        n = model.n
        problems = []
        if method not in _kernel.METHODS:
            problems.append(f"method must be one of {list(_kernel.METHODS)} (native integrators), got {method!r}")
        if not (np.isfinite(t_final) and t_final > 0):
            problems.append(f"t_final must be positive and finite, got {t_final}")
        if not (rtol > 0 and atol > 0):
            problems.append(f"rtol and atol must be positive, got {rtol}, {atol}")
        bounds = self.controller.bounds
        assert bounds is not None
        real, more = realism_problems(model, bounds.lower, t_final, control_rate, noise, seed, box, saturate)
        problems += more
        if problems or real is None:
            raise SimulationError(problems, header=f"cannot simulate ({len(problems)} problems)")
        lo, hi = np.array(bounds.lower, dtype=float), np.array(bounds.upper, dtype=float)
        count = samples or max(201, int(round(100 * t_final)) + 1)
        check_memory(count * (2 * n + 3 * model.m + 4) * 32.0, f"{count:,} output samples", "shorten t_final or pass fewer samples")
        if real.box is None:
            box_lo, box_hi, use_box = np.zeros(n), np.zeros(n), False
        else:
            box_lo, box_hi, use_box = np.ascontiguousarray(real.box[:, 0]), np.ascontiguousarray(real.box[:, 1]), True
        return {"lo": lo, "hi": hi, "sat": real.saturate, "lo_slack": np.ascontiguousarray(real.lo_slack),
                "check_slack": real.check_slack, "box_lo": box_lo, "box_hi": box_hi, "use_box": use_box,
                "period": float(real.period), "sigma": real.sigma, "realism": real,
                "t_eval": np.linspace(0.0, float(t_final), int(count)), "rtol": float(rtol), "atol": float(atol),
                "method": _kernel.METHODS.index(method)}

    def work(self, opts: Mapping[str, Any], thp: np.ndarray) -> np.ndarray:
        """The run's work vector (see :func:`idapbc.sim._kernel.layout`)."""
        off = self.module.LAYOUT
        m = self.model.m
        w = np.zeros(off["size"])
        w[off["sat"]] = 1.0 if opts["sat"] else 0.0
        w[off["margin"]] = float(self.controller.margin)
        assert self.thc is not None
        w[off["same"]] = float(np.array_equal(thp, self.thc[:thp.size]))
        w[off["lo"]:off["lo"] + m] = opts["lo"]
        w[off["hi"]:off["hi"] + m] = opts["hi"]
        w[off["thp"]:off["thp"] + thp.size] = thp
        w[off["thc"]:off["thc"] + self.thc.size] = self.thc
        w[off["Kv"]:off["Kv"] + m * m] = np.asarray(self.controller.compiled.Kv, dtype=float).reshape(-1)
        return w

    def law(self, q: Sequence[float], p: Sequence[float], saturate: bool = True) -> tuple[np.ndarray, np.ndarray, float]:
        """The compiled law at (q, p): ``(unsaturated u, applied u, Hd)`` (for checks against the NumPy law)."""
        opts = self._options(1.0, 2, None, None, None, None, saturate, 1e-8, 1e-10)
        w = self.work(opts, self.controller.compiled.theta)
        x = np.ascontiguousarray(np.r_[np.asarray(q, dtype=float), np.asarray(p, dtype=float)])
        rhs, observe, _, dist = self._functions()
        _kernel.law_at(rhs, dist, x, w, np.zeros(x.size))
        hd = _kernel.observe_at(observe, dist, x, w)
        off, m = self.module.LAYOUT, self.model.m
        return w[off["uu"]:off["uu"] + m].copy(), w[off["u"]:off["u"] + m].copy(), float(hd)

    def noise(self, opts: Mapping[str, Any], seed: int | None) -> np.ndarray:
        """Measurement noise at the sample instants (rows), seeded (:meth:`Realism.noise_table`)."""
        return dataclasses.replace(opts["realism"], seed=seed).noise_table()

    def run(self, q0: Sequence[float], p0: Sequence[float] | None = None, t_final: float = 20.0, *,
            plant_params: Mapping[str, float] | None = None, samples: int | None = None, rtol: float = 1e-8,
            atol: float = 1e-10, control_rate: float | None = None, noise: Any = None, seed: int | None = None,
            box: Any = None, saturate: bool = True, max_steps: int = 200_000, method: str = RUN_METHOD) -> Trajectory:
        """One closed-loop run; ``metrics["stop_reason"]`` says why it ended (see :data:`STATUS`).

        Parameters
        ----------
        q0, p0 : initial configuration and momentum
        t_final : float
        plant_params : parameter values of the plant that differ from the controller's
        samples : number of output samples (default 100 per second, at least 201)
        rtol, atol : tolerances of the step control
        control_rate : float, optional
            Sampled-data control: the input is computed at this rate (Hz) and held (zero-order hold).
        noise : float or 2n floats, optional
            Standard deviation of Gaussian measurement noise on (q, p) at each sample instant.
        seed : int, optional
            Seed of the noise.
        box : n pairs (low, high), optional
            The run stops with ``left_box`` when a coordinate leaves its interval.
        saturate : bool
            Apply the input bounds (5.48); with ``False`` a tension below its lower bound
            (0 when none is given) stops the run with ``cable_slack``.
        method : ``"dopri5"`` or ``"dop853"``
            Dormand-Prince 5(4) with SciPy RK45's step control, or Dormand-Prince 8(5,3) with SciPy
            DOP853's: the same steps as ``simulate(..., method="RK45")`` or ``method="DOP853"``.
        """
        model = self.model
        n = model.n
        opts = self._options(t_final, samples, control_rate, noise, seed, box, saturate, rtol, atol, method)
        x0 = np.ascontiguousarray(np.concatenate([np.asarray(q0, dtype=float).reshape(-1),
                                                  np.zeros(n) if p0 is None else np.asarray(p0, dtype=float).reshape(-1)]))
        if x0.shape != (2 * n,) or not np.all(np.isfinite(x0)):
            raise SimulationError(f"q0 and p0 must be {n} finite numbers each ({list(model.coordinate_names)})")
        thp = plant_theta(model, plant_params)
        cd = self.controller.compiled
        S = opts["t_eval"].size + 1
        T, Y = np.zeros(S), np.zeros((S, 2 * n))
        U, UU = np.zeros((S, model.m)), np.zeros((S, model.m))
        HD = np.zeros(S)
        nl = self.module.NL
        L = np.zeros((S, max(nl, 1)))
        w = self.work(opts, thp)
        start = time.perf_counter()
        status, n_out, nfev, nsteps = _entries()[0](
            opts["method"], *self._functions(self._general(opts, thp)), model.m, x0, w, opts["lo_slack"], opts["check_slack"], opts["box_lo"],
            opts["box_hi"], opts["use_box"], opts["period"], self.noise(opts, seed), opts["t_eval"], opts["rtol"],
            opts["atol"], int(max_steps), False, _NO_ACC, _NO_ACC, 0.0, T, Y, U, UU, HD, L)
        elapsed = time.perf_counter() - start
        k = int(n_out)
        q, p = Y[:k, :n], Y[:k, n:]
        lengths = L[:k, :nl] if nl else np.zeros((k, 0))
        metrics = compute_metrics(T[:k], q, U[:k], HD[:k], cd.target, lengths, model.input_kind)
        metrics.update({"rhs_evaluations": int(nfev), "steps": int(nsteps), "integration_s": elapsed,
                        "stop_reason": STATUS[int(status)], "integrator": f"numba-{method}"})
        meta = {"model": model.name, "controller_params": model.params,
                "plant_params": dict(zip(model.params, thp.tolist(), strict=True)), "method": _METHOD_NAMES[method],
                "rtol": rtol, "atol": atol, "q0": x0[:n].tolist(), "p0": x0[n:].tolist(),
                "bounds": self.controller.bounds.to_dict() if self.controller.bounds is not None else None,
                "design_method": cd.design.method,
                "disturbance": {"matched": bool(self.module.HAS_MATCHED), "unmatched": bool(self.module.HAS_UNMATCHED)},
                "control_rate": control_rate, "noise": opts["sigma"].tolist(), "seed": seed, "saturate": saturate}
        return Trajectory(t=T[:k], q=q, p=p, u=U[:k], u_unsat=UU[:k], Hd=HD[:k], lengths=lengths, target=cd.target,
                          coordinate_names=model.coordinate_names, input_names=model.input_names, metrics=metrics, meta=meta)

    def run_batch(self, x0: np.ndarray, theta: np.ndarray, t_final: float, *, samples: int | None = None,
                  keep: int = 0, rtol: float = 1e-8, atol: float = 1e-10, control_rate: float | None = None,
                  noise: Any = None, seeds: Sequence[int] | None = None, box: Any = None, saturate: bool = True,
                  band: float = 0.02, max_steps: int = 200_000,
                  method: str = BATCH_METHOD) -> tuple[np.ndarray, np.ndarray | None]:
        """Run ``x0[b]`` (B, 2n) with plant parameters ``theta[b]`` (B, k) in parallel.

        ``method`` is as in :meth:`run`; batches default to ``"dop853"`` (fewer evaluations at the same tolerance).

        Returns ``(metrics (B, len(METRICS)), trajectories (B, keep, 2n) or None)``; the metrics are taken
        over the start, every accepted step and the stop point (no interpolation: ``samples`` in the metrics is
        their number), trajectories are ``keep`` states equally spaced over the ``samples`` output times.
        """
        model = self.model
        opts = self._options(t_final, samples, control_rate, noise, None, box, saturate, rtol, atol, method)
        x0 = np.ascontiguousarray(x0, dtype=float)
        theta = np.ascontiguousarray(theta, dtype=float)
        B = x0.shape[0]
        if np.any(opts["sigma"] > 0):
            seeds = list(seeds) if seeds is not None else list(range(B))
            NOISE = np.ascontiguousarray(np.stack([self.noise(opts, s) for s in seeds]))
        else:
            NOISE = np.zeros((1, 1, 2 * model.n))
        S = opts["t_eval"].size
        keep_idx = np.linspace(0, S - 1, keep).round().astype(np.int64) if keep else np.zeros(0, dtype=np.int64)
        # the metrics are accumulated over the accepted steps: only the kept samples (and both ends) are interpolated
        full = opts["t_eval"]
        grid = np.unique(np.r_[full[0], full[keep_idx], full[-1]])
        keep_pos = np.searchsorted(grid, full[keep_idx]).astype(np.int64)
        TRAJ = np.zeros((B, keep_idx.size, 2 * model.n))
        MET = np.zeros((B, len(METRICS)))
        mod = self.module
        w = self.work(opts, np.asarray(self.controller.compiled.theta, dtype=float))
        _entries()[1](opts["method"], *self._functions(self._general(opts, theta)), model.m, mod.NL, x0, theta, w, mod.LAYOUT["thp"],
                          opts["lo_slack"], opts["check_slack"], opts["box_lo"], opts["box_hi"], opts["use_box"],
                          opts["period"], NOISE, np.ascontiguousarray(grid), opts["rtol"], opts["atol"],
                          int(max_steps), np.ascontiguousarray(self.controller.compiled.target, dtype=float),
                          float(band), keep_pos, TRAJ, MET)
        return MET, (TRAJ if keep else None)


def compile_closed_loop(controller: IDAPBCController, *, matched: Sequence[sp.Expr] | None = None,
                        unmatched: Sequence[sp.Expr] | None = None, directory: str | os.PathLike[str] | None = None,
                        warm: bool = True) -> NativeLoop:
    """Generate, cache and load the native closed loop of ``controller``.

    Parameters
    ----------
    controller : IDAPBCController
        Design, controller parameter values, Kv and bounds (bounds and Kv are run-time inputs).
    matched, unmatched : sequences of SymPy expressions in ``t``, optional
        Matched disturbance d(t) (m entries, ``p' = ... + G (u + d)``) and unmatched force f(t) (n entries).
    directory : path, optional
        Cache directory (default :func:`cache_dir`).
    warm : bool
        Compile (or load from numba's cache) the single-run kernel now, so ``seconds`` includes it.

    Examples
    --------
    >>> from idapbc.model import get_model
    >>> from idapbc.design import potential_shaping
    >>> from idapbc.numeric import compile_design
    >>> d = potential_shaping(get_model("spatial-ucdr"), [1.5, -2.0, 0.0], invariants="lengths", gains=1.0, Kv=2.0)
    >>> loop = compile_closed_loop(IDAPBCController(compile_design(d)))
    >>> tr = loop.run([1.0, -1.5, 0.0], t_final=20.0)
    >>> tr.metrics["stop_reason"], tr.metrics["final_error"] < 1e-3
    ('completed', True)
    """
    start = time.perf_counter()
    model = controller.compiled.design.model
    problems = []
    if matched is not None and len(matched) != model.m:
        problems.append(f"matched disturbance has {len(matched)} entries, expected {model.m} (one per input)")
    if unmatched is not None and len(unmatched) != model.n:
        problems.append(f"unmatched disturbance has {len(unmatched)} entries, expected {model.n} (one per coordinate)")
    for label, exprs in (("matched", matched), ("unmatched", unmatched)):
        for e in exprs or []:
            extra = sorted(str(s) for s in sp.sympify(e).free_symbols if s.name != "t")
            if extra:
                problems.append(f"{label} disturbance {e} uses {extra}; only t is allowed")
    if problems:
        raise SimulationError(problems, header="cannot compile the closed loop")
    folder = _writable(Path(directory) if directory is not None else cache_dir())
    key, lifted_values = _resolve(controller, matched, unmatched, folder)
    module, path = _load(key, lambda: generate_source(controller, matched, unmatched), folder)
    backend, note, functions = _compiled_functions(module, path)
    loop = NativeLoop(controller, module, path, path.stem.rsplit("_", 1)[-1], 0.0,
                      controller_theta(controller, lifted_values), functions, backend, note)
    if warm:
        loop.run(np.asarray(controller.compiled.target), t_final=1e-3, samples=2)
    object.__setattr__(loop, "seconds", time.perf_counter() - start)
    return loop
