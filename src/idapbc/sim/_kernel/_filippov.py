"""Exact-sign laws: Filippov's solution through the controller's sign modes (one run, Dormand-Prince 5(4)).

A law with ``nsg`` sign channels (``eps = 0`` of ``robust``, ``smc-planar``, ``smc-spatial``) writes its sign values
``sigma_k`` as the last ``nsg`` entries of the state (controller states with rate 0) and, as its first ``nsg`` mode
switches, the margins ``sigma_k s_k`` of its surfaces ``s_k(x)`` (so ``s_k`` is the margin with ``sigma_k = 1``).
Each channel is in one of three modes:

* ``+1`` / ``-1``: ``sigma_k`` is that value; the margin ``sigma_k s_k`` going from >= 0 to < 0 (the surface
  crossed) is located by bisection on the step's interpolant, like any mode switch, and the step is cut there;
* ``0``, sliding: on ``s_k = 0`` when the vector fields of both sides point into the surface.  The flow is
  Filippov's convex combination ``alpha f+ + (1 - alpha) f-`` with the ``alpha`` in [0, 1] that keeps
  ``s_k' = 0``; with r channels sliding at once, the multilinear combination of the 2^r fields ``f_v`` of the
  sign vertices ``v in {-1, 1}^r`` (weights ``prod alpha_a`` or ``1 - alpha_a``), ``alpha`` from ``s_j' = 0`` by
  Newton's method (:func:`settle`, re-solved at every stage; ``ds/dx . f_v`` is a central difference of the switch
  function along ``f_v``).  Where the law is affine in the sign this is the law at ``sign = 2 alpha - 1``
  (Utkin's equivalent control), one Newton step; where an input saturates across the surface it is still
  Filippov's combination (not the law at ``2 alpha - 1``, which is what the state's sign entry records).  The
  channel leaves the surface when ``alpha`` leaves [0, 1] (``1 - |2 alpha - 1|`` below ``-SLIDE_TOL``, the finite
  difference's error; located by bisection), into the mode ``sign(2 alpha - 1)``.  A boundary case
  ``|2 alpha - 1| = 1`` (a gain that exactly equals the term it must dominate, as kappa of (7.5)) is thereby a
  sliding mode, not an endless sequence of crossings.

At a crossing the channel slides if, with the other sliding channels re-solved, its alpha is in [0, 1] and
``d s_k'/d alpha_k < 0`` (both sides point into the surface), alone or jointly with channels on their own surface
there (sliding on an intersection); otherwise it crosses (``sigma_k`` flips).  A crossing where the sign has no
effect on the field (its input saturated on both sides) cuts no step.  The states stored at the samples carry
``2 alpha - 1`` in the sliding channels' entries.  ``counts`` returns (crossings, sliding entries, sliding exits,
steps taken while a channel slides).

The loop is :func:`._driver.drive` on :class:`FilippovField` (the hooks of :mod:`._fields` below).  Not here: a
zero-order hold (a sampled sign law runs on :func:`run_one`, whose mode switches track the sign at the samples) and
DOP853 (the field is integrated with RK45's tableau, :func:`._dopri5.attempt45`, and step control).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import types as nt

from idapbc.sim._kernel._driver import drive
from idapbc.sim._kernel._events import crossings
from idapbc.sim._kernel._fields import (
    accepted,
    crossing,
    event_law,
    field,
    implements,
    jump,
    margins,
    metrics_at,
    metrics_point,
    prepare,
    prepare_row,
    stage,
    start,
)
from idapbc.sim._kernel._methods import interpolate
from idapbc.sim._kernel._metrics import accumulate
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._scalar import FUNCTIONS_T
from idapbc.sim._kernel._types import _A, _A2, _B, _F, _I, _IA, DIST_T, LEN_T, OBS_T, RHS_T, SW_T

__all__ = ["FD_STEP", "MAX_SIGNS", "SLIDE_TOL", "FilippovField", "init_modes", "run_filippov", "run_filippov_f", "settle"]

FD_STEP = 1e-6  # the central difference's step along v, relative to max(1, |x|_inf) / |v|_inf
MAX_SIGNS = 4  # sign channels of one law (2^4 vertex fields per evaluation while all slide)
NEAR = 1e-10  # |s_j| <= NEAR (1 + |x|_inf): channel j is on its surface (a joint sliding mode is tried with it)
INERT = 1e-12  # a sign whose two values change the field by less (relative) has no effect: its crossing cuts no step
SLIDE_TOL = 1e-6  # |sigma| <= 1 + tol on a sliding mode: alpha in [0, 1] up to the finite difference's error


@_jit(_F(SW_T, _F, _A, _A, _I, _A, _A, _A, _A, _I), cache=True, error_model="numpy", **_LEAF)
def _ddir(switch, t, x, w, nsg, v, xs, swa, swb, j):
    """``ds_j/dx . v`` by a central difference of the switch function (the sign entries of x set to +1)."""
    NX = x.shape[0]
    xn = 1.0
    vn = 0.0
    for i in range(NX):
        xn = max(xn, abs(x[i]))
        vn = max(vn, abs(v[i]))
    if vn == 0.0:
        return 0.0
    d = FD_STEP * xn / vn
    iz = NX - nsg
    for i in range(NX):
        xs[i] = x[i] + d * v[i]
    for k in range(nsg):
        xs[iz + k] = 1.0
    switch(t, xs.ctypes, w.ctypes, swa.ctypes)
    for i in range(NX):
        xs[i] = x[i] - d * v[i]
    for k in range(nsg):
        xs[iz + k] = 1.0
    switch(t, xs.ctypes, w.ctypes, swb.ctypes)
    return (swa[j] - swb[j]) / (2.0 * d)


@_jit(_F(_A, _I, _I, _I), cache=True, error_model="numpy", **_LEAF)
def _weight(alpha, r, v, skip):
    """Vertex v's weight ``prod_a (alpha_a if bit a of v else 1 - alpha_a)`` (factor ``skip`` left out; -1: none)."""
    wv = 1.0
    for a in range(r):
        if a != skip:
            wv *= alpha[a] if (v >> a) & 1 else 1.0 - alpha[a]
    return wv


