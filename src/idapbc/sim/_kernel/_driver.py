"""The one driver loop of a single run (:func:`drive`): either method, terminal events, mode switches, zero-order hold,
output samples and metrics, on any field (:mod:`._fields`: the loop's own right-hand side for :func:`._scalar.run_one`,
a sign law's Filippov field for :func:`._filippov.run_filippov`).  An event, a metric or a way of storing samples is
added here once for every field; what differs between fields is a hook of :mod:`._fields`."""

from __future__ import annotations

import numpy as np
from numba import njit

from idapbc.numeric import W_HELD
from idapbc.sim._kernel._dop853 import D8_NF, D8_NS, D8_NSE, dense853, error853, prepare_dense853, stages853
from idapbc.sim._kernel._dopri5 import DP, attempt45
from idapbc.sim._kernel._events import crossings, event_value, locate_event, locate_switch, probe_switch
from idapbc.sim._kernel._fields import (
    accepted,
    crossing,
    field,
    jump,
    margins,
    metrics_at,
    metrics_point,
    prepare,
    prepare_row,
    start,
)
from idapbc.sim._kernel._loop import record, sample_input
from idapbc.sim._kernel._methods import interpolate
from idapbc.sim._kernel._step_size import initial_step, step_control

__all__ = ["drive"]


