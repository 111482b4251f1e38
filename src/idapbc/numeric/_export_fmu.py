"""FMU export: the C export of a law (:func:`~idapbc.numeric.generate_c`) wrapped as an FMI 2.0 Co-Simulation FMU.

:func:`generate_fmu` returns the text files of the FMU (``modelDescription.xml`` and ``sources/``); the caller
compiles ``sources/idapbc_fmu.c`` (one translation unit: it includes the others) into
``binaries/<platform>/<modelIdentifier>.so`` and zips them (:func:`idapbc.interop.export_fmu`).

* ``sources/idapbc_law.h``, ``sources/idapbc_law.c``: the output of :func:`generate_c` for the same program and
  bounds, with one change: the baked arrays that hold the law's parameters and the input bounds
  (``idapbc_law_params``, ``idapbc_lower``, ``idapbc_upper``) are declared ``static double`` instead of
  ``static const double``, so the FMU can set them from its FMI parameters (:func:`tunable_c`; every statement
  is the C export's, byte for byte).
* ``sources/idapbc_plant.c`` (closed loop only): the plant (2.18) of the model, ``q' = M^-1 p``,
  ``p' = -dH/dq - R q' + G (u + d(t)) + f(t)``, with the plant's parameters as an argument, and what the
  controller measures when they differ from the controller's, ``p^ = M(q; controller) q'`` (as the simulation).
* ``sources/idapbc_fmu.c``: the FMI 2.0 C API (the declarations of the standard's ``fmi2TypesPlatform.h`` and
  ``fmi2FunctionTypes.h`` that it needs are written in the file; nothing else is included but libc and libm).

Variables (value references in this order): the coordinates ``q`` and momenta ``p_<q>`` (inputs of the
controller FMU; outputs of the closed loop, their start values the scenario's q0, p0), the controller state
``z`` (locals), the applied inputs ``u`` (outputs: saturated, tensions distributed, as ``Controller.evaluate``),
then the parameters: the law's parameter entries the C reads (``Kv[0][0]``, ...), the input bounds
(``T1.lower``, ``T1.upper``), in the closed loop the plant's model parameters (``plant.m``, ...), and
``rk4_h_max``, the largest step of the fixed-step classical Runge-Kutta method (RK4, global error O(h^4)) that
``fmi2DoStep`` integrates with (the controller state z with the inputs held over the step; the closed loop's
q, p, z), in ``ceil(step / rk4_h_max)`` equal substeps.
"""

from __future__ import annotations

import hashlib
import re
import uuid
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from idapbc.numeric._codegen import _Gen
from idapbc.numeric._export_c import C_FILES, CPrinter, _c_double, _comment, _live, generate_c
from idapbc.numeric._program import ControllerProgram, LawContext, Straight, rename

__all__ = ["FMU_GLUE", "TUNABLE_ARRAYS", "FMUVariable", "PlantSetup", "generate_fmu", "model_identifier", "tunable_c"]

FMU_GLUE = "idapbc_fmu.c"
PLANT_FILE = "idapbc_plant.c"
TUNABLE_ARRAYS = ("idapbc_law_params", "idapbc_lower", "idapbc_upper")
DEFAULT_H_MAX = 1e-3


@dataclass(frozen=True)
class FMUVariable:
    """One FMI ScalarVariable (all are Real): name, value reference, causality, variability, initial, start."""

    name: str
    vr: int
    causality: str
    variability: str
    initial: str | None
    start: float | None
    description: str


@dataclass(frozen=True)
class PlantSetup:
    """What the closed-loop FMU integrates besides the law: the plant's parameter values (the model's order),
    the initial state, the disturbances (matched: m formulas in t, unmatched: n, or None)."""

    theta: np.ndarray
    q0: np.ndarray
    p0: np.ndarray
    matched: Sequence[sp.Expr] | None = None
    unmatched: Sequence[sp.Expr] | None = None


def tunable_c(source: str, names: Sequence[str] = TUNABLE_ARRAYS) -> str:
    """``source`` (an ``idapbc_law.c`` of :func:`generate_c`) with the baked arrays ``names`` that it declares made
    writable (``static const double NAME[`` -> ``static double NAME[``); ``ValueError`` if one is declared twice."""
    out = source
    for name in names:
        decl = f"static const double {name}["
        count = out.count(decl)
        if count > 1:
            raise ValueError(f"the generated C declares {name} {count} times")
        out = out.replace(decl, f"static double {name}[")
    return out


def _declared(source: str, name: str) -> bool:
    return f"static double {name}[" in source


