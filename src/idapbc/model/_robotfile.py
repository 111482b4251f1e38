"""Robot files: a cable robot described in TOML (``[robot]`` + ``[[cable]]``).

Example::

    [robot]
    name = "my-bar"                 # optional
    kind = "planar-rigid"           # planar-point | planar-rigid | spatial-point | spatial-rigid
    mass = 1.6
    inertia = 0.03                  # scalar (planar); 3 numbers or 3x3 (spatial); not for point kinds
    gravity = [0.0, -9.81]
    damping = [0.05, 0.05, 0.01]    # optional: diagonal (one per coordinate) or n x n natural damping R
    [[cable]]
    anchor = [0.0, 0.0]
    attachment = [-0.24, 0.0]       # body frame, from the centre of mass (rigid kinds only)
    [[cable]]
    anchor = [1.49, 0.0]
    attachment = [0.24, 0.0]

Entries are numbers, or formulas (strings) in the names of an optional
``[robot.parameters]`` table (e.g. ``b = 1.49``; ``anchor = ["b", 0]``),
parsed by the whitelist parser (never evaluated).  Every problem is reported
at once with the file, the key and what was expected.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from idapbc.errors import IdapbcError, ModelError
from idapbc.expr import parse_expression
from idapbc.model._cable import KINDS, CableRobot
from idapbc.model._files import register_model_file
from idapbc.model._mechanical import MechanicalModel

__all__ = ["load_robot", "robot_from_dict"]

ROBOT_KEYS = {"name", "description", "kind", "mass", "inertia", "gravity", "damping", "parameters"}
CABLE_KEYS = {"anchor", "attachment"}


def _isfinite(v: float) -> bool:
    """``math.isfinite`` that is false (not OverflowError) for integers beyond the float range."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


class _Reader:
    def __init__(self, where: str, params: Mapping[str, float]) -> None:
        self.where = where
        self.problems: list[str] = []
        self.symbols = {name: sp.Symbol(name, real=True) for name in params}

    def scalar(self, key: str, v: Any) -> sp.Expr | None:
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            self.problems.append(f"{self.where}: {key}: expected a number or a formula (string), got {v!r}")
            return None
        if isinstance(v, str):
            try:
                return parse_expression(v, list(self.symbols.values()), where=f"{self.where}: {key}")
            except IdapbcError as exc:
                self.problems.extend(exc.problems)
                return None
        if not _isfinite(v):
            self.problems.append(f"{self.where}: {key}: {v:.6g} is not a finite number")
            return None
        return sp.Integer(v) if isinstance(v, int) else sp.Float(v)

    def vector(self, key: str, v: Any, size: int, what: str) -> list[sp.Expr] | None:
        if not isinstance(v, list):
            self.problems.append(f"{self.where}: {key}: expected {what} ({size} numbers), got {v!r}")
            return None
        if len(v) != size:
            self.problems.append(f"{self.where}: {key}: has {len(v)} entries, expected {size} ({what})")
            return None
        out = [self.scalar(f"{key}[{i}]", x) for i, x in enumerate(v)]
        return None if any(e is None for e in out) else out  # type: ignore[return-value]


