"""The one code generator: a controller program + its plant -> straight-line Python, cached on disk.

:func:`generate_module` writes a :class:`~idapbc.numeric.ControllerProgram`
and the plant (2.18) of its model as straight-line functions in the statement
IR (:mod:`idapbc.numeric._ir`) with fixed signatures over a work vector ``w``
(:func:`layout`), and prints them as Python (:func:`python_module`):

* ``_rhs(t, x, w, dx, dist)``: the closed loop with the plant's parameters equal to the controller's: the law,
  the saturation (5.48) or, for m > n, the tension distribution ``dist``, the projection of z, the plant;
* ``_rhs_full(t, x, w, dx, dist)``: the same for a held input (``w[0]``) or plant parameters that differ; with
  plant parameters that differ (``w[W_SAME] == 0``) the law is fed what a real controller measures: q and
  ``p^ = M(q; controller) q' = M(q; controller) M(q; plant)^-1 p`` (the plant integrates its true p);
  ``_switch`` and ``_jump`` (evaluated by the native loop with the run's work vector) do the same;
* ``_observe(x, w, dist) -> storage`` (Hd of (2.10) for IDA-PBC; evaluated at the plant's true state, and a
  storage may read the plant's parameters, ``LawContext.plant_param``), ``_lengths(x, w, out)`` (cable lengths);
* ``_law(t, x, w, dx, dist)`` (the law alone: applied input in ``w``, ``z'`` in ``dx[2n:]``) and
  ``_monitors(t, x, w, out, dist)``: plain Python, for the reference route and ``Controller.evaluate``.

The state is ``x = (q, p, z)`` (:class:`StateLayout`).  The module is written to
``<cache>/idapbc_native_<hash>.py`` (``$IDAPBC_CACHE_DIR`` or
``~/.cache/idapbc/native``), its IR beside it (``.ir``, :func:`load_module_ir`);
:mod:`idapbc.sim` prints machine code from the IR (:func:`idapbc.numeric.print_llvm`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import marshal
import os
import re
import sys
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import sympy as sp

from idapbc._io import atomic_write_bytes, cache_dir
from idapbc.expr import fingerprint
from idapbc.numeric._ir import Lowerer, python_lines
from idapbc.numeric._llvm import Unsupported
from idapbc.numeric._program import (
    ControllerProgram,
    LawContext,
    LawOutput,
    Straight,
    rename,
)

__all__ = ["ModuleIR", "StateLayout", "cache_dir", "controller_vector", "default_storage", "generate_module", "generate_source",
           "layout", "load_module_ir", "load_program_module", "py_distribute", "python_module", "work_vector"]

# header of the work vector; the rest is laid out by `layout`
W_HELD = 0  # 1.0: the input is the held one (zero-order hold), else the law
W_SAT = 1  # 1.0: saturate the law into [lo, hi] (5.48)
W_MARGIN = 2  # reference tension above a one-sided bound (tension distribution)
W_SAME = 3  # 1.0: the plant's parameters are the controller's (set once per run: rhs then reuses the law's terms)
W_LO = 4


def layout(n: int, m: int, n_plant: int, n_ctrl: int, n_law: int = 0, n_mon: int = 0) -> dict[str, int]:
    """Offsets of the blocks of the work vector ``w`` (and its size, ``"size"``)."""
    off = {"held": W_HELD, "sat": W_SAT, "margin": W_MARGIN, "same": W_SAME, "lo": W_LO}
    k = W_LO
    for name, size in (("lo", m), ("hi", m), ("uheld", m), ("u", m), ("uu", m), ("thp", n_plant), ("thc", n_ctrl),
                       ("law", n_law), ("G", n * m), ("f", n), ("scratch", n * n + 2 * n + 2 * m), ("mon", n_mon)):
        off[name] = k
        k += size
    off["size"] = k
    return off


@dataclass(frozen=True)
class StateLayout:
    """The closed-loop state ``x = (q, p, z)``: slices and names.  Measurement noise and the zero-order hold act on
    the measured signals ``q, p`` only, the workspace box on ``q``."""

    q_names: tuple[str, ...]
    z_names: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return len(self.q_names)

    @property
    def nz(self) -> int:
        return len(self.z_names)

    @property
    def size(self) -> int:
        return 2 * self.n + self.nz

    @property
    def q(self) -> slice:
        return slice(0, self.n)

    @property
    def p(self) -> slice:
        return slice(self.n, 2 * self.n)

    @property
    def z(self) -> slice:
        return slice(2 * self.n, self.size)

    @property
    def measured(self) -> slice:
        return slice(0, 2 * self.n)

    @property
    def names(self) -> tuple[str, ...]:
        return (*self.q_names, *(f"p_{c}" for c in self.q_names), *self.z_names)


Tree = tuple[Any, ...]  # an expression or a statement of the statement IR (:mod:`idapbc.numeric._ir`)
ModuleIR = dict[str, tuple[list[str], list[Tree]]]  # function name -> (arguments, body)


def _x(k: int) -> Tree:
    return ("l", "x", k)


def _w(k: int) -> Tree:
    return ("l", "w", k)


def _c(v: Any) -> Tree:
    return ("c", v)


def _set(name: str, e: Tree) -> Tree:
    return ("=", name, e)


def _store(array: str, k: int, e: Tree) -> Tree:
    return ("st", array, k, e)


def _if(test: Tree, body: Sequence[Tree], orelse: Sequence[Tree] = ()) -> Tree:
    return ("if", test, tuple(body), tuple(orelse))


def _ne0(e: Tree) -> Tree:
    return ("cmp", "!=", e, _c(0.0))


def _eq0(e: Tree) -> Tree:
    return ("cmp", "==", e, _c(0.0))


def default_storage(ctx: LawContext) -> sp.Expr:
    """Hd (2.10) of the program's design, ``1/2 p^T Md^-1 p + Vd``; 0 without a design."""
    d = ctx.design
    if d is None:
        return sp.Integer(0)
    n = ctx.n
    Mh = sp.Matrix(ctx.model.M) if d.Md_equals_M else sp.Matrix(d.Md)
    vals = ctx.prog.exprs([ctx.sub(e) for e in [*Mh, d.Vd]], "h")
    wp = ctx.prog.chol_solve(sp.Matrix(n, n, vals[:n * n]), ctx.p)
    return sp.Rational(1, 2) * sum(ctx.p[i] * wp[i] for i in range(n)) + vals[n * n]


