"""Tension distribution for redundantly actuated robots (more cables than degrees of freedom).

When ``m > n`` the IDA-PBC law (2.15) fixes only the generalized force
``f = G u`` (``G`` has full row rank ``n``); every ``u = G^+ f + N lambda``
with ``N`` a basis of ker G gives the same closed loop.  We take the
closed-form choice of Pott (2009), "An improved force distribution algorithm
for over-constrained cable-driven parallel robots": the ``u`` nearest (in the
2-norm) to a reference tension ``u_ref`` inside the bounds,

    u = u_ref + G^T (G G^T)^-1 (f - G u_ref),

and, while a tension leaves ``[lower, upper]``, the most violated one is fixed
at its bound and the rest are recomputed with it removed (at most ``m - n``
times: ``n`` cables must stay free).  ``u_ref`` is the middle of the bounds
when both are finite, ``lower + margin`` (or ``upper - margin``) when only one
is, and 0 when none is (the minimum-norm ``G^+ f``).

The result is continuous in ``(G, f)`` (a tension is fixed exactly when it
reaches its bound), needs only an ``n x n`` positive definite solve per
clamp.  When no clamp sequence meets the bounds the last solution is
returned and the saturation (5.47) clips it; where ``G`` loses rank the result
is NaN (a simulation then stops with ``non_finite``).

The algorithm is written once, as :func:`distribute`, on a flat work vector in the generated code's calling
convention (plain Python that numba accepts), and every user runs that function:

* the simulation: the compiled closed loop's ``dist`` is it compiled by numba
  (:mod:`idapbc.sim._kernel._distribution`), the Python route (``Controller.evaluate``, SciPy) runs it as
  Python;
* the C export: :mod:`idapbc.numeric._export_c` prints it as C99 from its own source
  (:mod:`idapbc.numeric._pyfunc` reads the function's syntax tree into the statement IR, the C printer prints
  that), so the exported C computes the same bits;
* the designs, certificates and bounds: :func:`distribute_tensions` packs ``(G, f, bounds, margin)`` into a work
  vector in the layout of :func:`work_layout` and calls it (the same IEEE operations in the same order as the
  compiled and the printed function: ``tests/test_distribution_agree.py`` checks the three bit for bit).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["distribute", "distribute_footprint", "distribute_tensions", "reference_tensions", "work_layout"]

_PIVOT = 1e-12  # a pivot below this fraction of the largest diagonal entry means the free columns lost rank
W_MARGIN = 2  # the work vector's entry of the reference's distance from a one-sided bound (idapbc.numeric.W_MARGIN)


def reference_tensions(lower: np.ndarray, upper: np.ndarray, margin: float = 1.0) -> np.ndarray:
    """``u_ref`` of the module docstring: mid-range, one-sided ``bound +- margin``, or 0."""
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    flo, fhi = np.isfinite(lo), np.isfinite(hi)
    return np.where(flo & fhi, 0.5 * (np.where(flo, lo, 0.0) + np.where(fhi, hi, 0.0)),
                    np.where(flo, np.where(flo, lo, 0.0) + margin, np.where(fhi, np.where(fhi, hi, 0.0) - margin, 0.0)))


def distribute(w, n, m, oG, of, olo, ohi, ouu, os_):  # noqa: ANN001, ANN201 - numba compiles it as it is
    """The tension distribution on a work vector (the module docstring's algorithm), the only one: compiled by
    numba as the kernel's ``dist`` (:mod:`idapbc.sim._kernel._distribution`), run as plain Python (on an array or
    a list of floats: the same IEEE arithmetic; :func:`distribute_tensions`) and printed as C by the export from
    this source, so it is written in the subset all three accept (scalars, indexing, ``for``/``range``, ``if``,
    ``math``; the list is :mod:`idapbc.numeric._pyfunc`'s, which refuses anything else at export time).

    ``G`` (n x m) is row-major at ``w[oG:]``, ``f`` at ``w[of:]``, the bounds at ``w[olo:]``, ``w[ohi:]``, the
    margin at ``w[W_MARGIN]``; the tensions are written to ``w[ouu:ouu + m]``, which holds the base vector
    (reference, or the bound of a fixed entry) during the iteration; scratch at ``w[os_:]`` (n*n + 2n + 2m
    entries: L D L^T, y, x, the free flags, the last solution).  Each solve is
    ``u = base + G_F^T (G_F G_F^T)^-1 (f - G base)`` on the free entries, by an unpivoted L D L^T; a solve that
    loses rank leaves the last solution in place (all NaN when the first one does).
    """
    oA = os_
    oy = oA + n * n
    ox = oy + n
    ofree = ox + n
    ou = ofree + m
    margin = w[W_MARGIN]
    for a in range(m):
        lo = w[olo + a]
        hi = w[ohi + a]
        flo = math.isfinite(lo)
        fhi = math.isfinite(hi)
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
    for it in range(m - n + 1):  # the solve with every entry free, then one per entry fixed at its bound
        if it > 0:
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
        for i in range(n):  # y = f - G base
            acc = w[of + i]
            for a in range(m):
                acc -= w[oG + i * m + a] * w[ouu + a]
            w[oy + i] = acc
        scale = 0.0
        for i in range(n):  # the lower triangle of A = G_F G_F^T
            for j in range(i + 1):
                acc = 0.0
                for a in range(m):
                    if w[ofree + a] != 0.0:
                        acc += w[oG + i * m + a] * w[oG + j * m + a]
                w[oA + i * n + j] = acc
            scale = max(scale, w[oA + i * n + i])
        scale = max(scale, 1e-300)
        ok = True
        for j in range(n):  # L D L^T in place (L strictly below the diagonal, D on it)
            d = w[oA + j * n + j]
            for k in range(j):
                d -= w[oA + j * n + k] * w[oA + j * n + k] * w[oA + k * n + k]
            if not d > _PIVOT * scale:
                ok = False
                break
            w[oA + j * n + j] = d
            for i in range(j + 1, n):
                acc = w[oA + i * n + j]
                for k in range(j):
                    acc -= w[oA + i * n + k] * w[oA + j * n + k] * w[oA + k * n + k]
                w[oA + i * n + j] = acc / d
        if not ok:
            if it == 0:  # G lost rank at this configuration: no tensions produce f (a run stops non-finite)
                for a in range(m):
                    w[ouu + a] = math.nan
                return
            break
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
            v = w[ouu + a]
            if w[ofree + a] != 0.0:
                for i in range(n):
                    v += w[oG + i * m + a] * w[ox + i]
            w[ou + a] = v
    for a in range(m):
        w[ouu + a] = w[ou + a]


def distribute_footprint(n: int, m: int, oG: int, of: int, olo: int, ohi: int, ouu: int,
                         os_: int) -> tuple[list[int], list[int]]:
    """The entries of ``w`` that :func:`distribute` may read, and those it may write: the lane code copies only
    these between a lane's entries and the scalar array it calls the function on (tests/test_lanes.py checks
    both sets against the function)."""
    scratch = range(os_, os_ + n * n + 2 * n + 2 * m)  # L D L^T, y, x, the free flags, the last solution
    reads = {W_MARGIN, *range(olo, olo + m), *range(ohi, ohi + m), *range(oG, oG + n * m), *range(of, of + n),
             *range(ouu, ouu + m), *scratch}
    return sorted(reads), sorted({*range(ouu, ouu + m), *scratch})


def work_layout(n: int, m: int) -> tuple[int, tuple[int, int, int, int, int, int]]:
    """The size of a work vector holding one problem for :func:`distribute`, and the offsets
    ``(oG, of, olo, ohi, ouu, os_)`` of its arguments: the margin at ``W_MARGIN``, then ``G`` (row-major), ``f``,
    the bounds, the tensions and the scratch (:func:`distribute_tensions` and the C export's wrapper use it)."""
    oG = W_MARGIN + 1
    of = oG + n * m
    olo = of + n
    ohi = olo + m
    ouu = ohi + m
    os_ = ouu + m
    return os_ + n * n + 2 * n + 2 * m, (oG, of, olo, ohi, ouu, os_)


def distribute_tensions(G: np.ndarray, f: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                        margin: float = 1.0) -> np.ndarray:
    """``u`` with ``G u = f`` nearest to the reference tensions, clamped into the bounds (module docstring):
    :func:`distribute` run as Python on a work vector of :func:`work_layout` (a list of floats).

    With no more inputs than coordinates (``m <= n``) there is nothing to distribute: ``u`` is the least-squares
    solution (NumPy's ``lstsq``; the static tensions of a fully constrained robot's certificate).  The simulation
    never distributes then.

    Parameters
    ----------
    G : (n, m) array, m > n, full row rank
    f : (n,) array, the generalized force to produce
    lower, upper : (m,) arrays (infinite entries mean no bound)
    margin : float
        Distance of the reference tension from a one-sided bound.

    Examples
    --------
    >>> G = np.array([[1.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
    >>> u = distribute_tensions(G, np.array([0.0, 2.0]), np.zeros(3), np.full(3, np.inf))
    >>> bool(np.allclose(G @ u, [0.0, 2.0])), u.round(6).tolist()
    (True, [1.0, 1.0, 2.0])
    """
    G = np.asarray(G, dtype=float)
    f = np.asarray(f, dtype=float)
    n, m = G.shape
    if m <= n:
        return np.linalg.lstsq(G, f, rcond=None)[0]
    size, (oG, of, olo, ohi, ouu, os_) = work_layout(n, m)
    w = [0.0] * size
    w[W_MARGIN] = float(margin)
    w[oG:of] = G.reshape(-1).tolist()
    w[of:olo] = f.reshape(n).tolist()
    w[olo:ohi] = np.broadcast_to(np.asarray(lower, dtype=float), (m,)).tolist()
    w[ohi:ouu] = np.broadcast_to(np.asarray(upper, dtype=float), (m,)).tolist()
    distribute(w, n, m, oG, of, olo, ohi, ouu, os_)
    return np.array(w[ouu:ouu + m])