@_jit(_B(RHS_T, SW_T, DIST_T, _F, _A, _A, _I, _A, _A2, _A2, _A, _A, _A2, _IA, _A), cache=True, error_model="numpy", **_LEAF)
def settle(rhs, switch, dist, t, x, w, nsg, mode, XB, FK, swa, swb, AM, idx, sol):
    """Filippov's weights of the sliding channels at ``x`` (module docstring): their ``sign = 2 alpha - 1`` into
    x's sign entries (the others get their mode), the fields of the 2^r vertices into FK[:2^r] (for
    :func:`_frhs`); ``sol[k]`` gets ``d s_k'/d alpha_k`` (< 0: the surface attracts).  False when the Newton
    iteration on ``s_j'(alpha) = 0`` meets a singular Jacobian (alpha then 1/2)."""
    NX = x.shape[0]
    iz = NX - nsg
    r = 0
    for k in range(nsg):
        if mode[k] == 0.0:
            idx[r] = k
            r += 1
        else:
            x[iz + k] = mode[k]
    if r == 0:
        return True
    xs = XB[1]
    nv = 1 << r
    # the vertices sign in {-1, 1}^r: their fields, and D[v, j] = ds_j/dx . f_v in AM[v, 5 + j]
    for v in range(nv):
        for a in range(r):
            x[iz + idx[a]] = 1.0 if (v >> a) & 1 else -1.0
        rhs(t, x.ctypes, w.ctypes, FK[v].ctypes, dist)
        for a in range(r):
            AM[v, 5 + a] = _ddir(switch, t, x, w, nsg, FK[v], xs, swa, swb, idx[a])
    alpha = XB[2]
    for a in range(r):
        alpha[a] = 0.5
    ok = True
    for _ in range(30):  # Newton on the multilinear s'(alpha) (one step when the law is affine in the sign)
        for j in range(r):
            g = 0.0
            for v in range(nv):
                g += _weight(alpha, r, v, -1) * AM[v, 5 + j]
            AM[j, 4] = -g
            for c in range(r):
                d = 0.0
                for v in range(nv):
                    d += (1.0 if (v >> c) & 1 else -1.0) * _weight(alpha, r, v, c) * AM[v, 5 + j]
                AM[j, c] = d
        for j in range(r):
            sol[idx[j]] = AM[j, j]
        for c in range(r):  # Gauss elimination with partial pivoting on [J | -g]
            piv = c
            for a in range(c + 1, r):
                if abs(AM[a, c]) > abs(AM[piv, c]):
                    piv = a
            if AM[piv, c] == 0.0:
                ok = False
                break
            if piv != c:
                for e in range(5):
                    if e < r or e == 4:
                        tmp = AM[c, e]
                        AM[c, e] = AM[piv, e]
                        AM[piv, e] = tmp
            for a in range(c + 1, r):
                fac = AM[a, c] / AM[c, c]
                for e in range(c, r):
                    AM[a, e] -= fac * AM[c, e]
                AM[a, 4] -= fac * AM[c, 4]
        if not ok:
            for a in range(r):
                alpha[a] = 0.5
            break
        step = 0.0
        for c in range(r - 1, -1, -1):
            acc = AM[c, 4]
            for e in range(c + 1, r):
                acc -= AM[c, e] * AM[e, 4]
            AM[c, 4] = acc / AM[c, c]
            step = max(step, abs(AM[c, 4]))
        for a in range(r):
            alpha[a] += AM[a, 4]
        if step <= 1e-13:
            break
    for a in range(r):
        x[iz + idx[a]] = 2.0 * alpha[a] - 1.0
    return ok


