"""The least-squares law ``u = (G^T G)^-1 G^T r + h`` enclosed through its structure, not one expanded expression.

The symbolic ``adj(G^T G) G^T r / det(G^T G)`` of a cable robot has thousands of operations, and its natural
interval extension (and its mean-value form) overestimates the range 70x (4x) on boxes a thousandth of the set
wide: ``det`` and ``adj`` cancel.  Here, on each box ``X`` with centre ``c``:

1. ``u_c`` solves the normal equations at ``c`` (floating point: any point will do) and ``Y ~ (G_c^T G_c)^-1``;
2. every ``u(x) = u_c + d`` of the box solves ``A(x) d = s(x)``, ``A = G^T G``, ``s = G^T (r - G u_c)``, so
   ``d = Y s + (I - Y A) d`` (Krawczyk): with ``gamma = ||I - Y A(X)||_inf < 1``,
   ``||d||_inf <= ||Y s||_inf / (1 - gamma)``;
3. ``u + h`` is then in ``u_c + (Y s + h)(X) + (I - Y A(X)) [-rho, rho]``, where ``Y s + h`` is one program of
   ``x`` (``u_c`` and ``Y`` point parameters, natural extension intersected with the mean-value form): the
   first-order term keeps the correlation of ``G``, ``r`` and ``h`` in the box; the last term is second order.

Boxes where ``gamma >= 1`` (too wide, or ``G^T G`` not proved invertible) get the natural extension of the
symbolic law (usually infinite), so branch and bound splits them.  ``h`` (the damping term, or the momentum
spread ``+- sqrt(2 K a^T Md a)``) is an explicit expression without the inverse.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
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


def _float_function(exprs: list[sp.Expr], symbols: tuple[sp.Symbol, ...]) -> Callable[[np.ndarray], np.ndarray] | None:
    """``x (N, d) -> values (N, k)`` in floating point (symengine's ``Lambdify`` with common subexpressions): the
    branch and bound's values at box centres, which are estimates (points of the set), never bounds, so they need
    no outward rounding.  ``None`` where symengine cannot convert an expression."""
    try:
        import symengine as se

        from idapbc.expr import to_symengine

        conv, _ = to_symengine([*exprs, *symbols])
        fn = se.Lambdify(list(conv[len(exprs):]), list(conv[: len(exprs)]), cse=True)
        probe = np.asarray(fn(np.zeros((2, len(symbols)))), dtype=float)
        if probe.shape != (2, len(exprs)):
            return None
    except (ImportError, TypeError, ValueError, RuntimeError, AttributeError, NotImplementedError, KeyError):
        return None

    def f(x: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            return np.asarray(fn(np.ascontiguousarray(x, dtype=float)), dtype=float).reshape(x.shape[0], len(exprs))

    return f


class SolvedLaw:
    """Columns ``u_i(x) + h(x)`` with ``u = G(x)^+ r(x)`` on stacks of boxes (module docstring); ``G`` n x m
    (``m <= n``), ``r`` n entries, ``h`` a list of ``(i, h(x))`` pairs, one per column (default: ``u`` itself,
    ``[(0, 0), ..., (m - 1, 0)]``).

    On a box with centre ``c``: ``u_c`` solves the normal equations at ``c``, ``Y ~ (G_c^T G_c)^-1``, and
    ``d = u - u_c`` solves ``A(x) d = s(x)`` with ``A = G^T G``, ``s = G^T (r - G u_c)``.  Krawczyk's identity
    ``d = Y s + (I - Y A) d`` splits ``u + h`` into ``u_c + (Y s(x) + h(x)) + (I - Y A(x)) d``: the middle term is
    ONE program of ``x`` (``u_c`` and ``Y`` its point parameters), enclosed by its natural extension intersected with
    its mean-value form, so the correlation of ``G``, ``r`` and ``h`` inside the box is kept (enclosing ``G``, the
    residual and ``h`` separately and multiplying intervals overestimates the law's variation 30-100x on small
    boxes); the last term is second order (``I - Y A`` and ``d`` both shrink with the box), bounded through
    ``||d||_inf <= ||Y s||_inf / (1 - gamma)``, ``gamma = ||I - Y A(X)||_inf < 1``.
    """

    def __init__(self, G: sp.Matrix, r: sp.Matrix, symbols: Sequence[sp.Symbol], widths: np.ndarray,
                 taylor_width: float | None, h: Sequence[tuple[int, sp.Expr]] | None = None) -> None:
        self.n, self.m = G.shape
        m = self.m
        self.symbols = tuple(symbols)
        d = len(self.symbols)
        U = [sp.Dummy(f"u{j}") for j in range(m)]
        Ys = [[sp.Dummy(f"y{i}_{j}") for j in range(m)] for i in range(m)]
        self._U = U
        params = (*self.symbols, *U, *[y for row in Ys for y in row])
        s_expr = G.T * (r - G * sp.Matrix(U))
        ys = [sp.Add(*[Ys[i][j] * s_expr[j] for j in range(m)]) for i in range(m)]
        hs = [(int(i), sp.sympify(e)) for i, e in h] if h is not None else [(i, sp.Integer(0)) for i in range(m)]
        self.index = np.array([i for i, _ in hs], dtype=int)
        scale = np.concatenate([widths, np.ones(len(params) - d)])
        # [Y s (m), (Y s)_i + h for each column] and A = G^T G (m x m): programs of x, u_c and Y given as points
        self.Z = TaylorProgram(cse_program([*ys, *[ys[i] + e for i, e in hs]], params), taylor_width, scale, active=d)
        self.A = TaylorProgram(cse_program(list(G.T * G), self.symbols), taylor_width, widths)
        self.Gr = IntervalProgram([*list(G), *list(r)], self.symbols)
        self._cache: tuple[bytes, Any] | None = None
        self._parts = (list(G), list(r), [e for _, e in hs])

    def float_parts(self) -> Any:
        """``x (N, d) -> (N, k)``: the columns at points in floating point (``G``, ``r``, ``h`` by symengine's
        ``Lambdify``, the normal equations solved per point): estimates at box centres, never bounds.  ``None``
        where symengine cannot convert an expression."""
        G, r, hs = self._parts
        fn = _float_function([*G, *r, *hs], self.symbols)
        if fn is None:
            return None
        n, m, index = self.n, self.m, self.index

        def f(x: np.ndarray) -> np.ndarray:
            N = x.shape[0]
            v = fn(x)
            with np.errstate(all="ignore"):
                Gc, rc, hc = v[:, : n * m].reshape(N, n, m), v[:, n * m: n * m + n], v[:, n * m + n:]
                A = np.einsum("nki,nkj->nij", Gc, Gc)
                b = np.einsum("nki,nk->ni", Gc, rc)
                good = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(b), axis=1)
                good &= np.abs(np.linalg.det(np.where(good[:, None, None], A, np.eye(m)))) > 1e-300
                u = np.linalg.solve(np.where(good[:, None, None], A, np.eye(m)), np.where(good[:, None], b, 0.0)[:, :, None])[:, :, 0]
                out = u[:, index] + hc
            return np.where(good[:, None], out, np.nan)

        return f

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(lo, hi, ok)`` of the columns: shapes (N, k), (N, k), (N,); ``ok`` False where Krawczyk's test failed."""
        key = lo.tobytes() + hi.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        N, n, m = lo.shape[0], self.n, self.m
        eps = np.finfo(float).eps
        with np.errstate(all="ignore"):
            c = np.minimum(np.maximum(0.5 * lo + 0.5 * hi, lo), hi)
            glo, ghi = self.Gr(c, c)
            gr = 0.5 * glo + 0.5 * ghi
            Gc, rc = gr[:, : n * m].reshape(N, n, m), gr[:, n * m:]
            Ac = np.einsum("nki,nkj->nij", Gc, Gc)
            good = np.all(np.isfinite(Ac), axis=(1, 2)) & np.all(np.isfinite(rc), axis=1)
            Ac = np.where(good[:, None, None], Ac, np.eye(m))
            det_ok = np.abs(np.linalg.det(Ac)) > 1e-300
            Ac = np.where(det_ok[:, None, None], Ac, np.eye(m))
            Y = np.linalg.inv(Ac)
            bc = np.einsum("nki,nk->ni", Gc, np.where(good[:, None], rc, 0.0))
            uc = np.einsum("nij,nj->ni", Y, bc)
            uc = np.where(np.isfinite(uc), uc, 0.0)
            Yf = Y.reshape(N, m * m)
            zlo, zhi = self.Z(np.concatenate([lo, uc, Yf], axis=1), np.concatenate([hi, uc, Yf], axis=1))
            alo, ahi = self.A(lo, hi)
            alo, ahi = alo.reshape(N, m, m), ahi.reshape(N, m, m)
            # C = I - Y A(X) (Y a point matrix), its magnitude, gamma = ||C||_inf
            Cmag = np.zeros((N, m, m))
            for i in range(m):
                for j in range(m):
                    ya = _sum([_mul(Y[:, i, k], Y[:, i, k], alo[:, k, j], ahi[:, k, j]) for k in range(m)])
                    one = 1.0 if i == j else 0.0
                    clo, chi = _out(one - ya[1], one - ya[0])
                    Cmag[:, i, j] = np.maximum(np.abs(clo), np.abs(chi))
            gamma = np.nextafter(np.max(np.sum(Cmag, axis=2), axis=1) * (1 + 4 * m * eps), np.inf)
            zmag = np.max(np.maximum(np.abs(zlo[:, :m]), np.abs(zhi[:, :m])), axis=1)
            rho = np.nextafter(zmag / np.nextafter(1.0 - gamma, -np.inf) * (1 + 4 * eps), np.inf)
            ok = good & det_ok & (gamma < 1) & np.isfinite(rho) & np.all(np.isfinite(zlo) & np.isfinite(zhi), axis=1)
            rho = np.where(ok, rho, np.inf)
            k = self.index.size
            ulo, uhi = np.empty((N, k)), np.empty((N, k))
            for col, i in enumerate(self.index):
                spread = np.nextafter(np.sum(Cmag[:, i, :], axis=1) * rho * (1 + 4 * m * eps), np.inf)
                a, b = _out(uc[:, i] + zlo[:, m + col], uc[:, i] + zhi[:, m + col])
                a, b = _out(a - spread, b + spread)
                ulo[:, col], uhi[:, col] = np.where(ok, a, -np.inf), np.where(ok, b, np.inf)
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