def robot_from_dict(data: Mapping[str, Any], where: str = "robot file") -> CableRobot:
    """Validate a parsed robot file and build the :class:`CableRobot` (all problems at once)."""
    problems: list[str] = []
    top_unknown = sorted(set(data) - {"robot", "cable"})
    if top_unknown:
        problems.append(f"{where}: unknown table(s) {top_unknown}; a robot file has [robot] and [[cable]] tables")
    robot = data.get("robot")
    if not isinstance(robot, dict):
        raise ModelError(f"{where}: missing [robot] table (kind, mass, gravity, ...)")
    unknown = sorted(set(robot) - ROBOT_KEYS)
    if unknown:
        problems.append(f"{where}: unknown key(s) {['robot.' + k for k in unknown]}; [robot] takes {sorted(ROBOT_KEYS)}")
    params = robot.get("parameters", {})
    if not isinstance(params, dict):
        problems.append(f"{where}: robot.parameters: expected a table of name = number, got {params!r}")
        params = {}
    good_params: dict[str, float] = {}
    for k, v in params.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not _isfinite(v):
            problems.append(f"{where}: robot.parameters.{k}: expected a finite number, got {v!r}")
        elif k in sum((list(c) for _, c in KINDS.values()), []):
            problems.append(f"{where}: robot.parameters.{k}: {k!r} is a coordinate name; choose another name")
        else:
            good_params[k] = float(v)
    rd = _Reader(where, good_params)
    kind = robot.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        problems.append(f"{where}: robot.kind: expected one of {sorted(KINDS)}, got {kind!r}")
        raise ModelError(problems + rd.problems, header=f"{where} is invalid")
    dim, coords = KINDS[kind]
    rigid = kind.endswith("rigid")
    for key in ("mass", "gravity"):
        if key not in robot:
            problems.append(f"{where}: robot.{key} is missing")
    mass = rd.scalar("robot.mass", robot["mass"]) if "mass" in robot else None
    gravity = rd.vector("robot.gravity", robot["gravity"], dim, f"the gravity vector of a {kind} robot") if "gravity" in robot else None
    subs = {rd.symbols[k]: v for k, v in good_params.items()}

    def num(e: sp.Expr) -> float:
        return float(e.subs(subs))

    if mass is not None and num(mass) <= 0:
        problems.append(f"{where}: robot.mass: must be positive, got {num(mass):g}")
    inertia: Any = 0
    if rigid:
        if "inertia" not in robot:
            problems.append(f"{where}: robot.inertia is missing (kind {kind!r} is a rigid body)")
        else:
            raw = robot["inertia"]
            if kind == "planar-rigid":
                inertia = rd.scalar("robot.inertia", raw)
                if inertia is not None and num(inertia) <= 0:
                    problems.append(f"{where}: robot.inertia: must be positive, got {num(inertia):g}")
            elif isinstance(raw, list) and raw and all(isinstance(r, list) for r in raw):
                rows = [rd.vector(f"robot.inertia[{i}]", r, 3, "a row of the 3x3 inertia matrix") for i, r in enumerate(raw)]
                if len(raw) != 3:
                    problems.append(f"{where}: robot.inertia: a matrix needs 3 rows, got {len(raw)}")
                elif all(r is not None for r in rows):
                    inertia = [list(r) for r in rows]  # type: ignore[arg-type]
                    mat = np.array([[num(e) for e in r] for r in inertia])
                    if not np.allclose(mat, mat.T) or np.linalg.eigvalsh(0.5 * (mat + mat.T))[0] <= 0:
                        problems.append(f"{where}: robot.inertia: must be symmetric positive definite, got {mat.tolist()}")
            elif isinstance(raw, list):
                vals = rd.vector("robot.inertia", raw, 3, "principal moments of inertia (or a 3x3 matrix)")
                if vals is not None:
                    inertia = vals
                    if any(num(v) <= 0 for v in vals):
                        problems.append(f"{where}: robot.inertia: moments must be positive, got {[num(v) for v in vals]}")
            else:
                val = rd.scalar("robot.inertia", raw)
                if val is not None:
                    inertia = [val] * 3
                    if num(val) <= 0:
                        problems.append(f"{where}: robot.inertia: must be positive, got {num(val):g}")
    elif "inertia" in robot:
        problems.append(f"{where}: robot.inertia: kind {kind!r} is a point mass and takes no inertia (use a '-rigid' kind)")
    damping = None
    if "damping" in robot:
        raw = robot["damping"]
        n = len(coords)
        if isinstance(raw, list) and raw and all(isinstance(r, list) for r in raw):
            rows = [rd.vector(f"robot.damping[{i}]", r, n, "a row of the damping matrix") for i, r in enumerate(raw)]
            if len(raw) != n:
                problems.append(f"{where}: robot.damping: a matrix needs {n} rows (one per coordinate {list(coords)}), got {len(raw)}")
            elif all(r is not None for r in rows):
                damping = [list(r) for r in rows]  # type: ignore[arg-type]
        else:
            vals = rd.vector("robot.damping", raw, n, f"one damping coefficient per coordinate {list(coords)}")
            if vals is not None:
                if any(num(v) < 0 for v in vals):
                    problems.append(f"{where}: robot.damping: coefficients must be >= 0, got {[num(v) for v in vals]}")
                damping = vals
    cables = data.get("cable")
    anchors: list[list[sp.Expr]] = []
    atts: list[list[sp.Expr]] = []
    if not isinstance(cables, list) or not cables:
        problems.append(f"{where}: no [[cable]] tables: give one per cable with anchor = [...]"
                        + (" and attachment = [...]" if rigid else ""))
        cables = []
    for i, cab in enumerate(cables):
        key = f"cable[{i + 1}]"
        if not isinstance(cab, dict):
            problems.append(f"{where}: {key}: expected a table")
            continue
        bad = sorted(set(cab) - CABLE_KEYS)
        if bad:
            problems.append(f"{where}: unknown key(s) {[f'{key}.{b}' for b in bad]}; a cable takes {sorted(CABLE_KEYS)}")
        if "anchor" not in cab:
            problems.append(f"{where}: {key}.anchor is missing ({dim} numbers, fixed frame)")
            continue
        a = rd.vector(f"{key}.anchor", cab["anchor"], dim, f"the anchor point of a {kind} robot")
        if rigid:
            if "attachment" not in cab:
                problems.append(f"{where}: {key}.attachment is missing ({dim} numbers, body frame from the centre of mass)")
                continue
            b = rd.vector(f"{key}.attachment", cab["attachment"], dim, "the attachment point in the body frame")
        else:
            if "attachment" in cab:
                problems.append(f"{where}: {key}.attachment: kind {kind!r} is a point mass, its cables attach at the point "
                                "(remove attachment or use a '-rigid' kind)")
            b = [sp.Integer(0)] * dim
        if a is not None and b is not None:
            anchors.append(a)
            atts.append(b)
    for i in range(len(anchors)):
        for j in range(i + 1, len(anchors)):
            same_a = np.allclose([num(e) for e in anchors[i]], [num(e) for e in anchors[j]])
            if same_a and (not rigid or np.allclose([num(e) for e in atts[i]], [num(e) for e in atts[j]])):
                problems.append(f"{where}: cable[{i + 1}] and cable[{j + 1}] have coincident anchors "
                                f"{[num(e) for e in anchors[i]]}" + (" and the same attachment point" if rigid else "")
                                + ": every cable needs its own anchor")
    problems += rd.problems
    if problems:
        raise ModelError(problems, header=f"{where} is invalid ({len(problems)} problems)")
    name = robot.get("name", Path(where).stem if where.endswith(".toml") else "robot")
    try:
        return CableRobot(kind=kind, anchors=anchors, attachments=atts if rigid else None, mass=mass, inertia=inertia,
                          gravity=gravity or [], damping=damping, parameters=good_params, name=str(name),
                          description=str(robot.get("description", f"{kind} cable robot from {where}")))
    except ModelError as exc:
        raise ModelError([f"{where}: {p}" for p in exc.problems], header=f"{where} is invalid") from exc


def load_robot(path: str | Path) -> CableRobot:
    """Read a robot file (TOML) into a :class:`CableRobot`."""
    from idapbc._io import read_toml

    path = Path(path)
    return robot_from_dict(read_toml(path, f"robot file {str(path)!r}", ModelError), str(path))


@register_model_file("robot")
def _load(data: Mapping[str, Any], path: Path) -> MechanicalModel:
    robot = robot_from_dict(data, str(path))
    try:
        return robot.model()
    except ModelError as exc:
        raise ModelError([f"{path}: {p}" for p in exc.problems], header=f"{path}: the robot is invalid") from exc
