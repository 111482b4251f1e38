"""Fuzz benchmark: generated inputs to the formula parser, the model/scenario loaders and ``--set`` values.

Every input must be answered -- accepted, or refused with an :class:`idapbc.errors.IdapbcError` naming the
problem -- and never with another exception (a traceback for the user) or a hang.  The generator is seeded
(``random.Random(seed)``), so a run is reproducible and a failing input can be replayed from its index.

Targets (shares of the inputs):

* ``formula`` (70%): :func:`idapbc.expr.parse_expression` on random formulas -- well-formed trees of the
  allowed grammar, and hostile text: Python constructs (attribute access, calls, lambdas, comprehensions),
  deep nesting, long sums, runs of signs, huge integers and exponents (``9**9**9**9``), non-finite
  constants, random bytes and Unicode, mutations of valid formulas;
* ``set`` (20%): ``--set`` overrides (:func:`idapbc.scenarios.apply_overrides` + ``validate_config`` on the
  planar-ucdr scenario) and sweep specifications (``parse_vary``, ``parse_sample``) with random keys and values;
* ``file`` (10%): model files (``[system]``, ``[robot]``) through :func:`idapbc.model.load_model_file` and
  scenario files through :func:`idapbc.scenarios.load_scenario` (validation only: nothing is designed or run),
  generated from valid templates by value replacements and byte-level mutations (binary, truncated, deep).

Each input runs under a wall-clock guard (``--guard`` seconds, default 5): one that hits it counts as a hang.
Prints one JSON object: counts per target and outcome, the slowest input, every crash and hang (clipped);
exits 1 if there was any crash or hang.

Run: ``.venv/bin/python benchmarks/fuzz_inputs.py --count 100000 --seed 0``.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import sympy as sp

from idapbc.errors import IdapbcError
from idapbc.expr import FUNCTIONS, BudgetExceeded, parse_expression, time_limit
from idapbc.model import load_model_file
from idapbc.scenarios import apply_overrides, load_scenario, validate_config
from idapbc.scenarios._sweep import parse_sample, parse_vary

__all__ = ["generate", "main", "run"]

SYMBOLS = {n: sp.Symbol(n, real=True) for n in ("q1", "q2", "x", "theta", "m", "l", "g", "t")}
NAMES = [*SYMBOLS, "pi", "E", "h", "__import__", "os", "sin", "True", "None"]
FUNCS = [*FUNCTIONS, "eval", "exec", "open", "getattr", "lambda"]
HOSTILE = [
    "__import__('os').system('true')", "().__class__.__bases__[0]", "[x for x in (1,2)]", "lambda: 0", "q1.real",
    "q1 if q2 else m", "q1 < q2", "q1 and q2", "'text'", "b'bytes'", "f'{q1}'", "q1[0]", "{1: 2}", "{1, 2}", "...",
    "q1 @ q2", "q1 // q2", "q1 % q2", "q1 << 2", "~q1", "not q1", "q1 := 2", "*q1", "sin(x=q1)", "sin(*q1)",
    "1e999", "-1e999", "nan", "inf", "0x1F", "1_000", "1j", "1.5e-400", "0**-1", "0.0**-2.5", "(-1)**0.5", "1/0",
    "9**9**9**9", "q1**(10**10**10)", "10**10**10", "2**100000", "q1**1e300", "exp(10**400)", "sqrt(-1)", "log(0)",
    "atan2(q1)", "atan2(q1, q2, m)", "sin()", "\x00", "\ud800", "q\u00b2", "\u0430", "q1\n+q2", "#comment", "",
    "   ", "(", ")", "((q1)", "q1))", "q1 +", "* q1", "q1 ** ** q2",
]


def _number(rng: random.Random) -> str:
    k = rng.random()
    if k < 0.4:
        return str(rng.randint(0, 20))
    if k < 0.7:
        return repr(round(rng.uniform(-10, 10), rng.randint(0, 6)))
    if k < 0.8:
        return f"{rng.uniform(0, 10):.3g}e{rng.randint(-400, 400)}"
    if k < 0.9:
        return str(rng.randint(0, 10)) + "**" + str(rng.randint(-50, 5000))
    return "1" * rng.randint(1, 2500)


def _tree(rng: random.Random, depth: int) -> str:
    if depth <= 0 or rng.random() < 0.25:
        return rng.choice(NAMES) if rng.random() < 0.6 else _number(rng)
    k = rng.random()
    if k < 0.45:
        op = rng.choice(["+", "-", "*", "/", "**"])
        return f"{_tree(rng, depth - 1)} {op} {_tree(rng, depth - 1)}"
    if k < 0.55:
        return f"({_tree(rng, depth - 1)})"
    if k < 0.65:
        return rng.choice(["-", "+", "--", "-+"]) + _tree(rng, depth - 1)
    f = rng.choice(FUNCS)
    args = ", ".join(_tree(rng, depth - 1) for _ in range(rng.choice([1, 1, 1, 2, 0, 3])))
    return f"{f}({args})"


def _mutate(rng: random.Random, text: str) -> str:
    chars = list(text)
    for _ in range(rng.randint(1, 4)):
        k = rng.random()
        pos = rng.randint(0, len(chars))
        if k < 0.4:
            chars.insert(pos, rng.choice("()+-*/.,^e0123456789 qxlmgt_[]{}'\"\\#:;=<>!@$&|~`\x00\u00e9\u2212"))
        elif k < 0.7 and chars:
            del chars[min(pos, len(chars) - 1)]
        else:
            chars.insert(pos, chr(rng.randint(0, 0x2FFF)))
    return "".join(chars)


def formula(rng: random.Random) -> str:
    """One generated formula (valid, hostile, huge or mutated)."""
    k = rng.random()
    if k < 0.45:
        return _tree(rng, rng.randint(1, 6))
    if k < 0.6:
        return _mutate(rng, _tree(rng, rng.randint(1, 5)))
    if k < 0.72:
        return rng.choice(HOSTILE)
    if k < 0.8:  # deep nesting
        n = rng.choice([10, 60, 99, 101, 150, 1000, 20_000])
        kind = rng.random()
        if kind < 0.4:
            return "(" * n + "q1" + ")" * n
        if kind < 0.7:
            return rng.choice("-+") * n + "q1"
        return "sin(" * n + "q1" + ")" * n
    if k < 0.88:  # long flat expressions
        n = rng.choice([100, 1000, 2400, 3000, 5000, 200_000])
        return rng.choice(["+", "*", "-"]).join([rng.choice(["q1", "q2*m", "1", "x**2"])] * n)
    if k < 0.94:  # power towers
        return "**".join(_number(rng) if rng.random() < 0.7 else rng.choice(["q1", "t"]) for _ in range(rng.randint(2, 5)))
    return "".join(chr(rng.randint(0, 0x10FFF)) for _ in range(rng.randint(0, 40)))


# ---------------------------------------------------------------------------------------------- --set values

SET_KEYS = ["design.target", "design.gains", "design.gains.k3", "design.gains.k", "design.Kv", "design.shape",
            "design.method", "design.invariants", "design.Vd", "design.Md", "design.time_budget", "simulation.q0",
            "simulation.p0", "simulation.t_final", "simulation.rtol", "simulation.samples", "simulation.method",
            "simulation.box", "simulation.noise", "simulation.seed", "simulation.legs", "simulation.control_rate",
            "plant.params.m", "plant.params.nonsense", "model.params", "bounds.lower", "bounds.upper",
            "expected.final_error_max", "certificate.budget", "certificate.accept_unproved", "disturbance.matched",
            "scenario.name", "nosuch.key", "design", "design.gains.k3.deeper", "", ".", "design..target", "a" * 300]


def _json_value(rng: random.Random, depth: int = 0) -> str:
    k = rng.random()
    if depth > 3 or k < 0.3:
        return rng.choice(["1", "-2.5", "0", "1e308", "1e309", "-1e-320", "NaN", "Infinity", "-Infinity", "null",
                           "true", "false", '"null"', '"nan"', '"2.0"', '"lncosh"', "cubic", "nan", "9" * 400,
                           '"' + formula(rng).replace("\\", "").replace('"', "") + '"'])
    if k < 0.7:
        return "[" + ",".join(_json_value(rng, depth + 1) for _ in range(rng.randint(0, 5))) + "]"
    if k < 0.8:
        return "{" + ",".join(f'"{rng.choice(["k", "k3", "m", "x", "target", "t_final"])}":{_json_value(rng, depth + 1)}'
                              for _ in range(rng.randint(0, 3))) + "}"
    if k < 0.9:
        n = rng.choice([33, 100, 5000])
        return "[" * n + "]" * n
    return _mutate(rng, "[4.0,-2.0,null]")


def set_value(rng: random.Random) -> tuple[str, str]:
    """One ``--set``-like input: ``("set", "key=value")``, ``("vary", spec)`` or ``("sample", spec)``."""
    k = rng.random()
    key = rng.choice(SET_KEYS)
    if rng.random() < 0.1:
        key += f"[{rng.randint(0, 9)}]"
    if k < 0.8:
        sep = "=" if rng.random() < 0.95 else rng.choice(["", "==", ":"])
        return "set", f"{key}{sep}{_json_value(rng)}"
    spec = f"{rng.uniform(-10, 10):g}:{rng.uniform(-10, 10):g}:{rng.choice([0, 1, 5, 10**7, 10**9, -1])}"
    if k < 0.9:
        return "vary", f"{rng.choice(['simulation.q0[0]', 'plant.params.m', key])}={spec if rng.random() < 0.8 else _mutate(rng, spec)}"
    law = rng.choice(["normal", "uniform", "gauss"])
    return "sample", f"{rng.choice(['plant.params.m', key])}={law}({rng.uniform(-3, 3):g},{rng.uniform(-3, 3):g})"


# ---------------------------------------------------------------------------------------------- files

SYSTEM = {"coordinates": '["q1", "q2"]', "parameters": "{ m = 1.0, l = 0.5, g = 9.81 }",
          "M": '[["m*l**2 + 1", "m*l*cos(q2)"], ["m*l*cos(q2)", "m*l**2"]]', "V": '"m*g*l*cos(q2)"', "G": '[["1"], ["0"]]',
          "R": '[["0.1", "0"], ["0", "0.05"]]', "domain": "[[-1, 1], [-0.5, 0.5]]"}
ROBOT = {"kind": '"planar-point"', "mass": "1.5", "gravity": "[0.0, -9.81]", "inertia": "0.03", "damping": "[0.05, 0.05]"}
CABLES = ["[0.0, 0.0]", "[4.0, 0.0]", "[2.0, 1.0]"]
SCENARIO = {"model": {"name": '"planar-ucdr"'}, "design": {"method": '"potential"', "target": '[3.0, -3.5, "null"]',
                                                         "gains": "{ k3 = 0.1, k4 = 0.1 }", "Kv": "3.0"},
            "bounds": {"lower": "[1.0, 1.0]", "upper": "[60.0, 60.0]"},
            "simulation": {"q0": "[4.0, -2.0, 0.0]", "t_final": "20.0", "method": '"DOP853"'},
            "expected": {"final_error_max": "1e-3"}}


def _toml_value(rng: random.Random) -> str:
    k = rng.random()
    if k < 0.35:
        return '"' + formula(rng).replace("\\", "\\\\").replace('"', '\\"').replace("\n", " ") + '"'
    if k < 0.5:
        return rng.choice(["1", "-1", "0", "nan", "inf", "-inf", "1e400", "true", '"x"', "[]", "{}", '["q1"]', "[[1]]",
                           '[["1", "2"], ["3"]]', "[1, [2, [3]]]", '"' + "a" * 5000 + '"'])
    if k < 0.6:
        n = rng.choice([5, 40, 3000])
        return "[" * n + "1" + "]" * n
    return _mutate(rng, rng.choice(list(SYSTEM.values()) + list(ROBOT.values())))


def file_text(rng: random.Random) -> tuple[str, bytes]:
    """One generated file: ``("model", bytes)`` or ``("scenario", bytes)``."""
    kind = rng.random()
    if kind < 0.4:
        body = dict(SYSTEM)
        for key in rng.sample(list(body), rng.randint(0, 3)):
            if rng.random() < 0.3:
                del body[key]
            else:
                body[key] = _toml_value(rng)
        if rng.random() < 0.1:
            body[rng.choice(["extra", "name", "input_names"])] = _toml_value(rng)
        text = "[system]\n" + "".join(f"{k} = {v}\n" for k, v in body.items())
        target = "model"
    elif kind < 0.7:
        body = dict(ROBOT)
        for key in rng.sample(list(body), rng.randint(0, 2)):
            body[key] = _toml_value(rng)
        cables = rng.sample(CABLES, rng.randint(0, 3))
        text = "[robot]\n" + "".join(f"{k} = {v}\n" for k, v in body.items())
        text += "".join(f"[[cable]]\nanchor = {c if rng.random() < 0.9 else _toml_value(rng)}\n" for c in cables)
        target = "model"
    else:
        tables = {s: dict(v) for s, v in SCENARIO.items()}
        for _ in range(rng.randint(0, 3)):
            sec = rng.choice([*tables, "typo", "certificate"])
            tables.setdefault(sec, {})[rng.choice([*SCENARIO.get(sec, {"x": ""}), "unknown"])] = _toml_value(rng)
        text = "".join(f"[{s}]\n" + "".join(f"{k} = {v}\n" for k, v in body.items()) for s, body in tables.items())
        target = "scenario"
    data = text.encode("utf-8", "surrogatepass")
    k = rng.random()
    if k < 0.05:
        data = bytes(rng.randint(0, 255) for _ in range(rng.randint(0, 300)))
    elif k < 0.1:
        data = data[:rng.randint(0, len(data))]
    elif k < 0.13:
        data = data + b"x = " + b"[" * 100_000 + b"]" * 100_000 + b"\n"
    elif k < 0.16:
        data = text.encode("latin-1", "replace") + b"\xe9\xff"
    return target, data


# ---------------------------------------------------------------------------------------------- driver

_BASE = None


def _planar_config() -> dict[str, Any]:
    global _BASE
    if _BASE is None:
        _BASE = dict(load_scenario("planar-ucdr").config)
    return _BASE


def generate(rng: random.Random, workdir: Path, index: int) -> tuple[str, str, Callable[[], Any]]:
    """One input: ``(target, text shown in reports, thunk)``."""
    k = rng.random()
    if k < 0.7:
        text = formula(rng)
        return "formula", text, lambda: parse_expression(text, SYMBOLS, where="fuzz")
    if k < 0.9:
        what, text = set_value(rng)
        if what == "set":
            return "set", text, lambda: validate_config(apply_overrides(_planar_config(), [text]), "fuzz")
        return "set", f"--{what} {text}", lambda: (parse_vary if what == "vary" else parse_sample)(text)
    target, data = file_text(rng)
    path = workdir / f"in{index % 64}.toml"
    path.write_bytes(data)
    shown = data[:300].decode("utf-8", "replace")
    return "file", shown, (lambda: load_model_file(path)) if target == "model" else (lambda: load_scenario(path))


def run(count: int, seed: int = 0, guard: float = 5.0) -> dict[str, Any]:
    """Feed ``count`` generated inputs; return the counts, the slowest input, crashes and hangs."""
    rng = random.Random(seed)
    outcomes: Counter[str] = Counter()
    targets: Counter[str] = Counter()
    crashes: list[dict[str, Any]] = []
    hangs: list[dict[str, Any]] = []
    slowest: dict[str, Any] = {"seconds": 0.0}
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="idapbc-fuzz-") as tmp:
        workdir = Path(tmp)
        for i in range(count):
            target, text, thunk = generate(rng, workdir, i)
            targets[target] += 1
            t0 = time.perf_counter()
            try:
                with time_limit(guard):
                    thunk()
                outcome = "accepted"
            except IdapbcError:
                outcome = "refused"
            except BudgetExceeded:
                outcome = "hang"
                hangs.append({"index": i, "target": target, "input": text[:300]})
            except Exception as exc:  # a traceback the user would see
                outcome = "crash"
                crashes.append({"index": i, "target": target, "input": text[:300], "error": f"{type(exc).__name__}: {exc}"[:300],
                                "where": traceback.format_exc().splitlines()[-3][:300]})
            dt = time.perf_counter() - t0
            outcomes[f"{target}:{outcome}"] += 1
            if dt > slowest["seconds"]:
                slowest = {"seconds": dt, "index": i, "target": target, "input": text[:200]}
    wall = time.perf_counter() - start
    return {"inputs": count, "seed": seed, "guard_s": guard, "targets": dict(targets), "outcomes": dict(sorted(outcomes.items())),
            "crashes": len(crashes), "hangs": len(hangs), "wall_s": round(wall, 1),
            "inputs_per_s": round(count / wall, 1) if wall > 0 else None, "slowest": slowest,
            "crash_examples": crashes[:20], "hang_examples": hangs[:20]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=100_000, help="number of inputs (default 100,000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--guard", type=float, default=5.0, help="seconds after which an input counts as a hang")
    args = parser.parse_args(argv)
    report = run(args.count, args.seed, args.guard)
    print(json.dumps(report, indent=2, ensure_ascii=True))
    return 1 if report["crashes"] or report["hangs"] else 0


if __name__ == "__main__":
    sys.exit(main())
