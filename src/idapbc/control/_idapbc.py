"""The IDA-PBC law (2.15) with natural damping (2.18)-(2.20) and saturation (5.47).

With ``v = M^-1 p`` and ``w = Md^-1 p`` (so ``grad_p Hd = w``), the closed
loop (2.19) is matched by

    G u = grad_q H + R v - Md M^-1 grad_q Hd + J2 w
          - 1/2 (R M^-1 Md + Md M^-1 R) w - G Kv G^T w,

and u is its least-squares solution (``(G^T G)^-1 G^T``, (2.15)), solved
numerically at each call.  Without natural damping this is exactly (2.15):
``u_es = (G^T G)^-1 G^T (grad_q H - Md M^-1 grad_q Hd + J2 Md^-1 p)``,
``u_di = -Kv G^T grad_p Hd``.  Bounds saturate the whole law, as in (5.47).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from idapbc.control._bounds import InputBounds
from idapbc.control._redundant import distribute_tensions
from idapbc.numeric import CompiledDesign

__all__ = ["IDAPBCController"]


@dataclass(frozen=True, eq=False)
class IDAPBCController:
    """``u(t, q, p)`` of (2.15) for a compiled design, with optional bounds.

    Examples
    --------
    >>> from idapbc.model import get_model
    >>> from idapbc.design import potential_shaping
    >>> from idapbc.numeric import compile_design
    >>> d = potential_shaping(get_model("planar-ucdr"), [4.0, -2.0, 0.0], gains=0.1, Kv=3.0)
    >>> ctrl = IDAPBCController(compile_design(d))
    >>> ctrl(0.0, np.array([4.0, -2.0, 0.0]), np.zeros(3)).round(3).tolist()
    [19.773, 19.773]
    """

    compiled: CompiledDesign
    bounds: InputBounds | None = None
    margin: float = 1.0  # redundant robots (m > n): reference tension above a one-sided bound (control/_redundant.py)

    def __post_init__(self) -> None:
        m = self.compiled.design.model
        if self.bounds is None:
            object.__setattr__(self, "bounds", InputBounds.create(m.m, input_kind=m.input_kind, names=m.input_names))

    def unsaturated(self, q: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The law (2.15)/(2.19) before saturation."""
        cd = self.compiled
        theta = cd.theta
        M, v, gH, G, R = cd.model.momentum_gradient(q, p, theta)
        Md, dMd, gVd, J2 = cd.terms(q, p)
        w = v if cd.Md_equals_M else np.linalg.solve(Md, p)
        gHd = gVd if cd.Md_constant else gVd - 0.5 * np.einsum("i,kij,j->k", w, dMd, w)
        if cd.Md_equals_M:
            rhs = gH - gHd + J2 @ w  # w = v: the natural-damping terms cancel
        else:
            MdMi = Md @ np.linalg.inv(M)
            rhs = gH + R @ v - MdMi @ gHd + J2 @ w - 0.5 * (R @ v + MdMi @ (R @ w))
        if G.shape[1] > G.shape[0]:  # more inputs than coordinates: distribute the force G u (control/_redundant.py)
            assert self.bounds is not None
            return distribute_tensions(G, rhs - G @ (cd.Kv @ (G.T @ w)), self.bounds.lower, self.bounds.upper,
                                       self.margin)
        GtG = G.T @ G
        u_es = np.linalg.solve(GtG, G.T @ rhs)
        return u_es - cd.Kv @ (G.T @ w)

    def __call__(self, t: float, q: np.ndarray, p: np.ndarray) -> np.ndarray:
        u = self.unsaturated(q, p)
        assert self.bounds is not None
        return self.bounds.saturate(u) if self.bounds.active else u

    def Hd(self, q: np.ndarray, p: np.ndarray) -> float:
        return self.compiled.Hd(q, p)
