"""Cable robots from geometry: one builder for planar/spatial, point/rigid bodies.

A cable ``i`` runs from its anchor ``A_i`` (fixed frame) to its attachment
point ``B_i`` (body frame, measured from the centre of mass).  With the pose
``P`` (centre of mass) and rotation ``R``,

    l_i(q) = | P + R B_i - A_i |                      (3.3), (3.19), (3.27 corrected)
    G(q)   = -(dl/dq)^T                               (3.8)/(3.11), tensions are inputs
    V(q)   = -mass * (gravity . P)

Rotations: planar ``R(theta)``; spatial ``R = Rz(gamma) Ry(beta) Rx(alpha)``.
For a spatial rigid body the kinetic energy is the exact one,
``1/2 m |P'|^2 + 1/2 w_b^T I_b w_b`` with the body angular velocity
``w_b = T_b(Theta) Theta'`` obtained from ``R^T R'``, so ``M`` depends on the
Euler angles.  This departs from (3.31), which takes a constant ``M`` and uses
the Jacobian (3.30) of (P', omega) as if it were ``dl/dq`` (see REFERENCE.md).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from idapbc.errors import ModelError
from idapbc.model._mechanical import MechanicalModel

__all__ = ["CableRobot", "KINDS", "rotation_matrix"]

KINDS: dict[str, tuple[int, tuple[str, ...]]] = {
    "planar-point": (2, ("x", "y")),
    "planar-rigid": (2, ("x", "y", "theta")),
    "spatial-point": (3, ("x", "y", "z")),
    "spatial-rigid": (3, ("x", "y", "z", "alpha", "beta", "gamma")),
}


def rotation_matrix(kind: str, angles: Sequence[sp.Expr]) -> sp.Matrix:
    """Body-to-world rotation: planar R(theta), spatial Rz(gamma) Ry(beta) Rx(alpha)."""
    if kind == "planar-rigid":
        (t,) = angles
        return sp.Matrix([[sp.cos(t), -sp.sin(t)], [sp.sin(t), sp.cos(t)]])
    if kind == "spatial-rigid":
        a, b, g = angles
        Rx = sp.Matrix([[1, 0, 0], [0, sp.cos(a), -sp.sin(a)], [0, sp.sin(a), sp.cos(a)]])
        Ry = sp.Matrix([[sp.cos(b), 0, sp.sin(b)], [0, 1, 0], [-sp.sin(b), 0, sp.cos(b)]])
        Rz = sp.Matrix([[sp.cos(g), -sp.sin(g), 0], [sp.sin(g), sp.cos(g), 0], [0, 0, 1]])
        return Rz * Ry * Rx
    dim = KINDS[kind][0]
    return sp.eye(dim)


def _num(value: Any) -> sp.Expr:
    return value if isinstance(value, sp.Basic) else sp.nsimplify(value) if isinstance(value, int) else sp.Float(value)


@dataclass(frozen=True, eq=False)
class CableRobot:
    """Geometry of a cable-suspended (or cable-driven) robot.

    Parameters
    ----------
    kind : {"planar-point", "planar-rigid", "spatial-point", "spatial-rigid"}
    anchors : sequence of vectors (2 or 3 entries), one per cable
    attachments : sequence of vectors in the body frame from the centre of
        mass; zero vectors (or omitted) for point masses
    mass : number or sympy expression
    inertia : scalar (planar), 3 numbers or 3x3 matrix (spatial), about the
        centre of mass in the body frame
    gravity : vector (2 or 3 entries), e.g. ``(0, -9.81)``
    damping : optional diagonal (sequence of n numbers) or n x n natural damping R
    parameters : mapping name -> default value for symbols used in the entries
    name, description : labels
    extra_invariants : mapping name -> functions f(q) with G_perp grad f = 0 (besides ``"lengths"``)
    default_invariants : name of the set listed first (the default of potential shaping);
        by default the first extra set, else ``"lengths"``

    Entries may be numbers or sympy expressions in the declared parameters.
    """

    kind: str
    anchors: Sequence[Sequence[Any]]
    attachments: Sequence[Sequence[Any]] | None
    mass: Any
    inertia: Any = 0
    gravity: Sequence[Any] = (0, -9.81)
    damping: Any = None
    parameters: Mapping[str, float] = field(default_factory=dict)
    name: str = "cable-robot"
    description: str = ""
    extra_invariants: Mapping[str, Sequence[Any]] = field(default_factory=dict)
    default_invariants: str | None = None

    def __post_init__(self) -> None:
        problems: list[str] = []
        if self.kind not in KINDS:
            raise ModelError(f"unknown robot kind {self.kind!r}; expected one of {sorted(KINDS)}")
        dim, coords = KINDS[self.kind]
        anchors = [list(a) for a in self.anchors]
        if not anchors:
            problems.append("a cable robot needs at least one cable")
        for i, a in enumerate(anchors):
            if len(a) != dim:
                problems.append(f"cable {i + 1}: anchor has {len(a)} coordinates, expected {dim} for kind {self.kind!r}")
        rigid = self.kind.endswith("rigid")
        atts = [list(b) for b in self.attachments] if self.attachments is not None else [[0] * dim for _ in anchors]
        if len(atts) != len(anchors):
            problems.append(f"{len(anchors)} anchors but {len(atts)} attachment points: give one per cable")
        for i, b in enumerate(atts):
            if len(b) != dim:
                problems.append(f"cable {i + 1}: attachment has {len(b)} coordinates, expected {dim}")
        if len(self.gravity) != dim:
            problems.append(f"gravity has {len(self.gravity)} entries, expected {dim}")
        defaults = self._defaults(problems)

        def value(e: Any) -> float:
            return float(sp.sympify(e).subs(defaults))

        if not problems:
            try:
                if value(self.mass) <= 0:
                    problems.append(f"mass must be positive, got {value(self.mass)}")
            except (TypeError, ValueError):
                problems.append(f"mass {self.mass!r} is not a number")
            pts = [tuple(value(c) for c in a) for a in anchors]
            for i in range(len(pts)):
                for j in range(i + 1, len(pts)):
                    if np.allclose(pts[i], pts[j]) and (not rigid or np.allclose([value(c) for c in atts[i]], [value(c) for c in atts[j]])):
                        problems.append(f"cables {i + 1} and {j + 1} are identical: anchors coincide at {pts[i]} with the same attachment point")
            if not rigid and any(any(value(c) != 0 for c in b) for b in atts):
                problems.append(f"kind {self.kind!r} is a point mass: attachment points must be zero (use a '-rigid' kind)")
            if rigid:
                try:
                    self._inertia_matrix(value)
                except ModelError as exc:
                    problems.extend(exc.problems)
        if problems:
            raise ModelError(problems, header=f"cable robot {self.name!r} is invalid ({len(problems)} problems)")

    def _entries(self) -> list[Any]:
        out: list[Any] = [self.mass, self.inertia, *self.gravity]
        for seq in (self.anchors, self.attachments or []):
            for vec in seq:
                out.extend(vec)
        for funcs in self.extra_invariants.values():
            out.extend(funcs)
        if self.damping is not None:
            out.append(sp.Matrix(self.damping))
        return out

    def _defaults(self, problems: list[str] | None = None) -> dict[sp.Symbol, float]:
        """Parameter symbols (as used in the entries, matched by name) -> defaults."""
        found: dict[str, sp.Symbol] = {}
        for e in self._entries():
            try:
                syms = sp.sympify(e).free_symbols if not isinstance(e, (list, tuple)) else sp.Matrix(e).free_symbols
            except (sp.SympifyError, TypeError):
                continue
            for s in syms:
                found[s.name] = s
        coords = set(KINDS[self.kind][1])
        out: dict[sp.Symbol, float] = {}
        for name, val in self.parameters.items():
            out[found.get(name, sp.Symbol(name, real=True))] = float(val)
        missing = sorted(set(found) - set(self.parameters) - coords)
        if missing and problems is not None:
            problems.append(f"symbols {missing} are used but not declared in parameters (give each a default value)")
        return out

    def _inertia_matrix(self, value: Any) -> sp.Matrix:
        if self.kind == "planar-rigid":
            inertia = self.inertia
            if isinstance(inertia, (list, tuple)):
                raise ModelError(f"planar inertia must be a scalar, got {inertia!r}")
            if value(inertia) <= 0:
                raise ModelError(f"inertia must be positive, got {value(inertia)}")
            return sp.Matrix([[sp.sympify(inertia)]])
        inertia = self.inertia
        if isinstance(inertia, (int, float, sp.Basic)) and not isinstance(inertia, sp.MatrixBase):
            mat = sp.eye(3) * sp.sympify(inertia)
        else:
            arr = list(inertia)
            if len(arr) == 3 and not isinstance(arr[0], (list, tuple)):
                mat = sp.diag(*[sp.sympify(v) for v in arr])
            else:
                mat = sp.Matrix(arr)
                if mat.shape != (3, 3):
                    raise ModelError(f"spatial inertia must be a scalar, 3 numbers or a 3x3 matrix, got shape {mat.shape}")
        num = np.array([[value(e) for e in row] for row in mat.tolist()])
        if not np.allclose(num, num.T) or np.linalg.eigvalsh(num)[0] <= 0:
            raise ModelError(f"inertia matrix must be symmetric positive definite, got {num.tolist()}")
        return mat

    # ------------------------------------------------------------------ build
    @property
    def coordinates(self) -> tuple[sp.Symbol, ...]:
        return tuple(sp.Symbol(c, real=True) for c in KINDS[self.kind][1])

    @property
    def n_cables(self) -> int:
        return len(self.anchors)

    def model(self) -> MechanicalModel:
        """Build the mechanical model (tensions are the inputs)."""
        dim, _ = KINDS[self.kind]
        q = self.coordinates
        P = sp.Matrix(q[:dim])
        angles = q[dim:]
        R = rotation_matrix(self.kind, angles)
        defaults = self._defaults()
        atts = self.attachments if self.attachments is not None else [[0] * dim for _ in self.anchors]
        lengths = []
        for A, B in zip(self.anchors, atts, strict=True):
            # l_i^2 = |P - A_i|^2 + |B_i|^2 + 2 (P - A_i)^T R B_i  ((3.27) corrected; R^T R = I)
            d = P - sp.Matrix([sp.sympify(a) for a in A])
            Bv = sp.Matrix([sp.sympify(b) for b in B])
            sq = sp.expand((d.T * d)[0, 0] + (Bv.T * Bv)[0, 0] + 2 * (d.T * R * Bv)[0, 0])
            lengths.append(sp.sqrt(sq))
        lvec = sp.Matrix(lengths)
        Ja = lvec.jacobian(sp.Matrix(q))
        G = -Ja.T
        mass = sp.sympify(self.mass)
        grav = sp.Matrix([sp.sympify(g) for g in self.gravity])
        V = sp.expand(-mass * (grav.T * P)[0, 0])
        M = sp.zeros(len(q), len(q))
        M[:dim, :dim] = mass * sp.eye(dim)
        if self.kind == "planar-rigid":
            M[2, 2] = self._inertia_matrix(lambda e: float(sp.sympify(e).subs(defaults)))[0, 0]
        elif self.kind == "spatial-rigid":
            Ib = self._inertia_matrix(lambda e: float(sp.sympify(e).subs(defaults)))
            Tb = body_rate_matrix(angles)
            M[dim:, dim:] = (Tb.T * Ib * Tb).applyfunc(_trig_reduce)
        Rn = None
        if self.damping is not None:
            d = self.damping
            if isinstance(d, (list, tuple)) and d and not isinstance(d[0], (list, tuple)):
                if len(d) != len(q):
                    raise ModelError(f"damping has {len(d)} entries, expected {len(q)} (one per coordinate {list(KINDS[self.kind][1])})")
                Rn = sp.diag(*[sp.sympify(v) for v in d])
            else:
                Rn = sp.Matrix(d)
        # Extra (preset-specific) sets come first: the first set is the default.
        invariants: dict[str, list[sp.Expr]] = {k: list(v) for k, v in self.extra_invariants.items()}
        invariants["lengths"] = lengths
        if self.default_invariants is not None:
            if self.default_invariants not in invariants:
                raise ModelError(f"default_invariants {self.default_invariants!r} is not one of {sorted(invariants)}")
            invariants = {self.default_invariants: invariants[self.default_invariants], **invariants}
        return MechanicalModel(
            name=self.name,
            coordinates=q,
            M=M,
            V=V,
            G=G,
            R=Rn,
            parameters=defaults,
            outputs={"cable_lengths": lvec},
            invariants=invariants,
            input_names=[f"T{i + 1}" for i in range(self.n_cables)],
            input_kind="tension",
            domain=self._domain(defaults),
            description=self.description or f"{self.kind} cable robot with {self.n_cables} cables",
            units={**{c.name: ("m" if k < dim else "rad") for k, c in enumerate(q)},
                   **{f"T{i + 1}": "N" for i in range(self.n_cables)}, "energy": "J"},
            geometry={"kind": self.kind, "anchors": [[sp.sympify(c) for c in a] for a in self.anchors],
                      "attachments": [[sp.sympify(c) for c in b] for b in atts],
                      "gravity": [sp.sympify(c) for c in self.gravity]},
        )

    def _domain(self, defaults: Mapping[sp.Symbol, float]) -> list[tuple[float, float]]:
        dim, _ = KINDS[self.kind]
        A = np.array([[float(sp.sympify(c).subs(defaults)) for c in a] for a in self.anchors])
        g = np.array([float(sp.sympify(c).subs(defaults)) for c in self.gravity])
        lo, hi = A.min(axis=0), A.max(axis=0)
        span = float(max(np.max(hi - lo), 1.0))
        box = []
        down = int(np.argmax(np.abs(g))) if np.any(g) else -1
        for k in range(dim):
            if k == down:
                if g[k] < 0:
                    box.append((lo[k] - 0.6 * span, lo[k] - 0.1 * span))
                else:
                    box.append((hi[k] + 0.1 * span, hi[k] + 0.6 * span))
            elif hi[k] - lo[k] > 1e-9:
                w = hi[k] - lo[k]
                box.append((lo[k] + 0.15 * w, hi[k] - 0.15 * w))
            else:
                box.append((lo[k] - 0.1 * span, lo[k] + 0.1 * span))
        box += [(-0.5, 0.5)] * (len(KINDS[self.kind][1]) - dim)
        return box


def _trig_reduce(e: sp.Expr) -> sp.Expr:
    """Expand, then replace ``cos(u)**2`` by ``1 - sin(u)**2`` (cheap, exact)."""
    e = sp.expand(e)
    reps = {c: 1 - sp.sin(c.base.args[0]) ** 2 for c in e.atoms(sp.Pow)
            if isinstance(c.base, sp.cos) and c.exp == 2}
    return sp.expand(e.subs(reps)) if reps else e


def body_rate_matrix(angles: Sequence[sp.Symbol]) -> sp.Matrix:
    """``T_b`` with body angular velocity ``w_b = T_b(Theta) Theta'`` for ``R = Rz(gamma) Ry(beta) Rx(alpha)``.

    Closed form of ``vee(R^T R')``; :func:`derive_body_rate_matrix` derives it
    symbolically (the tests check that both agree).
    """
    a, b, _ = angles
    return sp.Matrix([[1, 0, -sp.sin(b)],
                      [0, sp.cos(a), sp.sin(a) * sp.cos(b)],
                      [0, -sp.sin(a), sp.cos(a) * sp.cos(b)]])


def derive_body_rate_matrix(angles: Sequence[sp.Symbol]) -> sp.Matrix:
    """``T_b`` derived from ``R^T R'`` (slow; used to check :func:`body_rate_matrix`)."""
    t = sp.Symbol("t")
    funcs = [sp.Function(f"_{a.name}")(t) for a in angles]
    R = rotation_matrix("spatial-rigid", funcs)
    W = (R.T * R.diff(t)).applyfunc(lambda e: sp.trigsimp(sp.expand(e)))
    w = sp.Matrix([W[2, 1], W[0, 2], W[1, 0]])
    rates = [f.diff(t) for f in funcs]
    T = w.jacobian(sp.Matrix(rates))
    back = {f: a for f, a in zip(funcs, angles, strict=True)}
    return T.subs(back).applyfunc(sp.simplify)
