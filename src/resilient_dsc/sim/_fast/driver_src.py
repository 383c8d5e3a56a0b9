# ruff: noqa: F821
"""Closed-loop right-hand side and embedded Runge-Kutta driver (source text, not a module).

This file is *never imported*: :mod:`.modules` joins its text into the one engine module,
after ``psi_all``/``phi_all`` (see :mod:`.codegen`) and the imports of the law
functions ``dsc_rhs``, ``dsc_init``, ``domination_rhs``, ``domination_init`` of
:mod:`resilient_dsc.control.laws` (the single source of the control law, compiled here by
Numba) and of ``_jit``/``_jit_parallel``/``np``/``math``/``prange``.

System ``S``: a :class:`~resilient_dsc.sim._fast.system.System`, a named tuple of NumPy
arrays (see :mod:`.system`)::

    S.psi_ints, S.psi_floats, S.psi_meta    the psi programs and tables (see .codegen)
    S.phi_ints, S.phi_floats, S.phi_meta    the phi programs and tables
    S.layout (N, 6): n_i, plant offset, controller start, controller end, kind, CP offset
    S.controller_params: the controllers' parameters ``CP``
    S.phi_overrides (N, 4): per-subsystem sensitivity override ``[mode, a, w, p]``: mode 0
            scales the scenario's phi_i about 1 by ``a`` (a = 1: unchanged); mode 1 replaces it
            by ``1 + a sin(w t + p)`` (the sweep and tuning axes)
    S.u_max (N,): actuator limit, the plant gets ``sat(u_i)`` at ``u_max[i]`` (inf: none);
            each controller's observer keeps its commanded u_i
    S.stack: scratch of the plant evaluator (one stack slice per member of the largest group)
    S.hold (N + 1,): ``hold[0] = 0`` continuous-time controllers; ``hold[0] = 1`` the
            sampled-data hold: u_i = ``hold[1 + i]`` (already saturated) and the controller
            states stay constant (zero derivative) between samples
    S.jac_col_ptr, S.jac_col_rows, S.jac_colour_ptr, S.jac_colour_cols: the Jacobian's
            structural pattern (rows per column) and its column colouring (.sparsity), read
            by the coloured finite differences of the stiff methods

One step loop (``_drive``, below): every integrator of the engine is a *stepper* plugged into
it (the explicit pairs here, ROS34PW2 in ``rosenbrock_src``, LSODA in ``multistep_src``), so the
sampling of the grid, the counters, the carry, the budget and the divergence checks are one
piece of code; the sampled-data loop (``sampled_src``) runs it on each hold interval.

Integrator: SciPy's explicit Runge-Kutta pairs (RK23, RK45, DOP853) with SciPy's semantics
(``select_initial_step``, RMS error norm with ``scale = atol + max(|y|, |y_new|) rtol``,
DOP853's combined 5th/3rd-order estimate, SAFETY 0.9, factors 0.2..10, the same dense output
to sample the grid), plus the checks of the reference path: non-finite derivatives, divergence
``|X| > bound`` after every accepted step, the RHS budget, and too-small steps.
"""

SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
ST_OK, ST_DIVERGED, ST_NONFINITE, ST_SMALL_STEP, ST_NFEV, ST_NONFINITE_STATE = 0, 1, 2, 3, 4, 5


@_inline
def _run_system(S, cp, ph):
    """``S`` with one run's controller parameters and sensitivity overrides (batch runs)."""
    return System(
        S.psi_ints,
        S.psi_floats,
        S.psi_meta,
        S.phi_ints,
        S.phi_floats,
        S.phi_meta,
        S.layout,
        cp,
        ph,
        S.u_max,
        S.hold,
        np.empty(S.stack.size),  # each run of a batch evaluates the plant on its own stack
        S.jac_col_ptr,
        S.jac_col_rows,
        S.jac_colour_ptr,
        S.jac_colour_cols,
    )


@_inline
def _phi(t, S, phi):
    """phi_i(t) of (1), with the per-subsystem override ``S.phi_overrides`` (batch variations).

    The scenario's phi_i(t) (before the overrides) is cached by ``t`` in the tail of
    ``S.stack`` (``[t, tag, phi_1..phi_N]``, see ``PlantTables.stack_size``): the integrators
    call the RHS at one ``t`` several times (LSODA's corrector and Jacobian columns, the
    Rosenbrock Jacobian), and the values read back are the very doubles computed before. The
    tag (the last entry of ``S.phi_floats``, a number >= 2 naming the phi tables) keeps a stale
    tail of another plant's stack (``np.empty``) from ever matching."""
    stk = S.stack
    N = S.phi_overrides.shape[0]
    c0 = stk.size - N - 2
    tag = S.phi_floats[S.phi_floats.size - 1]
    if stk[c0] == t and stk[c0 + 1] == tag:
        for i in range(N):
            phi[i] = stk[c0 + 2 + i]
    else:
        phi_all(t, phi, S.phi_ints, S.phi_floats, S.phi_meta, stk)
        stk[c0] = t
        stk[c0 + 1] = tag
        for i in range(N):
            stk[c0 + 2 + i] = phi[i]
    ph = S.phi_overrides
    for i in range(phi.size):
        if ph[i, 0] == 1.0:
            phi[i] = 1.0 + ph[i, 1] * math.sin(ph[i, 2] * t + ph[i, 3])
        elif ph[i, 1] != 1.0:
            phi[i] = 1.0 + ph[i, 1] * (phi[i] - 1.0)


