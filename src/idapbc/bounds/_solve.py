"""The least-squares law ``u = (G^T G)^-1 G^T r + h`` enclosed through its structure, not one expanded expression.

The symbolic ``adj(G^T G) G^T r / det(G^T G)`` of a cable robot has thousands of operations, and its natural
interval extension (and its mean-value form) overestimates the range 70x (4x) on boxes a thousandth of the set
wide: ``det`` and ``adj`` cancel.  Here, on each box ``X`` with centre ``c``:

1. ``u_c`` solves the normal equations at ``c`` (floating point: any point will do) and ``Y ~ (G_c^T G_c)^-1``;
2. ``G(X)`` and the residual ``e(X) = r(X) - G(X) u_c`` are enclosed by small programs (natural extension
   intersected with the mean-value form, :class:`~idapbc.expr.TaylorProgram`; ``e`` is small and its enclosure
   width is first order in the box, since ``u_c`` enters as a constant);
3. with ``A = G^T G``, ``s = G^T e`` (interval products), every ``u(x) = u_c + d`` of the box solves ``A d = s``
   for some ``A`` in ``A(X)``, ``s`` in ``s(X)``, so ``d = Y s + (I - Y A) d`` (Krawczyk): when
   ``gamma = ||I - Y A(X)||_inf < 1``, ``||d||_inf <= ||Y s||_inf / (1 - gamma)`` and then
   ``d in Y s + (I - Y A)[-rho, rho]``.

Boxes where ``gamma >= 1`` (too wide, or ``G^T G`` not proved invertible) get the natural extension of the
symbolic law (usually infinite), so branch and bound splits them.  ``h`` (the damping term, or the momentum
spread ``+- sqrt(2 K a^T Md a)``) is an explicit expression without the inverse, enclosed by its own program.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp

from idapbc.expr import IntervalProgram, Quantity, TaylorProgram, cse_program

__all__ = ["SolvedLaw", "SolvedQuantity"]


def _out(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)


def _mul(alo: np.ndarray, ahi: np.ndarray, blo: np.ndarray, bhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = np.stack(np.broadcast_arrays(alo * blo, alo * bhi, ahi * blo, ahi * bhi))
    c = np.where(np.isnan(c), 0.0, c)
    return _out(c.min(axis=0), c.max(axis=0))


def _sum(terms: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = terms[0]
    for a, b in terms[1:]:
        lo, hi = _out(lo + a, hi + b)
    return lo, hi


class SolvedLaw:
    """``u(x) = G(x)^+ r(x)`` on stacks of boxes (module docstring); ``G`` n x m (``m <= n``), ``r`` n entries."""

    def __init__(self, G: sp.Matrix, r: sp.Matrix, symbols: Sequence[sp.Symbol], widths: np.ndarray,
                 taylor_width: float | None) -> None:
        self.n, self.m = G.shape
        self.symbols = tuple(symbols)
        U = [sp.Dummy(f"u{j}") for j in range(self.m)]
        self._U = U
        self.G = TaylorProgram(cse_program(list(G), self.symbols), taylor_width, widths)
        res = r - G * sp.Matrix(U)
        self.E = TaylorProgram(cse_program(list(res), (*self.symbols, *U)), taylor_width,
                               np.concatenate([widths, np.ones(self.m)]))
        self.r = IntervalProgram(list(r), self.symbols)
        self._cache: tuple[bytes, Any] | None = None

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(ulo, uhi, ok)``: shapes (N, m), (N, m), (N,); ``ok`` False where Krawczyk's test failed."""
        key = lo.tobytes() + hi.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        N, n, m = lo.shape[0], self.n, self.m
        with np.errstate(all="ignore"):
            c = np.minimum(np.maximum(0.5 * lo + 0.5 * hi, lo), hi)
            gclo, gchi = self.G.program(c, c)
            Gc = (0.5 * gclo + 0.5 * gchi).reshape(N, n, m)
            rlo, rhi = self.r(c, c)
            rc = 0.5 * rlo + 0.5 * rhi
            Ac = np.einsum("nki,nkj->nij", Gc, Gc)
            good = np.all(np.isfinite(Ac), axis=(1, 2)) & np.all(np.isfinite(rc), axis=1)
            Ac = np.where(good[:, None, None], Ac, np.eye(m))
            det_ok = np.abs(np.linalg.det(Ac)) > 1e-300
            Ac = np.where(det_ok[:, None, None], Ac, np.eye(m))
            Y = np.linalg.inv(Ac)
            bc = np.einsum("nki,nk->ni", Gc, np.where(good[:, None], rc, 0.0))
            uc = np.einsum("nij,nj->ni", Y, bc)
            uc = np.where(np.isfinite(uc), uc, 0.0)
            glo, ghi = self.G(lo, hi)
            glo, ghi = glo.reshape(N, n, m), ghi.reshape(N, n, m)
            elo, ehi = self.E(np.concatenate([lo, uc], axis=1), np.concatenate([hi, uc], axis=1))
            # s = G^T e and A = G^T G (interval products, outward rounded)
            s = [_sum([_mul(glo[:, k, j], ghi[:, k, j], elo[:, k], ehi[:, k]) for k in range(n)]) for j in range(m)]
            A: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
            for i in range(m):
                for j in range(i, m):
                    if i == j:
                        terms = []
                        for k in range(n):
                            a, b = glo[:, k, i], ghi[:, k, i]
                            mag = np.maximum(np.abs(a), np.abs(b))
                            mig = np.where((a <= 0) & (b >= 0), 0.0, np.minimum(np.abs(a), np.abs(b)))
                            terms.append(_out(mig * mig, mag * mag))
                        A[i, j] = _sum(terms)
                    else:
                        A[i, j] = A[j, i] = _sum([_mul(glo[:, k, i], ghi[:, k, i], glo[:, k, j], ghi[:, k, j]) for k in range(n)])
            # Z = Y s, C = I - Y A (Y a point matrix)
            Z = [_sum([_mul(Y[:, i, ll], Y[:, i, ll], *s[ll]) for ll in range(m)]) for i in range(m)]
            Cmag = np.zeros((N, m, m))
            C: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
            for i in range(m):
                for j in range(m):
                    ya = _sum([_mul(Y[:, i, k], Y[:, i, k], *A[k, j]) for k in range(m)])
                    one = 1.0 if i == j else 0.0
                    C[i, j] = _out(one - ya[1], one - ya[0])
                    Cmag[:, i, j] = np.maximum(np.abs(C[i, j][0]), np.abs(C[i, j][1]))
            gamma = np.nextafter(np.max(np.sum(Cmag, axis=2), axis=1) * (1 + 4 * m * np.finfo(float).eps), np.inf)
            zmag = np.max(np.stack([np.maximum(np.abs(a), np.abs(b)) for a, b in Z], axis=1), axis=1)
            rho = np.nextafter(zmag / np.nextafter(1.0 - gamma, -np.inf) * (1 + 4 * np.finfo(float).eps), np.inf)
            ok = good & det_ok & (gamma < 1) & np.isfinite(rho)
            rho = np.where(ok, rho, np.inf)
            ulo, uhi = np.empty((N, m)), np.empty((N, m))
            for i in range(m):
                spread = np.nextafter(np.sum(Cmag[:, i, :], axis=1) * rho * (1 + 4 * m * np.finfo(float).eps), np.inf)
                dlo, dhi = _out(Z[i][0] - spread, Z[i][1] + spread)
                # the a-priori box [-rho, rho] holds d too
                dlo, dhi = np.maximum(dlo, -rho), np.minimum(dhi, rho)
                a, b = _out(uc[:, i] + dlo, uc[:, i] + dhi)
                ulo[:, i], uhi[:, i] = np.where(ok, a, -np.inf), np.where(ok, b, np.inf)
        out = (ulo, uhi, ok)
        self._cache = (key, out)
        return out