@_jit(nt.void(RHS_T, SW_T, DIST_T, _F, _A, _A, _A, _I, _A, _A2, _A2, _A, _A, _A2, _IA, _A), cache=True, error_model="numpy", **_LEAF)
def _frhs(rhs, switch, dist, t, x, w, dx, nsg, mode, XB, FK, swa, swb, AM, idx, sol):
    """The Filippov vector field at ``x`` (into dx): the combination ``sum_v weight_v f_v`` of the vertices'
    fields while channels slide (the law at ``sign = 2 alpha - 1`` left in w, for the metrics), else the law."""
    xw = XB[0]
    NX = x.shape[0]
    for i in range(NX):
        xw[i] = x[i]
    settle(rhs, switch, dist, t, xw, w, nsg, mode, XB, FK, swa, swb, AM, idx, sol)
    rhs(t, xw.ctypes, w.ctypes, dx.ctypes, dist)
    r = 0
    for k in range(nsg):
        if mode[k] == 0.0:
            r += 1
    if r == 0:
        return
    alpha = XB[2]
    for i in range(NX):
        dx[i] = 0.0
    for v in range(1 << r):
        wv = _weight(alpha, r, v, -1)
        for i in range(NX):
            dx[i] += wv * FK[v, i]


@_jit(nt.void(RHS_T, SW_T, DIST_T, _F, _A, _A, _I, _A, _A, _A2, _A2, _A, _A, _A2, _IA, _A), cache=True, error_model="numpy", **_LEAF)
def _margins(rhs, switch, dist, t, x, w, nsg, mode, out, XB, FK, swa, swb, AM, idx, sol):
    """Per channel: ``sigma_k s_k`` in mode +-1, ``1 + SLIDE_TOL - |sigma_k|`` while sliding (>= 0 while the mode
    holds)."""
    xw = XB[3]
    for i in range(x.shape[0]):
        xw[i] = x[i]
    settle(rhs, switch, dist, t, xw, w, nsg, mode, XB, FK, swa, swb, AM, idx, sol)
    switch(t, xw.ctypes, w.ctypes, swa.ctypes)
    iz = x.shape[0] - nsg
    for k in range(nsg):
        out[k] = swa[k] if mode[k] != 0.0 else 1.0 + SLIDE_TOL - abs(xw[iz + k])


