"""Statics of cable robots: equilibria, forward kinematics, static workspace.

* Equilibrium manifold (3.12): ``G_perp grad V = 0``, i.e. ``grad V = G u``
  has a solution ``u`` (the static tensions).  Computed numerically as the
  zero set of ``(I - G G^+) grad V`` so that no symbolic ``G_perp`` is needed.
* Forward kinematics of a suspended robot: with the cable lengths held at
  ``l_d`` the robot settles where ``V`` is minimal on ``{q : l(q) = l_d}``.
  At such a point ``grad V = -sum_i u_i grad l_i = G u`` (the multipliers are
  the static tensions); it is stable when the Hessian of the Lagrangian
  ``V + sum_i u_i (l_i - l_id)`` is positive definite on the tangent space
  ``{dq : (dl/dq) dq = 0}``, and physical when every ``u_i > 0``.
* Static workspace: the poses with an equilibrium whose tensions lie in
  ``[u_min, u_max]`` (the grid map of Fig. 3.2).
* ARAS UCDR: theta from measured ``x, y, l1, l2`` (3.32, corrected).
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from idapbc._io import atomic_write_bytes, cache_dir
from idapbc.errors import EquilibriumError, ModelError
from idapbc.expr import fingerprint, numpy_function
from idapbc.model._mechanical import MechanicalModel

__all__ = ["Pose", "Statics", "WorkspaceMap", "aras_theta", "statics"]


@dataclass(frozen=True)
class Pose:
    """A static pose: ``q``, the static tensions ``u`` and the checks on them."""

    q: np.ndarray
    tensions: np.ndarray
    lengths: np.ndarray
    residual: float
    reduced_hessian_min: float
    stable: bool
    positive: bool

    def to_dict(self) -> dict[str, object]:
        return {"q": self.q.tolist(), "tensions": self.tensions.tolist(), "lengths": self.lengths.tolist(),
                "residual": self.residual, "reduced_hessian_min": self.reduced_hessian_min,
                "stable": self.stable, "positive_tensions": self.positive}


@dataclass(frozen=True)
class WorkspaceMap:
    """Static workspace on a grid of two coordinates.

    ``solved[i, j, :]`` are the solved coordinates (NaN where no equilibrium
    was found), ``tensions[i, j, :]`` the static tensions and ``feasible[i, j]``
    whether they lie in the bounds.  Axis 0 follows ``axes[0]``.
    """

    axes: tuple[str, str]
    grid: tuple[np.ndarray, np.ndarray]
    fixed: dict[str, float]
    solved_names: tuple[str, ...]
    solved: np.ndarray
    tensions: np.ndarray
    feasible: np.ndarray
    bounds: tuple[np.ndarray, np.ndarray]

    def rows(self) -> list[dict[str, float | bool | None]]:
        """The grid as table rows (one per grid point)."""
        out = []
        for i, a in enumerate(self.grid[0]):
            for j, b in enumerate(self.grid[1]):
                row: dict[str, float | bool | None] = {self.axes[0]: float(a), self.axes[1]: float(b)}
                for k, nm in enumerate(self.solved_names):
                    v = self.solved[i, j, k]
                    row[nm] = float(v) if np.isfinite(v) else None
                for k in range(self.tensions.shape[2]):
                    v = self.tensions[i, j, k]
                    row[f"T{k + 1}"] = float(v) if np.isfinite(v) else None
                row["feasible"] = bool(self.feasible[i, j])
                out.append(row)
        return out

    def to_csv(self) -> str:
        rows = self.rows()
        keys = list(rows[0])
        lines = [",".join(keys)]
        for r in rows:
            lines.append(",".join("" if r[k] is None else (str(int(r[k])) if isinstance(r[k], bool) else f"{r[k]:.10g}")
                                  for k in keys))
        return "\n".join(lines) + "\n"


class Statics:
    """Numeric statics of one model (parameter defaults); see the module docstring."""

    def __init__(self, model: MechanicalModel) -> None:
        if "cable_lengths" not in model.outputs and model.input_kind == "tension":
            raise ModelError(f"model {model.name!r} has tension inputs but no 'cable_lengths' output")
        self.model = model
        q = list(model.coordinates)
        args = q + list(model.parameters)
        self._p = model.param_values()
        self._args = args
        self.has_lengths = "cable_lengths" in model.outputs

    # V, grad V, G, l and its Jacobian drive SLSQP (forward kinematics) and give the design's constants: SymPy's
    # lambdify, whose rounding the designs were made with (symengine's differs in the last bits, which moves q* by
    # 1e-16 and a saturated run's step acceptance with it); each made at its first use.  The Hessians are only
    # checked (signs of eigenvalues), where the last bits do not matter: symengine's, much cheaper to make.
    def _lam(self, expr):  # noqa: ANN001, ANN202
        return sp.lambdify(self._args, expr, modules="numpy", cse=True)

    @cached_property
    def _V(self):  # noqa: ANN202
        return self._lam(self.model.V)

    @cached_property
    def _gV(self):  # noqa: ANN202
        return self._lam(self.model.grad_V)

    @cached_property
    def _HV(self):  # noqa: ANN202
        return numpy_function(self._args, self.model.V, hessian_of=list(self.model.coordinates))

    @cached_property
    def _G(self):  # noqa: ANN202
        return self._lam(self.model.G)

    @cached_property
    def _l(self):  # noqa: ANN202
        return self._lam(sp.Matrix(self.model.outputs["cable_lengths"]))

    @cached_property
    def _Jl(self):  # noqa: ANN202
        return self._lam(sp.Matrix(self.model.outputs["cable_lengths"]).jacobian(sp.Matrix(list(self.model.coordinates))))

    # ------------------------------------------------------------ primitives
    def V(self, q: Sequence[float]) -> float:
        return float(self._V(*q, *self._p))

    def grad_V(self, q: Sequence[float]) -> np.ndarray:
        return np.asarray(self._gV(*q, *self._p), dtype=float).reshape(-1)

    def G(self, q: Sequence[float]) -> np.ndarray:
        return np.asarray(self._G(*q, *self._p), dtype=float).reshape(self.model.n, self.model.m)

    def lengths(self, q: Sequence[float]) -> np.ndarray:
        return np.asarray(self._l(*q, *self._p), dtype=float).reshape(-1)

    def length_jacobian(self, q: Sequence[float]) -> np.ndarray:
        return np.asarray(self._Jl(*q, *self._p), dtype=float).reshape(self.model.m, self.model.n)

    @cached_property
    def _hess_l(self):  # noqa: ANN202
        model = self.model
        q = list(model.coordinates)
        lvec = model.outputs["cable_lengths"]
        return [numpy_function(q + list(model.parameters), li, hessian_of=q) for li in lvec]

    def tensions(self, q: Sequence[float]) -> np.ndarray:
        """Static inputs ``u`` with ``G u = grad V`` (least squares; minimum norm if m > n)."""
        u, *_ = np.linalg.lstsq(self.G(q), self.grad_V(q), rcond=None)
        return u

    def residual_vector(self, q: Sequence[float]) -> np.ndarray:
        """``(I - G G^+) grad V``: zero exactly on the equilibrium manifold (3.12)."""
        G, g = self.G(q), self.grad_V(q)
        u, *_ = np.linalg.lstsq(G, g, rcond=None)
        return g - G @ u

    def stiffness(self, q: Sequence[float], u: Sequence[float] | None = None) -> np.ndarray:
        """Hessian of the Lagrangian ``V + sum u_i l_i``: ``Hess V + sum_i u_i Hess l_i``."""
        u = self.tensions(q) if u is None else np.asarray(u, dtype=float)
        H = np.asarray(self._HV(*q, *self._p), dtype=float).reshape(self.model.n, self.model.n)
        for ui, f in zip(u, self._hess_l, strict=True):
            H = H + ui * np.asarray(f(*q, *self._p), dtype=float).reshape(H.shape)
        return H

    def pose(self, q: Sequence[float]) -> Pose:
        """Static tensions, residual and stability (reduced Hessian) at ``q``."""
        q = np.asarray(q, dtype=float)
        u = self.tensions(q)
        res = float(np.linalg.norm(self.residual_vector(q)))
        H = self.stiffness(q, u)
        J = self.length_jacobian(q)
        _, s, vt = np.linalg.svd(J)
        rank = int(np.sum(s > 1e-10 * max(1.0, s[0])))
        N = vt[rank:].T
        hmin = float(np.linalg.eigvalsh(0.5 * (N.T @ H @ N))[0]) if N.shape[1] else float("inf")
        return Pose(q, u, self.lengths(q), res, hmin, hmin > 0, bool(np.all(u > 0)))

    # ------------------------------------------------------------ forward kinematics
    def forward_kinematics(self, lengths: Sequence[float], q0: Sequence[float] | None = None, *,
                           starts: int = 12, seed: int = 0, tol: float = 1e-9, cache: bool = False) -> Pose:
        """The pose a suspended robot settles in with cable lengths ``l_d``.

        Minimises ``V`` subject to ``l(q) = l_d`` (SLSQP from ``q0`` and from
        seeded starts in the model's domain), keeps the solutions that are
        stable with positive tensions and returns the one of lowest ``V``.

        With ``cache``, a pose found before for the same model (every field), arguments, library versions and
        source of the model and expression packages is read from :func:`idapbc._io.cache_dir` (bit for bit the
        pose computed then: a pure function of those), and a new one is kept there.

        Raises
        ------
        EquilibriumError
            If no stable pose with positive tensions exists for ``l_d``.
        """
        if not cache:
            return self._forward_kinematics(lengths, q0, starts=starts, seed=seed, tol=tol)
        path = None
        try:
            path = cache_dir() / f"idapbc_fk_{self._fk_key(lengths, q0, starts, seed, tol)}.json"
            pose = _read_pose(path)
        except (TypeError, ValueError, OverflowError):  # lengths that are not numbers: the solver says what is wrong
            pose = None
        if pose is not None:
            return pose
        pose = self._forward_kinematics(lengths, q0, starts=starts, seed=seed, tol=tol)
        if path is not None:
            _write_pose(path, pose)
        return pose

    def _fk_key(self, lengths: Sequence[float], q0: Sequence[float] | None, starts: int, seed: int, tol: float) -> str:
        import scipy

        args = [[float(v).hex() for v in np.asarray(lengths, dtype=float).reshape(-1)],
                None if q0 is None else [float(v).hex() for v in np.asarray(q0, dtype=float).reshape(-1)],
                int(starts), int(seed), float(tol).hex()]
        parts = [sys.version, sp.__version__, np.__version__, scipy.__version__, _source_digest(),
                 fingerprint(self.model), json.dumps(args)]
        return hashlib.sha256("\x00".join(parts).encode()).hexdigest()[:24]

    def _forward_kinematics(self, lengths: Sequence[float], q0: Sequence[float] | None, *,
                            starts: int, seed: int, tol: float) -> Pose:
        from scipy import optimize

        if not self.has_lengths:
            raise ModelError(f"model {self.model.name!r} has no cable lengths: forward kinematics needs a cable robot")
        ld = np.asarray(lengths, dtype=float)
        m, n = self.model.m, self.model.n
        if ld.shape != (m,):
            raise EquilibriumError(f"target_lengths has {ld.size} entries, expected {m} (one per cable)")
        if np.any(ld <= 0) or not np.all(np.isfinite(ld)):
            raise EquilibriumError(f"cable lengths must be positive and finite, got {ld.tolist()}")
        rng = np.random.default_rng(seed)
        lo = np.array([d[0] for d in self.model.domain])
        hi = np.array([d[1] for d in self.model.domain])
        inits = ([np.asarray(q0, dtype=float)] if q0 is not None else []) + [0.5 * (lo + hi)]
        inits += [lo + (hi - lo) * rng.random(n) for _ in range(starts)]
        cons = {"type": "eq", "fun": lambda q: self.lengths(q) - ld, "jac": self.length_jacobian}
        found: list[Pose] = []
        for z in inits:
            with np.errstate(all="ignore"):
                sol = optimize.minimize(self.V, z, jac=self.grad_V, constraints=[cons], method="SLSQP",
                                        options={"ftol": 1e-15, "maxiter": 500})
            q = sol.x
            if not np.all(np.isfinite(q)) or np.max(np.abs(self.lengths(q) - ld)) > 1e-7:
                continue
            q = self._polish(q, ld)
            pose = self.pose(q)
            if pose.residual < tol * max(1.0, float(np.linalg.norm(self.grad_V(q)))) and pose.stable and pose.positive:
                found.append(pose)
        if not found:
            raise EquilibriumError(f"no stable pose with positive tensions found for cable lengths {ld.tolist()} "
                                   f"of {self.model.name!r}: the lengths may be unreachable (check them against the anchors)")
        # the lowest V; among poses whose V ties to rounding (one physical pose in two coordinate charts, e.g. Euler
        # angles (a, b, c) and (a + pi, pi - b, c + pi)), the one nearest the middle of the domain: the pick must
        # not depend on the last bits of the arithmetic
        vmin = min(self.V(p.q) for p in found)
        ties = [p for p in found if self.V(p.q) <= vmin + 1e-9 * max(1.0, abs(vmin))]
        mid = 0.5 * (lo + hi)
        near = min(ties, key=lambda p: float(np.linalg.norm(p.q - mid)))
        chart = [p for p in ties if float(np.linalg.norm(p.q - near.q)) < 1e-6]  # that pose, from several starts
        return min(chart, key=lambda p: self.V(p.q))

    def _polish(self, q: np.ndarray, ld: np.ndarray) -> np.ndarray:
        """Newton on the KKT system ``grad V + J^T u = 0, l(q) = l_d``."""
        n = self.model.n
        u = self.tensions(q)

        def kkt(z: np.ndarray) -> np.ndarray:
            qq, uu = z[:n], z[n:]
            return np.concatenate([self.grad_V(qq) + self.length_jacobian(qq).T @ uu, self.lengths(qq) - ld])

        from scipy import optimize

        sol = optimize.least_squares(kkt, np.concatenate([q, u]), xtol=1e-15, ftol=1e-15, gtol=1e-15)
        return sol.x[:n] if np.linalg.norm(kkt(sol.x)) <= np.linalg.norm(kkt(np.concatenate([q, u]))) else q

    # ------------------------------------------------------------ equilibrium manifold / workspace
    def solve_free(self, fixed: dict[int, float], free: Sequence[int], z0: np.ndarray) -> np.ndarray | None:
        """Solve the free coordinates so that ``q`` is an equilibrium (None if it fails)."""
        n = self.model.n
        base = np.zeros(n)
        for i, v in fixed.items():
            base[i] = v

        def fun(z: np.ndarray) -> np.ndarray:
            q = base.copy()
            q[list(free)] = z
            with np.errstate(all="ignore"):
                r = self.residual_vector(q)
            return np.where(np.isfinite(r), r, 1e6)

        from scipy import optimize

        sol = optimize.least_squares(fun, z0, xtol=1e-13, ftol=1e-13, gtol=1e-13)
        q = base.copy()
        q[list(free)] = sol.x
        scale = max(1.0, float(np.linalg.norm(self.grad_V(q))))
        return q if np.linalg.norm(fun(sol.x)) < 1e-8 * scale else None

    def workspace(self, axes: Sequence[str] | None = None, *, ranges: Sequence[tuple[float, float]] | None = None,
                  resolution: int = 41, fixed: dict[str, float] | None = None, solve: Sequence[str] | None = None,
                  lower: float | Sequence[float] = 0.0, upper: float | Sequence[float] = np.inf,
                  solved_range: tuple[float, float] = (-np.pi / 2, np.pi / 2)) -> WorkspaceMap:
        """Static workspace: equilibria with tensions in ``[lower, upper]`` on a grid.

        Parameters
        ----------
        axes : two coordinate names for the grid (default: the first two)
        ranges : their ranges (default: the model's domain, widened to the anchors)
        resolution : grid points per axis
        fixed : values of the coordinates that are neither grid axes nor solved (default 0)
        solve : the ``n - m`` coordinates solved from (3.12) (default: the last ``n - m``)
        lower, upper : tension bounds
        solved_range : solved coordinates outside this interval (e.g. ``|theta| >= pi/2``) are rejected
        """
        model = self.model
        names = list(model.coordinate_names)
        axes = list(axes) if axes is not None else names[:2]
        k = max(model.underactuation, 0)
        solve = list(solve) if solve is not None else names[model.n - k:] if k else []
        problems = [f"unknown coordinate {a!r}; the model's coordinates are {names}" for a in [*axes, *solve] if a not in names]
        if len(axes) != 2:
            problems.append(f"workspace needs two grid axes, got {axes}")
        if len(solve) != k:
            problems.append(f"solve names {len(solve)} coordinates, expected n - m = {k}")
        free = [a for a in names if a not in solve]
        if set(axes) & set(solve) and len(free) < 2:
            problems.append(f"{model.name} has {model.n} coordinates {names} and {k} (n - m) of them, {solve}, are solved from "
                            f"the equilibrium condition (3.12), which leaves {len(free)} for a grid of two axes: a workspace map "
                            f"needs a model with n - m + 2 coordinates or more, such as a cable robot (planar-ucdr, spatial-ucdr)")
        elif set(axes) & set(solve):
            problems.append(f"grid axes {axes} and solved coordinates {solve} overlap; choose two axes among {free} "
                            f"(e.g. --axes {','.join(free[:2])})")
        if problems:
            raise ModelError(problems, header="invalid workspace request")
        if ranges is None:
            ranges = [model.domain[names.index(a)] for a in axes]
        g0 = np.linspace(ranges[0][0], ranges[0][1], resolution)
        g1 = np.linspace(ranges[1][0], ranges[1][1], resolution)
        fixed = dict(fixed or {})
        m = model.m
        lo = np.broadcast_to(np.asarray(lower, dtype=float), (m,)).copy()
        hi = np.broadcast_to(np.asarray(upper, dtype=float), (m,)).copy()
        free = [names.index(s) for s in solve]
        solved = np.full((resolution, resolution, k), np.nan)
        tens = np.full((resolution, resolution, m), np.nan)
        feas = np.zeros((resolution, resolution), dtype=bool)
        prev_row: np.ndarray | None = None
        for i, a in enumerate(g0):
            z_prev = prev_row
            for j, b in enumerate(g1):
                fx = {names.index(nm): float(v) for nm, v in fixed.items()}
                fx[names.index(axes[0])] = float(a)
                fx[names.index(axes[1])] = float(b)
                for idx in range(model.n):
                    if idx not in fx and idx not in free:
                        fx[idx] = 0.0
                q = None
                if k:
                    guesses = [z for z in (z_prev, solved[i - 1, j] if i else None) if z is not None and np.all(np.isfinite(z))]
                    guesses += [np.zeros(k), np.full(k, 0.5 * solved_range[0]), np.full(k, 0.5 * solved_range[1])]
                    for z0 in guesses:
                        q = self.solve_free(fx, free, np.asarray(z0, dtype=float))
                        if q is not None and np.all((q[free] > solved_range[0]) & (q[free] < solved_range[1])):
                            break
                        q = None
                else:
                    q = np.array([fx[idx] for idx in range(model.n)])
                if q is None:
                    z_prev = None
                    continue
                with np.errstate(all="ignore"):
                    u = self._feasible_tensions(q, lo, hi)
                if k:
                    solved[i, j] = q[free]
                    z_prev = q[free]
                if u is not None:
                    tens[i, j] = u
                    feas[i, j] = bool(np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9))
                else:
                    tens[i, j] = self.tensions(q)
            prev_row = solved[i, 0] if k and np.all(np.isfinite(solved[i, 0])) else None
        return WorkspaceMap((axes[0], axes[1]), (g0, g1), {**fixed}, tuple(solve), solved, tens, feas, (lo, hi))

    def _feasible_tensions(self, q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
        """Tensions holding q: unique if m <= n; for m > n a feasible point of ``G u = grad V, lo <= u <= hi``."""
        G, g = self.G(q), self.grad_V(q)
        if self.model.m <= self.model.n:
            return self.tensions(q)
        bnds = [(float(a) if np.isfinite(a) else None, float(b) if np.isfinite(b) else None) for a, b in zip(lo, hi, strict=True)]
        from scipy import optimize

        res = optimize.linprog(np.ones(self.model.m), A_eq=G, b_eq=g, bounds=bnds, method="highs")
        return np.asarray(res.x) if res.status == 0 else None


def _source_digest() -> str:
    """Digest of the source a pose is computed from (the model and expression packages, the errors)."""
    global _SOURCE
    if _SOURCE is None:
        root = Path(__file__).resolve().parents[1]
        h = hashlib.sha256()
        for path in sorted([*root.joinpath("model").glob("*.py"), *root.joinpath("expr").glob("*.py"), root / "errors.py"]):
            h.update(path.name.encode() + b"\x00" + path.read_bytes())
        _SOURCE = h.hexdigest()
    return _SOURCE


_SOURCE: str | None = None


def _hexes(a: np.ndarray) -> list[str]:
    return [float(v).hex() for v in np.asarray(a, dtype=float).reshape(-1)]


def _unhex(items: Any) -> np.ndarray:
    return np.array([float.fromhex(str(v)) for v in items], dtype=float)


def _read_pose(path: Path) -> Pose | None:
    """A pose kept by :func:`_write_pose` (floats in hexadecimal: exact), or None (absent or unreadable)."""
    try:
        d = json.loads(path.read_text())
        return Pose(_unhex(d["q"]), _unhex(d["tensions"]), _unhex(d["lengths"]), float.fromhex(d["residual"]),
                    float.fromhex(d["reduced_hessian_min"]), bool(d["stable"]), bool(d["positive"]))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def _write_pose(path: Path, pose: Pose) -> None:
    d = {"q": _hexes(pose.q), "tensions": _hexes(pose.tensions), "lengths": _hexes(pose.lengths),
         "residual": float(pose.residual).hex(), "reduced_hessian_min": float(pose.reduced_hessian_min).hex(),
         "stable": bool(pose.stable), "positive": bool(pose.positive)}
    text = json.dumps(d).encode()
    try:
        atomic_write_bytes(path, lambda fh: fh.write(text))
    except OSError:
        pass  # a read-only cache: solved again next time


@lru_cache(maxsize=32)
def statics(model: MechanicalModel) -> Statics:
    """Numeric statics of ``model`` (see :class:`Statics`); cached per model object (models are frozen, hashed
    by identity)."""
    return Statics(model)


def aras_theta(x: float, y: float, l1: float, l2: float, a: float, b: float) -> float:
    """theta of the ARAS UCDR from measured ``x, y, l1, l2`` ((3.32), corrected).

    With cable 1 from (0, 0) to the attachment (-a, 0) and cable 2 from (b, 0)
    to (a, 0) (the numbering of (3.3), (3.8)),

        l1^2 = x^2 + y^2 + a^2 - 2a (x cos th + y sin th),
        l2^2 = (x - b)^2 + y^2 + a^2 + 2a ((x - b) cos th + y sin th),

    so each cable gives ``alpha_i sin th + beta_i cos th = gamma_i`` with
    ``gamma_1 = x^2 + y^2 + a^2 - l1^2`` and
    ``gamma_2 = l2^2 - x^2 - b^2 - y^2 - a^2 + 2bx``.  The thesis prints l2 in
    gamma_1 and l1 in gamma_2 (the cables swapped).  Each equation is the
    quadratic ``A_i s^2 + B_i s + C_i = 0`` in ``s = sin th`` of (3.32); of its
    roots the pair that agrees between the two cables is taken (the thesis
    fixes the signs, + for cable 1 and - for cable 2, which holds only in part
    of the workspace) and theta is the mean of the two arcsines
    (``|theta| < pi/2``).
    """
    g1 = x * x + y * y + a * a - l1 * l1
    g2 = l2 * l2 - x * x - b * b - y * y - a * a + 2 * b * x
    al = 2 * a * y
    be1, be2 = 2 * a * x, 2 * a * x - 2 * a * b

    def roots(alpha: float, beta: float, gamma: float) -> list[float]:
        A, B, C = alpha**2 + beta**2, -2 * alpha * gamma, gamma**2 - beta**2
        disc = max(B * B - 4 * A * C, 0.0)
        out = []
        for sgn in (1.0, -1.0):
            s = (-B + sgn * np.sqrt(disc)) / (2 * A)
            if abs(s) <= 1 + 1e-12:
                th = float(np.arcsin(np.clip(s, -1.0, 1.0)))
                if abs(alpha * np.sin(th) + beta * np.cos(th) - gamma) <= 1e-6 * max(1.0, abs(gamma)):
                    out.append(th)
        return out

    r1, r2 = roots(al, be1, g1), roots(al, be2, g2)
    if not r1 or not r2:
        raise EquilibriumError(f"no theta with |theta| < pi/2 matches x = {x}, y = {y}, l1 = {l1}, l2 = {l2}")
    t1, t2 = min(((u, v) for u in r1 for v in r2), key=lambda uv: abs(uv[0] - uv[1]))
    return 0.5 * (t1 + t2)