class _Gen:
    """Shared symbols and loads of one generated module (statements in the statement IR)."""

    def __init__(self, program: ControllerProgram, matched: Sequence[sp.Expr] | None,
                 unmatched: Sequence[sp.Expr] | None) -> None:
        self.program = program
        model = program.model
        self.model = model
        self.n, self.m, self.nz = model.n, model.m, program.nz
        design = program.lifted_design
        lifted_syms = () if design is None else design.symbols
        self.n_plant = len(model.parameter_symbols)
        self.n_ctrl = self.n_plant + len(lifted_syms)
        self.law_values = program.param_vector()
        self.off = layout(self.n, self.m, self.n_plant, self.n_ctrl, self.law_values.size, len(program.monitors))
        n, off = self.n, self.off
        self.qs = [sp.Symbol(f"q_{i}", real=True) for i in range(n)]
        self.ps = [sp.Symbol(f"p_{i}", real=True) for i in range(n)]
        self.zs = [sp.Symbol(f"z_{j}", real=True) for j in range(self.nz)]
        thc = [sp.Symbol(f"thc_{i}", real=True) for i in range(self.n_ctrl)]
        thp = [sp.Symbol(f"thp_{i}", real=True) for i in range(self.n_plant)]
        base = dict(zip(model.coordinates, self.qs, strict=True)) | dict(zip(model.momenta, self.ps, strict=True))
        self.sub_c = base | dict(zip((*model.parameter_symbols, *lifted_syms), thc, strict=True))
        self.sub_p = base | dict(zip(model.parameter_symbols, thp, strict=True))
        self.low = Lowerer()  # SymPy -> IR, in the order SymPy's Python printer writes (one memo per module)
        self.state: list[Tree] = ([_set(f"q_{i}", _x(i)) for i in range(n)]
                                  + [_set(f"p_{i}", _x(n + i)) for i in range(n)])
        box = program.z_box
        for j in range(self.nz):
            src = _x(2 * n + j)
            if box is not None and (np.isfinite(box[j, 0]) or np.isfinite(box[j, 1])):
                if np.isfinite(box[j, 0]):
                    src = ("call", "max", (src, _c(float(box[j, 0]))))
                if np.isfinite(box[j, 1]):
                    src = ("call", "min", (src, _c(float(box[j, 1]))))
            self.state.append(_set(f"z_{j}", src))
        flat_names = []
        for name, value in program.params.items():
            dense = name in program.dense
            flat_names += [f"lp_{name}_{k}" if (dense or v != 0.0) else None
                           for k, v in enumerate(np.asarray(value).reshape(-1))]
        self.load_c = ([_set(f"thc_{i}", _w(off["thc"] + i)) for i in range(self.n_ctrl)]
                       + [_set(nm, _w(off["law"] + k)) for k, nm in enumerate(flat_names) if nm is not None])
        self.load_p = [_set(f"thp_{i}", _w(off["thp"] + i)) for i in range(self.n_plant)]
        self.tsym = sp.Symbol("t", real=True)
        self.matched, self.unmatched = matched, unmatched

    def law(self, prefix: str) -> tuple[Straight, LawOutput, LawContext]:
        prog = Straight(prefix)
        ctx = LawContext(self.program, prog, self.sub_c, self.qs, self.ps, self.zs, self.tsym)
        out = self.program.emit(ctx)
        m, n = self.m, self.n
        if (out.u is None) == (out.force is None):
            raise ValueError(f"law {self.program.law!r} must return exactly one of u (m = {m}) or force (n = {n})")
        if out.u is not None and len(out.u) != m:
            raise ValueError(f"law {self.program.law!r} returned {len(out.u)} inputs, expected {m}")
        if out.force is not None and (len(out.force) != n or m <= n):
            raise ValueError(f"law {self.program.law!r}: a force output needs more inputs than coordinates")
        if len(out.zdot) != self.nz:
            raise ValueError(f"law {self.program.law!r} returned {len(out.zdot)} state rates, expected {self.nz}")
        return prog, out, ctx

    def apply(self, prog: Straight, out: LawOutput, ctx: LawContext, lowered: Sequence[Tree] | None = None) -> list[Tree]:
        """Law statements (``lowered``: already lowered), then the applied input (distribution, saturation) into w
        and ``ua_a``, then ``zd_j``."""
        low, off, n, m = self.low, self.off, self.n, self.m
        body = list(prog.ir(low) if lowered is None else lowered)
        if out.force is not None:  # f = G u, distributed over the m > n inputs (written to w[uu])
            G = out.shared.get("G")
            if G is None:
                G = ctx.terms()["G"]
            for i in range(n):
                for a in range(m):
                    body.append(_store("w", off["G"] + i * m + a, low(G[i, a])))
                body.append(_store("w", off["f"] + i, low(out.force[i])))
            body.append(("dist", "w", (n, m, off["G"], off["f"], off["lo"], off["hi"], off["uu"], off["scratch"])))
            uu = [_w(off["uu"] + a) for a in range(m)]
        else:
            assert out.u is not None
            uu = [low(e) for e in out.u]
        body.append(_set("sat", _ne0(_w(1))))
        ua = ("n", "ua")
        for a in range(m):
            body += [_set("ua", uu[a]), _store("w", off["uu"] + a, ua),
                     _if(("n", "sat"), [_set("ua", ("call", "min", (("call", "max", (ua, _w(off["lo"] + a))),
                                                                    _w(off["hi"] + a))))]),
                     _store("w", off["u"] + a, ua), _set(f"ua_{a}", ua)]
        body += self.zdot(out)
        return body

    def zdot(self, out: LawOutput) -> list[Tree]:
        box, n = self.program.z_box, self.n
        body: list[Tree] = []
        for j in range(self.nz):
            zd = ("n", f"zd_{j}")
            body.append(_set(f"zd_{j}", self.low(out.zdot[j])))
            if box is not None:  # projection: at the boundary, a rate pointing outward is zeroed
                if np.isfinite(box[j, 0]):
                    body.append(_if(("bool", "and", (("cmp", "<=", _x(2 * n + j), _c(float(box[j, 0]))),
                                                     ("cmp", "<", zd, _c(0.0)))), [_set(f"zd_{j}", _c(0.0))]))
                if np.isfinite(box[j, 1]):
                    body.append(_if(("bool", "and", (("cmp", ">=", _x(2 * n + j), _c(float(box[j, 1]))),
                                                     ("cmp", ">", zd, _c(0.0)))), [_set(f"zd_{j}", _c(0.0))]))
        return body

    def disturbances(self) -> list[Tree]:
        t = sp.Symbol("t")
        body: list[Tree] = []
        if self.matched is not None:
            body += [_set(f"dm_{a}", self.low(sp.sympify(e).xreplace({s: t for s in sp.sympify(e).free_symbols})))
                     for a, e in enumerate(self.matched)]
        if self.unmatched is not None:
            body += [_set(f"df_{i}", self.low(sp.sympify(e).xreplace({s: t for s in sp.sympify(e).free_symbols})))
                     for i, e in enumerate(self.unmatched)]
        return body

    def measure(self) -> list[Tree]:
        """Statements that, when the plant's parameters differ from the controller's (``w[W_SAME] == 0``), replace
        the true momenta ``p_i`` by the measured ``p^ = M(q; thc) M(q; thp)^-1 p`` (q' from the plant, M from the
        controller's belief); they need ``thp_*`` and ``thc_*`` loaded.  When the parameters are equal nothing
        runs, so the law's numbers are those of the lean right-hand side, bit for bit."""
        n, M = self.n, sp.Matrix(self.model.M)
        if not any(s in M.free_symbols for s in self.model.parameter_symbols):
            return []  # M does not depend on the parameters: p^ = p
        prog = Straight("ms_")
        Mp = sp.Matrix(n, n, prog.exprs([rename(e, self.sub_p) for e in M], "Mp"))
        v = prog.chol_solve(Mp, self.ps)
        Mc = sp.Matrix(n, n, prog.exprs([rename(e, self.sub_c) for e in M], "Mc"))
        ph = prog.exprs([sum(Mc[i, j] * v[j] for j in range(n)) for i in range(n)], "ph")
        body = [*prog.ir(self.low), *(_set(f"phv_{i}", self.low(ph[i])) for i in range(n)),
                *(_set(f"p_{i}", ("n", f"phv_{i}")) for i in range(n))]
        return [_if(_eq0(_w(self.off["same"])), body)]

    def plant(self) -> tuple[list[Tree], dict[str, Any], list[sp.Expr], list[sp.Expr]]:
        """The plant's statements (parameters thp), its terms, v and the momentum rate."""
        n, m = self.n, self.m
        pp = Straight("r_")
        ctx = LawContext(self.program, pp, self.sub_p, self.qs, self.ps, self.zs, self.tsym)  # the plant's parameters
        T = ctx.terms(with_design=False)
        P = {"gV": list(T["gV"]), "G": T["G"], "R": T["R"]}
        v, gH = ctx.velocity(), ctx.grad_H()
        body = pp.ir(self.low)
        ua = [sp.Symbol(f"ua_{a}") for a in range(m)]
        ins = [ua[a] + (sp.Symbol(f"dm_{a}") if self.matched is not None else 0) for a in range(m)]
        pdot = [-gH[i] - sum(P["R"][i, j] * v[j] for j in range(n)) + sum(P["G"][i, a] * ins[a] for a in range(m))
                + (sp.Symbol(f"df_{i}") if self.unmatched is not None else 0) for i in range(n)]
        return body, {"G": P["G"], "R": P["R"], "v": v, "gH": gH}, v, pdot

    def outputs(self, v: Sequence[sp.Expr], pdot: Sequence[sp.Expr]) -> list[Tree]:
        n = self.n
        return ([_store("dx", i, self.low(v[i])) for i in range(n)]
                + [_store("dx", n + i, self.low(pdot[i])) for i in range(n)]
                + [_store("dx", 2 * n + j, ("n", f"zd_{j}")) for j in range(self.nz)])


