"""The one code generator: a controller program + its plant -> straight-line Python, cached on disk.

:func:`generate_source` prints a :class:`~idapbc.numeric.ControllerProgram`
and the plant (2.18) of its model as straight-line Python in functions with
fixed signatures over a work vector ``w`` (:func:`layout`):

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
``~/.cache/idapbc/native``); machine code is made from it by :mod:`idapbc.sim`.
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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import sympy as sp

from idapbc._io import atomic_write_bytes, cache_dir
from idapbc.expr import fingerprint
from idapbc.numeric._program import (
    ControllerProgram,
    LawContext,
    LawOutput,
    Printer,
    Straight,
    rename,
)

__all__ = ["StateLayout", "cache_dir", "controller_vector", "default_storage", "generate_source", "layout", "load_program_module", "py_distribute",
           "work_vector"]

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


def _ind(lines: Sequence[str], k: int = 1) -> list[str]:
    return ["    " * k + ln for ln in lines]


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
    """Shared symbols and loads of one generated module."""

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
        self.printer = Printer()
        self.state = ([f"q_{i} = x[{i}]" for i in range(n)] + [f"p_{i} = x[{n + i}]" for i in range(n)])
        box = program.z_box
        for j in range(self.nz):
            src = f"x[{2 * n + j}]"
            if box is not None and (np.isfinite(box[j, 0]) or np.isfinite(box[j, 1])):
                if np.isfinite(box[j, 0]):
                    src = f"max({src}, {float(box[j, 0])!r})"
                if np.isfinite(box[j, 1]):
                    src = f"min({src}, {float(box[j, 1])!r})"
            self.state.append(f"z_{j} = {src}")
        flat_names = []
        for name, value in program.params.items():
            dense = name in program.dense
            flat_names += [f"lp_{name}_{k}" if (dense or v != 0.0) else None
                           for k, v in enumerate(np.asarray(value).reshape(-1))]
        self.load_c = ([f"thc_{i} = w[{off['thc'] + i}]" for i in range(self.n_ctrl)]
                       + [f"{nm} = w[{off['law'] + k}]" for k, nm in enumerate(flat_names) if nm is not None])
        self.load_p = [f"thp_{i} = w[{off['thp'] + i}]" for i in range(self.n_plant)]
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

    def apply(self, prog: Straight, out: LawOutput, ctx: LawContext, printed: Sequence[str] | None = None) -> list[str]:
        """Law statements (``printed``: already printed), then the applied input (distribution, saturation) into w
        and ``ua_a``, then ``zd_j``."""
        pr, off, n, m = self.printer, self.off, self.n, self.m
        lines = list(prog.lines(pr) if printed is None else printed)
        if out.force is not None:  # f = G u, distributed over the m > n inputs (written to w[uu])
            G = out.shared.get("G")
            if G is None:
                G = ctx.terms()["G"]
            for i in range(n):
                for a in range(m):
                    lines.append(f"w[{off['G'] + i * m + a}] = {pr.doprint(G[i, a])}")
                lines.append(f"w[{off['f'] + i}] = {pr.doprint(out.force[i])}")
            lines.append(f"dist(w, {n}, {m}, {off['G']}, {off['f']}, {off['lo']}, {off['hi']}, {off['uu']}, "
                         f"{off['scratch']})")
            uu = [f"w[{off['uu'] + a}]" for a in range(m)]
        else:
            assert out.u is not None
            uu = [pr.doprint(e) for e in out.u]
        lines.append("sat = w[1] != 0.0")
        for a in range(m):
            lines += [f"ua = {uu[a]}", f"w[{off['uu'] + a}] = ua", "if sat:",
                      f"    ua = min(max(ua, w[{off['lo'] + a}]), w[{off['hi'] + a}])", f"w[{off['u'] + a}] = ua",
                      f"ua_{a} = ua"]
        lines += self.zdot_lines(out)
        return lines

    def zdot_lines(self, out: LawOutput) -> list[str]:
        pr, box, n = self.printer, self.program.z_box, self.n
        lines = []
        for j in range(self.nz):
            lines.append(f"zd_{j} = {pr.doprint(out.zdot[j])}")
            if box is not None:  # projection: at the boundary, a rate pointing outward is zeroed
                if np.isfinite(box[j, 0]):
                    lines += [f"if x[{2 * n + j}] <= {float(box[j, 0])!r} and zd_{j} < 0.0:", f"    zd_{j} = 0.0"]
                if np.isfinite(box[j, 1]):
                    lines += [f"if x[{2 * n + j}] >= {float(box[j, 1])!r} and zd_{j} > 0.0:", f"    zd_{j} = 0.0"]
        return lines

    def disturbances(self) -> list[str]:
        pr, t = self.printer, sp.Symbol("t")
        out = []
        if self.matched is not None:
            out += [f"dm_{a} = {pr.doprint(sp.sympify(e).xreplace({s: t for s in sp.sympify(e).free_symbols}))}"
                    for a, e in enumerate(self.matched)]
        if self.unmatched is not None:
            out += [f"df_{i} = {pr.doprint(sp.sympify(e).xreplace({s: t for s in sp.sympify(e).free_symbols}))}"
                    for i, e in enumerate(self.unmatched)]
        return out

    def measure(self) -> list[str]:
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
        pr = self.printer
        body = [*prog.lines(pr), *(f"phv_{i} = {pr.doprint(ph[i])}" for i in range(n)),
                *(f"p_{i} = phv_{i}" for i in range(n))]
        return [f"if w[{self.off['same']}] == 0.0:", *_ind(body)]

    def plant(self) -> tuple[list[str], dict[str, Any], list[sp.Expr], list[sp.Expr]]:
        """The plant's statements (parameters thp), its terms, v and the momentum rate."""
        n, m = self.n, self.m
        pp = Straight("r_")
        ctx = LawContext(self.program, pp, self.sub_p, self.qs, self.ps, self.zs, self.tsym)  # the plant's parameters
        T = ctx.terms(with_design=False)
        P = {"gV": list(T["gV"]), "G": T["G"], "R": T["R"]}
        v, gH = ctx.velocity(), ctx.grad_H()
        lines = pp.lines(self.printer)
        ua = [sp.Symbol(f"ua_{a}") for a in range(m)]
        ins = [ua[a] + (sp.Symbol(f"dm_{a}") if self.matched is not None else 0) for a in range(m)]
        pdot = [-gH[i] - sum(P["R"][i, j] * v[j] for j in range(n)) + sum(P["G"][i, a] * ins[a] for a in range(m))
                + (sp.Symbol(f"df_{i}") if self.unmatched is not None else 0) for i in range(n)]
        return lines, {"G": P["G"], "R": P["R"], "v": v, "gH": gH}, v, pdot

    def outputs(self, v: Sequence[sp.Expr], pdot: Sequence[sp.Expr]) -> list[str]:
        pr, n = self.printer, self.n
        return ([f"dx[{i}] = {pr.doprint(v[i])}" for i in range(n)]
                + [f"dx[{n + i}] = {pr.doprint(pdot[i])}" for i in range(n)]
                + [f"dx[{2 * n + j}] = zd_{j}" for j in range(self.nz)])


