"""Batches in lanes: DOP853 in lockstep over LANES runs per right-hand-side call (SIMD across runs).

A lane right-hand side (``idapbc.sim._llvm`` with ``lanes``) evaluates LANES closed loops in one call: entry k of
lane l of each array at k * LANES + l, the stage times an array of LANES.  Each lane runs its own DOP853 (its own
step size, accepted or rejected on its own): the stages of all lanes are computed together, the step control,
the metrics and the dense output of the kept samples lane by lane with the scalar functions.  A lane's
arithmetic is the scalar driver's, operation for operation, so a run gives the same numbers in a lane as in
run_one.  A run that meets anything but accepted steps to t_final (an event, a non-finite state, the step
size or step count limits) is run again from its start by the scalar driver (_batch_run).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import types as nt

from idapbc.numeric import W_HELD
from idapbc.sim._kernel._batch import start_run
from idapbc.sim._kernel._dop853 import _A8, _B8, _C8, D8_NF, D8_NS, D8_NSE, dense853, error_terms, prepare_dense853
from idapbc.sim._kernel._events import event_margin, event_value
from idapbc.sim._kernel._metrics import NACC, accumulate, accumulate_at, finish
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._step_size import initial_step, step_control
from idapbc.sim._kernel._types import _A, _A2, _A3, _B, _BA, _F, _I, _IA, DIST_T, LANE_OBS_T, LANE_T, LANES, OBS_T, RHS_T

__all__ = ["lane_advance", "lane_dense", "lane_finish", "lane_group", "lane_sizes", "lanes_batch"]


@_jit(nt.void(LANE_T, DIST_T, _A, _A, _A, _A, _A2, _A, _A, _A, _A, _A), cache=True, error_model="numpy", **_LEAF)
def lane_stages(rhsv, dist, TS, Y, F0, H, K, YNEW, YTMP, W, TV, HJ):
    """:func:`stages853` for every lane (its own t and h; HJ scratch: the step of each entry's lane).  Flat loops
    over entry and lane: 30-45 % faster than nested ones (measured), the same operations."""
    L = LANES
    NXL = Y.shape[0]
    for j in range(NXL):
        K[0, j] = F0[j]
        HJ[j] = H[j % L]
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[1, 0] * K[0, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[1] * H[lane]
    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[1].ctypes, dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[2, 0] * K[0, j] + _A8[2, 1] * K[1, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[2] * H[lane]
    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[2].ctypes, dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[3, 0] * K[0, j] + _A8[3, 2] * K[2, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[3] * H[lane]
    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[3].ctypes, dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[4, 0] * K[0, j] + _A8[4, 2] * K[2, j] + _A8[4, 3] * K[3, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[4] * H[lane]
    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[4].ctypes, dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[5, 0] * K[0, j] + _A8[5, 3] * K[3, j] + _A8[5, 4] * K[4, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[5] * H[lane]
    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[5].ctypes, dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[6, 0] * K[0, j] + _A8[6, 3] * K[3, j] + _A8[6, 4] * K[4, j] +
                _A8[6, 5] * K[5, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[6] * H[lane]
    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[6].ctypes, dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[7, 0] * K[0, j] + _A8[7, 3] * K[3, j] + _A8[7, 4] * K[4, j] +
                _A8[7, 5] * K[5, j] + _A8[7, 6] * K[6, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[7] * H[lane]
    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[7].ctypes, dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[8, 0] * K[0, j] + _A8[8, 3] * K[3, j] + _A8[8, 4] * K[4, j] +
                _A8[8, 5] * K[5, j] + _A8[8, 6] * K[6, j] + _A8[8, 7] * K[7, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[8] * H[lane]
    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[8].ctypes, dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[9, 0] * K[0, j] + _A8[9, 3] * K[3, j] + _A8[9, 4] * K[4, j] +
                _A8[9, 5] * K[5, j] + _A8[9, 6] * K[6, j] + _A8[9, 7] * K[7, j] + _A8[9, 8] * K[8, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[9] * H[lane]
    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[9].ctypes, dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[10, 0] * K[0, j] + _A8[10, 3] * K[3, j] + _A8[10, 4] * K[4, j] +
                _A8[10, 5] * K[5, j] + _A8[10, 6] * K[6, j] + _A8[10, 7] * K[7, j] + _A8[10, 8] * K[8, j] +
                        _A8[10, 9] * K[9, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[10] * H[lane]
    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[10].ctypes, dist)
    for j in range(NXL):
        YTMP[j] = Y[j] + (_A8[11, 0] * K[0, j] + _A8[11, 3] * K[3, j] + _A8[11, 4] * K[4, j] +
                _A8[11, 5] * K[5, j] + _A8[11, 6] * K[6, j] + _A8[11, 7] * K[7, j] + _A8[11, 8] * K[8, j] +
                        _A8[11, 9] * K[9, j] + _A8[11, 10] * K[10, j]) * HJ[j]
    for lane in range(L):
        TV[lane] = TS[lane] + _C8[11] * H[lane]
    rhsv(TV.ctypes, YTMP.ctypes, W.ctypes, K[11].ctypes, dist)
    for j in range(NXL):
        YNEW[j] = Y[j] + HJ[j] * (_B8[0] * K[0, j] + _B8[5] * K[5, j] + _B8[6] * K[6, j] + _B8[7] * K[7, j] +
                _B8[8] * K[8, j] + _B8[9] * K[9, j] + _B8[10] * K[10, j] + _B8[11] * K[11, j])
    for lane in range(L):
        TV[lane] = TS[lane] + H[lane]
    rhsv(TV.ctypes, YNEW.ctypes, W.ctypes, K[12].ctypes, dist)


@_jit(nt.void(_A2, _A, _A, _A, _F, _F, _A, _A, _A, _A), cache=True, error_model="numpy", **_LEAF)
def lane_errors(K, Y, YNEW, H, rtol, atol, ERR, FIN, E5, E3):
    """:func:`error853` of every lane (FIN 1.0 where y_new and f_new are finite); E5, E3 scratch of LANES."""
    L = LANES
    NX = Y.shape[0] // L
    for lane in range(L):
        E5[lane] = 0.0
        E3[lane] = 0.0
        FIN[lane] = 1.0
    for i in range(NX):
        for lane in range(L):
            j = i * L + lane
            sc = atol + max(abs(Y[j]), abs(YNEW[j])) * rtol
            a5, a3 = error_terms(K, j)
            e5 = a5 / sc
            e3 = a3 / sc
            E5[lane] += e5 * e5
            E3[lane] += e3 * e3
            if not (np.isfinite(YNEW[j]) and np.isfinite(K[12, j])):
                FIN[lane] = 0.0
    for lane in range(L):
        e5n = E5[lane]
        e3n = E3[lane]
        if e5n == 0.0 and e3n == 0.0:
            ERR[lane] = 0.0
        else:
            ERR[lane] = abs(H[lane]) * e5n / np.sqrt((e5n + 0.01 * e3n) * NX)


@_jit(nt.void(_A, _I, _A), cache=True, error_model="numpy", **_LEAF)
def lane_get(V, lane, v):
    """Lane ``lane`` of the interleaved V into v."""
    L = LANES
    for k in range(v.shape[0]):
        v[k] = V[k * L + lane]


@_jit(nt.void(_A, _A, _I), cache=True, error_model="numpy", **_LEAF)
def lane_put(v, V, lane):
    """v into lane ``lane`` of the interleaved V."""
    L = LANES
    for k in range(v.shape[0]):
        V[k * L + lane] = v[k]


@_jit(nt.Tuple((_B, _F, _F, _I))(RHS_T, OBS_T, DIST_T, _I, _A, _A2, _I, _I, _A, _A, _B, _A, _A, _B, _A, _F, _F,
                                _A, _F, _A, _A, _A, _A, _A, _A2, _A3, _I),
      cache=True, error_model="numpy", **_LEAF)
def lane_start(rhs, observe, dist, nm, w0, THP, othp, b, x0, lo_slack, check_slack, box_lo, box_hi, use_box, t_eval,
               rtol, atol, acc, band, target, w, y, f, ytmp, K1, YS, lane):
    """The start of run ``b`` (what _batch_run and run_one do before the first step, without a held input) on the
    scalar buffers: ``(ok, g_old, h_abs, samples recorded)``; not ok: the scalar driver runs it."""
    NX = y.shape[0]
    start_run(w, w0, THP, othp, b, acc)
    for i in range(NX):
        y[i] = x0[i]
    t = t_eval[0]
    w[W_HELD] = 0.0
    rhs(t, y.ctypes, w.ctypes, f.ctypes, dist)
    for i in range(NX):
        if not (np.isfinite(f[i]) and np.isfinite(y[i])):
            return False, 0.0, 0.0, 0
    g_old, which = event_value(y, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
    if g_old < 0.0:
        return False, 0.0, 0.0, 0
    accumulate(acc, t, y, w, nm, target, band, observe(y.ctypes, w.ctypes, dist))
    n_out = 0
    while n_out < t_eval.shape[0] and t_eval[n_out] <= t:
        for i in range(NX):
            YS[lane, n_out, i] = y[i]
        n_out += 1
    h_abs = initial_step(rhs, dist, t, t_eval[t_eval.shape[0] - 1], y, f, w, K1, ytmp, rtol, atol, 7)
    return True, g_old, h_abs, n_out


@_jit(_I(_IA, _A, _A, _A, _A, _A, _BA, _BA, _IA, _I, _F, _IA, _I), cache=True, error_model="numpy", **_LEAF)
def lane_sizes(run, TS, H, TNEW, hab, mins, fresh, rej, nst, max_steps, t_final, redo, nr):
    """The step size of every busy lane's attempt into H (0 in idle lanes) and its end into TNEW (run_one's step
    loop up to the stages); a lane at the step count limit or below the smallest step is handed back (into
    ``redo`` from ``nr``, its lane made idle).  Returns the new count of handed-back runs."""
    for lane in range(LANES):
        H[lane] = 0.0
        if run[lane] < 0:
            continue
        t = TS[lane]
        if fresh[lane]:
            if nst[lane] >= max_steps:
                redo[nr] = run[lane]
                nr += 1
                run[lane] = -1
                continue
            mins[lane] = 10.0 * abs(np.nextafter(t, np.inf) - t)
            if hab[lane] < mins[lane]:
                hab[lane] = mins[lane]
            rej[lane] = False
        if hab[lane] < mins[lane]:
            redo[nr] = run[lane]
            nr += 1
            run[lane] = -1
            continue
        t_new = t + hab[lane]
        if t_new - t_final > 0.0:
            t_new = t_final
        H[lane] = t_new - t
        hab[lane] = abs(H[lane])
        TNEW[lane] = t_new
    return nr


@_jit(_I(RHS_T, DIST_T, _A2, _A, _A, _A, _I, _F, _F, _F, _A, _I, _A2, _A2, _A2, _A, _A, _A, _A), cache=True,
      error_model="numpy", **_LEAF)
def lane_dense(rhs, dist, K, Y, YNEW, W, lane, t, t_new, h, t_eval, jev, YS, K1, F1, w1, y1, yn1, t1):
    """The kept samples in lane ``lane``'s accepted step from t to t_new (t_eval[jev:] up to t_new) into YS, by
    DOP853's dense output on the scalar buffers (three more evaluations).  Returns the index of the next sample."""
    L = LANES
    NX = y1.shape[0]
    S = t_eval.shape[0]
    lane_get(W, lane, w1)
    lane_get(YNEW, lane, yn1)
    lane_get(Y, lane, y1)
    for s in range(D8_NS + 1):
        for i in range(NX):
            K1[s, i] = K[s, i * L + lane]
    prepare_dense853(rhs, dist, t, y1, yn1, h, K1, F1, t1, w1)
    while jev < S and t_eval[jev] <= t_new:
        dense853(y1, F1, (t_eval[jev] - t) / h, YS[jev])
        jev += 1
    return jev


