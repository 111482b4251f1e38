"""The tension distribution of redundantly actuated robots (m > n inputs) on the work vector: the function value
``dist`` that the generated right-hand sides call, and the entries of ``w`` it touches (which the lane code copies)."""

from __future__ import annotations

import numpy as np

from idapbc.numeric import W_MARGIN
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._types import _A, _B, _I, DIST_SIG

__all__ = ["distribute", "distribute_footprint"]

_PIVOT = 1e-12


@_jit(_B(_A, _I, _I, _I, _I, _I, _I), cache=True, error_model="numpy", **_LEAF)
def _solve_free(w, n, m, oG, of, ob, os_):
    """u = base + G_F^T (G_F G_F^T)^-1 (f - G base) on the free entries (flags at os_ + n*n + 2n + m); False if rank lost."""
    oA = os_
    oy = os_ + n * n
    ox = oy + n
    ofree = ox + n
    ou = ofree + m
    for i in range(n):
        acc = w[of + i]
        for a in range(m):
            acc -= w[oG + i * m + a] * w[ob + a]
        w[oy + i] = acc
    scale = 0.0
    for i in range(n):
        for j in range(i + 1):
            acc = 0.0
            for a in range(m):
                if w[ofree + a] != 0.0:
                    acc += w[oG + i * m + a] * w[oG + j * m + a]
            w[oA + i * n + j] = acc
        scale = max(scale, w[oA + i * n + i])
    scale = max(scale, 1e-300)
    # L D L^T in place (L strictly below the diagonal, D on it)
    for j in range(n):
        d = w[oA + j * n + j]
        for k in range(j):
            d -= w[oA + j * n + k] ** 2 * w[oA + k * n + k]
        if not d > _PIVOT * scale:
            return False
        w[oA + j * n + j] = d
        for i in range(j + 1, n):
            acc = w[oA + i * n + j]
            for k in range(j):
                acc -= w[oA + i * n + k] * w[oA + j * n + k] * w[oA + k * n + k]
            w[oA + i * n + j] = acc / d
    for i in range(n):
        acc = w[oy + i]
        for k in range(i):
            acc -= w[oA + i * n + k] * w[oy + k]
        w[oy + i] = acc
    for i in range(n - 1, -1, -1):
        acc = w[oy + i] / w[oA + i * n + i]
        for k in range(i + 1, n):
            acc -= w[oA + k * n + i] * w[ox + k]
        w[ox + i] = acc
    for a in range(m):
        v = w[ob + a]
        if w[ofree + a] != 0.0:
            for i in range(n):
                v += w[oG + i * m + a] * w[ox + i]
        w[ou + a] = v
    return True


def distribute_footprint(n: int, m: int, oG: int, of: int, olo: int, ohi: int, ouu: int,
                         os_: int) -> tuple[list[int], list[int]]:
    """The entries of ``w`` that :func:`distribute` (and ``_solve_free``) may read, and those they may write: the
    lane code copies only these between a lane's entries and the scalar array it calls the function on
    (tests/test_lanes.py checks both sets against the function)."""
    scratch = range(os_, os_ + n * n + 2 * n + 2 * m)  # L D L^T, y, x, the free flags, the last solution
    reads = {W_MARGIN, *range(olo, olo + m), *range(ohi, ohi + m), *range(oG, oG + n * m), *range(of, of + n),
             *range(ouu, ouu + m), *scratch}
    return sorted(reads), sorted({*range(ouu, ouu + m), *scratch})


@_jit(DIST_SIG, cache=True, error_model="numpy", **_LEAF)
def distribute(w, n, m, oG, of, olo, ohi, ouu, os_):
    """Tensions with ``G u = f`` nearest the reference, clamped (the algorithm of control/_redundant.py) into w[ouu:].

    ``G`` is row-major at ``w[oG:]``, ``f`` at ``w[of:]``, scratch at ``w[os_:]`` (n*n + 2n + 2m entries);
    ``w[ouu:]`` holds the base vector (reference, or the bound of a fixed entry) during the iteration.
    A failed solve leaves the last solution in place (``_solve_free`` writes only on success).
    """
    ofree = os_ + n * n + 2 * n
    ou = ofree + m
    margin = w[W_MARGIN]
    for a in range(m):
        lo = w[olo + a]
        hi = w[ohi + a]
        flo = np.isfinite(lo)
        fhi = np.isfinite(hi)
        if flo and fhi:
            ref = 0.5 * (lo + hi)
        elif flo:
            ref = lo + margin
        elif fhi:
            ref = hi - margin
        else:
            ref = 0.0
        w[ouu + a] = ref
        w[ofree + a] = 1.0
    if not _solve_free(w, n, m, oG, of, ouu, os_):
        for a in range(m):  # G lost rank at this configuration: no tensions produce f (the run stops non-finite)
            w[ouu + a] = np.nan
        return
    for _ in range(m - n):
        worst = 0.0
        which = -1
        for a in range(m):
            if w[ofree + a] != 0.0:
                v = max(w[olo + a] - w[ou + a], w[ou + a] - w[ohi + a])
                if v > worst:
                    worst = v
                    which = a
        if which < 0:
            break
        if w[olo + which] - w[ou + which] > w[ou + which] - w[ohi + which]:
            w[ouu + which] = w[olo + which]
        else:
            w[ouu + which] = w[ohi + which]
        w[ofree + which] = 0.0
        if not _solve_free(w, n, m, oG, of, ouu, os_):
            break
    for a in range(m):
        w[ouu + a] = w[ou + a]