def _reads_plant(expr: Sequence[Any]) -> bool:
    """Whether a storage function reads the plant's parameters (``thp_k``, :meth:`LawContext.plant_param`)."""
    return any(s.name.startswith("thp_") for e in expr for s in sp.sympify(e).free_symbols)


def _alias(gen: _Gen, plant_terms: Mapping[str, Any], shared: Mapping[str, Any]) -> list[str] | None:
    """Plant terms bound to the law's values (the plant has the controller's parameters), or None when the law does
    not share all of them."""
    if not all(k in shared for k in ("G", "R", "v", "gH")):
        return None
    out = []
    for key in ("G", "R", "v", "gH"):
        for pv, cv in zip(list(plant_terms[key]), list(shared[key]), strict=True):
            if isinstance(pv, sp.Symbol) and pv != cv:
                out.append(f"{pv} = {gen.printer.doprint(cv)}")
            elif not isinstance(pv, sp.Symbol) and sp.sympify(pv) != sp.sympify(cv):
                return None  # a structural entry that differs: the plant computes its own
    return out


_STATE_CALL = re.compile(r"math\.(\w+)\(([qpz]_\d+)\)")
_ASSIGNED = re.compile(r"^\s*([qpz]_\d+) = ")


def _shared_calls(lines: Sequence[str]) -> list[str]:
    """``lines`` with each ``math.f(q_i)`` (of a state variable) that occurs on several lines computed once, first.

    The general right-hand side computes the law's terms and the plant's in separate branches (the plant has its
    own parameters), so the same ``cos(q_i)`` appears in both and LLVM cannot merge them; hoisted, it is computed
    once (the same call: the same value).
    """
    count: dict[tuple[str, str], int] = {}
    assigned = {mt.group(1) for ln in lines for mt in [_ASSIGNED.match(ln)] if mt}  # (p^ replaces p in the law)
    for ln in lines:
        for key in set(_STATE_CALL.findall(ln)):
            count[key] = count.get(key, 0) + 1
    shared = sorted(k for k, c in count.items() if c > 1 and k[1] not in assigned)
    if not shared:
        return list(lines)
    names = {k: f"sc_{k[0]}_{k[1]}" for k in shared}
    out = [f"{names[k]} = math.{k[0]}({k[1]})" for k in shared]
    for ln in lines:
        out.append(_STATE_CALL.sub(lambda mt: names.get((mt.group(1), mt.group(2)), mt.group(0)), ln))
    return out