def _reads_plant(expr: Sequence[Any]) -> bool:
    """Whether a storage function reads the plant's parameters (``thp_k``, :meth:`LawContext.plant_param`)."""
    return any(s.name.startswith("thp_") for e in expr for s in sp.sympify(e).free_symbols)


def _alias(gen: _Gen, plant_terms: Mapping[str, Any], shared: Mapping[str, Any]) -> list[Tree] | None:
    """Plant terms bound to the law's values (the plant has the controller's parameters), or None when the law does
    not share all of them."""
    if not all(k in shared for k in ("G", "R", "v", "gH")):
        return None
    out = []
    for key in ("G", "R", "v", "gH"):
        for pv, cv in zip(list(plant_terms[key]), list(shared[key]), strict=True):
            if isinstance(pv, sp.Symbol) and pv != cv:
                out.append(_set(pv.name, gen.low(cv)))
            elif not isinstance(pv, sp.Symbol) and sp.sympify(pv) != sp.sympify(cv):
                return None  # a structural entry that differs: the plant computes its own
    return out


_STATE = re.compile(r"[qpz]_\d+")


def _state_call(t: Tree) -> tuple[str, str] | None:
    """``(f, v)`` when ``t`` is ``math.f(v)`` of a state variable ``v``."""
    if t[0] == "call" and t[1].startswith("math.") and len(t[2]) == 1 and t[2][0][0] == "n" \
            and _STATE.fullmatch(t[2][0][1]):
        return t[1][5:], t[2][0][1]
    return None


