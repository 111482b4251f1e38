"""Source text of the generic part of a native closed loop (appended to generated code).

The generated module defines, before this text: the sizes ``N`` (coordinates),
``NM`` (inputs), ``NL`` (cable lengths), the flags ``HAS_MATCHED``,
``HAS_UNMATCHED``, ``RK45_P`` (SciPy RK45's dense-output matrix) and the njit
functions, all straight-line code:

* ``control(x, thc, Kv, lo, hi, sat, uu, u)``: the IDA-PBC law (2.15)/(2.19)
  at the controller's parameters ``thc``, unsaturated into ``uu``, applied
  (saturated (5.48) when ``sat``) into ``u``;
* ``rhs(t, x, thp, thc, Kv, lo, hi, sat, held, uheld, uu, u, dx)``: the
  closed loop (2.18) with plant parameters ``thp``; with ``held`` the input is
  ``uheld`` (zero-order hold), else ``control``; disturbances d(t), f(t);
* ``hd(x, thc)``: the desired Hamiltonian (2.10);
* ``observe(x, thc, Kv, lo, hi, sat, uu, u)``: ``control`` and returns ``Hd`` (shared terms);
* ``lengths(x, thp, out)``: cable lengths.

This text adds a Dormand-Prince 5(4) integrator with SciPy RK45's step
control, dense output, event location and a parallel batch driver.

Status codes of a run: 0 reached t_final, 1 non-finite state, 2 cable slack,
3 left the box, 4 step size too small, 5 too many steps.
"""