@_jit(_B(RHS_T, SW_T, DIST_T, _F, _A, _A, _I, _A, _I, _F, _A2, _A2, _A, _A, _A2, _IA, _A), cache=True, error_model="numpy")
def _try_slide(rhs, switch, dist, t, x, w, nsg, mode, k, fallback, XB, FK, swa, swb, AM, idx, sol):
    """Channel k (mode already 0) slides if its equivalent sigma is in [-1, 1] and attractive (A_kk < 0), alone
    or, failing that, together with the channels on their own surface at x (``|s_j| <= NEAR (1 + |x|_inf)``:
    sliding on the intersection of surfaces); else its mode becomes ``fallback`` (0: the side the flow with
    sigma_k = +1 moves to).  Whether it slides."""
    NX = x.shape[0]
    iz = NX - nsg
    xw = XB[4]
    for i in range(NX):
        xw[i] = x[i]
    ok = settle(rhs, switch, dist, t, xw, w, nsg, mode, XB, FK, swa, swb, AM, idx, sol)
    if ok and sol[k] < 0.0 and abs(xw[iz + k]) <= 1.0 + SLIDE_TOL:
        return True
    xn = 1.0
    for i in range(NX):
        xn = max(xn, abs(x[i]))
        xw[i] = x[i]
    for j in range(nsg):
        xw[iz + j] = 1.0
    switch(t, xw.ctypes, w.ctypes, swa.ctypes)
    old = mode.copy()
    joined = False
    for j in range(nsg):
        if j != k and mode[j] != 0.0 and abs(swa[j]) <= NEAR * xn:
            mode[j] = 0.0
            joined = True
    if joined:
        for i in range(NX):
            xw[i] = x[i]
        ok = settle(rhs, switch, dist, t, xw, w, nsg, mode, XB, FK, swa, swb, AM, idx, sol)
        for j in range(nsg):
            if mode[j] == 0.0 and old[j] != 0.0 and j != k or j == k:
                ok = ok and sol[j] < 0.0 and abs(xw[iz + j]) <= 1.0 + SLIDE_TOL
        if ok:
            return True
        for j in range(nsg):
            mode[j] = old[j]
        mode[k] = 0.0
    if fallback == 0.0:
        mode[k] = 1.0
        for i in range(x.shape[0]):
            xw[i] = x[i]
        settle(rhs, switch, dist, t, xw, w, nsg, mode, XB, FK, swa, swb, AM, idx, sol)
        f1 = XB[5]
        rhs(t, xw.ctypes, w.ctypes, f1.ctypes, dist)
        fallback = 1.0 if _ddir(switch, t, xw, w, nsg, f1, XB[1], swa, swb, k) >= 0.0 else -1.0
    mode[k] = fallback
    return False


@_jit(_F(RHS_T, DIST_T, _F, _A, _A, _I, _I, _A2), cache=True, error_model="numpy", **_LEAF)
def _effect(rhs, dist, t, x, w, nsg, k, XB):
    """``|f(sigma_k = +1) - f(sigma_k = -1)|_inf / (1 + |f|_inf)`` at ``x``: what the sign of channel k changes."""
    NX = x.shape[0]
    xw = XB[4]
    for i in range(NX):
        xw[i] = x[i]
    xw[NX - nsg + k] = 1.0
    rhs(t, xw.ctypes, w.ctypes, XB[5].ctypes, dist)
    xw[NX - nsg + k] = -1.0
    rhs(t, xw.ctypes, w.ctypes, XB[2].ctypes, dist)
    d = 0.0
    fn = 0.0
    for i in range(NX):
        d = max(d, abs(XB[5, i] - XB[2, i]))
        fn = max(fn, abs(XB[5, i]))
    return d / (1.0 + fn)


@_jit(nt.void(RHS_T, SW_T, DIST_T, _F, _A, _A, _I, _A, _A2, _A2, _A, _A, _A2, _IA, _A), cache=True, error_model="numpy")
def init_modes(rhs, switch, dist, t, x, w, nsg, mode, XB, FK, swa, swb, AM, idx, sol):
    """The sign modes at the initial state: ``sign(s_k)``; on a surface (``s_k = 0``, e.g. the robust law's
    passive output at rest), sliding if both sides point into it, else the side the flow moves to."""
    NX = x.shape[0]
    iz = NX - nsg
    xw = XB[3]
    for i in range(NX):
        xw[i] = x[i]
    for k in range(nsg):
        xw[iz + k] = 1.0
    switch(t, xw.ctypes, w.ctypes, swa.ctypes)
    on = np.zeros(nsg, dtype=np.bool_)
    for k in range(nsg):
        on[k] = swa[k] == 0.0
        mode[k] = -1.0 if swa[k] < 0.0 else 1.0
    for k in range(nsg):
        if on[k]:
            mode[k] = 0.0
            _try_slide(rhs, switch, dist, t, x, w, nsg, mode, k, 0.0, XB, FK, swa, swb, AM, idx, sol)
    settle(rhs, switch, dist, t, x, w, nsg, mode, XB, FK, swa, swb, AM, idx, sol)


FilippovField = namedtuple(
    "FilippovField", ["rhs", "dist", "switch", "nsg", "mode", "XB", "FK", "swa", "swb", "AM", "idx", "sol", "counts", "ys"]
)
FilippovField.__doc__ = """A sign law's Filippov field (:mod:`._fields`): the loop's functions, the channels' modes, the scratch of
:func:`settle` and the mode counts."""


@implements(stage, FilippovField)
def _stage_filippov(fld, t, x, w, K, s):
    _frhs(fld.rhs, fld.switch, fld.dist, t, x, w, K[s], fld.nsg, fld.mode, fld.XB, fld.FK, fld.swa, fld.swb, fld.AM, fld.idx, fld.sol)