@_jit(nt.void(_A, _A, _A2, _A, _I), cache=True, error_model="numpy", **_LEAF)
def lane_advance(Y, F0, K, YNEW, lane):
    """Lane ``lane`` takes its accepted step: y_new into Y, f(t + h, y_new) into F0."""
    L = LANES
    for i in range(Y.shape[0] // L):
        Y[i * L + lane] = YNEW[i * L + lane]
        F0[i * L + lane] = K[D8_NS, i * L + lane]


@_jit(nt.void(_A, _I, _A, _IA, _I, _A2, _A2), cache=True, error_model="numpy", **_LEAF)
def lane_finish(acc, nfe, met, keep, n_out, ys, traj):
    """A run done in a lane (run_one's status 0): its metrics into met, its kept samples (of the n_out in ys) into
    traj."""
    finish(acc, 0, nfe, met)
    for j in range(keep.shape[0]):
        k = min(keep[j], n_out - 1)
        for i in range(ys.shape[1]):
            traj[j, i] = ys[k, i]


@_jit(_I(LANE_T, LANE_OBS_T, RHS_T, OBS_T, DIST_T, _I, _A2, _A2, _A, _I, _A, _B, _A, _A, _B, _A, _F, _F, _I, _A, _F, _IA,
         _A3, _A2, _IA, _IA), cache=True, error_model="numpy")
def lane_group(rhsv, obsv, rhs, observe, dist, nm, X0, THP, w0, othp, lo_slack, check_slack, box_lo, box_hi, use_box, t_eval,
               rtol, atol, max_steps, target, band, keep, TRAJ, MET, runs, redo):
    """The runs ``runs`` (DOP853, no held input, no mode switches) in LANES lanes; metrics into MET, the kept samples
    into TRAJ.  Returns how many runs it left to the scalar driver (their indices in ``redo``).

    Each round: idle lanes take the next runs (:func:`lane_start`), the attempt's step sizes (:func:`lane_sizes`),
    the stages and error norms of all lanes (:func:`lane_stages`, :func:`lane_errors`), then lane by lane the
    step-size control (:func:`step_control`), the event check, the metrics, the kept samples (:func:`lane_dense`)
    and the step (:func:`lane_advance`, :func:`lane_finish`)."""
    L = LANES
    NX = X0.shape[1]
    NW = w0.shape[0]
    S = t_eval.shape[0]
    t_final = t_eval[S - 1]
    Y = np.zeros(NX * L)
    F0 = np.zeros(NX * L)
    YNEW = np.zeros(NX * L)
    YTMP = np.zeros(NX * L)
    K = np.zeros((D8_NS + 1, NX * L))
    W = np.zeros(NW * L)
    TS = np.zeros(L)
    TNEW = np.zeros(L)
    TV = np.zeros(L)
    H = np.zeros(L)
    ERR = np.zeros(L)
    FIN = np.zeros(L)
    E5 = np.zeros(L)
    E3 = np.zeros(L)
    HDV = np.zeros(L)
    HJ = np.zeros(NX * L)
    run = np.full(L, -1, dtype=np.int64)
    hab = np.zeros(L)
    nst = np.zeros(L, dtype=np.int64)
    nfe = np.zeros(L, dtype=np.int64)
    fresh = np.ones(L, dtype=np.bool_)  # the next attempt begins a step (not a retry after a rejection)
    rej = np.zeros(L, dtype=np.bool_)
    mins = np.zeros(L)
    jev = np.zeros(L, dtype=np.int64)
    gold = np.zeros(L)
    ACC = np.zeros((L, NACC))
    YS = np.zeros((L, S, NX))
    w1 = np.zeros(NW)
    y1 = np.zeros(NX)
    f1 = np.zeros(NX)
    yn1 = np.zeros(NX)
    t1 = np.zeros(NX)
    K1 = np.zeros((D8_NSE, NX))
    F1 = np.zeros((D8_NF, NX))
    nxt = 0
    nr = 0
    while True:
        busy = 0
        for lane in range(L):  # an idle lane takes the next run
            while run[lane] < 0 and nxt < runs.shape[0]:
                b = runs[nxt]
                nxt += 1
                ok, g0, h_abs, n0 = lane_start(rhs, observe, dist, nm, w0, THP, othp, b, X0[b], lo_slack, check_slack,
                                               box_lo, box_hi, use_box, t_eval, rtol, atol, ACC[lane], band, target,
                                               w1, y1, f1, t1, K1, YS, lane)
                if not ok:
                    redo[nr] = b
                    nr += 1
                    continue
                run[lane] = b
                lane_put(w1, W, lane)
                lane_put(y1, Y, lane)
                lane_put(f1, F0, lane)
                TS[lane] = t_eval[0]
                hab[lane] = h_abs
                nst[lane] = 0
                nfe[lane] = 2
                fresh[lane] = True
                rej[lane] = False
                jev[lane] = n0
                gold[lane] = g0
            if run[lane] >= 0:
                busy += 1
        if busy == 0:
            break
        nr = lane_sizes(run, TS, H, TNEW, hab, mins, fresh, rej, nst, max_steps, t_final, redo, nr)
        lane_stages(rhsv, dist, TS, Y, F0, H, K, YNEW, YTMP, W, TV, HJ)
        lane_errors(K, Y, YNEW, H, rtol, atol, ERR, FIN, E5, E3)
        obsv(YNEW.ctypes, W.ctypes, HDV.ctypes, dist)  # Hd at every lane's y_new (used where the step is accepted)
        for lane in range(L):
            b = run[lane]
            if b < 0:
                continue
            nfe[lane] += D8_NS
            if FIN[lane] == 0.0:
                redo[nr] = b
                nr += 1
                run[lane] = -1
                continue
            accepted, h_abs = step_control(ERR[lane], hab[lane], rej[lane], -1.0 / 8.0)
            hab[lane] = h_abs
            if not accepted:
                rej[lane] = True
                fresh[lane] = False
                continue
            fresh[lane] = True
            nst[lane] += 1
            t_new = TNEW[lane]
            g_new, which = event_margin(YNEW, W, L, lane, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
            if g_new < 0.0 <= gold[lane]:  # an event: located by the scalar driver
                redo[nr] = b
                nr += 1
                run[lane] = -1
                continue
            accumulate_at(ACC[lane], t_new, YNEW, W, L, lane, nm, target, band, HDV[lane])
            if jev[lane] < S and t_eval[jev[lane]] <= t_new:  # kept samples in the step: DOP853's dense output
                jev[lane] = lane_dense(rhs, dist, K, Y, YNEW, W, lane, TS[lane], t_new, H[lane], t_eval, jev[lane],
                                       YS[lane], K1, F1, w1, y1, yn1, t1)
                nfe[lane] += D8_NSE - D8_NS - 1
            gold[lane] = g_new
            TS[lane] = t_new
            lane_advance(Y, F0, K, YNEW, lane)
            if t_new >= t_final:  # done
                lane_finish(ACC[lane], nfe[lane], MET[b], keep, jev[lane], YS[lane], TRAJ[b])
                run[lane] = -1
    return nr


@_jit(nt.void(LANE_T, LANE_OBS_T, _I, RHS_T, OBS_T, DIST_T, _I, _A2, _A2, _A, _I, _A, _B, _A, _A, _B, _A, _F, _F, _I, _A,
                 _F, _IA, _A3, _A2, _IA), cache=True, parallel=True, error_model="numpy")
def lanes_batch(rhsv, obsv, groups, rhs, observe, dist, nm, X0, THP, w0, othp, lo_slack, check_slack, box_lo, box_hi,
                use_box, t_eval, rtol, atol, max_steps, target, band, keep, TRAJ, MET, REDO):
    """:func:`run_batch`'s runs (DOP853, no held input, no mode switches: the caller checks) with the lane right-hand
    side ``rhsv``, dealt round-robin to ``groups`` groups of LANES lanes (one per thread, :func:`lane_group`).
    ``REDO[b]`` is set to 1 for the runs a group handed back: the caller runs those with :func:`run_batch` (which
    keeps the scalar driver out of this function's machine code)."""
    B = X0.shape[0]
    G = max(1, min(groups, (B + LANES - 1) // LANES))
    for g in nb.prange(G):
        runs = np.arange(g, B, G)
        redo = np.zeros(runs.shape[0], dtype=np.int64)
        nr = lane_group(rhsv, obsv, rhs, observe, dist, nm, X0, THP, w0, othp, lo_slack, check_slack, box_lo, box_hi,
                        use_box, t_eval, rtol, atol, max_steps, target, band, keep, TRAJ, MET, runs, redo)
        for r in range(nr):
            REDO[redo[r]] = 1