SOURCE = r'''
# ---------------------------------------------------------------- generic part
RK_A = np.array([[0.0, 0.0, 0.0, 0.0, 0.0],
                 [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0],
                 [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0],
                 [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0],
                 [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0],
                 [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0]])
RK_B = np.array([35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0])
RK_C = np.array([0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0])
RK_E = np.array([-71.0 / 57600.0, 0.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0, -22.0 / 525.0, 1.0 / 40.0])
DP = np.array(RK45_P)
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
NX = 2 * N


@nb.njit(cache=True, error_model="numpy")
def event_value(x, u, lo_slack, check_slack, box_lo, box_hi, use_box):
    """Smallest margin of the slack and box events (negative when one fired) and which (2 or 3)."""
    g = np.inf
    which = 0
    if check_slack:
        for a in range(NM):
            m = u[a] - lo_slack[a]
            if m < g:
                g = m
                which = 2
    if use_box:
        for i in range(N):
            m = min(x[i] - box_lo[i], box_hi[i] - x[i])
            if m < g:
                g = m
                which = 3
    return g, which


@nb.njit(cache=True, error_model="numpy")
def dense(y_old, K, h, s, out):
    """SciPy RK45's quartic interpolant at fraction s of the step."""
    for i in range(NX):
        acc = 0.0
        xp = 1.0
        for j in range(4):
            xp *= s
            c = 0.0
            for k in range(7):
                c += K[k, i] * DP[k, j]
            acc += c * xp
        out[i] = y_old[i] + h * acc


@nb.njit(cache=True, error_model="numpy")
def record(k, tk, x, held, uheld, thp, thc, Kv, lo, hi, sat, uu, u, T, Y, U, UU, HD, L):
    """Store one output sample: state, inputs (held or not), unsaturated law, Hd, lengths."""
    T[k] = tk
    for i in range(NX):
        Y[k, i] = x[i]
    HD[k] = observe(x, thc, Kv, lo, hi, sat, uu, u)
    for a in range(NM):
        UU[k, a] = uu[a]
        U[k, a] = uheld[a] if held else u[a]
    lengths(x, thp, L[k])


@nb.njit(cache=True, error_model="numpy")
def run_one(x0, thp, thc, Kv, lo, hi, sat, lo_slack, check_slack, box_lo, box_hi, use_box, period, noise,
            t_eval, rtol, atol, max_steps, T, Y, U, UU, HD, L):
    """Integrate one closed loop; fill outputs at t_eval (plus the stop point); return (status, n_out, nfev, nsteps)."""
    K = np.zeros((7, NX))
    y = x0.copy()
    y_new = np.zeros(NX)
    ytmp = np.zeros(NX)
    uu = np.zeros(NM)
    u = np.zeros(NM)
    uheld = np.zeros(NM)
    xm = np.zeros(NX)
    f = np.zeros(NX)
    t_final = t_eval[t_eval.shape[0] - 1]
    t = t_eval[0]
    held = period > 0.0
    k_sample = 0
    nfev = 0
    nsteps = 0
    n_out = 0
    status = 0
    next_sample = np.inf
    if held:
        for i in range(NX):
            xm[i] = y[i] + noise[0, i]
        control(xm, thc, Kv, lo, hi, sat, uu, uheld)
        next_sample = t + period
    rhs(t, y, thp, thc, Kv, lo, hi, sat, held, uheld, uu, u, f)
    nfev += 1
    for i in range(NX):
        if not (np.isfinite(f[i]) and np.isfinite(y[i])):
            status = 1
    g_old, which = event_value(y, u, lo_slack, check_slack, box_lo, box_hi, use_box)
    if status == 0 and g_old < 0.0:
        status = which
    j_eval = 0
    while j_eval < t_eval.shape[0] and t_eval[j_eval] <= t:
        record(n_out, t_eval[j_eval], y, held, uheld, thp, thc, Kv, lo, hi, sat, uu, u, T, Y, U, UU, HD, L)
        n_out += 1
        j_eval += 1
    if status != 0:
        return status, n_out, nfev, nsteps
    # initial step (SciPy select_initial_step, error estimator order 4)
    d0 = 0.0
    d1 = 0.0
    for i in range(NX):
        sc = atol + abs(y[i]) * rtol
        d0 += (y[i] / sc) ** 2
        d1 += (f[i] / sc) ** 2
    d0 = np.sqrt(d0 / NX)
    d1 = np.sqrt(d1 / NX)
    t_bound = min(t_final, next_sample)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, t_bound - t)
    for i in range(NX):
        ytmp[i] = y[i] + h0 * f[i]
    rhs(t + h0, ytmp, thp, thc, Kv, lo, hi, sat, held, uheld, uu, u, K[1])
    nfev += 1
    d2 = 0.0
    for i in range(NX):
        sc = atol + abs(y[i]) * rtol
        d2 += ((K[1, i] - f[i]) / sc) ** 2
    d2 = np.sqrt(d2 / NX) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
    h_abs = min(100.0 * h0, h1, t_bound - t)
    while t < t_final:
        if nsteps >= max_steps:
            status = 5
            break
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        accepted = False
        rejected = False
        h = 0.0
        t_new = t
        while not accepted:
            if h_abs < min_step:
                status = 4
                break
            t_new = t + h_abs
            if t_new - t_bound > 0.0:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            for i in range(NX):
                K[0, i] = f[i]
            for s in range(1, 7):
                if s < 6:
                    for i in range(NX):
                        acc = 0.0
                        for r in range(s):
                            acc += RK_A[s, r] * K[r, i]
                        ytmp[i] = y[i] + h * acc
                    rhs(t + RK_C[s] * h, ytmp, thp, thc, Kv, lo, hi, sat, held, uheld, uu, u, K[s])
                else:
                    for i in range(NX):
                        acc = 0.0
                        for r in range(6):
                            acc += RK_B[r] * K[r, i]
                        y_new[i] = y[i] + h * acc
                    rhs(t + h, y_new, thp, thc, Kv, lo, hi, sat, held, uheld, uu, u, K[6])
            nfev += 6
            finite = True
            err = 0.0
            for i in range(NX):
                acc = 0.0
                for r in range(7):
                    acc += RK_E[r] * K[r, i]
                e = h * acc / (atol + max(abs(y[i]), abs(y_new[i])) * rtol)
                err += e * e
                if not (np.isfinite(y_new[i]) and np.isfinite(K[6, i])):
                    finite = False
            if not finite:
                status = 1
                break
            err = np.sqrt(err / NX)
            if err < 1.0:
                if err == 0.0:
                    factor = MAX_FACTOR
                else:
                    factor = min(MAX_FACTOR, SAFETY * err ** (-0.2))
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(MIN_FACTOR, SAFETY * err ** (-0.2))
                rejected = True
        if status != 0:
            break
        nsteps += 1
        # events: sign change of the margin over the step, located by bisection on the interpolant
        g_new, which = event_value(y_new, u, lo_slack, check_slack, box_lo, box_hi, use_box)
        t_stop = t_new
        if g_new < 0.0 <= g_old:
            a_s = 0.0
            b_s = 1.0
            for _ in range(60):
                mid = 0.5 * (a_s + b_s)
                dense(y, K, h, mid, ytmp)
                if not held:
                    control(ytmp, thc, Kv, lo, hi, sat, uu, u)
                gm, wm = event_value(ytmp, u, lo_slack, check_slack, box_lo, box_hi, use_box)
                if gm < 0.0:
                    b_s = mid
                else:
                    a_s = mid
            t_stop = t + b_s * h
            status = which
        while j_eval < t_eval.shape[0] and t_eval[j_eval] <= t_stop:
            dense(y, K, h, (t_eval[j_eval] - t) / h, ytmp)
            record(n_out, t_eval[j_eval], ytmp, held, uheld, thp, thc, Kv, lo, hi, sat, uu, u, T, Y, U, UU, HD, L)
            n_out += 1
            j_eval += 1
        if status != 0:
            if n_out == 0 or T[n_out - 1] < t_stop:
                dense(y, K, h, (t_stop - t) / h, ytmp)
                record(n_out, t_stop, ytmp, held, uheld, thp, thc, Kv, lo, hi, sat, uu, u, T, Y, U, UU, HD, L)
                n_out += 1
            break
        g_old = g_new
        t = t_new
        for i in range(NX):
            y[i] = y_new[i]
            f[i] = K[6, i]
        if held and t >= next_sample:
            # zero-order hold: a new (noisy) measurement and a new input; the stages restart
            k_sample += 1
            for i in range(NX):
                xm[i] = y[i] + noise[min(k_sample, noise.shape[0] - 1), i]
            control(xm, thc, Kv, lo, hi, sat, uu, uheld)
            next_sample = t_eval[0] + (k_sample + 1) * period
            rhs(t, y, thp, thc, Kv, lo, hi, sat, held, uheld, uu, u, f)
            nfev += 1
            g_old, which = event_value(y, uheld, lo_slack, check_slack, box_lo, box_hi, use_box)
            if g_old < 0.0:
                status = which
                break
        t_bound = min(t_final, next_sample)
    return status, n_out, nfev, nsteps


NMET = 13


@nb.njit(cache=True, error_model="numpy")
def run_metrics(T, Y, U, UU, HD, n_out, status, nfev, target, lo, hi, band, met):
    """Per-run metrics (columns of METRICS in _native.py) from the samples."""
    e0 = 0.0
    for i in range(N):
        e0 += (Y[0, i] - target[i]) ** 2
    e0 = np.sqrt(e0)
    last_out = -1
    ef = 0.0
    for k in range(n_out):
        e = 0.0
        for i in range(N):
            e += (Y[k, i] - target[i]) ** 2
        e = np.sqrt(e)
        if e > band * e0:
            last_out = k
        ef = e
    if e0 == 0.0:
        st = 0.0
    elif last_out == -1:
        st = T[0]
    elif last_out == n_out - 1:
        st = np.nan
    else:
        st = T[last_out + 1]
    umin = np.inf
    umax = -np.inf
    uabs = 0.0
    viol = 0.0
    hinc = 0.0
    for k in range(n_out):
        for a in range(NM):
            x = U[k, a]
            umin = min(umin, x)
            umax = max(umax, x)
            uabs = max(uabs, abs(x))
            viol = max(viol, lo[a] - UU[k, a], UU[k, a] - hi[a])
        if k > 0:
            hinc = max(hinc, HD[k] - HD[k - 1])
    met[0] = status
    met[1] = T[n_out - 1]
    met[2] = ef
    met[3] = st
    met[4] = umin
    met[5] = umax
    met[6] = uabs
    met[7] = HD[0]
    met[8] = HD[n_out - 1]
    met[9] = hinc
    met[10] = viol
    met[11] = nfev
    met[12] = n_out


@nb.njit(cache=True, parallel=True, error_model="numpy")
def run_batch(X0, THP, thc, Kv, lo, hi, sat, lo_slack, check_slack, box_lo, box_hi, use_box, period, NOISE,
              t_eval, rtol, atol, max_steps, target, band, keep, TRAJ, MET):
    """Runs in parallel (prange over the batch); metrics into MET, kept samples into TRAJ."""
    B = X0.shape[0]
    S = t_eval.shape[0] + 1
    for b in nb.prange(B):
        T = np.zeros(S)
        Y = np.zeros((S, NX))
        U = np.zeros((S, NM))
        UU = np.zeros((S, NM))
        HD = np.zeros(S)
        L = np.zeros((S, max(NL, 1)))
        noise = NOISE[b] if NOISE.shape[0] > 1 else NOISE[0]
        status, n_out, nfev, nsteps = run_one(X0[b], THP[b], thc, Kv, lo, hi, sat, lo_slack, check_slack, box_lo,
                                              box_hi, use_box, period, noise, t_eval, rtol, atol, max_steps,
                                              T, Y, U, UU, HD, L)
        run_metrics(T, Y, U, UU, HD, n_out, status, nfev, target, lo, hi, band, MET[b])
        for j in range(keep.shape[0]):
            k = min(keep[j], n_out - 1)
            for i in range(NX):
                TRAJ[b, j, i] = Y[k, i]
'''