def _law_labels(program: ControllerProgram) -> list[str]:
    """Names of the flat law parameter vector's entries, ``Kv[0][1]`` (the C export's comments)."""
    labels = []
    for name, value in program.params.items():
        arr = np.asarray(value, dtype=float)
        for idx in np.ndindex(arr.shape if arr.ndim else (1,)):
            labels.append(f"{name}[{']['.join(str(i) for i in idx)}]")
    return labels


def _plant_c(program: ControllerProgram, setup: PlantSetup, ctrl_theta: np.ndarray) -> str:
    """``idapbc_plant.c``: the plant's rates and the measurement p^ (see the module docstring)."""
    g = _Gen(program, None, None)
    model = program.model
    n, m = g.n, g.m
    pr = CPrinter()
    pp = Straight("r_")
    ctx = LawContext(program, pp, g.sub_p, g.qs, g.ps, g.zs, g.tsym)  # the plant's parameters thp_*
    T = ctx.terms(with_design=False)
    v, gH = ctx.velocity(), ctx.grad_H()
    G, R = T["G"], T["R"]
    ua = [sp.Symbol(f"ua_{a}", real=True) for a in range(m)]

    def in_t(e: Any) -> sp.Expr:
        e = sp.sympify(e)
        return e.xreplace({s: g.tsym for s in e.free_symbols})

    dm = [in_t(e) for e in setup.matched] if setup.matched is not None else [sp.Integer(0)] * m
    df = [in_t(e) for e in setup.unmatched] if setup.unmatched is not None else [sp.Integer(0)] * n
    ins = [ua[a] + dm[a] for a in range(m)]
    pdot = [-gH[i] - sum(R[i, j] * v[j] for j in range(n)) + sum(G[i, a] * ins[a] for a in range(m)) + df[i]
            for i in range(n)]
    roots = [*v, *pdot]
    thp = [sp.Symbol(f"thp_{i}", real=True) for i in range(len(model.parameter_symbols))]

    thc = [sp.Symbol(f"thc_{i}", real=True) for i in range(len(model.parameter_symbols))]

    def loads(statements: Sequence[tuple[sp.Symbol, sp.Expr]], outs: Sequence[Any]) -> list[str]:
        live = _live(statements, outs)
        used: set[sp.Basic] = set()
        for e in [*outs, *(e for _, e in live)]:
            used |= sp.sympify(e).free_symbols
        lines = [f"    const double {s} = q[{i}];" for i, s in enumerate(g.qs) if s in used]
        lines += [f"    const double {s} = p[{i}];" for i, s in enumerate(g.ps) if s in used]
        lines += [f"    const double {s} = theta[{i}];" for i, s in enumerate(thp) if s in used]
        lines += [f"    const double {s} = idapbc_ctrl_model[{i}];" for i, s in enumerate(thc) if s in used]
        lines += [f"    const double ua_{a} = u[{a}];" for a in range(m) if ua[a] in used]
        missing = sorted(str(s) for s in used - {g.tsym, *g.qs, *g.ps, *thp, *thc, *ua, *(s for s, _ in live)})
        if missing:
            raise ValueError(f"model {model.name!r}: the plant uses symbols with no value in C: {missing}")
        return lines + [f"    const double {pr.text(s)} = {pr.text(e)};" for s, e in live]

    body = loads(pp.statements, roots)
    body += [f"    qdot[{i}] = {pr.text(v[i])};" for i in range(n)]
    body += [f"    pdot[{i}] = {pr.text(pdot[i])};" for i in range(n)]
    M = sp.Matrix(model.M)
    measured = any(s in M.free_symbols for s in model.parameter_symbols)
    names = [str(s) for s in model.parameter_symbols]
    src = ["/* generated by idapbc (idapbc export --lang fmu --closed-loop): do not edit.",
           f" * the plant (2.18) of model {_comment(model.name)!s}: q' = M^-1 p, p' = -dH/dq - R q' + G (u + d(t)) + f(t)",
           " */", "",
           "/* q' and p' at time t, state (q, p), applied input u; theta: the plant's parameters "
           f"({_comment(', '.join(names) or '(none)')}) */",
           "static void idapbc_plant(double t, const double *q, const double *p, const double *u, const double *theta,",
           "                         double *qdot, double *pdot)",
           "{", "    (void)t;", "    (void)q;", "    (void)p;", "    (void)u;", "    (void)theta;", *body, "}", ""]
    thc_vals = np.asarray(ctrl_theta, dtype=float)[:len(names)]
    rows = [f"    {_c_double(x)},  /* {_comment(nm)} */" for x, nm in zip(thc_vals, names, strict=True)]
    src += ["/* the controller's model parameters (the law's beliefs) */",
            f"static const double idapbc_ctrl_model[{max(1, len(names))}] = {{", *(rows or ["    0.0,"]), "};", ""]
    src += ["/* 1 when the plant's parameters theta are the controller's (then the law measures p itself) */",
            "static int idapbc_same_params(const double *theta)", "{", "    int i;",
            f"    for (i = 0; i < {len(names)}; ++i)", "        if (theta[i] != idapbc_ctrl_model[i])",
            "            return 0;", "    return 1;", "}", ""]
    src += ["/* what the controller measures: p^ = M(q; controller) M(q; plant)^-1 p */",
            "static void idapbc_measure(const double *q, const double *p, const double *theta, double *ph)", "{",
            "    (void)q;", "    (void)theta;"]
    if measured:
        ms = Straight("ms_")
        Mp = sp.Matrix(n, n, ms.exprs([rename(e, g.sub_p) for e in M], "Mp"))
        vv = ms.chol_solve(Mp, g.ps)
        Mc = sp.Matrix(n, n, ms.exprs([rename(e, g.sub_c) for e in M], "Mc"))
        ph = [sum(Mc[i, j] * vv[j] for j in range(n)) for i in range(n)]
        src += [*loads(ms.statements, ph), *(f"    ph[{i}] = {pr.text(ph[i])};" for i in range(n))]
    else:  # M does not depend on the parameters: p^ = p
        src += [f"    ph[{i}] = p[{i}];" for i in range(n)]
    src += ["}", ""]
    return "\n".join(src)


