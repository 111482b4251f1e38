"""The batch driver: runs in parallel (chunks of runs over numba's threads), each by the scalar driver on its own
work vector and plant parameters."""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import types as nt

from idapbc.numeric import W_SAME
from idapbc.sim._kernel._metrics import NACC, finish
from idapbc.sim._kernel._registry import _LEAF, _jit
from idapbc.sim._kernel._scalar import run_one
from idapbc.sim._kernel._types import _A, _A2, _A3, _B, _F, _I, _IA, DIST_T, LEN_T, OBS_T, RHS_T, SW_T

__all__ = ["BATCH_CHUNK", "run_batch", "start_run"]

BATCH_CHUNK = 16  # runs per chunk of run_batch (one set of buffers; small enough to balance the threads)


@_jit(nt.void(_A, _A, _A2, _I, _I, _A), cache=True, error_model="numpy", **_LEAF)
def start_run(w, w0, THP, othp, b, acc):
    """Run ``b`` of a batch: its work vector (``w0`` with the plant parameters ``THP[b]`` at ``othp``, and whether
    they are the controller's) and a cleared metrics accumulator."""
    for j in range(w0.shape[0]):
        w[j] = w0[j]
    same = 1.0
    for j in range(THP.shape[1]):
        w[othp + j] = THP[b, j]
        if THP[b, j] != w[othp + THP.shape[1] + j]:  # the controller's parameters follow the plant's
            same = 0.0
    w[W_SAME] = same
    for j in range(NACC):
        acc[j] = 0.0


@_jit(nt.void(_I, RHS_T, OBS_T, LEN_T, DIST_T, SW_T, SW_T, _I, _I, _A2, _A2, _A, _I, _A, _B, _A, _A, _B, _F, _A3, _A, _F, _F, _I,
                 _A, _F, _IA, _A3, _A2, _I, _A, _A, _A, _A2, _A2, _A2, _A, _A2), cache=True, error_model="numpy")
def _batch_run(method, rhs, observe, lengths, dist, switch, jump, nsw, nm, X0, THP, w0, othp, lo_slack, check_slack,
               box_lo, box_hi, use_box, period, NOISE, t_eval, rtol, atol, max_steps, target, band, keep, TRAJ, MET, b, w,
               acc, T, Y, U, UU, HD, L):
    """Run ``b`` of :func:`run_batch` on the chunk's buffers (``w``, ``acc`` reset here; the outputs are
    overwritten before they are read)."""
    NX = X0.shape[1]
    start_run(w, w0, THP, othp, b, acc)
    noise = NOISE[b] if NOISE.shape[0] > 1 else NOISE[0]
    status, n_out, nfev, nsteps = run_one(method, rhs, observe, lengths, dist, switch, jump, nsw, nm, X0[b], w, lo_slack,
                                          check_slack, box_lo, box_hi, use_box, period, noise, t_eval, rtol, atol,
                                          max_steps, True, acc, target, band, T, Y, U, UU, HD, L)
    finish(acc, status, nfev, MET[b])
    for j in range(keep.shape[0]):
        k = min(keep[j], n_out - 1)
        for i in range(NX):
            TRAJ[b, j, i] = Y[k, i]


@_jit(nt.void(_I, RHS_T, OBS_T, LEN_T, DIST_T, SW_T, SW_T, _I, _I, _I, _A2, _A2, _A, _I, _A, _B, _A, _A, _B, _F, _A3, _A, _F, _F, _I,
                 _A, _F, _IA, _A3, _A2), cache=True, parallel=True, error_model="numpy")
def run_batch(method, rhs, observe, lengths, dist, switch, jump, nsw, nm, nl, X0, THP, w0, othp, lo_slack, check_slack, box_lo, box_hi, use_box, period,
              NOISE, t_eval, rtol, atol, max_steps, target, band, keep, TRAJ, MET):
    """Runs with ``method`` (0 DOPRI5, 1 DOP853) in parallel (prange over chunks of the batch), each on its own copy of the
    work vector ``w0`` with the plant parameters ``THP[b]`` at ``othp``; metrics (accumulated over the accepted
    steps) into MET, the samples at ``t_eval`` (the kept ones) into TRAJ."""
    B = X0.shape[0]
    NX = X0.shape[1]
    S = t_eval.shape[0] + 1
    # chunks of BATCH_CHUNK runs, each with its buffers allocated once (a run overwrites what it reads)
    nchunk = (B + BATCH_CHUNK - 1) // BATCH_CHUNK
    for c in nb.prange(nchunk):
        w = np.empty_like(w0)
        T = np.zeros(S)
        Y = np.zeros((S, NX))
        U = np.zeros((S, nm))
        UU = np.zeros((S, nm))
        HD = np.zeros(S)
        L = np.zeros((S, max(nl, 1)))
        acc = np.zeros(NACC)
        for b in range(c * BATCH_CHUNK, min(B, (c + 1) * BATCH_CHUNK)):
            _batch_run(method, rhs, observe, lengths, dist, switch, jump, nsw, nm, X0, THP, w0, othp, lo_slack,
                       check_slack, box_lo, box_hi, use_box, period, NOISE, t_eval, rtol, atol, max_steps, target,
                       band, keep, TRAJ, MET, b, w, acc, T, Y, U, UU, HD, L)