@_inline
def _law_of(S, i, y, s, ds):
    """u_i of controller ``i`` at its state ``s`` and measurement ``y``; writes d s/dt into
    ``ds`` (the controller's gains are its slice of ``CP``, see :mod:`.system`)."""
    si = S.layout
    CP = S.controller_params
    n = si[i, 0]
    o = si[i, 5]
    if si[i, 4] == 0:
        return dsc_rhs(
            n,
            CP[o],
            CP[o + 5 : o + 5 + n],
            CP[o + 5 + n : o + 5 + 2 * n],
            CP[o + 5 + 2 * n : o + 4 + 3 * n],
            CP[o + 1],
            CP[o + 2],
            CP[o + 3],
            CP[o + 4 + 3 * n : o + 4 + 4 * n],
            y,
            s,
            ds,
        )
    return domination_rhs(n, CP[o], CP[o + 1 : o + 1 + n], CP[o + 1 + n : o + 1 + 2 * n], y, s, ds)


@_inline
def _law_init_of(S, i, y0, s):
    """Controller ``i``'s state from its first measurement ``y0`` (docs/method.md §3)."""
    si = S.layout
    CP = S.controller_params
    n = si[i, 0]
    o = si[i, 5]
    if si[i, 4] == 0:
        dsc_init(
            n,
            CP[o],
            CP[o + 5 : o + 5 + n],
            CP[o + 5 + n : o + 5 + 2 * n],
            y0,
            CP[o + 4 + 4 * n : o + 4 + 5 * n],
            CP[o + 4],
            s,
        )
    else:
        domination_init(n, CP[o + 1 + 2 * n : o + 1 + 3 * n], s)


@_inline
def _controllers(X, dX, S, u, phi):
    """u_i and d(controller state)/dt for every subsystem, from y_i = phi_i x_{i,1} only."""
    si = S.layout
    for i in prange(si.shape[0]):  # parallel in the *_par twins
        a = si[i, 2]
        e = si[i, 3]
        u[i] = _law_of(S, i, phi[i] * X[si[i, 1]], X[a:e], dX[a:e])


@_inline
def _outputs(t, X, dX, S, u, phi):
    """phi_i(t), the inputs u_i the plant gets (saturated) and, for continuous-time
    controllers, d(controller state)/dt: every part of :func:`_rhs` but the plant's."""
    _phi(t, S, phi)
    hold = S.hold
    if hold[0] == 0.0:
        _controllers(X, dX, S, u, phi)
    else:  # sampled-data hold: u_i held, controller states frozen between samples
        si = S.layout
        for k in range(si[0, 2], si[si.shape[0] - 1, 3]):
            dX[k] = 0.0
        for i in range(u.size):
            u[i] = hold[1 + i]
    umax = S.u_max
    for i in range(u.size):  # actuator saturation: the plant gets sat(u_i)
        if u[i] > umax[i]:
            u[i] = umax[i]
        elif u[i] < -umax[i]:
            u[i] = -umax[i]


@_inline
def _rhs(t, X, dX, S, u, phi):
    """dX/dt of the closed loop (same layout and order of operations as ClosedLoop.rhs)."""
    _outputs(t, X, dX, S, u, phi)
    psi_all(t, X, u, dX, S.psi_ints, S.psi_floats, S.psi_meta, S.stack)
    si = S.layout
    for i in range(si.shape[0]):
        n = si[i, 0]
        b = si[i, 1]
        for j in range(n - 1):
            dX[b + j] += X[b + j + 1]
        dX[b + n - 1] += u[i]


@_jit
def _rhs_call(t, X, dX, S, u, phi):
    """:func:`_rhs` behind a real call (cold call sites; the stage loop inlines ``_rhs``)."""
    _rhs(t, X, dX, S, u, phi)


@_jit
def _outputs_call(t, X, dX, S, u, phi):
    """:func:`_outputs` behind a real call (recording the grid)."""
    _outputs(t, X, dX, S, u, phi)


@_jit
def _initial_state(t0, x0, S, X):
    """X(0): plant x0, controllers initialised from their own y_i(0) (docs/method.md §3)."""
    si = S.layout
    N = si.shape[0]
    phi = np.empty(N)
    _phi(t0, S, phi)
    for k in range(x0.size):
        X[k] = x0[k]
    for i in range(N):
        _law_init_of(S, i, phi[i] * x0[si[i, 1]], X[si[i, 2] : si[i, 3]])