def _subtrees(t: Any) -> Iterable[Tree]:
    """Every expression node of an expression."""
    if not isinstance(t, tuple) or not t or t[0] == "c":
        return
    yield t
    for a in t[1:]:
        if isinstance(a, tuple):
            if a and isinstance(a[0], str):
                yield from _subtrees(a)
            else:  # the arguments of a call, the operands of and/or
                for b in a:
                    yield from _subtrees(b)


def _own(st: Tree) -> list[Tree]:
    """A statement's own expressions (an ``if``'s test, not its branches)."""
    kind = st[0]
    if kind == "=":
        return [st[2]]
    if kind == "st":
        return [st[3]]
    if kind == "if":
        return [st[1]]
    if kind == "ret" and st[1] is not None:
        return [st[1]]
    return []


def _flat(body: Sequence[Tree]) -> Iterable[Tree]:
    """Every statement, those inside branches too."""
    for st in body:
        yield st
        if st[0] == "if":
            yield from _flat(st[2])
            yield from _flat(st[3])


def _replace(t: Any, names: Mapping[tuple[str, str], str]) -> Any:
    if not isinstance(t, tuple) or not t or t[0] == "c":
        return t
    key = _state_call(t)
    if key is not None and key in names:
        return ("n", names[key])
    if t[0] in ("call", "bool"):
        return (t[0], t[1], tuple(_replace(a, names) for a in t[2]))
    return tuple(_replace(a, names) if isinstance(a, tuple) else a for a in t)