@implements(field, FilippovField)
def _field_filippov(fld, t, x, w, out):
    _frhs(fld.rhs, fld.switch, fld.dist, t, x, w, out, fld.nsg, fld.mode, fld.XB, fld.FK, fld.swa, fld.swb, fld.AM, fld.idx, fld.sol)


@implements(start, FilippovField)
def _start_filippov(fld, t, y, w):
    init_modes(fld.rhs, fld.switch, fld.dist, t, y, w, fld.nsg, fld.mode, fld.XB, fld.FK, fld.swa, fld.swb, fld.AM, fld.idx, fld.sol)
    for k in range(fld.nsg):
        if fld.mode[k] == 0.0:
            fld.counts[1] += 1


@implements(margins, FilippovField)
def _margins_filippov(fld, t, x, w, out):
    _margins(fld.rhs, fld.switch, fld.dist, t, x, w, fld.nsg, fld.mode, out, fld.XB, fld.FK, fld.swa, fld.swb, fld.AM, fld.idx, fld.sol)


@implements(event_law, FilippovField)
def _event_law_filippov(fld, held, t, x, w, scratch):
    _frhs(fld.rhs, fld.switch, fld.dist, t, x, w, scratch, fld.nsg, fld.mode, fld.XB, fld.FK, fld.swa, fld.swb, fld.AM, fld.idx, fld.sol)


@implements(accepted, FilippovField)
def _accepted_filippov(fld):
    for k in range(fld.nsg):
        if fld.mode[k] == 0.0:
            fld.counts[3] += 1
            break


@implements(crossing, FilippovField)
def _crossing_filippov(fld, method, t, y, K, F, h, w, ytmp, nsw, sw_old, sw_new, sw_mid, sw_flags, b_s, t_stop, t_new, y_new):
    # a surface crossed (mode +-1) or alpha leaving [0, 1] (sliding); a sign without effect cuts no step
    nsg = fld.nsg
    NX = y.shape[0]
    interpolate(method, y, K, F, h, b_s, ytmp)
    margins(fld, t + b_s * h, ytmp, w, sw_mid)
    crossings(sw_mid, sw_old, nsw, sw_flags)
    inert = True
    for k in range(nsg):
        if sw_flags[k] != 0.0 and (
            fld.mode[k] == 0.0
            or _effect(fld.rhs, fld.dist, t + b_s * h, ytmp, w, nsg, k, fld.XB) > INERT
            or _effect(fld.rhs, fld.dist, t_new, y_new, w, nsg, k, fld.XB) > INERT
        ):
            inert = False
    if inert:  # the sign has no effect there (e.g. its input saturated): the step stands, the mode follows s
        for k in range(nsg):
            if sw_flags[k] != 0.0:
                fld.mode[k] = -fld.mode[k]
                y_new[NX - nsg + k] = fld.mode[k]
                fld.counts[0] += 1
        margins(fld, t_new, y_new, w, sw_new)
        fld.rhs(t_new, y_new.ctypes, w.ctypes, K[6].ctypes, fld.dist)  # the field after the flip (the same, up to INERT)
        return False
    return t + b_s * h < t_stop  # before any terminal event (found again after the change of mode)


@implements(prepare, FilippovField)
def _prepare_filippov(fld, t, x, w):
    settle(fld.rhs, fld.switch, fld.dist, t, x, w, fld.nsg, fld.mode, fld.XB, fld.FK, fld.swa, fld.swb, fld.AM, fld.idx, fld.sol)


@implements(prepare_row, FilippovField)
def _prepare_row_filippov(fld, t, Y, k, w):
    prepare(fld, t, Y[k], w)


@implements(metrics_point, FilippovField)
def _metrics_point_filippov(fld, t, x, w, scratch, observe, nm, macc, target, band):
    fld.rhs(t, x.ctypes, w.ctypes, scratch.ctypes, fld.dist)  # the law at x (the sliding channels' sigma) into w
    accumulate(macc, t, x, w, nm, target, band, observe(x.ctypes, w.ctypes, fld.dist))


@implements(metrics_at, FilippovField)
def _metrics_at_filippov(fld, held, t, x, w, scratch, observe, nm, macc, target, band):
    ys = fld.ys
    for i in range(x.shape[0]):
        ys[i] = x[i]
    prepare(fld, t, ys, w)
    metrics_point(fld, t, ys, w, scratch, observe, nm, macc, target, band)