@_inline
def _first_bad(v):
    """Index of the first non-finite entry of ``v``, or -1 (a sum of ``v - v``, which is 0
    exactly unless some entry is inf or NaN, runs first: one vectorised/parallel pass)."""
    chk = 0.0
    for k in prange(v.size):
        chk += v[k] - v[k]
    if chk == 0.0:
        return -1
    for k in range(v.size):
        if not math.isfinite(v[k]):
            return k
    return -1


@_inline
def _first_step(t, t_end, y, f, k1, ytmp, S, u, phi, rtol, atol, max_step, err_order):
    """f(t, y) into ``f`` and SciPy's ``select_initial_step`` (Hairer II.4), with ``k1`` and
    ``ytmp`` as scratch; returns ``(h_abs, RHS calls, status, fail index, time, value)``."""
    n = y.size
    calls = 0
    h_abs = 0.0
    status, fidx, ftime, fval = ST_OK, -1, math.nan, math.nan
    if t_end > t:
        _rhs_call(t, y, f, S, u, phi)
        calls += 1
        bad = _first_bad(f)
        if bad >= 0:
            status, fidx, ftime, fval = ST_NONFINITE, bad, t, f[bad]
    if t_end > t and status == ST_OK:
        interval = t_end - t
        d0 = 0.0
        d1 = 0.0
        for q in range(n):
            sc = atol + abs(y[q]) * rtol
            d0 += (y[q] / sc) ** 2
            d1 += (f[q] / sc) ** 2
        d0 = math.sqrt(d0 / n)
        d1 = math.sqrt(d1 / n)
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        h0 = min(h0, interval)
        for q in range(n):
            ytmp[q] = y[q] + h0 * f[q]
        _rhs_call(t + h0, ytmp, k1, S, u, phi)
        calls += 1
        bad = _first_bad(k1)
        if bad >= 0:
            status, fidx, ftime, fval = ST_NONFINITE, bad, t + h0, k1[bad]
        d2 = 0.0
        for q in range(n):
            sc = atol + abs(y[q]) * rtol
            d2 += ((k1[q] - f[q]) / sc) ** 2
        d2 = math.sqrt(d2 / n) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** (1.0 / (err_order + 1.0))
        h_abs = min(100.0 * h0, h1, interval, max_step)
    return h_abs, calls, status, fidx, ftime, fval


@_inline
def _save_carry(
    C,
    Y,
    y,
    t,
    h_abs,
    nfev,
    steps,
    rejected,
    filled,
    status,
    fidx,
    ftime,
    fval,
    S,
    rec,
    u,
    phi,
    scratch,
    band,
):
    """End of a piece: the failure state as the last row (if any), the state into ``Y`` and
    the counters into the carry ``C`` (shared by every integrator of the module)."""
    if status != ST_OK:
        rows = filled
        if t > rec[0][filled - 1]:  # keep the failure state as the last row
            _sample(t, y, S, filled, rec, u, phi, scratch, band)
            rows = filled + 1
        C[C_ROWS] = rows
    else:
        C[C_ROWS] = filled
    for q in range(y.size):
        Y[q] = y[q]
    C[C_T] = t
    C[C_H] = h_abs
    C[C_NFEV] = nfev
    C[C_STEPS] = steps
    C[C_REJ] = rejected
    C[C_FILLED] = filled
    C[C_STATUS] = status
    C[C_FIDX] = fidx
    C[C_FTIME] = ftime
    C[C_FVAL] = fval


@_inline
def _combine(out, y, K, a, rows, h):
    """``out = y + h sum_{r < rows} a[r] K[r]`` (a Runge-Kutta stage): the sum runs in
    ``r`` order as a scalar loop would (same rounding), but row by row, streaming contiguous
    rows of ``K`` (each row pass in parallel in the twins)."""
    for q in prange(out.size):
        out[q] = 0.0
    for r in range(rows):
        c = a[r]
        for q in prange(out.size):
            out[q] += c * K[r, q]
    for q in prange(out.size):
        out[q] = y[q] + out[q] * h


# Output record ``rec`` of one run (all arrays; see sim/compiled.py ``record``)::
#
#     rec = (T, Xs, U, Yo, PHo, store_idx, u_idx, y_idx, phi_idx, M, RB)
#
# T (G + 1,) times; Xs (G + 1, store_idx.size) the stored states; U / Yo / PHo
# (G + 1, *_idx.size): u_i as applied to the plant, y_i = phi_i x_{i,1}, phi_i of the selected
# subsystems; M (4, N) running metrics ``[last row outside the band, iae, max |u_i|, previous
# |x_{i,1}|]`` and RB (R, N) a ring buffer of |x_{i,1}| over the last R rows (enough rows for
# the ultimate-bound window); ``RB.shape[0] == 0`` switches the metrics off. Every integrator
# of this module (the explicit pairs here, the stiff one of rosenbrock_src) records its rows
# through ``_sample`` so all of them return the same signals.