def generate_source(program: ControllerProgram, matched: Sequence[sp.Expr] | None = None,
                    unmatched: Sequence[sp.Expr] | None = None) -> str:
    """Python source of the closed loop of ``program`` and its model's plant (see the module docstring)."""
    g = _Gen(program, matched, unmatched)
    n, m, off, pr = g.n, g.m, g.off, g.printer
    # storage: observe(x, w, dist)
    sp_ = Straight("h_")
    sctx = LawContext(program, sp_, g.sub_c, g.qs, g.ps, g.zs, g.tsym)
    hd = (program.storage or default_storage)(sctx)
    hd_sym = sp_.let(hd, "H")
    observe = ["def _observe(x, w, dist):",
               *_ind(g.state + g.load_c + (g.load_p if _reads_plant([hd, *(e for _, e in sp_.statements)]) else []) + sp_.lines(pr)
                     + [f"return {pr.doprint(sp.sympify(hd_sym))}"]), "", ""]
    # the law
    pk, out, ctx = g.law("k_")
    statements = pk.lines(pr)  # printed once: the law's statements serve _rhs, _law, _monitors, _switch, _jump
    law_lines = g.apply(pk, out, ctx, statements)
    plant_lines, plant_terms, v, pdot = g.plant()
    alias = _alias(g, plant_terms, out.shared)
    dist = g.disturbances()
    tail = [*_ind(dist), *_ind(g.outputs(v, pdot)), "", ""]
    lean_plant = alias if alias is not None else g.load_p + plant_lines
    rhs = ["def _rhs(t, x, w, dx, dist):", *_ind(g.state + g.load_c + law_lines + lean_plant), *tail]
    held = [f"ua_{a} = w[{off['uheld'] + a}]" for a in range(m)] + [f"w[{off['u'] + a}] = ua_{a}" for a in range(m)]
    measure = g.measure()  # plant parameters that differ: the law sees p^ (restored to the true p for the plant)
    restore = [f"if w[{off['same']}] == 0.0:", *_ind([f"p_{i} = x[{n + i}]" for i in range(n)])] if measure else []
    if g.nz:  # the controller state runs on: the law is evaluated for z' also while the input is held
        body_full = g.load_c + measure + law_lines + restore + ["if held:", *_ind(held)]
    else:
        body_full = ["if held:", *_ind(held), "else:", *_ind(g.load_c + measure + law_lines + restore)]
    same = [f"same = (not held) and w[{off['same']}] != 0.0"]
    if alias is not None:  # the law's terms serve the plant when its parameters are the controller's
        plant_full = [*same, "if same:", *_ind(alias or ["pass"]), "else:", *_ind(plant_lines or ["pass"])]
    else:
        plant_full = plant_lines
    rhs_full = ["def _rhs_full(t, x, w, dx, dist):",
                *_ind(g.state + _shared_calls(g.load_p + ["held = w[0] != 0.0"] + body_full + plant_full)), *tail]
    law_fn = ["def _law(t, x, w, dx, dist):", *_ind(g.state + g.load_c + law_lines
                                                    + [f"dx[{2 * n + j}] = zd_{j}" for j in range(g.nz)]
                                                    + ["return"]), "", ""]
    # the monitors, the switch margins and the jumps are values of the same emission of the law (its statements,
    # printed once, then their own expressions): each function computes them from the state as the law does
    mon_lines = ["pass"]
    if program.monitors:
        missing = sorted(set(program.monitors) - set(out.monitors))
        if missing:
            raise ValueError(f"law {program.law!r} declares monitors {missing} it does not compute")
        mon_lines = [*statements, *(f"out[{k}] = {pr.doprint(out.monitors[name])}"
                                    for k, name in enumerate(program.monitors))]
    sw_lines, jump_lines = ["pass"], ["pass"]
    if program.switches:
        if len(out.switches) != program.switches:
            raise ValueError(f"law {program.law!r} declares {program.switches} switches, returned {len(out.switches)}")
        sw_lines = [*statements, *(f"out[{k}] = {pr.doprint(sw.margin)}" for k, sw in enumerate(out.switches))]
        jump_lines = list(statements)
        news = []
        for k, sw in enumerate(out.switches):
            for j, value in sorted(sw.jump.items()):
                if not 0 <= j < g.nz:
                    raise ValueError(f"law {program.law!r}: switch {k} sets z[{j}], the law has {g.nz} states")
                jump_lines.append(f"zj_{k}_{j} = {pr.doprint(value)}")
                news.append((k, j))
        for k, j in news:  # every new value is computed from the state before the switch
            jump_lines += [f"if flags[{k}] != 0.0:", f"    x[{2 * n + j}] = zj_{k}_{j}"]
    seen = g.load_p + measure if (measure and program.switches) else []  # the native loop's w carries the plant's
    switch_fn = ["def _switch(t, x, w, out):", *_ind(g.state + g.load_c + seen + sw_lines + ["return"]), "", ""]
    jump_fn = ["def _jump(t, x, w, flags):", *_ind(g.state + g.load_c + seen + jump_lines + ["return"]), "", ""]
    monitors = ["def _monitors(t, x, w, out, dist):", *_ind(g.state + g.load_c + mon_lines + ["return"]), "", ""]
    lens = g.model.outputs.get("cable_lengths")
    nl = 0 if lens is None else len(lens)
    pl = Straight("l_")
    lv = pl.exprs([rename(e, g.sub_p) for e in (lens or [])], "o")
    lenf = ["def _lengths(x, w, out):",
            *_ind(g.state + g.load_p + pl.lines(pr) + [f"out[{i}] = {pr.doprint(lv[i])}" for i in range(nl)]
                  + ["return"]), "", ""]
    head = [
        "# generated by idapbc.numeric._codegen: do not edit (the file name is the hash of this text)",
        "import math", "", "",
        f"N = {n}", f"NM = {m}", f"NZ = {g.nz}", f"NL = {nl}", f"NMON = {len(program.monitors)}", f"NSW = {program.switches}",
        f"LAW = {program.law!r}",
        f"HAS_MATCHED = {matched is not None}", f"HAS_UNMATCHED = {unmatched is not None}",
        f"LAYOUT = {off!r}", "", "",
    ]
    return "\n".join(head + observe + rhs + rhs_full + law_fn + monitors + switch_fn + jump_fn + lenf)


