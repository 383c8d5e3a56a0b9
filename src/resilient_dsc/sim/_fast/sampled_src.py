"""Sampled-data real loop on the compiled driver (source text, not a module).

Joined by :mod:`.modules` after the sources its prelude names (``_phi``, ``_rhs_call``,
``integrate_carry``, ``new_record``, ``new_carry``; the contract's carry slots ``C_*`` and
status codes ``ST_*``). Same loop as
:func:`resilient_dsc.realloop.loop.integrate_sampled` (the reference), sample by sample:

1. at ``t_k`` each controller reads ``y_meas = Q(h_i(t_k) phi0_i(t_k) x_{i,1}(t_k) + n_{i,k})``
   (faults ``h_i`` and quantisation ``Q`` below; the noise ``n_{i,k}`` is generated in Python
   by the reference path's own generator and passed in);
2. ``u_k`` = the law at the current state, then one classical RK4 step of the controller ODE
   over ``Ts`` with ``y`` held (same operation order as ``realloop.sampled.rk4_step``);
3. the plant is integrated over the hold interval by the ordinary compiled integrator
   ``integrate_carry`` in hold mode (``S.hold``: ``hold[HOLD_ON] = 1``, ``u_i = hold[HOLD_U +
   i]``, controller states frozen; ``S.u_max`` saturates), the step size carried from interval
   to interval as the reference passes ``first_step``.

Fault table ``FH`` (N, 6), one row per subsystem ``[kind, time, p1, p2, p3, p4]`` (columns
``FH_*`` and kinds ``FAULT_*`` of the contract); its health factor is ``fault_health`` of
:mod:`.health`, the very function the reference loop's faults call.
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names this source uses of the contract and the earlier sources
    from .contract import (
        C_FIDX,
        C_FILLED,
        C_FTIME,
        C_FVAL,
        C_NFEV,
        C_ROWS,
        C_STARTED,
        C_STATUS,
        C_T,
        HOLD_ON,
        HOLD_U,
        LY_CEND,
        LY_CSTART,
        LY_PLANT,
        ST_DIVERGED,
        ST_NONFINITE,
        ST_NONFINITE_STATE,
        ST_OK,
    )
    from .head_src import SampledRows, _inline, _jit, _jit_leaf, fault_health, math, np
    from .record_src import new_record
    from .rhs_src import _law_init_of, _law_of, _phi, _rhs_call
    from .rk_src import integrate_carry, new_carry


@_jit_leaf
def faulted_phi(t, S, FH, phi):
    """phi_i(t) = h_i(t) phi0_i(t) for every subsystem (the plant's sensitivity times the
    fault's health factor)."""
    _phi(t, S, phi)
    for i in range(phi.size):
        phi[i] *= fault_health(FH[i], t)


@_inline
def _quantise(v, q):
    """``q * round(v / q)``, round half to even as Python's ``round`` (q = 0: exact)."""
    if not q > 0.0:
        return v
    x = v / q
    r = math.floor(x)
    d = x - r
    if d > 0.5 or (d == 0.5 and np.fmod(r, 2.0) != 0.0):
        r += 1.0
    return q * r


@_jit_leaf
def _law(S, i, y, s, ds):
    """u_i of controller ``i`` at state ``s`` and measurement ``y`` (the driver's
    ``_law_of`` behind a real call); writes d s/dt into ``ds``."""
    return _law_of(S, i, y, s, ds)


@_jit_leaf
def _law_init(S, i, y0, s):
    """Controller ``i``'s state from its first measurement (the driver's ``_law_init_of``)."""
    _law_init_of(S, i, y0, s)


@_jit_leaf
def _rk4_period(S, i, y, s, out, Ts, k1, k2, k3, k4, tmp):
    """``u = law(s, y)`` and one RK4 step of length ``Ts`` into ``out`` (realloop.sampled)."""
    m = s.size
    u = _law(S, i, y, s, k1)
    h2 = 0.5 * Ts
    for j in range(m):
        tmp[j] = s[j] + h2 * k1[j]
    _law(S, i, y, tmp, k2)
    for j in range(m):
        tmp[j] = s[j] + h2 * k2[j]
    _law(S, i, y, tmp, k3)
    for j in range(m):
        tmp[j] = s[j] + Ts * k3[j]
    _law(S, i, y, tmp, k4)
    h6 = Ts / 6.0
    for j in range(m):
        out[j] = s[j] + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    return u


@_jit_leaf
def _sampled_row(r, t_row, t_phi, Y, S, FH, rows, ucmd, uapp, ymeas, phi, nx):
    """Output row ``r``: time, full state, held u (applied and commanded), ymeas, phi, y."""
    rows.T[r] = t_row
    for q in range(Y.size):
        rows.X[r, q] = Y[q]
    faulted_phi(t_phi, S, FH, phi)
    si = S.layout
    for i in range(phi.size):
        rows.U[r, i] = uapp[i]
        rows.UCMD[r, i] = ucmd[i]
        rows.YMEAS[r, i] = ymeas[i]
        rows.PHI[r, i] = phi[i]
        rows.Y[r, i] = phi[i] * Y[si[i, LY_PLANT]]


@_jit
def sampled_run(
    S, x0, t_grid, kidx, tb, Ts, noise, quantum, FH, rtol, atol, max_step, bound, max_nfev, tab
):
    """The sampled-data loop at period ``Ts`` over the sample instants ``tb[0..K-1]``
    (``tb[K]`` = horizon).

    ``kidx[g]``: the hold interval of grid point ``g`` (as the reference assigns it);
    ``noise`` (K, N); ``quantum`` (N,), 0 for exact; ``FH`` the fault table. ``S.hold`` must be
    a HOLD array of this run (it is overwritten). Returns ``(rows, C, Y, bad_input)`` with
    ``rows`` a :class:`~.contract.SampledRows` filled up to ``C[C_ROWS]``, the integrator's
    carry ``C`` (counters, status, failure) and ``bad_input`` the subsystem whose ``u`` became
    non-finite (-1: none).
    """
    si = S.layout
    N = si.shape[0]
    nx = si[0, LY_CSTART]
    n = si[N - 1, LY_CEND]
    hold = S.hold
    umax = S.u_max
    K = tb.size - 1
    G = t_grid.size
    rows = SampledRows(
        np.empty(G + 1),
        np.empty((G + 1, n)),
        np.empty((G + 1, N)),
        np.empty((G + 1, N)),
        np.empty((G + 1, N)),
        np.empty((G + 1, N)),
        np.empty((G + 1, N)),
    )
    X0 = np.zeros(n)
    for q in range(nx):
        X0[q] = x0[q]
    C, Y, F = new_carry(X0, S, tab)
    cnext = np.empty(n)
    ucmd = np.zeros(N)
    uapp = np.zeros(N)
    ymeas = np.zeros(N)
    phi = np.zeros(N)
    u = np.zeros(N)
    mmax = 0
    for i in range(N):
        mmax = max(mmax, si[i, LY_CEND] - si[i, LY_CSTART])
    k1 = np.empty(mmax)
    k2 = np.empty(mmax)
    k3 = np.empty(mmax)
    k4 = np.empty(mmax)
    tmp = np.empty(mmax)
    # local grid and record of one hold interval: [t_k, interior grid points, t_{k+1}]
    counts = np.zeros(K, dtype=np.int64)
    for g in range(G):
        counts[kidx[g]] += 1
    cap = 2
    for k in range(K):
        cap = max(cap, counts[k] + 2)
    store = np.arange(n)
    none = np.empty(0, dtype=np.int64)
    # np.int64: literal ints would compile these real calls again (Literal[int] signatures)
    rec = new_record(cap, n, store, none, none, none, N, np.int64(0))
    tloc = np.empty(cap)
    hold[HOLD_ON] = 1.0
    filled = np.int64(0)
    bad_input = -1
    for k in range(K):
        tk = tb[k]
        tk1 = tb[k + 1]
        if k > 0:  # the controller states computed at the previous sample
            for q in range(nx, n):
                Y[q] = cnext[q]
        faulted_phi(tk, S, FH, phi)
        for i in range(N):
            a = si[i, LY_CSTART]
            e = si[i, LY_CEND]
            ymeas[i] = _quantise(phi[i] * Y[si[i, LY_PLANT]] + noise[k, i], quantum[i])
            if k == 0:
                _law_init(S, i, ymeas[i], Y[a:e])
            ucmd[i] = _rk4_period(S, i, ymeas[i], Y[a:e], cnext[a:e], Ts, k1, k2, k3, k4, tmp)
            v = ucmd[i]
            if v > umax[i]:
                v = umax[i]
            elif v < -umax[i]:
                v = -umax[i]
            uapp[i] = v
            hold[HOLD_U + i] = v
        # the controller states of this interval against the bound (as the reference)
        jmax = -1
        big = -1.0
        for q in range(nx, n):
            w = abs(Y[q])
            if math.isnan(w):
                jmax = q
                break
            if w > big:
                big = w
                jmax = q
        if jmax >= 0 and not abs(Y[jmax]) <= bound:
            C[C_STATUS] = ST_DIVERGED if math.isfinite(Y[jmax]) else ST_NONFINITE_STATE
            C[C_FIDX] = jmax
            C[C_FTIME] = tk
            C[C_FVAL] = Y[jmax]
            if filled == 0 or tk > rows.T[filled - 1]:
                _sampled_row(filled, tk, tk, Y, S, FH, rows, ucmd, uapp, ymeas, phi, nx)
                filled += 1
            break
        for i in range(N):
            if not math.isfinite(ucmd[i]):
                bad_input = i
                break
        if bad_input >= 0:
            C[C_STATUS] = ST_NONFINITE
            C[C_FIDX] = si[bad_input, LY_PLANT]
            C[C_FTIME] = tk
            break
        # grid points on the sample instant carry x(t_k)
        tol = 1e-12 * max(1.0, tk)
        while filled < G and kidx[filled] == k and t_grid[filled] <= tk + tol:
            _sampled_row(filled, t_grid[filled], tk, Y, S, FH, rows, ucmd, uapp, ymeas, phi, nx)
            filled += 1
        g0 = filled
        tloc[0] = tk
        m = 1
        while g0 + m - 1 < G and kidx[g0 + m - 1] == k:
            tloc[m] = t_grid[g0 + m - 1]
            m += 1
        n_inner = m - 1
        if m == 1 or tloc[m - 1] < tk1:
            tloc[m] = tk1
            m += 1
        if tk1 <= tk:
            break
        # the plant over [t_k, t_{k+1}] with u held
        C[C_T] = tk
        # local row 0 is t_k; without interior grid points nothing is sampled (no dense
        # output for the end point, which belongs to the next interval)
        C[C_FILLED] = 1.0 if n_inner > 0 else float(m)
        if k == 0:
            C[C_STARTED] = 0.0  # select_initial_step, as a solver without first_step
        else:
            _rhs_call(tk, Y, F, S, u, phi)  # the new solver's first derivative
            C[C_NFEV] += 1.0
        integrate_carry(
            S, tloc[:m], rec, C, Y, F, math.inf, rtol, atol, max_step, bound, max_nfev, tab, 0.0
        )
        got = min(int(C[C_FILLED]) - 1, n_inner)
        for j in range(got):
            g = g0 + j
            r_t = rec.T[1 + j]
            for q in range(n):
                rows.X[g, q] = rec.Xs[1 + j, q]
            rows.T[g] = r_t
            faulted_phi(r_t, S, FH, phi)
            for i in range(N):
                rows.U[g, i] = uapp[i]
                rows.UCMD[g, i] = ucmd[i]
                rows.YMEAS[g, i] = ymeas[i]
                rows.PHI[g, i] = phi[i]
                rows.Y[g, i] = phi[i] * rec.Xs[1 + j, si[i, LY_PLANT]]
        filled = g0 + got
        if C[C_STATUS] != ST_OK:
            t_fail = C[C_T]
            if filled == 0 or t_fail > rows.T[filled - 1]:
                _sampled_row(filled, t_fail, t_fail, Y, S, FH, rows, ucmd, uapp, ymeas, phi, nx)
                filled += 1
            break
    if C[C_STATUS] == ST_OK:
        while filled < G:  # horizon on a sample instant after the last hold
            tg = t_grid[filled]
            _sampled_row(filled, tg, tg, Y, S, FH, rows, ucmd, uapp, ymeas, phi, nx)
            filled += 1
    C[C_ROWS] = filled
    return rows, C, Y, bad_input