@_jit
def _sample(t, y, S, row, rec, u, phi, scratch, band):
    """Record output row ``row``: time, the stored states, u_i, y_i, phi_i (as
    ClosedLoop.outputs) and the running per-subsystem metrics of SimulationResult.summary().

    Goes through :func:`_outputs_call` (u_i, phi_i without the plant's psi evaluation).
    """
    T, Xs, U, Yo, PHo, store_idx, u_idx, y_idx, phi_idx, M, RB = rec
    T[row] = t
    for m in range(store_idx.size):
        Xs[row, m] = y[store_idx[m]]
    metrics = RB.shape[0] > 0
    if not (metrics or u_idx.size > 0 or y_idx.size > 0 or phi_idx.size > 0):
        return
    _outputs_call(t, y, scratch, S, u, phi)
    si = S.layout
    for m in range(u_idx.size):
        U[row, m] = u[u_idx[m]]
    for m in range(y_idx.size):
        i = y_idx[m]
        Yo[row, m] = phi[i] * y[si[i, 1]]
    for m in range(phi_idx.size):
        PHo[row, m] = phi[phi_idx[m]]
    if metrics:
        R = RB.shape[0]
        dt = T[row] - T[row - 1] if row > 0 else 0.0
        slot = row % R
        for i in range(si.shape[0]):
            v = abs(y[si[i, 1]])
            RB[slot, i] = v
            if v > band:
                M[0, i] = row
            if row > 0:
                M[1, i] += 0.5 * dt * (v + M[3, i])
            M[3, i] = v
            w = abs(u[i])
            if w > M[2, i] or math.isnan(w):
                M[2, i] = w


@_jit
def new_record(G, n_store, store_idx, u_idx, y_idx, phi_idx, N, ring_rows):
    """Allocate the output record of a run on a grid of ``G`` points (one spare row for the
    failure state); ``ring_rows = 0``: no metrics."""
    T = np.empty(G + 1)
    Xs = np.empty((G + 1, n_store))
    U = np.empty((G + 1, u_idx.size))
    Yo = np.empty((G + 1, y_idx.size))
    PHo = np.empty((G + 1, phi_idx.size))
    M = np.zeros((4, N))
    M[0, :] = -1.0
    M[2, :] = -math.inf
    RB = np.empty((ring_rows, N))
    return (T, Xs, U, Yo, PHo, store_idx, u_idx, y_idx, phi_idx, M, RB)


@_jit
def finish_metrics(rec, rows, ok, y_last, si, window, out):
    """Per-subsystem metrics of SimulationResult.summary() from the running ones of ``rec``.

    ``out[i] = (ultimate_bound, settling_time, iae_x1, max_abs_u, final_Pihat)``, NaN for
    "None"; the ultimate bound is the max of |x_{i,1}| over the rows within ``window`` of the
    last row (read from the ring buffer).
    """
    T = rec[0]
    M = rec[9]
    RB = rec[10]
    R = RB.shape[0]
    N = si.shape[0]
    t_last = T[rows - 1]
    ub = np.full(N, -math.inf)
    for r in range(max(0, rows - R), rows):
        if T[r] >= t_last - window:
            slot = r % R
            for i in range(N):
                v = RB[slot, i]
                if v > ub[i] or math.isnan(v):
                    ub[i] = v
    for i in range(N):
        last_out = int(M[0, i])
        if not ok:
            st = math.nan
        elif last_out < 0:
            st = T[0]
        elif last_out + 1 < rows:
            st = T[last_out + 1]
        else:
            st = math.nan
        out[i, 0] = ub[i]
        out[i, 1] = st
        out[i, 2] = M[1, i]
        out[i, 3] = M[2, i]
        out[i, 4] = y_last[si[i, 3] - 1] if si[i, 4] == 0 else math.nan


# Carry of an integration split into calls (progress reporting): ``C`` float (12,)
#     [t, h_abs, nfev, steps, rejected, filled, status, fail index, fail time, fail value,
#      started, rows]
# plus the state ``Y`` (n,) and the FSAL derivative ``F`` (n,). A run split at any stop times
# takes exactly the steps of one call.
C_T, C_H, C_NFEV, C_STEPS, C_REJ, C_FILLED, C_STATUS, C_FIDX, C_FTIME, C_FVAL = range(10)
C_STARTED, C_ROWS = 10, 11


@_jit
def new_carry(X0):
    """Carry ``(C, Y, F)`` of a run starting from the full closed-loop state ``X0``."""
    return _carry_slots(12), X0.copy(), np.empty(X0.size)