def _replace_statement(st: Tree, names: Mapping[tuple[str, str], str]) -> Tree:
    kind = st[0]
    if kind == "=":
        return ("=", st[1], _replace(st[2], names))
    if kind == "st":
        return ("st", st[1], st[2], _replace(st[3], names))
    if kind == "if":
        return ("if", _replace(st[1], names), tuple(_replace_statement(s, names) for s in st[2]),
                tuple(_replace_statement(s, names) for s in st[3]))
    if kind == "ret" and st[1] is not None:
        return ("ret", _replace(st[1], names))
    return st


def _shared_calls(body: Sequence[Tree]) -> list[Tree]:
    """``body`` with each ``math.f(v)`` (of a state variable ``v``) that occurs in several statements computed once,
    first.

    The general right-hand side computes the law's terms and the plant's in separate branches (the plant has its
    own parameters), so the same ``cos(q_i)`` appears in both and LLVM cannot merge them; hoisted, it is computed
    once (the same call: the same value).  A variable assigned in ``body`` (p^ replaces p in the law) is left alone.
    """
    count: dict[tuple[str, str], int] = {}
    statements = list(_flat(body))
    assigned = {st[1] for st in statements if st[0] == "=" and _STATE.fullmatch(st[1])}
    for st in statements:
        keys = {k for e in _own(st) for node in _subtrees(e) for k in [_state_call(node)] if k is not None}
        for key in keys:
            count[key] = count.get(key, 0) + 1
    shared = sorted(k for k, c in count.items() if c > 1 and k[1] not in assigned)
    if not shared:
        return list(body)
    names = {k: f"sc_{k[0]}_{k[1]}" for k in shared}
    return [*(_set(names[k], ("call", f"math.{k[0]}", (("n", k[1]),))) for k in shared),
            *(_replace_statement(st, names) for st in body)]