@njit(cache=True, error_model="numpy")
def drive(
    method,
    fld,
    observe,
    lengths,
    nsw,
    nm,
    x0,
    w,
    lo_slack,
    check_slack,
    box_lo,
    box_hi,
    use_box,
    period,
    noise,
    t_eval,
    rtol,
    atol,
    max_steps,
    stream,
    macc,
    target,
    band,
    T,
    Y,
    U,
    UU,
    HD,
    L,
):
    """Integrate one closed loop on the field ``fld``; fill outputs at t_eval (plus the stop point); return (status,
    n_out, nfev, nsteps).

    ``method`` 0 is Dormand-Prince 5(4) with SciPy RK45's step control, 1 is Dormand-Prince 8(5,3) with SciPy
    DOP853's (error exponent -1/8, the blended 5th/3rd-order error norm, initial step for error order 7); the
    three extra stages of DOP853's dense output are computed only for steps that hold an output sample or an
    event, as SciPy does.  ``nsw`` mode switches (:func:`._fields.margins`): a margin that goes from >= 0 to < 0
    over a step is located by bisection on the interpolant, the step is cut there (:func:`._fields.crossing`),
    :func:`._fields.jump` sets the new modes and the integration restarts from there (not terminal).
    ``w`` is the run's work vector (modified: held input, law outputs).  With ``stream`` the metrics are
    accumulated into ``macc`` at the start, at every accepted step and at a stop point, so only the ``t_eval``
    samples themselves need the dense output.
    """
    rhs = fld.rhs
    dist = fld.dist
    NX = x0.shape[0]
    dop853 = method == 1
    K = np.zeros((D8_NSE if dop853 else 7, NX))
    F = np.zeros((D8_NF if dop853 else 1, NX))
    Q = np.zeros((4, NX))  # RK45's interpolant of a step (states-only samples)
    order = 7 if dop853 else 4  # of the error estimator
    expo = -1.0 / (order + 1)
    y = x0.copy()
    y_new = np.zeros(NX)
    ytmp = np.zeros(NX)
    xm = np.zeros(NX)
    f = np.zeros(NX)
    dxs = np.zeros(NX)
    nsa = max(nsw, 1)
    sw_old = np.zeros(nsa)
    sw_new = np.zeros(nsa)
    sw_mid = np.zeros(nsa)
    sw_flags = np.zeros(nsa)
    t_final = t_eval[t_eval.shape[0] - 1]
    t = t_eval[0]
    held = period > 0.0
    w[W_HELD] = 1.0 if held else 0.0
    k_sample = 0
    nfev = 0
    nsteps = 0
    n_out = 0
    status = 0
    next_sample = np.inf
    if held:
        for i in range(NX):
            xm[i] = y[i] + noise[0, i]
        sample_input(rhs, dist, nm, xm, w, dxs)
        next_sample = t + period
    start(fld, t, y, w)
    field(fld, t, y, w, f)
    nfev += 1
    for i in range(NX):
        if not (np.isfinite(f[i]) and np.isfinite(y[i])):
            status = 1
    g_old, which = event_value(y, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
    if status == 0 and g_old < 0.0:
        status = which
    if nsw > 0:
        margins(fld, t, y, w, sw_old)
    if stream:
        metrics_at(fld, held, t, y, w, dxs, observe, nm, macc, target, band)
    j_eval = 0
    while j_eval < t_eval.shape[0] and t_eval[j_eval] <= t:
        record(rhs, observe, lengths, dist, nm, n_out, t_eval[j_eval], y, w, dxs, T, Y, U, UU, HD, L)
        n_out += 1
        j_eval += 1
    if status != 0:
        return status, n_out, nfev, nsteps
    t_bound = min(t_final, next_sample)
    h_abs = initial_step(rhs, dist, t, t_bound, y, f, w, K, ytmp, rtol, atol, order)
    nfev += 1
    while t < t_final:
        if nsteps >= max_steps:
            status = 5
            break
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        is_accepted = False
        rejected = False
        h = 0.0
        t_new = t
        while not is_accepted:
            if h_abs < min_step:
                status = 4
                break
            t_new = t + h_abs
            if t_new - t_bound > 0.0:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            if dop853:
                stages853(rhs, dist, t, y, f, h, K, y_new, ytmp, w)
                nfev += D8_NS
                err, finite = error853(K, y, y_new, h, rtol, atol)
            else:
                err, finite = attempt45(fld, t, y, f, h, K, y_new, ytmp, w, rtol, atol)
                nfev += 6
            if not finite:
                status = 1
                break
            is_accepted, h_abs = step_control(err, h_abs, rejected, expo)
            rejected = not is_accepted
        if status != 0:
            break
        nsteps += 1
        accepted(fld)
        have_dense = not dop853  # DOP853: the extra stages only when the step is interpolated
        # events: sign change of the margin over the step, located by bisection on the interpolant
        g_new, which = event_value(y_new, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
        t_stop = t_new
        if g_new < 0.0 <= g_old:
            if not have_dense:
                prepare_dense853(rhs, dist, t, y, y_new, h, K, F, ytmp, w)
                nfev += D8_NSE - D8_NS - 1
                have_dense = True
            b_s = locate_event(fld, method, held, t, y, K, F, h, w, ytmp, dxs, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
            t_stop = t + b_s * h
            status = which
        # mode switches: located like the events; the first one that cuts the step cuts it
        switched = False
        s_sw = 1.0
        if nsw > 0:
            margins(fld, t_new, y_new, w, sw_new)
            hit = crossings(sw_new, sw_old, nsw, sw_flags)
            b_s = 1.0
            armed = False
            for k in range(nsw):
                armed = armed or sw_old[k] >= 0.0
            if not hit and armed:  # a dip below 0 that begins and ends inside the step: probe the interpolant
                if not have_dense:
                    prepare_dense853(rhs, dist, t, y, y_new, h, K, F, ytmp, w)
                    nfev += D8_NSE - D8_NS - 1
                    have_dense = True
                hit, b_s = probe_switch(fld, method, t, y, K, F, h, w, ytmp, nsw, sw_old, sw_mid, sw_flags)
            if hit:
                if not have_dense:
                    prepare_dense853(rhs, dist, t, y, y_new, h, K, F, ytmp, w)
                    nfev += D8_NSE - D8_NS - 1
                    have_dense = True
                b_s = locate_switch(fld, method, t, y, K, F, h, w, ytmp, nsw, sw_old, sw_mid, sw_flags, b_s)
                # before any terminal event (which is found again after the change of mode)
                if crossing(fld, method, t, y, K, F, h, w, ytmp, nsw, sw_old, sw_new, sw_mid, sw_flags, b_s, t_stop, t_new, y_new):
                    switched = True
                    s_sw = b_s
                    t_stop = t + b_s * h
                    status = 0
        if stream and status == 0 and not switched:  # the last stage was at (t_new, y_new): the law there is in w
            metrics_at(fld, held, t_new, y_new, w, dxs, observe, nm, macc, target, band)
        if not have_dense and j_eval < t_eval.shape[0] and t_eval[j_eval] <= t_stop:
            prepare_dense853(rhs, dist, t, y, y_new, h, K, F, ytmp, w)
            nfev += D8_NSE - D8_NS - 1
            have_dense = True
        if U.shape[0] == 0 and dop853:  # the states only (the outputs later): DOP853's interpolant in place
            while j_eval < t_eval.shape[0] and t_eval[j_eval] <= t_stop:
                T[n_out] = t_eval[j_eval]
                dense853(y, F, (t_eval[j_eval] - t) / h, Y[n_out])
                prepare_row(fld, t_eval[j_eval], Y, n_out, w)
                if HD.shape[0] > 0:
                    HD[n_out] = observe(Y[n_out].ctypes, w.ctypes, dist)
                n_out += 1
                j_eval += 1
        elif U.shape[0] == 0 and j_eval < t_eval.shape[0] and t_eval[j_eval] <= t_stop:  # RK45's quartic in place
            for i in range(NX):  # its coefficients once per step (dense computes them at every sample)
                for j in range(4):
                    c = 0.0
                    for r in range(7):
                        c += K[r, i] * DP[r, j]
                    Q[j, i] = c
            while j_eval < t_eval.shape[0] and t_eval[j_eval] <= t_stop:
                tk = t_eval[j_eval]
                T[n_out] = tk
                s = (tk - t) / h
                for i in range(NX):
                    acc = 0.0
                    xp = 1.0
                    for j in range(4):
                        xp *= s
                        acc += Q[j, i] * xp
                    Y[n_out, i] = y[i] + h * acc
                prepare_row(fld, tk, Y, n_out, w)
                if HD.shape[0] > 0:
                    HD[n_out] = observe(Y[n_out].ctypes, w.ctypes, dist)
                n_out += 1
                j_eval += 1
        while j_eval < t_eval.shape[0] and t_eval[j_eval] <= t_stop:
            interpolate(method, y, K, F, h, (t_eval[j_eval] - t) / h, ytmp)
            prepare(fld, t_eval[j_eval], ytmp, w)
            record(rhs, observe, lengths, dist, nm, n_out, t_eval[j_eval], ytmp, w, dxs, T, Y, U, UU, HD, L)
            n_out += 1
            j_eval += 1
        if status != 0:
            interpolate(method, y, K, F, h, (t_stop - t) / h, ytmp)
            prepare(fld, t_stop, ytmp, w)
            if n_out == 0 or T[n_out - 1] < t_stop:
                record(rhs, observe, lengths, dist, nm, n_out, t_stop, ytmp, w, dxs, T, Y, U, UU, HD, L)
                n_out += 1
            if stream:
                metrics_point(fld, t_stop, ytmp, w, dxs, observe, nm, macc, target, band)
            break
        if switched:  # the change of mode at the switch, and a restart of the stages there
            interpolate(method, y, K, F, h, s_sw, ytmp)
            jump(fld, stream, t_stop, ytmp, y, w, sw_flags, dxs, observe, nm, macc, target, band)
            t = t_stop
            field(fld, t, y, w, f)
            nfev += 1
            g_old, which = event_value(y, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
            if g_old < 0.0:
                status = which
                break
            margins(fld, t, y, w, sw_old)
            t_bound = min(t_final, next_sample)
            continue
        g_old = g_new
        t = t_new
        for i in range(NX):
            y[i] = y_new[i]
            f[i] = K[D8_NS if dop853 else 6, i]
        if nsw > 0:
            for k in range(nsw):
                sw_old[k] = sw_new[k]
        if held and t >= next_sample:
            # zero-order hold: a new (noisy) measurement and a new input; the stages restart
            k_sample += 1
            for i in range(NX):
                xm[i] = y[i] + noise[min(k_sample, noise.shape[0] - 1), i]
            sample_input(rhs, dist, nm, xm, w, dxs)
            next_sample = t_eval[0] + (k_sample + 1) * period
            field(fld, t, y, w, f)
            nfev += 1
            g_old, which = event_value(y, w, nm, lo_slack, check_slack, box_lo, box_hi, use_box)
            if g_old < 0.0:
                status = which
                break
        t_bound = min(t_final, next_sample)
    if (status == 1 or status == 4 or status == 5) and (n_out == 0 or T[n_out - 1] < t):
        # stopped inside a step (non-finite stage, step size below the float spacing, too many steps): the stop
        # point is the last accepted state, as in the SciPy route
        for i in range(NX):
            ytmp[i] = y[i]
        prepare(fld, t, ytmp, w)
        record(rhs, observe, lengths, dist, nm, n_out, t, ytmp, w, dxs, T, Y, U, UU, HD, L)
        n_out += 1
    return status, n_out, nfev, nsteps