@_inline
def _carry_slots(size):
    """The carry ``C`` of a run not yet started (no failure), with ``size`` slots (a
    stepper's own slots follow the driver's)."""
    C = np.zeros(size)
    C[C_FIDX] = -1.0
    C[C_FTIME] = math.nan
    C[C_FVAL] = math.nan
    return C


@_inline
def _clip_step(t, h_abs, max_step):
    """``(h_abs, min_step)``: the step bounded by ``max_step`` and by SciPy's smallest step
    at ``t`` (ten spacings of the floating-point numbers there)."""
    min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
    if h_abs > max_step:
        h_abs = max_step
    elif h_abs < min_step:
        h_abs = min_step
    return h_abs, min_step


# The one step loop. Every integrator of the engine (the explicit pairs here, ROS34PW2 in
# rosenbrock_src, LSODA in multistep_src) is a *stepper*: seven functions under the names
# below, which ``_drive`` calls and ``_twin`` swaps in (``integrate_carry``,
# ``rosenbrock_carry``, ``lsoda_carry`` are ``_drive`` compiled with each stepper), so the
# sampling of the grid, the bookkeeping (counters, carry), the budget and the divergence check
# run in one loop for all of them:
#
#   _stepper_work(S, n, F, tab)        -> W, the method's work arrays (views of the carry F)
#   _stepper_start(t, t_end, y, ytmp, C, F, W, S, u, phi, rtol, atol, max_step, tab)
#                                      -> (h_abs, calls, status, fidx, ftime, fval)
#   _stepper_step(t, t_end, y, ynew, ytmp, h_abs, nfev, max_nfev, C, F, W, S, u, phi,
#                 rtol, atol, max_step, tab)
#                                      -> (t_new, h_abs, calls, rejected, status, fidx, ftime,
#                                          fval): one accepted step into ``ynew``; on failure
#                                          ``y`` holds the state at ``t``
#   _stepper_dense_prepare(t, t_new, y, ynew, ytmp, C, F, W, S, u, phi, tab) -> calls
#   _stepper_dense(tg, t, t_new, y, ynew, out, C, F, W, tab)   the state at grid time ``tg``
#   _stepper_accepted(y, C, F, W, tab)  after an accepted step (``y`` is the new state)
#   _stepper_finish(t, C, F, W, tab)    end of a piece (the method's own carry slots)


def _drive(S, t_grid, rec, C, Y, F, t_stop, rtol, atol, max_step, bound, max_nfev, tab, band):
    """Integrate the closed loop from the carry ``(C, Y, F)`` over ``t_grid`` until the first
    accepted step that reaches ``t_stop`` (inf: the horizon), recording rows into ``rec``
    through :func:`_sample`; see the module docstring for the checks. Updates the carry in
    place (rows past ``C[C_ROWS]`` are unused). Compiled once per stepper (see above)."""
    n = Y.size
    N = S.layout.shape[0]
    u = np.zeros(N)
    phi = np.zeros(N)
    scratch = np.empty(n)
    W = _stepper_work(S, n, F, tab)
    G = t_grid.size
    y = Y.copy()
    ynew = np.empty(n)
    ytmp = np.empty(n)
    t_end = t_grid[G - 1]
    t = C[C_T]
    h_abs = C[C_H]
    nfev = int(C[C_NFEV])
    steps = int(C[C_STEPS])
    rejected_steps = int(C[C_REJ])
    filled = int(C[C_FILLED])
    status = int(C[C_STATUS])
    fidx = int(C[C_FIDX])
    ftime = C[C_FTIME]
    fval = C[C_FVAL]
    if C[C_STARTED] == 0.0:
        C[C_STARTED] = 1.0
        t = t_grid[0]
        _sample(t, y, S, 0, rec, u, phi, scratch, band)
        filled = 1
        h_abs, calls, status, fidx, ftime, fval = _stepper_start(
            t, t_end, y, ytmp, C, F, W, S, u, phi, rtol, atol, max_step, tab
        )
        nfev += calls
    elif status != ST_OK:
        return
    while t_end > t and status == ST_OK and t < t_stop:
        t_new, h_abs, calls, rej, st, fi, ft, fv = _stepper_step(
            t,
            t_end,
            y,
            ynew,
            ytmp,
            h_abs,
            nfev,
            max_nfev,
            C,
            F,
            W,
            S,
            u,
            phi,
            rtol,
            atol,
            max_step,
            tab,
        )
        nfev += calls
        rejected_steps += rej
        if st != ST_OK:
            status, fidx, ftime, fval = st, fi, ft, fv
            break
        steps += 1
        if max_nfev >= 0 and nfev > max_nfev:
            status, ftime = ST_NFEV, t_new
            t = t_new
            y, ynew = ynew, y
            break
        hi = filled
        while hi < G and t_grid[hi] <= t_new:
            hi += 1
        if hi > filled:  # the stepper's dense output on the grid points of (t, t_new]
            nfev += _stepper_dense_prepare(t, t_new, y, ynew, ytmp, C, F, W, S, u, phi, tab)
            for g in range(filled, hi):
                _stepper_dense(t_grid[g], t, t_new, y, ynew, ytmp, C, F, W, tab)
                _sample(t_grid[g], ytmp, S, g, rec, u, phi, scratch, band)
            filled = hi
        kmax = _largest(ynew)
        t = t_new
        y, ynew = ynew, y
        _stepper_accepted(y, C, F, W, tab)
        if not abs(y[kmax]) <= bound:
            status = ST_DIVERGED if math.isfinite(y[kmax]) else ST_NONFINITE_STATE
            fidx, ftime, fval = kmax, t, y[kmax]
            break
    _stepper_finish(t, C, F, W, tab)
    _save_carry(
        C,
        Y,
        y,
        t,
        h_abs,
        nfev,
        steps,
        rejected_steps,
        filled,
        status,
        fidx,
        ftime,
        fval,
        S,
        rec,
        u,
        phi,
        scratch,
        band,
    )