def generate_module(program: ControllerProgram, matched: Sequence[sp.Expr] | None = None,
                    unmatched: Sequence[sp.Expr] | None = None) -> tuple[str, ModuleIR]:
    """The closed loop of ``program`` and its model's plant (see the module docstring) as statement IR, and its
    Python text (:func:`python_module`, the IR's Python printer)."""
    g = _Gen(program, matched, unmatched)
    n, m, off, low = g.n, g.m, g.off, g.low
    fns: ModuleIR = {}
    # storage: observe(x, w, dist)
    sp_ = Straight("h_")
    sctx = LawContext(program, sp_, g.sub_c, g.qs, g.ps, g.zs, g.tsym)
    hd = (program.storage or default_storage)(sctx)
    hd_sym = sp_.let(hd, "H")
    reads_plant = _reads_plant([hd, *(e for _, e in sp_.statements)])
    fns["_observe"] = (["x", "w", "dist"], [*g.state, *g.load_c, *(g.load_p if reads_plant else []), *sp_.ir(low),
                                            ("ret", low(sp.sympify(hd_sym)))])
    # the law
    pk, out, ctx = g.law("k_")
    statements = pk.ir(low)  # lowered once: the law's statements serve _rhs, _law, _monitors, _switch, _jump
    law_body = g.apply(pk, out, ctx, statements)
    plant_body, plant_terms, v, pdot = g.plant()
    alias = _alias(g, plant_terms, out.shared)
    tail = [*g.disturbances(), *g.outputs(v, pdot)]
    lean_plant = alias if alias is not None else g.load_p + plant_body
    fns["_rhs"] = (["t", "x", "w", "dx", "dist"], [*g.state, *g.load_c, *law_body, *lean_plant, *tail])
    held = ([_set(f"ua_{a}", _w(off["uheld"] + a)) for a in range(m)]
            + [_store("w", off["u"] + a, ("n", f"ua_{a}")) for a in range(m)])
    measure = g.measure()  # plant parameters that differ: the law sees p^ (restored to the true p for the plant)
    restore = [_if(_eq0(_w(off["same"])), [_set(f"p_{i}", _x(n + i)) for i in range(n)])] if measure else []
    if g.nz:  # the controller state runs on: the law is evaluated for z' also while the input is held
        body_full = [*g.load_c, *measure, *law_body, *restore, _if(("n", "held"), held)]
    else:
        body_full = [_if(("n", "held"), held, [*g.load_c, *measure, *law_body, *restore])]
    if alias is not None:  # the law's terms serve the plant when its parameters are the controller's
        same = _set("same", ("bool", "and", (("u", "not", ("n", "held")), _ne0(_w(off["same"])))))
        plant_full = [same, _if(("n", "same"), alias, plant_body)]
    else:
        plant_full = plant_body
    fns["_rhs_full"] = (["t", "x", "w", "dx", "dist"],
                        [*g.state, *_shared_calls([*g.load_p, _set("held", _ne0(_w(0))), *body_full, *plant_full]),
                         *tail])
    fns["_law"] = (["t", "x", "w", "dx", "dist"],
                   [*g.state, *g.load_c, *law_body, *(_store("dx", 2 * n + j, ("n", f"zd_{j}")) for j in range(g.nz)),
                    ("ret", None)])
    # the monitors, the switch margins and the jumps are values of the same emission of the law (its statements,
    # lowered once, then their own expressions): each function computes them from the state as the law does
    mon_body: list[Tree] = []
    if program.monitors:
        missing = sorted(set(program.monitors) - set(out.monitors))
        if missing:
            raise ValueError(f"law {program.law!r} declares monitors {missing} it does not compute")
        mon_body = [*statements, *(_store("out", k, low(out.monitors[name])) for k, name in enumerate(program.monitors))]
    sw_body: list[Tree] = []
    jump_body: list[Tree] = []
    if program.switches:
        if len(out.switches) != program.switches:
            raise ValueError(f"law {program.law!r} declares {program.switches} switches, returned {len(out.switches)}")
        sw_body = [*statements, *(_store("out", k, low(sw.margin)) for k, sw in enumerate(out.switches))]
        jump_body = list(statements)
        news = []
        for k, sw in enumerate(out.switches):
            for j, value in sorted(sw.jump.items()):
                if not 0 <= j < g.nz:
                    raise ValueError(f"law {program.law!r}: switch {k} sets z[{j}], the law has {g.nz} states")
                jump_body.append(_set(f"zj_{k}_{j}", low(value)))
                news.append((k, j))
        for k, j in news:  # every new value is computed from the state before the switch
            jump_body.append(_if(_ne0(("l", "flags", k)), [_store("x", 2 * n + j, ("n", f"zj_{k}_{j}"))]))
    seen = g.load_p + measure if (measure and program.switches) else []  # the native loop's w carries the plant's
    fns["_monitors"] = (["t", "x", "w", "out", "dist"], [*g.state, *g.load_c, *mon_body, ("ret", None)])
    fns["_switch"] = (["t", "x", "w", "out"], [*g.state, *g.load_c, *seen, *sw_body, ("ret", None)])
    fns["_jump"] = (["t", "x", "w", "flags"], [*g.state, *g.load_c, *seen, *jump_body, ("ret", None)])
    lens = g.model.outputs.get("cable_lengths")
    nl = 0 if lens is None else len(lens)
    pl = Straight("l_")
    lv = pl.exprs([rename(e, g.sub_p) for e in (lens or [])], "o")
    fns["_lengths"] = (["x", "w", "out"], [*g.state, *g.load_p, *pl.ir(low),
                                           *(_store("out", i, low(lv[i])) for i in range(nl)), ("ret", None)])
    head = [
        "# generated by idapbc.numeric._codegen: do not edit (the file name is the hash of this text)",
        "import math", "", "",
        f"N = {n}", f"NM = {m}", f"NZ = {g.nz}", f"NL = {nl}", f"NMON = {len(program.monitors)}", f"NSW = {program.switches}",
        f"LAW = {program.law!r}",
        f"HAS_MATCHED = {matched is not None}", f"HAS_UNMATCHED = {unmatched is not None}",
        f"LAYOUT = {off!r}", "", "",
    ]
    order = ("_observe", "_rhs", "_rhs_full", "_law", "_monitors", "_switch", "_jump", "_lengths")
    return python_module(head, {name: fns[name] for name in order}), fns


def python_module(head: Sequence[str], functions: Mapping[str, tuple[Sequence[str], Sequence[Tree]]]) -> str:
    """The Python text of a module: ``head`` lines, then each function of the IR (:func:`idapbc.numeric._ir.python_lines`)."""
    lines = list(head)
    for name, (args, body) in functions.items():
        lines += [f"def {name}({', '.join(args)}):", *(python_lines(body) or ["    pass"]), "", ""]
    return "\n".join(lines)


def generate_source(program: ControllerProgram, matched: Sequence[sp.Expr] | None = None,
                    unmatched: Sequence[sp.Expr] | None = None) -> str:
    """Python source of the closed loop of ``program`` and its model's plant (:func:`generate_module`'s text)."""
    return generate_module(program, matched, unmatched)[0]