def _variables(program: ControllerProgram, lo: np.ndarray, hi: np.ndarray, law_used: Sequence[int],
               bounds_used: tuple[bool, bool], setup: PlantSetup | None, h_max: float) -> list[FMUVariable]:
    model = program.model
    n, m, nz = model.n, model.m, program.nz
    qn = list(model.coordinate_names)
    closed = setup is not None
    out: list[FMUVariable] = []

    def add(name: str, causality: str, variability: str, initial: str | None, start: float | None, text: str) -> None:
        out.append(FMUVariable(name, len(out), causality, variability, initial, start, text))

    q0 = setup.q0 if setup is not None else np.asarray(program.target, dtype=float)
    p0 = setup.p0 if setup is not None else np.zeros(n)
    for i, c in enumerate(qn):
        if closed:
            add(c, "output", "continuous", "exact", float(q0[i]), f"coordinate {c} (start: the scenario's q0)")
        else:
            add(c, "input", "continuous", None, float(q0[i]), f"measured coordinate {c} (start: the target q*)")
    for i, c in enumerate(qn):
        if closed:
            add(f"p_{c}", "output", "continuous", "exact", float(p0[i]), f"momentum conjugate to {c} (start: p0)")
        else:
            add(f"p_{c}", "input", "continuous", None, 0.0, f"momentum conjugate to {c} (p = M(q) q')")
    for j, zn in enumerate(program.z_names):
        add(zn, "local", "continuous", "exact", float(program.z0[j]), f"controller state {zn} (start: z0)")
    for un in model.input_names:
        add(un, "output", "continuous", "calculated", None, f"applied input {un} (saturated to the bounds"
            + (", tensions distributed" if m > n else "") + ")")
    labels = _law_labels(program)
    values = program.param_vector()
    for k in law_used:
        add(labels[k], "parameter", "tunable", "exact", float(values[k]), f"law {program.law!r} parameter {labels[k]}")
    for which, arr, used in (("lower", lo, bounds_used[0]), ("upper", hi, bounds_used[1])):
        if used:
            for a, un in enumerate(model.input_names):
                add(f"{un}.{which}", "parameter", "tunable", "exact", float(arr[a]), f"{which} bound of input {un}")
    if setup is not None:
        for i, s in enumerate(model.parameter_symbols):
            add(f"plant.{s}", "parameter", "fixed", "exact", float(setup.theta[i]), f"the plant's model parameter {s}")
    if closed or nz:
        add("rk4_h_max", "parameter", "fixed", "exact", float(h_max),
            "largest substep of fmi2DoStep's fixed-step RK4 (classical Runge-Kutta, global error O(h^4))")
    names = [v.name for v in out]
    dup = sorted({x for x in names if names.count(x) > 1})
    if dup:
        raise ValueError(f"model {model.name!r}: FMI variable names {dup} are used twice (coordinates, inputs and "
                         "controller states must have distinct names)")
    return out