@_inline
def _largest(v):
    """Index of the first NaN of ``v``, else of its largest |entry| (the divergence check)."""
    kmax = -1
    big = -1.0
    for q in range(v.size):
        a = abs(v[q])
        if math.isnan(a):
            return q
        if a > big:
            big = a
            kmax = q
    return kmax


# The explicit pairs as a stepper: SciPy's RungeKutta step (``_step_impl``) and dense output.
# ``tab = (dop, A, B, C, E, E3, E5, P, D, AX, CX, n_stages, error_order)``; ``F`` is the FSAL
# derivative f(t, y).


@_inline
def _rk_work(S, n, F, tab):
    """Stages ``K`` (with DOP853's extra dense-output stages) and the dense coefficients ``Q``."""
    dop, A, B, CC, E, E3, E5, P, DD, AX, CX, n_stages, err_order = tab
    n_extra = AX.shape[0] if dop else 0
    K = np.empty((n_stages + 1 + n_extra, n))
    Q = np.empty((max(P.shape[1], DD.shape[0] + 3), n))
    return K, Q


@_inline
def _rk_start(t, t_end, y, ytmp, C, F, W, S, u, phi, rtol, atol, max_step, tab):
    """f(t0, y0) into ``F`` and SciPy's initial step."""
    K, Q = W
    return _first_step(t, t_end, y, F, K[1], ytmp, S, u, phi, rtol, atol, max_step, tab[12])


@_inline
def _rk_step(
    t, t_end, y, ynew, ytmp, h_abs, nfev, max_nfev, C, F, W, S, u, phi, rtol, atol, max_step, tab
):
    """One accepted step of the explicit pair (rejected attempts shrink ``h_abs``)."""
    dop, A, B, CC, E, E3, E5, P, DD, AX, CX, n_stages, err_order = tab
    K, Q = W
    f = F
    n = y.size
    exponent = -1.0 / (err_order + 1.0)
    calls = 0
    rejected_steps = 0
    status, fidx, ftime, fval = ST_OK, -1, math.nan, math.nan
    h_abs, min_step = _clip_step(t, h_abs, max_step)
    accepted = False
    rejected = False
    t_new = t
    while not accepted:
        if h_abs < min_step:
            status, ftime = ST_SMALL_STEP, t
            break
        t_new = t + h_abs
        if t_new > t_end:
            t_new = t_end
        h = t_new - t
        h_abs = abs(h)
        for q in prange(n):
            K[0, q] = f[q]
        bad = -1
        for s in range(1, n_stages + 1):
            if s < n_stages:
                yin = ytmp
                _combine(ytmp, y, K, A[s], s, h)
                ts = t + CC[s] * h
            else:
                yin = ynew
                _combine(ynew, y, K, B, n_stages, h)
                ts = t_new
            _rhs(ts, yin, K[s], S, u, phi)  # the one inlined call site (hot loop)
            calls += 1
            bad = _first_bad(K[s])
            if bad >= 0:
                status, fidx, ftime, fval = ST_NONFINITE, bad, ts, K[s, bad]
                break
        if bad >= 0:
            break
        if dop:
            e5 = 0.0
            e3 = 0.0
            for q in prange(n):
                sc = atol + max(abs(y[q]), abs(ynew[q])) * rtol
                a5 = 0.0
                a3 = 0.0
                for r in range(n_stages + 1):
                    a5 += K[r, q] * E5[r]
                    a3 += K[r, q] * E3[r]
                e5 += (a5 / sc) ** 2
                e3 += (a3 / sc) ** 2
            if e5 == 0.0 and e3 == 0.0:
                err = 0.0
            else:
                err = abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)
        else:
            acc2 = 0.0
            for q in prange(n):
                sc = atol + max(abs(y[q]), abs(ynew[q])) * rtol
                a1 = 0.0
                for r in range(n_stages + 1):
                    a1 += K[r, q] * E[r]
                acc2 += (a1 * h / sc) ** 2
            err = math.sqrt(acc2 / n)
        if err < 1.0:
            if err == 0.0:
                factor = MAX_FACTOR
            else:
                factor = min(MAX_FACTOR, SAFETY * err**exponent)
            if rejected:
                factor = min(1.0, factor)
            h_abs *= factor
            accepted = True
        else:
            h_abs *= max(MIN_FACTOR, SAFETY * err**exponent)
            rejected = True
            rejected_steps += 1
    return t_new, h_abs, calls, rejected_steps, status, fidx, ftime, fval


