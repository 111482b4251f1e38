"""C export of a controller program: the law's statements printed as a self-contained C99 pair.

:func:`generate_c` prints the same straight-line statements as the Python and
native backends (:mod:`idapbc.numeric._codegen`: one source per law), lowered
to the statement IR by the same :class:`~idapbc.numeric._ir.Lowerer` and
printed by the IR's C printer (:mod:`idapbc.numeric._c_printer`, so the law
computes the bits the Python route computes), and after them what the loop
applies after a law:
the tension distribution for more inputs than coordinates
(:func:`idapbc.model.distribute`, the function the kernel compiles and the
Python route runs, printed as C from its own source: :func:`distribution_c`),
the saturation (5.48), the projection of the controller
state onto its box.  Every run-time value (the model's parameters, the design's
lifted constants, the law's parameters, the bounds and the reference margin)
is baked in as a ``static const double`` array, so the pair needs only libm::

    void idapbc_law(double t, const double *q, const double *p, const double *z, double *u, double *zdot);

``u`` (``IDAPBC_NU`` entries) is the applied input; ``z``/``zdot`` (``IDAPBC_NZ``)
may be NULL when the law has no state.  A law with discrete modes (``IDAPBC_NSW`` switches) also gets
``idapbc_switch_margins`` and ``idapbc_jump``, the counterparts of ``Controller.switch_margins`` / ``jump``.  Statements the outputs do not need are
dropped (the code compiles with ``-std=c99 -Wall -Wextra -Werror -pedantic``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp
from sympy.printing.c import C99CodePrinter

import idapbc.model
from idapbc.numeric._c_printer import CExpr, c_function, c_lines, c_literal
from idapbc.numeric._codegen import W_MARGIN, _Gen, controller_vector
from idapbc.numeric._llvm import Unsupported
from idapbc.numeric._program import ControllerProgram, Printer
from idapbc.numeric._pyfunc import function_ir

__all__ = ["C_FILES", "CPrinter", "distribution_c", "generate_c"]

C_FILES = ("idapbc_law.h", "idapbc_law.c")


_c_double = c_literal  # a C double literal that reads back to exactly the float


class CPrinter(C99CodePrinter):
    """SymPy's C99 printer (the FMU's plant code; the law is printed from the statement IR), printing what the Python backend prints the same way: ``tanh`` as
    ``1 - 2/(exp(2a) + 1)`` when :class:`~idapbc.numeric._program.Printer` does, ``x**-1/2`` as ``1.0/sqrt(x)``,
    pi and E as numbers (``M_PI`` is not C99).  A function C has no counterpart for raises ``ValueError``."""

    def __init__(self) -> None:
        super().__init__({"strict": True, "math_macros": {}})  # M_SQRT2 etc. are not C99

    def _print_tanh(self, expr: sp.Expr) -> str:
        arg = self._print(expr.args[0])
        if not Printer.fast_tanh:
            return f"tanh({arg})"
        return f"(1.0 - 2.0/(exp(2.0*({arg})) + 1.0))"

    def _print_Pow(self, expr: sp.Expr) -> str:
        if expr.exp == sp.Rational(-1, 2):
            return f"(1.0/sqrt({self._print(expr.base)}))"
        return super()._print_Pow(expr)

    def _print_NumberSymbol(self, expr: sp.Expr) -> str:
        return _c_double(float(expr))

    _print_Pi = _print_NumberSymbol
    _print_Exp1 = _print_NumberSymbol
    _print_GoldenRatio = _print_NumberSymbol
    _print_EulerGamma = _print_NumberSymbol
    _print_Catalan = _print_NumberSymbol

    def text(self, expr: Any) -> str:
        try:
            return self.doprint(sp.sympify(expr))
        except Exception as exc:  # SymPy's PrintMethodNotImplementedError and friends, with its message
            raise ValueError(f"cannot export to C: {exc}") from exc


def _live(statements: Sequence[tuple[sp.Symbol, sp.Expr]], roots: Sequence[Any]) -> list[tuple[sp.Symbol, sp.Expr]]:
    """The statements the ``roots`` need, in program order (dead ones would be unused variables in C)."""
    need: set[sp.Basic] = set()
    for e in roots:
        need |= sp.sympify(e).free_symbols
    keep = []
    for sym, expr in reversed(statements):
        if sym in need:
            keep.append((sym, expr))
            need |= expr.free_symbols
    keep.reverse()
    return keep


def _array(name: str, values: Sequence[float], labels: Sequence[str]) -> list[str]:
    rows = [f"    {_c_double(v)},  /* {_comment(lab)} */" for v, lab in zip(values, labels, strict=True)]
    return [f"static const double {name}[{len(values)}] = {{", *rows, "};"]


def _comment(text: str) -> str:
    """``text`` safe inside a C comment (one line, no comment delimiters)."""
    return " ".join(str(text).split()).replace("*/", "* /").replace("/*", "/ *")


def _ref(names: Sequence[str]) -> str:
    return ", ".join(names) if names else "(none)"


class _IRText:
    """SymPy expressions as C: lowered to the statement IR by the module's :class:`~idapbc.numeric._ir.Lowerer`
    (the lowering the Python route and the LLVM printer use), then printed by :class:`CExpr`."""

    def __init__(self, low: Any) -> None:
        self.low, self.expr = low, CExpr()

    def text(self, e: Any) -> str:
        try:
            return self.expr(self.low(e))
        except Unsupported as exc:
            raise ValueError(f"cannot export to C: {exc}") from exc

    def statements(self, statements: Sequence[tuple[sp.Symbol, sp.Expr]]) -> list[str]:
        """``name = expr`` statements as C (each name assigned once: ``const double``)."""
        try:
            return c_lines([("=", s.name, self.low(e)) for s, e in statements], self.expr)
        except Unsupported as exc:
            raise ValueError(f"cannot export to C: {exc}") from exc


class _Loader:
    """The loads of a C function body (inputs, baked values: only those its live statements use) and the
    statements themselves; records which baked arrays any body used."""

    def __init__(self, g: _Gen, cx: _IRText, n_theta: int) -> None:
        self.g, self.cx = g, cx
        self.theta = [sp.Symbol(f"thc_{i}", real=True) for i in range(n_theta)]
        self.law: list[tuple[sp.Symbol, int]] = []  # (symbol as _Gen loads it, index in the flat parameter vector)
        self.law_labels: list[str] = []
        for name, value in g.program.params.items():
            arr = np.asarray(value, dtype=float)
            for k, idx in enumerate(np.ndindex(arr.shape if arr.ndim else (1,))):
                self.law.append((sp.Symbol(f"lp_{name}_{k}", real=True), len(self.law_labels)))
                self.law_labels.append(f"{name}[{']['.join(str(i) for i in idx)}]")
        self.uses_thc = self.uses_law = False

    def body(self, statements: Sequence[tuple[sp.Symbol, sp.Expr]], roots: Sequence[Any]) -> list[str]:
        g, cx = self.g, self.cx
        live = _live(statements, roots)
        used: set[sp.Basic] = set()
        for e in roots:
            used |= sp.sympify(e).free_symbols
        for _, e in live:
            used |= e.free_symbols
        box = g.program.z_box
        loads: list[str] = []
        known: set[sp.Basic] = {g.tsym, *g.qs, *g.ps, *g.zs, *self.theta, *(s for s, _ in self.law)}
        loads += [f"    const double {s.name} = q[{i}];" for i, s in enumerate(g.qs) if s in used]
        loads += [f"    const double {s.name} = p[{i}];" for i, s in enumerate(g.ps) if s in used]
        for j, s in enumerate(g.zs):
            if s in used:  # the law sees z projected onto its box
                src = f"z[{j}]"
                if box is not None and np.isfinite(box[j, 0]):
                    src = f"(({_c_double(box[j, 0])} > {src}) ? {_c_double(box[j, 0])} : {src})"
                if box is not None and np.isfinite(box[j, 1]):
                    src = f"(({_c_double(box[j, 1])} < {src}) ? {_c_double(box[j, 1])} : {src})"
                loads.append(f"    const double {s.name} = {src};")
        for i, s in enumerate(self.theta):
            if s in used:
                loads.append(f"    const double {s.name} = idapbc_theta[{i}];")
                self.uses_thc = True
        for s, k in self.law:
            if s in used:
                loads.append(f"    const double {s.name} = idapbc_law_params[{k}];")
                self.uses_law = True
        missing = sorted(str(s) for s in used - {s for s, _ in live} - known)
        if missing:
            raise ValueError(f"law {g.program.law!r}: the program uses symbols with no value in C: {missing}")
        return loads + cx.statements(live)


def generate_c(program: ControllerProgram, lower: Sequence[float], upper: Sequence[float], *, saturate: bool = True,
               margin: float = 1.0, lifted_values: Sequence[float] | None = None,
               title: str = "") -> dict[str, str]:
    """The C99 pair ``{"idapbc_law.h": ..., "idapbc_law.c": ...}`` of a program with its bounds (module docstring).

    Parameters
    ----------
    program : ControllerProgram
        The law (its model's parameter values are the controller's).
    lower, upper : m bounds of the inputs (``-inf``/``inf`` for none)
    saturate : bool
        Apply the saturation (5.48) with the bounds (as ``Controller.evaluate`` does).
    margin : float
        The reference tension's distance from a one-sided bound (tension distribution, m > n).
    lifted_values : the design's lifted constants (default: the program's lifted design's)
    title : a line for the files' head comment (e.g. the scenario)
    """
    g = _Gen(program, None, None)
    model = program.model
    n, m, nz = g.n, g.m, g.nz
    pr = _IRText(g.low)
    lo = np.asarray(lower, dtype=float).reshape(-1)
    hi = np.asarray(upper, dtype=float).reshape(-1)
    if lo.shape != (m,) or hi.shape != (m,):
        raise ValueError(f"the bounds must have {m} entries (one per input), got {lo.size} and {hi.size}")
    if lifted_values is None:
        design = program.lifted_design
        lifted_values = np.zeros(0) if design is None else design.values
    thc = controller_vector(program, np.asarray(lifted_values, dtype=float))
    law_values = program.param_vector()
    prog, out, ctx = g.law("k_")

    body: list[str] = []  # after the statements: the applied input and z'
    roots: list[Any] = []
    distributed = out.force is not None
    if distributed:  # f = G u distributed over the m > n inputs (as _Gen.apply: G shared by the law, else the model's)
        G = out.shared.get("G")
        if G is None:
            G = ctx.terms()["G"]
        assert out.force is not None
        body.append(f"    double dist_G[{n * m}];")
        body.append(f"    double dist_f[{n}];")
        body.append(f"    double dist_u[{m}];")
        for i in range(n):
            for a in range(m):
                body.append(f"    dist_G[{i * m + a}] = {pr.text(G[i, a])};")
                roots.append(G[i, a])
            body.append(f"    dist_f[{i}] = {pr.text(out.force[i])};")
            roots.append(out.force[i])
        body.append("    idapbc_distribute(dist_G, dist_f, dist_u);")
        uu = [f"dist_u[{a}]" for a in range(m)]
    else:
        assert out.u is not None
        uu = [pr.text(e) for e in out.u]
        roots += list(out.u)
    sat = bool(saturate) and bool(np.any(np.isfinite(lo)) or np.any(np.isfinite(hi)))
    uses_lo = uses_hi = distributed
    for a in range(m):
        body.append(f"    double ua_{a} = {uu[a]};")
        if sat and np.isfinite(lo[a]):  # Python's min(max(ua, lo), hi), NaN included
            body.append(f"    ua_{a} = (idapbc_lower[{a}] > ua_{a}) ? idapbc_lower[{a}] : ua_{a};")
            uses_lo = True
        if sat and np.isfinite(hi[a]):
            body.append(f"    ua_{a} = (idapbc_upper[{a}] < ua_{a}) ? idapbc_upper[{a}] : ua_{a};")
            uses_hi = True
        body.append(f"    u[{a}] = ua_{a};")
    box = program.z_box
    for j in range(nz):
        body.append(f"    double zd_{j} = {pr.text(out.zdot[j])};")
        roots.append(out.zdot[j])
        if box is not None:  # projection: at the boundary, a rate pointing outward is zeroed
            if np.isfinite(box[j, 0]):
                body.append(f"    if (z[{j}] <= {_c_double(box[j, 0])} && zd_{j} < 0.0) zd_{j} = 0.0;")
            if np.isfinite(box[j, 1]):
                body.append(f"    if (z[{j}] >= {_c_double(box[j, 1])} && zd_{j} > 0.0) zd_{j} = 0.0;")
        body.append(f"    zdot[{j}] = zd_{j};")

    loader = _Loader(g, pr, thc.size)
    law_body = loader.body(prog.statements, roots)
    switch_fns: list[str] = []
    nsw = program.switches
    if nsw:  # the mode switches: margins, and the jump of z (every new value from the state before the switch)
        sw_prog, sw_out, _ = g.law("s_")
        if len(sw_out.switches) != nsw:
            raise ValueError(f"law {program.law!r} declares {nsw} switches, returned {len(sw_out.switches)}")
        margins = [sw.margin for sw in sw_out.switches]
        margin_lines = [f"    margin[{k}] = {pr.text(e)};" for k, e in enumerate(margins)]
        news = [(k, j, value) for k, sw in enumerate(sw_out.switches) for j, value in sorted(sw.jump.items())]
        for k, j, _ in news:
            if not 0 <= j < nz:
                raise ValueError(f"law {program.law!r}: switch {k} sets z[{j}], the law has {nz} states")
        jump_lines = [f"    const double zj_{k}_{j} = {pr.text(v)};" for k, j, v in news]
        jump_lines += [f"    if (fired[{k}]) z[{j}] = zj_{k}_{j};" for k, j, _ in news]
        switch_fns = [
            "", "void idapbc_switch_margins(double t, const double *q, const double *p, const double *z, double *margin)",
            "{", "    (void)t;", "    (void)q;", "    (void)p;", "    (void)z;",
            *loader.body(sw_prog.statements, margins), *margin_lines, "}", "",
            "void idapbc_jump(double t, const double *q, const double *p, double *z, const int *fired)",
            "{", "    (void)t;", "    (void)q;", "    (void)p;", "    (void)fired;",
            *loader.body(sw_prog.statements, [v for *_, v in news]), *jump_lines, "}"]
    q_names, u_names, z_names = list(model.coordinate_names), list(model.input_names), list(program.z_names)
    guard = "IDAPBC_LAW_H"
    head = ["/* generated by idapbc (idapbc export --lang c): do not edit.",
            *([f" * {_comment(title)}"] if title else []),
            " * " + _comment(f"law {program.law!r}" + (f": {program.description}" if program.description else "")),
            " */"]
    header = [
        *head,
        f"#ifndef {guard}", f"#define {guard}", "",
        f"#define IDAPBC_NQ {n}  /* q: {_comment(_ref(q_names))}; p: the conjugate momenta */",
        f"#define IDAPBC_NU {m}  /* u: {_comment(_ref(u_names))} */",
        f"#define IDAPBC_NZ {nz}  /* z: {_comment(_ref(z_names))} */",
    ]
    header.append(f"#define IDAPBC_NSW {nsw}  /* mode switches of the law */")
    if nz:
        header.append(f"#define IDAPBC_Z0 {{ {', '.join(_c_double(v) for v in program.z0)} }}  /* initial z */")
    header += [
        "", "#ifdef __cplusplus", 'extern "C" {', "#endif", "",
        "/* The applied input u (IDAPBC_NU entries: saturated to the bounds"
        + (", tensions distributed over the cables" if distributed else "") + ") and the controller state's rate",
        " * zdot (IDAPBC_NZ entries) at time t, configuration q and momentum p (IDAPBC_NQ entries each) and controller",
        " * state z.  z and zdot may be NULL when IDAPBC_NZ is 0. */",
        "void idapbc_law(double t, const double *q, const double *p, const double *z, double *u, double *zdot);",
    ]
    if nsw:
        header += [
            "",
            "/* The law's discrete modes live in z.  Switch k fires when margin[k] goes from >= 0 to < 0 (an integrator",
            " * locates the crossing); idapbc_jump then sets the entries of z the fired switches (fired[k] != 0) assign,",
            " * every new value computed from the state before the switch, and the integration restarts there. */",
            "void idapbc_switch_margins(double t, const double *q, const double *p, const double *z, double *margin);",
            "void idapbc_jump(double t, const double *q, const double *p, double *z, const int *fired);",
        ]
    header += ["", "#ifdef __cplusplus", "}", "#endif", "", f"#endif  /* {guard} */", ""]

    dist_text = ""
    if distributed:  # printed before the helpers are listed: it calls idapbc_max
        try:
            dist_text = distribution_c(n, m, pr.expr)
        except Unsupported as exc:
            raise ValueError(f"cannot export to C: the tension distribution: {exc}") from exc
    src = [*head, '#include "idapbc_law.h"', "", "#include <math.h>", ""]
    for helper in pr.expr.helpers():
        src += [helper, ""]
    if loader.uses_thc:
        pnames = [str(s) for s in model.parameter_symbols]
        nl = thc.size - len(pnames)
        src += [f"/* the controller's model parameters, then the design's {nl} lifted constants */",
                *_array("idapbc_theta", thc, pnames + [f"kc_{i}" for i in range(nl)]), ""]
    if loader.uses_law:
        src += ["/* the law's parameters */", *_array("idapbc_law_params", law_values, loader.law_labels), ""]
    if uses_lo:
        src += ["/* lower input bounds */", *_array("idapbc_lower", lo, u_names), ""]
    if uses_hi:
        src += ["/* upper input bounds */", *_array("idapbc_upper", hi, u_names), ""]
    if distributed:
        src += [f"static const double idapbc_margin = {_c_double(margin)};  /* reference above a one-sided bound */",
                "", dist_text, ""]
    src += ["void idapbc_law(double t, const double *q, const double *p, const double *z, double *u, double *zdot)",
            "{", "    (void)t;", "    (void)q;", "    (void)p;", "    (void)z;", "    (void)zdot;",
            *law_body, *body, "}", *switch_fns, ""]
    return {C_FILES[0]: "\n".join(header), C_FILES[1]: "\n".join(src)}


def distribution_c(n: int, m: int, expr: CExpr) -> str:
    """The C of the tension distribution for ``n`` coordinates and ``m`` inputs: :func:`idapbc.model.distribute`
    printed from its own source (:func:`~idapbc.numeric._pyfunc.function_ir`, then
    :func:`~idapbc.numeric._c_printer.c_function` with ``expr``, which records the helpers it calls), and
    ``idapbc_distribute(G, f, u)``, which packs ``G``, ``f``, the bounds and the margin into a work vector in the
    layout of :func:`idapbc.model.work_layout` (as :func:`idapbc.model.distribute_tensions` does), calls it and
    copies the tensions out.  The file defines ``idapbc_lower``, ``idapbc_upper`` and ``idapbc_margin`` before it.

    Raises :class:`Unsupported` when the function uses a construct outside the printed subset."""
    fn = function_ir(idapbc.model.distribute, ["w"])
    size, offsets = idapbc.model.work_layout(n, m)
    oG, of, olo, ohi, ouu, _ = offsets
    wrapper = [
        "/* u with G u = f nearest the reference tensions (mid-range, a one-sided bound +- margin, or 0), the most",
        " * violated one fixed at its bound and the rest recomputed while one leaves its bounds (at most NU - NQ",
        " * times); NaN where G loses rank.  The algorithm is idapbc.model.distribute, printed above from its Python",
        " * source, on a work vector: the margin, G (row-major), f, the bounds, the tensions, scratch. */",
        "static void idapbc_distribute(const double *G, const double *f, double *u)",
        "{",
        f"    double w[{size}];",
        "    int k;",
        f"    for (k = 0; k < {size}; ++k)",
        "        w[k] = 0.0;",
        f"    w[{W_MARGIN}] = idapbc_margin;",
        f"    for (k = 0; k < {n * m}; ++k)",
        f"        w[{oG} + k] = G[k];",
        f"    for (k = 0; k < {n}; ++k)",
        f"        w[{of} + k] = f[k];",
        f"    for (k = 0; k < {m}; ++k) {{",
        f"        w[{olo} + k] = idapbc_lower[k];",
        f"        w[{ohi} + k] = idapbc_upper[k];",
        "    }",
        f"    idapbc_distribute_w(w, {n}, {m}, {', '.join(str(o) for o in offsets)});",
        f"    for (k = 0; k < {m}; ++k)",
        f"        u[k] = w[{ouu} + k];",
        "}",
    ]
    head = "/* idapbc.model.distribute, printed from its Python source by idapbc.numeric._pyfunc */"
    return "\n".join([head, *c_function(fn, expr, "idapbc_distribute_w"), "", *wrapper])