class SolvedQuantity(Quantity):
    """Entry ``index`` of ``G^+ r + h``: ``law`` a shared :class:`SolvedLaw`, ``h`` an explicit expression
    (enclosed by its own program), ``fallback`` the whole entry as one program (boxes where Krawczyk fails), so
    every box gets a valid enclosure, the tighter of the two where both apply."""

    def __init__(self, law: SolvedLaw, index: int, h: sp.Expr, fallback: Any, label: str = "",
                 widths: np.ndarray | None = None, taylor_width: float | None = None) -> None:
        self.law, self.index, self.label = law, index, label
        self.symbols = law.symbols
        self.h = TaylorProgram(cse_program([h], self.symbols), taylor_width, widths)
        self.fallback = fallback

    def interval(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.atleast_2d(lo), np.atleast_2d(hi)
        ulo, uhi, ok = self.law(lo, hi)
        hlo, hhi = self.h(lo, hi)
        with np.errstate(all="ignore"):
            a, b = _out(ulo[:, self.index] + hlo[:, 0], uhi[:, self.index] + hhi[:, 0])
        if not ok.all():
            flo, fhi = self.fallback(lo[~ok], hi[~ok])
            a[~ok], b[~ok] = flo[:, 0], fhi[:, 0]
        nan = np.isnan(hlo[:, 0]) | np.isnan(hhi[:, 0])  # h undefined on the whole box: not in the domain
        return np.where(nan, np.nan, a), np.where(nan, np.nan, b)

    def point(self, x: np.ndarray) -> np.ndarray:
        a, b = self.fallback(x, x)
        return 0.5 * a[:, 0] + 0.5 * b[:, 0]