@_inline
def _rk_dense_prepare(t, t_new, y, ynew, ytmp, C, F, W, S, u, phi, tab):
    """The dense-output coefficients ``Q`` of the step (DOP853: its 3 extra stages)."""
    dop, A, B, CC, E, E3, E5, P, DD, AX, CX, n_stages, err_order = tab
    K, Q = W
    n = y.size
    h = t_new - t
    calls = 0
    if dop:
        for s in range(AX.shape[0]):
            row = n_stages + 1 + s
            _combine(ytmp, y, K, AX[s], row, h)
            _rhs_call(t + CX[s] * h, ytmp, K[row], S, u, phi)
            calls += 1
        for q in prange(n):
            dy = ynew[q] - y[q]
            Q[0, q] = dy
            Q[1, q] = h * K[0, q] - dy
            Q[2, q] = 2.0 * dy - h * (K[n_stages, q] + K[0, q])
            for m in range(DD.shape[0]):
                acc = 0.0
                for r in range(DD.shape[1]):
                    acc += DD[m, r] * K[r, q]
                Q[3 + m, q] = h * acc
    else:
        nF = P.shape[1]
        for q in prange(n):
            for m in range(nF):
                acc = 0.0
                for r in range(n_stages + 1):
                    acc += K[r, q] * P[r, m]
                Q[m, q] = acc
    return calls


@_inline
def _rk_dense(tg, t, t_new, y, ynew, out, C, F, W, tab):
    """SciPy's dense output of the explicit pair at ``tg`` in ``(t, t_new]``."""
    dop, A, B, CC, E, E3, E5, P, DD, AX, CX, n_stages, err_order = tab
    K, Q = W
    n = y.size
    h = t_new - t
    x = (tg - t) / h
    if dop:
        nF = DD.shape[0] + 3
        for q in prange(n):
            v = 0.0
            for m in range(nF):
                v += Q[nF - 1 - m, q]
                if m % 2 == 0:
                    v *= x
                else:
                    v *= 1.0 - x
            out[q] = v + y[q]
    else:
        nF = P.shape[1]
        for q in prange(n):
            v = 0.0
            p = 1.0
            for m in range(nF):
                p *= x
                v += Q[m, q] * p
            out[q] = h * v + y[q]


@_inline
def _rk_accepted(y, C, F, W, tab):
    """FSAL: the last stage is f at the new point."""
    K, Q = W
    n_stages = tab[11]
    for q in prange(y.size):
        F[q] = K[n_stages, q]


@_inline
def _rk_finish(t, C, F, W, tab):
    """Nothing beyond the driver's carry."""
    return


#: the parts of a stepper, in the order of the list above
STEPPER_PARTS = ("work", "start", "step", "dense_prepare", "dense", "accepted", "finish")


def _stepper(prefix):
    """The stepper whose functions are ``_<prefix>_<part>``: the names ``_drive`` calls ->
    those functions (the callees of its ``_twin``)."""
    env = globals()
    return {f"_stepper_{part}": env[f"_{prefix}_{part}"] for part in STEPPER_PARTS}


RK_STEPPER = _stepper("rk")
integrate_carry = _twin(_drive, "integrate_carry", _jit, **RK_STEPPER)


@_jit
def initial_state(S, x0, t0):
    """The full closed-loop X(0) from the plant ``x0`` (controllers initialised inside)."""
    X0 = np.empty(S.layout[S.layout.shape[0] - 1, 3])
    _initial_state(t0, x0, S, X0)
    return X0


@_jit
def run_record(S, x0, t_grid, rec, rtol, atol, max_step, bound, max_nfev, tab, band):
    """One whole run from the plant initial state ``x0`` into ``rec``; returns ``(C, Y)``."""
    C, Y, F = new_carry(initial_state(S, x0, t_grid[0]))
    integrate_carry(
        S, t_grid, rec, C, Y, F, math.inf, rtol, atol, max_step, bound, max_nfev, tab, band
    )
    return C, Y