def _model_description(variables: Sequence[FMUVariable], *, model_name: str, identifier: str, guid: str,
                       description: str, version: str, t_final: float, step: float) -> str:
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": model_name, "guid": guid, "description": description,
        "generationTool": f"idapbc {version}", "variableNamingConvention": "flat", "numberOfEventIndicators": "0"})
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": identifier, "canHandleVariableCommunicationStepSize": "true",
        "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "false",
        "canSerializeFMUstate": "false", "providesDirectionalDerivative": "false"})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": repr(float(t_final)),
                                              "stepSize": repr(float(step))})
    mv = ET.SubElement(root, "ModelVariables")
    for v in variables:
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial is not None:
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        ET.SubElement(sv, "Real", {} if v.start is None else {"start": repr(float(v.start))})
    ms = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(ms, "Outputs")
    initial = []
    for k, v in enumerate(variables, start=1):  # indices are 1-based, in ModelVariables order
        if v.causality == "output":
            ET.SubElement(outputs, "Unknown", {"index": str(k)})
            if v.initial == "calculated":
                initial.append(k)
    if initial:
        iu = ET.SubElement(ms, "InitialUnknowns")
        for k in initial:
            ET.SubElement(iu, "Unknown", {"index": str(k)})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def generate_fmu(program: ControllerProgram, lower: Sequence[float], upper: Sequence[float], *, identifier: str,
                 saturate: bool = True, margin: float = 1.0, title: str = "", setup: PlantSetup | None = None,
                 t_final: float = 20.0, step: float = 0.01, h_max: float = DEFAULT_H_MAX,
                 version: str = "") -> tuple[dict[str, str], list[FMUVariable]]:
    """The text files of an FMI 2.0 Co-Simulation FMU of a law (the controller) or, with ``setup``, of the closed
    loop (module docstring), and its variables.

    Parameters
    ----------
    program, lower, upper, saturate, margin, title : as :func:`~idapbc.numeric.generate_c`
    identifier : the modelIdentifier (a C identifier: the binary is ``<identifier>.so``)
    setup : PlantSetup, optional
        The plant of the closed loop; without it the FMU is the controller alone.
    t_final, step : the DefaultExperiment's stop time and communication step
    h_max : the default of the parameter ``rk4_h_max``
    version : idapbc's version, for ``generationTool``

    Returns
    -------
    (files, variables)
        ``{"modelDescription.xml": ..., "sources/idapbc_law.h": ..., ...}`` and the :class:`FMUVariable` list.
    """
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", identifier):
        raise ValueError(f"modelIdentifier {identifier!r} is not a C identifier")
    if setup is not None and program.switches:
        raise ValueError(f"law {program.law!r} switches modes at located events; the closed-loop FMU's fixed-step "
                         "integrator does not locate events (export the controller alone, without --closed-loop)")
    if not h_max > 0.0:
        raise ValueError(f"rk4_h_max must be positive, got {h_max}")
    model = program.model
    n, m, nz = model.n, model.m, program.nz
    lo = np.asarray(lower, dtype=float).reshape(-1)
    hi = np.asarray(upper, dtype=float).reshape(-1)
    texts = generate_c(program, lo, hi, saturate=saturate, margin=margin, title=title)
    law_c = tunable_c(texts[C_FILES[1]])
    law_used = sorted({int(k) for k in re.findall(r"idapbc_law_params\[(\d+)\];", law_c)})
    bounds_used = (_declared(law_c, "idapbc_lower"), _declared(law_c, "idapbc_upper"))
    variables = _variables(program, lo, hi, law_used, bounds_used, setup, h_max)
    vr = {v.name: v.vr for v in variables}
    files = {f"sources/{C_FILES[0]}": texts[C_FILES[0]], f"sources/{C_FILES[1]}": law_c}
    design = program.lifted_design
    from idapbc.numeric._codegen import controller_vector

    thc = controller_vector(program, np.zeros(0) if design is None else design.values)
    if setup is not None:
        files[f"sources/{PLANT_FILE}"] = _plant_c(program, setup, thc)
    u0 = vr[model.input_names[0]]
    loads = []
    for k in law_used:
        loads.append(f"    idapbc_law_params[{k}] = r[{vr[_law_labels(program)[k]]}];")
    for which, arr_name, used in (("lower", "idapbc_lower", bounds_used[0]), ("upper", "idapbc_upper", bounds_used[1])):
        if used:
            loads += [f"    {arr_name}[{a}] = r[{vr[f'{un}.{which}']}];" for a, un in enumerate(model.input_names)]
    glue_head = [f'#include "{C_FILES[1]}"', *([f'#include "{PLANT_FILE}"'] if setup is not None else [])]
    content = hashlib.sha256("\0".join([identifier, *files.values(), *map(repr, variables)]).encode()).digest()
    guid = "{" + str(uuid.UUID(bytes=content[:16], version=5)) + "}"
    glue = _glue(identifier=identifier, guid=guid, n=n, m=m, nz=nz, nvr=len(variables), u0=u0,
                 starts=[v.start for v in variables], labels=[v.name for v in variables], loads=loads,
                 includes=glue_head, closed=setup is not None,
                 thp0=vr[f"plant.{model.parameter_symbols[0]}"] if setup is not None and model.parameter_symbols else None,
                 h_vr=vr.get("rk4_h_max"))
    files[f"sources/{FMU_GLUE}"] = glue
    desc = (("closed loop (plant + law) of " if setup is not None else "controller of ") + (title or model.name)
            + f": law {program.law!r}")
    files["modelDescription.xml"] = _model_description(variables, model_name=identifier, identifier=identifier,
                                                       guid=guid, description=desc, version=version,
                                                       t_final=t_final, step=step)
    return files, variables