_GENERATOR_SOURCE = "".join(Path(__file__).with_name(f).read_text() for f in ("_codegen.py", "_program.py", "_ir.py"))


_fingerprint = fingerprint


def _common_parts(program: ControllerProgram, matched: Sequence[sp.Expr] | None,
                  unmatched: Sequence[sp.Expr] | None) -> list[str]:
    mdl = program.model
    return [sys.version, sp.__version__, _GENERATOR_SOURCE, *program.key_parts(),
            *(_fingerprint(e) for e in (tuple(mdl.coordinates), tuple(mdl.parameter_symbols), mdl.M, mdl.V, mdl.G, mdl.R,
                                         mdl.outputs.get("cable_lengths"))),
            _fingerprint(None if matched is None else tuple(matched)),
            _fingerprint(None if unmatched is None else tuple(unmatched))]


def _key(program: ControllerProgram, common: Sequence[str]) -> str:
    d = program.lifted_design
    parts = list(common) + ([] if d is None else [_fingerprint(d.Md), _fingerprint(d.Vd), _fingerprint(d.J2)])
    return hashlib.sha256("\x00".join(parts).encode()).hexdigest()[:20]


def _resolve(program: ControllerProgram, matched: Sequence[sp.Expr] | None, unmatched: Sequence[sp.Expr] | None,
             directory: Path) -> tuple[str, np.ndarray]:
    """``(module key, lifted constant values)`` of a closed loop.

    Lifting the design's constants and hashing the lifted expressions cost more than the cached load itself on
    large models, so the result is kept in a small index file named by a hash of the design's raw expressions:
    a cached run reads it instead of lifting again.  An unwritable cache directory only costs the lifting.
    """
    design = program.design
    common = _common_parts(program, matched, unmatched)
    if design is None:
        return _key(program, common), np.zeros(0)
    parts = [*common, _fingerprint(design.Md), _fingerprint(design.Vd), _fingerprint(design.J2)]
    raw = hashlib.sha256("\x00".join(parts).encode()).hexdigest()[:20]
    index = directory / f"idapbc_index_{raw}.json"
    try:
        data = json.loads(index.read_text())
        key, values = str(data["key"]), np.array([float.fromhex(v) for v in data["values"]], dtype=float)
        if re.fullmatch(r"[0-9a-f]{20}", key) and values.ndim == 1:
            return key, values
    except (OSError, ValueError, KeyError, TypeError):
        pass  # no index yet (or an unreadable one): lift, and write it
    lifted = program.lifted_design
    assert lifted is not None
    key, values = _key(program, common), lifted.values
    text = json.dumps({"key": key, "values": [float.hex(float(v)) for v in values]})
    try:
        atomic_write_bytes(index, lambda fh: fh.write(text.encode()))
    except OSError:
        pass  # a read-only cache: computed again next time
    return key, values


def load_program_module(program: ControllerProgram, matched: Sequence[sp.Expr] | None = None,
                        unmatched: Sequence[sp.Expr] | None = None,
                        directory: str | os.PathLike[str] | None = None) -> tuple[ModuleType, Path, np.ndarray]:
    """The generated module of ``program`` (written on first use, loaded from the cache after), its path and the
    design's lifted constant values."""
    folder = Path(directory) if directory is not None else cache_dir()
    key, values = _resolve(program, matched, unmatched, folder)
    name = f"idapbc_native_{key}"
    if name in sys.modules:
        mod = sys.modules[name]
        return mod, Path(mod.__file__ or ""), values
    path = folder / f"{name}.py"
    if not (path.is_file() and path.with_suffix(".ir").is_file()):
        source, ir = generate_module(program, matched, unmatched)
        blob = hashlib.sha256(source.encode()).digest() + marshal.dumps(ir)
        try:  # the IR first: a module file on disk always has its IR beside it
            atomic_write_bytes(path.with_suffix(".ir"), lambda fh: fh.write(blob))
            if not path.is_file():  # never rewrite an existing file: numba's cache index is keyed by its time stamp
                atomic_write_bytes(path, lambda fh: fh.write(source.encode()))
        except OSError:  # a read-only cache directory: a private one for this process
            import tempfile

            path = Path(tempfile.mkdtemp(prefix="idapbc-native-")) / f"{name}.py"
            path.with_suffix(".ir").write_bytes(blob)
            path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    _exec_header(module, path)
    sys.modules[name] = module
    return module, path, values