@implements(jump, FilippovField)
def _jump_filippov(fld, stream, t, x, y, w, flags, scratch, observe, nm, macc, target, band):
    nsg = fld.nsg
    mode = fld.mode
    counts = fld.counts
    prepare(fld, t, x, w)
    iz = x.shape[0] - nsg
    for k in range(nsg):
        if flags[k] == 0.0:
            continue
        if mode[k] == 0.0:  # alpha left [0, 1]: the flow leaves the surface to the side sign(sigma)
            mode[k] = 1.0 if x[iz + k] > 0.0 else -1.0
            counts[2] += 1
        else:  # the surface is reached: slide if both sides point into it, else cross
            old = mode[k]
            mode[k] = 0.0
            if _try_slide(
                fld.rhs, fld.switch, fld.dist, t, x, w, nsg, mode, k, -old, fld.XB, fld.FK, fld.swa, fld.swb, fld.AM, fld.idx, fld.sol
            ):
                counts[1] += 1
            else:
                counts[0] += 1
    for i in range(y.shape[0]):
        y[i] = x[i]
    prepare(fld, t, y, w)
    if stream:  # the metrics after the change of mode (the new sigma)
        metrics_point(fld, t, y, w, scratch, observe, nm, macc, target, band)


_ARGS = (_I, _I, _A, _A, _A, _B, _A, _A, _B, _A, _F, _F, _I, _A, _A, _F, _A, _A2, _A2, _A2, _A, _A2, _IA)


@_jit(nt.UniTuple(_I, 4)(RHS_T, OBS_T, LEN_T, DIST_T, SW_T, *_ARGS), cache=True, error_model="numpy")
def run_filippov(
    rhs,
    observe,
    lengths,
    dist,
    switch,
    nsg,
    nm,
    x0,
    w,
    lo_slack,
    check_slack,
    box_lo,
    box_hi,
    use_box,
    t_eval,
    rtol,
    atol,
    max_steps,
    macc,
    target,
    band,
    T,
    Y,
    U,
    UU,
    HD,
    L,
    counts,
):
    """Integrate one closed loop of a sign law (module docstring): :func:`._driver.drive` on its Filippov field with
    RK45's tableau and SciPy's step control; outputs and metrics as :func:`run_one` with ``stream`` (no zero-order
    hold); returns (status, n_out, nfev, nsteps) and the mode counts in ``counts``."""
    NX = x0.shape[0]
    nsw_a = max(nsg, 1)
    for c in range(4):
        counts[c] = 0
    fld = FilippovField(
        rhs,
        dist,
        switch,
        nsg,
        np.zeros(nsw_a),
        np.zeros((6, NX)),
        np.zeros((1 << MAX_SIGNS, NX)),
        np.zeros(nsw_a + 8),
        np.zeros(nsw_a + 8),
        np.zeros((1 << MAX_SIGNS, 5 + MAX_SIGNS)),
        np.zeros(nsw_a, dtype=np.int64),
        np.zeros(nsw_a),
        counts,
        np.zeros(NX),
    )
    return drive(
        0,
        fld,
        observe,
        lengths,
        nsg,
        nm,
        x0,
        w,
        lo_slack,
        check_slack,
        box_lo,
        box_hi,
        use_box,
        0.0,
        np.zeros((1, NX)),
        t_eval,
        rtol,
        atol,
        max_steps,
        True,
        macc,
        target,
        band,
        T,
        Y,
        U,
        UU,
        HD,
        L,
    )


@_jit(nt.UniTuple(_I, 4)(FUNCTIONS_T, *_ARGS), cache=True, error_model="numpy")
def run_filippov_f(
    fns,
    nsg,
    nm,
    x0,
    w,
    lo_slack,
    check_slack,
    box_lo,
    box_hi,
    use_box,
    t_eval,
    rtol,
    atol,
    max_steps,
    macc,
    target,
    band,
    T,
    Y,
    U,
    UU,
    HD,
    L,
    counts,
):
    """:func:`run_filippov` with the functions as one :class:`~idapbc.sim._kernel.Functions` value."""
    return run_filippov(
        fns.rhs,
        fns.observe,
        fns.lengths,
        fns.dist,
        fns.switch,
        nsg,
        nm,
        x0,
        w,
        lo_slack,
        check_slack,
        box_lo,
        box_hi,
        use_box,
        t_eval,
        rtol,
        atol,
        max_steps,
        macc,
        target,
        band,
        T,
        Y,
        U,
        UU,
        HD,
        L,
        counts,
    )