def _glue(*, identifier: str, guid: str, n: int, m: int, nz: int, nvr: int, u0: int, starts: Sequence[float | None],
          labels: Sequence[str], loads: Sequence[str], includes: Sequence[str], closed: bool, thp0: int | None,
          h_vr: int | None) -> str:
    """``idapbc_fmu.c``: the FMI 2.0 Co-Simulation API over the law (and plant)."""
    nx = 2 * n + nz if closed else nz  # the state fmi2DoStep integrates: (q, p, z) at r[0..], or z at r[2n..]
    x0 = 0 if closed else 2 * n
    rows = [f"    {_c_double(0.0 if s is None else s)},  /* {vr}: {_comment(lab)} */"
            for vr, (s, lab) in enumerate(zip(starts, labels, strict=True))]
    zd_arg = "dx + 2 * IDAPBC_NQ" if (closed and nz) else ("dx" if nz else "NULL")
    c: list[str] = [
        f"/* generated by idapbc (idapbc export --lang fmu{' --closed-loop' if closed else ''}): do not edit.",
        f" * FMI 2.0 Co-Simulation wrapper of {'the closed loop (plant + law)' if closed else 'the law'}"
        f" {_comment(identifier)}; compile this file alone (it includes the others):",
        " *     cc -std=c99 -O2 -fPIC -shared idapbc_fmu.c -o <modelIdentifier>.so -lm",
        " */",
        *includes, "",
        "#include <math.h>", "#include <stddef.h>", "#include <stdlib.h>", "#include <string.h>", "",
        "/* --- the FMI 2.0 types and callbacks this file needs (fmi2TypesPlatform.h, fmi2FunctionTypes.h) --- */",
        "typedef void *fmi2Component;", "typedef void *fmi2ComponentEnvironment;", "typedef void *fmi2FMUstate;",
        "typedef unsigned int fmi2ValueReference;", "typedef double fmi2Real;", "typedef int fmi2Integer;",
        "typedef int fmi2Boolean;", "typedef char fmi2Char;", "typedef const fmi2Char *fmi2String;",
        "typedef char fmi2Byte;", "#define fmi2True 1", "#define fmi2False 0", "",
        "typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;",
        "typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;",
        "typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;",
        "typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);",
        "typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);",
        "typedef void (*fmi2CallbackFreeMemory)(void *);",
        "typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);",
        "typedef struct {", "    const fmi2CallbackLogger logger;", "    const fmi2CallbackAllocateMemory allocateMemory;",
        "    const fmi2CallbackFreeMemory freeMemory;", "    const fmi2StepFinished stepFinished;",
        "    const fmi2ComponentEnvironment componentEnvironment;", "} fmi2CallbackFunctions;", "",
        "#if defined(_WIN32)", "#define FMI2_EXPORT __declspec(dllexport)", "#else",
        '#define FMI2_EXPORT __attribute__((visibility("default")))', "#endif", "",
        f'#define FMU_GUID "{guid}"',
        f"#define FMU_NVR {nvr}  /* real variables, by value reference */",
        f"#define FMU_VR_U {u0}  /* the first applied input */",
        "",
        "/* every variable's start value (value reference: name) */",
        "static const double fmu_start[FMU_NVR] = {", *rows, "};", "",
        "typedef struct {",
        "    fmi2CallbackLogger logger;", "    fmi2ComponentEnvironment env;", "    char *name;",
        "    double time;", "    double r[FMU_NVR];", "} Instance;", "",
        "static void fmu_log(Instance *c, fmi2Status status, const char *message)", "{",
        "    if (c->logger)",
        '        c->logger(c->env, c->name, status, status == fmi2OK ? "logAll" : "logStatusError", "%s", message);',
        "}", "",
        "/* the instance's parameters into the law's arrays (instances share them: calls are not thread-safe) */",
        "static void fmu_load(const double *r)", "{", "    (void)r;", *loads, "}", "",
    ]
    if closed:
        c += [
            "/* u at time t and closed-loop state x = (q, p, z): the law sees q and what it measures of p */",
            "static void fmu_law(const Instance *c, double t, const double *x, double *u, double *zdot)", "{",
            f"    const double *theta = {'c->r + ' + str(thp0) if thp0 is not None else 'fmu_start'};",
            "    double ph[IDAPBC_NQ];", "    const double *p = x + IDAPBC_NQ;",
            "    if (!idapbc_same_params(theta)) {", "        idapbc_measure(x, x + IDAPBC_NQ, theta, ph);",
            "        p = ph;", "    }",
            *([] if nz else ["    (void)zdot;"]),
            "    fmu_load(c->r);", f"    idapbc_law(t, x, p, {'x + 2 * IDAPBC_NQ' if nz else 'NULL'}, u, {'zdot' if nz else 'NULL'});",
            "}", "",
            "static void fmu_deriv(const Instance *c, double t, const double *x, double *dx)", "{",
            f"    const double *theta = {'c->r + ' + str(thp0) if thp0 is not None else 'fmu_start'};",
            "    double u[IDAPBC_NU];",
            f"    fmu_law(c, t, x, u, {zd_arg if nz else 'NULL'});",
            "    idapbc_plant(t, x, x + IDAPBC_NQ, u, theta, dx, dx + IDAPBC_NQ);", "}", "",
            "/* the outputs u at the instance's time and state */",
            "static void fmu_outputs(Instance *c)", "{", *(["    double zd[IDAPBC_NZ];"] if nz else []),
            f"    fmu_law(c, c->time, c->r, c->r + FMU_VR_U, {'zd' if nz else 'NULL'});", "}", "",
        ]
    else:
        c += [
            "/* u from the inputs q, p and the state z at the instance's time */",
            "static void fmu_outputs(Instance *c)", "{",
            *(["    double zd[IDAPBC_NZ];"] if nz else []),
            "    fmu_load(c->r);",
            f"    idapbc_law(c->time, c->r, c->r + IDAPBC_NQ, {'c->r + 2 * IDAPBC_NQ' if nz else 'NULL'}, c->r + FMU_VR_U, "
            f"{'zd' if nz else 'NULL'});", "}", "",
        ]
        if nz:
            c += ["/* z' with the inputs q, p held */",
                  "static void fmu_deriv(const Instance *c, double t, const double *x, double *dx)", "{",
                  "    double u[IDAPBC_NU];", "    fmu_load(c->r);",
                  f"    idapbc_law(t, c->r, c->r + IDAPBC_NQ, x, u, {zd_arg});", "}", ""]
    if nx:
        c += [
            f"#define FMU_NX {nx}  /* integrated state: r[{x0}..{x0 + nx - 1}] */", "",
            "/* one classical Runge-Kutta step (RK4) of length h from t, x updated in place */",
            "static void fmu_rk4(const Instance *c, double t, double h, double *x)", "{",
            "    double k1[FMU_NX], k2[FMU_NX], k3[FMU_NX], k4[FMU_NX], y[FMU_NX];", "    int i;",
            "    fmu_deriv(c, t, x, k1);",
            "    for (i = 0; i < FMU_NX; ++i)", "        y[i] = x[i] + 0.5 * h * k1[i];",
            "    fmu_deriv(c, t + 0.5 * h, y, k2);",
            "    for (i = 0; i < FMU_NX; ++i)", "        y[i] = x[i] + 0.5 * h * k2[i];",
            "    fmu_deriv(c, t + 0.5 * h, y, k3);",
            "    for (i = 0; i < FMU_NX; ++i)", "        y[i] = x[i] + h * k3[i];",
            "    fmu_deriv(c, t + h, y, k4);",
            "    for (i = 0; i < FMU_NX; ++i)", "        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);",
            "}", "",
        ]
    c += [
        "/* --- the FMI 2.0 API --- */",
        'FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }',
        'FMI2_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }', "",
        "FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,",
        "                                           const fmi2String categories[])",
        "{", "    (void)c;", "    (void)loggingOn;", "    (void)nCategories;", "    (void)categories;",
        "    return fmi2OK;", "}", "",
        "FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,",
        "                                          fmi2String fmuResourceLocation,",
        "                                          const fmi2CallbackFunctions *functions, fmi2Boolean visible,",
        "                                          fmi2Boolean loggingOn)",
        "{",
        "    Instance *c;", "    const char *name = instanceName ? instanceName : \"\";",
        "    fmi2CallbackLogger logger = functions ? functions->logger : NULL;",
        "    fmi2ComponentEnvironment env = functions ? functions->componentEnvironment : NULL;",
        "    (void)fmuResourceLocation;", "    (void)visible;", "    (void)loggingOn;",
        "    if (fmuType != fmi2CoSimulation) {",
        "        if (logger)",
        '            logger(env, name, fmi2Error, "logStatusError", "%s", "this FMU is for Co-Simulation only");',
        "        return NULL;", "    }",
        "    if (!fmuGUID || strcmp(fmuGUID, FMU_GUID) != 0) {",
        "        if (logger)",
        '            logger(env, name, fmi2Error, "logStatusError", "GUID %s does not match the binary\'s %s",',
        '                   fmuGUID ? fmuGUID : "(null)", FMU_GUID);',
        "        return NULL;", "    }",
        "    c = (Instance *)calloc(1, sizeof(Instance));", "    if (!c)", "        return NULL;",
        "    c->name = (char *)malloc(strlen(name) + 1);",
        "    if (!c->name) {", "        free(c);", "        return NULL;", "    }",
        "    strcpy(c->name, name);", "    c->logger = logger;", "    c->env = env;", "    c->time = 0.0;",
        "    memcpy(c->r, fmu_start, sizeof c->r);", "    return c;", "}", "",
        "FMI2_EXPORT void fmi2FreeInstance(fmi2Component c)", "{", "    Instance *inst = (Instance *)c;",
        "    if (!inst)", "        return;", "    free(inst->name);", "    free(inst);", "}", "",
        "FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,",
        "                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)",
        "{", "    (void)toleranceDefined;", "    (void)tolerance;", "    (void)stopTimeDefined;", "    (void)stopTime;",
        "    ((Instance *)c)->time = startTime;", "    return fmi2OK;", "}", "",
        "FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }",
        "FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }",
        "FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }", "",
        "FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c)", "{", "    Instance *inst = (Instance *)c;",
        "    inst->time = 0.0;", "    memcpy(inst->r, fmu_start, sizeof inst->r);", "    return fmi2OK;", "}", "",
        "FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])",
        "{", "    Instance *inst = (Instance *)c;", "    size_t i;", "    int outputs = 0;",
        "    for (i = 0; i < nvr; ++i) {", "        if (vr[i] >= FMU_NVR) {",
        '            fmu_log(inst, fmi2Error, "fmi2GetReal: unknown value reference");', "            return fmi2Error;",
        "        }", "        if (vr[i] >= FMU_VR_U && vr[i] < FMU_VR_U + IDAPBC_NU)", "            outputs = 1;", "    }",
        "    if (outputs)", "        fmu_outputs(inst);",
        "    for (i = 0; i < nvr; ++i)", "        value[i] = inst->r[vr[i]];", "    return fmi2OK;", "}", "",
        "FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,",
        "                                   const fmi2Real value[])",
        "{", "    Instance *inst = (Instance *)c;", "    size_t i;",
        "    for (i = 0; i < nvr; ++i) {",
        "        if (vr[i] >= FMU_NVR || (vr[i] >= FMU_VR_U && vr[i] < FMU_VR_U + IDAPBC_NU)) {",
        '            fmu_log(inst, fmi2Error, "fmi2SetReal: not a settable value reference (the inputs u are outputs)");',
        "            return fmi2Error;", "        }", "    }",
        "    for (i = 0; i < nvr; ++i)", "        inst->r[vr[i]] = value[i];", "    return fmi2OK;", "}", "",
    ]
    for kind, ctype in (("Integer", "fmi2Integer"), ("Boolean", "fmi2Boolean"), ("String", "fmi2String")):
        for op, const in (("Get", ""), ("Set", "const ")):
            c += [f"FMI2_EXPORT fmi2Status fmi2{op}{kind}(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,",
                  f"                                     {const}{ctype} value[])",
                  "{", "    (void)vr;", "    (void)value;",
                  '    if (nvr) {', f'        fmu_log((Instance *)c, fmi2Error, "fmi2{op}{kind}: this FMU has no {kind} variables");',
                  "        return fmi2Error;", "    }", "    return fmi2OK;", "}", ""]
    unsupported = [
        ("fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)", ["FMUstate"]),
        ("fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)", ["FMUstate"]),
        ("fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)", ["FMUstate"]),
        ("fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)", ["FMUstate", "size"]),
        ("fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)",
         ["FMUstate", "serializedState", "size"]),
        ("fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate)",
         ["serializedState", "size", "FMUstate"]),
        ("fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown, "
         "const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])",
         ["vUnknown_ref", "nUnknown", "vKnown_ref", "nKnown", "dvKnown", "dvUnknown"]),
        ("fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], "
         "const fmi2Real value[])", ["vr", "nvr", "order", "value"]),
        ("fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], "
         "fmi2Real value[])", ["vr", "nvr", "order", "value"]),
        ("fmi2CancelStep(fmi2Component c)", []),
    ]
    for sig, params in unsupported:
        fname = sig.split("(")[0]
        c += ["/* not supported (modelDescription.xml: the capability flags are false) */",
              f"FMI2_EXPORT fmi2Status {sig}", "{", *(f"    (void){p};" for p in params),
              f'    fmu_log((Instance *)c, fmi2Error, "{fname} is not supported by this FMU");', "    return fmi2Error;",
              "}", ""]
    for kind, ctype in (("", "fmi2Status"), ("Real", "fmi2Real"), ("Integer", "fmi2Integer"),
                        ("Boolean", "fmi2Boolean"), ("String", "fmi2String")):
        c += [f"FMI2_EXPORT fmi2Status fmi2Get{kind}Status(fmi2Component c, const fmi2StatusKind s, {ctype} *value)", "{"]
        if kind == "Real":
            c += ["    if (s == fmi2LastSuccessfulTime) {", "        *value = ((Instance *)c)->time;",
                  "        return fmi2OK;", "    }", "    return fmi2Discard;", "}", ""]
        elif kind == "Boolean":
            c += ["    (void)c;", "    if (s == fmi2Terminated) {", "        *value = fmi2False;",
                  "        return fmi2OK;", "    }", "    return fmi2Discard;", "}", ""]
        else:
            c += ["    (void)c;", "    (void)s;", "    (void)value;", "    return fmi2Discard;", "}", ""]
    step = ["FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,",
            "                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)",
            "{", "    Instance *inst = (Instance *)c;", "    (void)noSetFMUStatePriorToCurrentPoint;",
            "    if (!(communicationStepSize >= 0.0)) {",
            '        fmu_log(inst, fmi2Error, "fmi2DoStep: the communication step must be >= 0");',
            "        return fmi2Error;", "    }"]
    if nx:
        assert h_vr is not None
        step += [
            "    {", f"        const double hmax = inst->r[{h_vr}];",
            "        double n_sub, h;", "        long k, count;", "        int i;",
            f"        double *x = inst->r + {x0};",
            "        if (!(hmax > 0.0)) {",
            '            fmu_log(inst, fmi2Error, "fmi2DoStep: rk4_h_max must be > 0");', "            return fmi2Error;",
            "        }",
            "        n_sub = ceil(communicationStepSize / hmax * (1.0 - 1e-12));",
            "        if (n_sub < 1.0)", "            n_sub = 1.0;",
            "        if (n_sub > 1e9) {",
            '            fmu_log(inst, fmi2Error, "fmi2DoStep: more than 1e9 RK4 substeps (raise rk4_h_max)");',
            "            return fmi2Error;", "        }",
            "        count = (long)n_sub;", "        h = communicationStepSize / n_sub;",
            "        if (communicationStepSize > 0.0)",
            "            for (k = 0; k < count; ++k)",
            "                fmu_rk4(inst, currentCommunicationPoint + (double)k * h, h, x);",
            "        for (i = 0; i < FMU_NX; ++i) {", "            if (!isfinite(x[i])) {",
            '                fmu_log(inst, fmi2Error, "fmi2DoStep: the state is no longer finite (the closed loop '
            'diverged or the law is undefined there)");',
            "                return fmi2Error;", "            }", "        }", "    }"]
    step += ["    inst->time = currentCommunicationPoint + communicationStepSize;", "    return fmi2OK;", "}", ""]
    c += step
    return "\n".join(c)


def model_identifier(name: str) -> str:
    """A C identifier from a scenario name: ``planar-ucdr`` -> ``idapbc_planar_ucdr``."""
    return "idapbc_" + re.sub(r"[^A-Za-z0-9_]", "_", name)