_GENERATOR_SOURCE = Path(__file__).read_text() + Path(__file__).with_name("_program.py").read_text()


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
    if not path.is_file():  # never rewrite an existing file: numba's cache index is keyed by its time stamp
        source = generate_source(program, matched, unmatched)
        try:
            atomic_write_bytes(path, lambda fh: fh.write(source.encode()))
        except OSError:  # a read-only cache directory: a private one for this process
            import tempfile

            path = Path(tempfile.mkdtemp(prefix="idapbc-native-")) / f"{name}.py"
            path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    _exec_header(module, path)
    sys.modules[name] = module
    return module, path, values


_FUNCTIONS_LOCK = threading.Lock()


def _exec_header(module: ModuleType, path: Path) -> None:
    """The generated module's constants now (N, LAYOUT, ...), its Python functions at the first use of one.

    A compiled loop calls the machine code translated from the text; the Python functions serve the reference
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
    """The tension distribution for the Python route, with the kernel's calling convention
    (:func:`idapbc.model.distribute_tensions`, the algorithm the kernel compiles)."""
    from idapbc.model import distribute_tensions

    G = np.asarray(w[oG:oG + n * m]).reshape(n, m)
    f = np.asarray(w[of:of + n])
    w[ouu:ouu + m] = distribute_tensions(G, f, w[olo:olo + m], w[ohi:ohi + m], float(w[W_MARGIN]))