@_jit
def _integrate(S, X0, t_grid, store_idx, rtol, atol, max_step, bound, max_nfev, tab, want_u):
    """One call from the full closed-loop state ``X0`` (e.g. a sampled-data hold interval).

    Returns ``(T, Xs, U, rows, status, fail_index, fail_time, fail_value, nfev, steps,
    rejected, y_last)``; ``U`` (rows, N) holds u_i only with ``want_u``; rows past ``rows``
    are unused. Built on :func:`integrate_carry` (same steps).
    """
    N = S.layout.shape[0]
    none = np.empty(0, dtype=np.int64)
    every = np.arange(N) if want_u else none
    rec = new_record(t_grid.size, store_idx.size, store_idx, every, none, none, N, 0)
    C, Y, F = new_carry(X0)
    integrate_carry(
        S, t_grid, rec, C, Y, F, math.inf, rtol, atol, max_step, bound, max_nfev, tab, 0.0
    )
    return (
        rec[0],
        rec[1],
        rec[2],
        int(C[C_ROWS]),
        int(C[C_STATUS]),
        int(C[C_FIDX]),
        C[C_FTIME],
        C[C_FVAL],
        int(C[C_NFEV]),
        int(C[C_STEPS]),
        int(C[C_REJ]),
        Y,
    )


@_jit
def run_one(S, x0, t_grid, store_idx, rtol, atol, max_step, bound, max_nfev, tab, want_u):
    """One run from the plant initial state ``x0`` (controllers initialised inside); returns
    the tuple of :func:`_integrate`."""
    return _integrate(
        S,
        initial_state(S, x0, t_grid[0]),
        t_grid,
        store_idx,
        rtol,
        atol,
        max_step,
        bound,
        max_nfev,
        tab,
        want_u,
    )


@_jit_parallel
def run_batch(S, x0s, CPs, PHs, t_grid, rtol, atol, max_step, bound, max_nfev, tab, band, window):
    """Runs ``r = 0..R-1`` in parallel (prange): plant x0 ``x0s[r]``, gains ``CPs[r]``,
    sensitivity overrides ``PHs[r]`` (N, 4); per-run metrics, outcome and counters, no
    trajectories (the metrics are accumulated while sampling the grid)."""
    R = x0s.shape[0]
    si = S.layout
    N = si.shape[0]
    metrics = np.empty((R, N, 5))
    info = np.empty((R, 7))  # status, fail index, fail time, fail value, nfev, steps, rejected
    none = np.empty(0, dtype=np.int64)
    G = t_grid.size
    ring = _window_rows(t_grid, window)
    for r in prange(R):
        Sr = _run_system(S, CPs[r], PHs[r])
        rec = new_record(G, 0, none, none, none, none, N, ring)
        C, Y = run_record(Sr, x0s[r], t_grid, rec, rtol, atol, max_step, bound, max_nfev, tab, band)
        status = int(C[C_STATUS])
        finish_metrics(rec, int(C[C_ROWS]), status == ST_OK, Y, si, window, metrics[r])
        info[r, 0] = status
        info[r, 1] = C[C_FIDX]
        info[r, 2] = C[C_FTIME]
        info[r, 3] = C[C_FVAL]
        info[r, 4] = C[C_NFEV]
        info[r, 5] = C[C_STEPS]
        info[r, 6] = C[C_REJ]
    return metrics, info


@_jit
def _window_rows(t_grid, window):
    """Ring-buffer rows for the ultimate-bound window: the most grid points within any
    ``window`` ending at a grid point, plus the failure row and one spare."""
    G = t_grid.size
    best = 1
    lo = 0
    for g in range(G):
        while t_grid[lo] < t_grid[g] - window:
            lo += 1
        if g - lo + 1 > best:
            best = g - lo + 1
    return min(G + 1, best + 2)


# Parallel twins for loops of many subsystems: the functions that inline ``_rhs``/``_outputs``
# compiled again with ``parallel=True``, so their ``prange`` loops over subsystems (controllers,
# the generated psi/phi loops) run on every core; their callers are serial twins that call
# them. Compiled only when used (see sim/compiled.py ``parallel_threads``).
_rhs_call_par = _twin(_rhs_call, "_rhs_call_par", _jit_parallel)
_outputs_call_par = _twin(_outputs_call, "_outputs_call_par", _jit_parallel)
_sample_par = _twin(_sample, "_sample_par", _jit, _outputs_call=_outputs_call_par)
_rk_dense_prepare_par = _twin(
    _rk_dense_prepare, "_rk_dense_prepare_par", _inline, _rhs_call=_rhs_call_par
)
integrate_carry_par = _twin(
    _drive,
    "integrate_carry_par",
    _jit_parallel,
    **{**RK_STEPPER, "_stepper_dense_prepare": _rk_dense_prepare_par, "_sample": _sample_par},
)
run_record_par = _twin(run_record, "run_record_par", _jit, integrate_carry=integrate_carry_par)