def load_module_ir(path: str | os.PathLike[str]) -> ModuleIR:
    """The statement IR of the generated module at ``path`` (written beside it, ``.ir``: the SHA-256 of the module's
    text, then the IR in :mod:`marshal`'s format), which the LLVM printer compiles; raises
    :class:`~idapbc.numeric.Unsupported` when it is missing or belongs to another text."""
    path = Path(path)
    try:
        blob = path.with_suffix(".ir").read_bytes()
        text = path.read_bytes()
    except OSError as exc:
        raise Unsupported(f"no statement IR beside {path.name}") from exc
    if blob[:32] != hashlib.sha256(text).digest():
        raise Unsupported(f"the statement IR beside {path.name} is not that of its text")
    try:
        data = marshal.loads(blob[32:])
    except (ValueError, EOFError, TypeError) as exc:
        raise Unsupported(f"unreadable statement IR beside {path.name}") from exc
    return {str(name): (list(args), list(body)) for name, (args, body) in data.items()}


_FUNCTIONS_LOCK = threading.Lock()


def _exec_header(module: ModuleType, path: Path) -> None:
    """The generated module's constants now (N, LAYOUT, ...), its Python functions at the first use of one.

    A compiled loop calls the machine code printed from the statement IR beside the text; the Python functions serve the reference
    route, ``evaluate`` and the numba fallback, so a loop that uses none of them does not pay for compiling them.
    """
    text = path.read_text()
    cut = text.find("\ndef ")
    exec(compile(text if cut < 0 else text[:cut], str(path), "exec"), module.__dict__)  # noqa: S102  (our own file)

    def __getattr__(name: str) -> Any:  # PEP 562: called for the names the header did not define
        if name.startswith("__"):
            raise AttributeError(name)
        d = module.__dict__
        with _FUNCTIONS_LOCK:
            if d.get("__getattr__") is __getattr__:
                exec(_code(path), d)  # noqa: S102  (our own generated file, compiled once and cached)
                d.pop("__getattr__", None)
        if name not in d:
            raise AttributeError(f"module {module.__name__!r} has no attribute {name!r}")
        return d[name]

    module.__getattr__ = __getattr__  # type: ignore[attr-defined]


def _code(path: Path) -> Any:
    """The compiled code of a generated module, cached beside it (marshal, checked against the source's digest):
    Python's own bytecode cache is off under ``PYTHONDONTWRITEBYTECODE``, and compiling a large model's module
    costs tens of milliseconds."""
    source = path.read_bytes()
    digest = hashlib.sha256(source).digest()
    cached = path.with_name(f"{path.stem}.{sys.implementation.cache_tag}.code")
    try:
        blob = cached.read_bytes()
        if blob[:32] == digest:
            return marshal.loads(blob[32:])
    except (OSError, ValueError, EOFError, TypeError):
        pass
    code = compile(source, str(path), "exec")
    try:
        atomic_write_bytes(cached, lambda fh: fh.write(digest + marshal.dumps(code)))
    except OSError:
        pass  # a read-only cache: compiled again next time
    return code


def controller_vector(program: ControllerProgram, lifted_values: np.ndarray) -> np.ndarray:
    """Run-time controller parameters: the model's, then the design's lifted constants."""
    return np.ascontiguousarray(np.concatenate([program.model.param_values(), lifted_values]), dtype=float)


def work_vector(module: ModuleType, program: ControllerProgram, thc: np.ndarray, thp: np.ndarray, lo: np.ndarray,
                hi: np.ndarray, saturate: bool, margin: float) -> np.ndarray:
    """The work vector of a run (:func:`layout`)."""
    off = module.LAYOUT
    m = program.model.m
    w = np.zeros(off["size"])
    w[off["sat"]] = 1.0 if saturate else 0.0
    w[off["margin"]] = float(margin)
    w[off["same"]] = float(np.array_equal(thp, thc[:thp.size]))
    w[off["lo"]:off["lo"] + m] = lo
    w[off["hi"]:off["hi"] + m] = hi
    w[off["thp"]:off["thp"] + thp.size] = thp
    w[off["thc"]:off["thc"] + thc.size] = thc
    lv = program.param_vector()
    w[off["law"]:off["law"] + lv.size] = lv
    return w


def py_distribute(w: np.ndarray, n: int, m: int, oG: int, of: int, olo: int, ohi: int, ouu: int, os_: int) -> None:
    """The tension distribution for the Python route, with the kernel's calling convention:
    :func:`idapbc.model.distribute_tensions`, which runs :func:`idapbc.model.distribute` (the function the kernel
    compiles) as Python on a compact copy of the entries it reads (the same bits)."""
    from idapbc.model import distribute_tensions

    G = np.asarray(w[oG:oG + n * m]).reshape(n, m)
    f = np.asarray(w[of:of + n])
    w[ouu:ouu + m] = distribute_tensions(G, f, w[olo:olo + m], w[ohi:ohi + m], float(w[W_MARGIN]))
