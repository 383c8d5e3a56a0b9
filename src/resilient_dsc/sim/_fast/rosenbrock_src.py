# ruff: noqa: F821
"""Stiff integrator of the compiled path: the Rosenbrock-W method ROS34PW2 (source text).

Like ``driver_src.py`` this file is *never imported*: :mod:`.modules` appends its text to the
generated module after the driver, so it uses the driver's ``_rhs``/``_rhs_call``,
``_first_bad``, ``_sample``, ``new_record``, ``initial_state``, ``finish_metrics``,
``_window_rows``, the status codes ``ST_*`` and the carry slots ``C_*``.

Method: ROS34PW2 of Rang & Angermann (2005), 4 stages, order 3 with an embedded order-2
solution, L-stable and a *W-method*: it keeps its order for any approximation W of the
Jacobian, so a finite-difference Jacobian (its columns coloured by the loop's structure: one
call per colour, the matrix of one call per column bit for bit) is computed and reused over
several steps (refreshed every ``jac_age`` accepted steps and after a rejected step). The
stages are solved with one dense LU of ``I / (h gamma) - W`` per step attempt (partial
pivoting), in the transformed form of Hairer & Wanner (IV.7, no products with W):

    (I / (h gamma) - W) U_i = f(t + a_i h, y + sum_j A_ij U_j) + sum_j C_ij U_j / h
                              + g_i h df/dt,          y_new = y + sum_i m_i U_i,

with df/dt from the same finite differences (the non-autonomous term: phi_i(t)). The error
estimate ``sum_i (m_i - mhat_i) U_i`` is measured with SciPy's RMS norm and
``scale = atol + max(|y|, |y_new|) rtol``; the grid is sampled with the cubic Hermite
interpolant of (y, f) at both ends of the step (f at the new point is the next step's first
stage, so sampling costs no extra call). The checks are those of the explicit driver:
non-finite derivatives, divergence after every accepted step, the RHS budget (the Jacobian's
calls count), too-small steps, and the partial trajectory on failure. A non-finite stage is
first treated as a rejected step (a stiff method may try a step far beyond where the explicit
pair would); it ends the run as ``nonfinite`` only when the step can shrink no more.

Carry (``new_carry_rosenbrock``): the driver's ``C`` with two more slots (Jacobian age, last
step rejected) and ``F = [f (n), W (n * n, row-major), df/dt (n)]``, so a run split at stop
times (progress) takes exactly the steps of one call.
"""

ROS_SAFETY = 0.9
ROS_MIN_FACTOR = 0.2
ROS_MAX_FACTOR = 6.0
C_JAGE, C_LASTREJ = 12, 13
ROS_CARRY_SIZE = 14


@_jit
def new_carry_rosenbrock(X0):
    """Carry ``(C, Y, F)`` of a Rosenbrock run from the full closed-loop state ``X0``."""
    n = X0.size
    C = np.zeros(ROS_CARRY_SIZE)
    C[C_FIDX] = -1.0
    C[C_FTIME] = math.nan
    C[C_FVAL] = math.nan
    C[C_JAGE] = -1.0  # no Jacobian yet
    return C, X0.copy(), np.zeros(n + n * n + n)


@_jit
def _fd_jacobian(t, y, f0, S, u, phi, W, ft, ytmp, col, rtol, atol):
    """W = df/dy by forward differences and df/dt; returns RHS calls (colours + 1).

    Coloured (``S.jac_*``, see :mod:`.sparsity`): the columns of one colour reach no common
    row and are perturbed together, each by its own increment, one call per colour; column
    ``j`` takes the rows of its pattern, 0 elsewhere (what ``(f_i - f_i) / d`` gives there):
    W is that of one call per column bit for bit. Non-finite entries (a perturbation across
    a singularity) are set to 0: a W-method keeps its order for any W, the error control
    sees the rest.
    """
    n = y.size
    sq = 1.4901161193847656e-08  # sqrt(machine epsilon)
    floor = max(atol / rtol, 1e-5)
    cptr = S.jac_colour_ptr
    ccol = S.jac_colour_cols
    rptr = S.jac_col_ptr
    rows = S.jac_col_rows
    for q in range(n):
        ytmp[q] = y[q]
        for j in range(n):
            W[q, j] = 0.0
    for c in range(cptr.size - 1):
        for k in range(cptr[c], cptr[c + 1]):
            j = ccol[k]
            ytmp[j] = y[j] + sq * max(abs(y[j]), floor)
        _rhs_call(t, ytmp, col, S, u, phi)
        for k in range(cptr[c], cptr[c + 1]):
            j = ccol[k]
            d = ytmp[j] - y[j]
            ytmp[j] = y[j]
            for p in range(rptr[j], rptr[j + 1]):
                q = rows[p]
                v = (col[q] - f0[q]) / d
                W[q, j] = v if math.isfinite(v) else 0.0
    dt = sq * max(abs(t), 1.0)
    _rhs_call(t + dt, y, col, S, u, phi)
    for q in range(n):
        v = (col[q] - f0[q]) / dt
        ft[q] = v if math.isfinite(v) else 0.0
    return cptr.size


@_jit
def _lu_factor(M, piv):
    """In-place LU with partial pivoting (LAPACK row-swap layout); False if singular."""
    n = M.shape[0]
    for k in range(n):
        p = k
        big = abs(M[k, k])
        for i in range(k + 1, n):
            v = abs(M[i, k])
            if v > big:
                big = v
                p = i
        piv[k] = p
        if not (big > 0.0 and math.isfinite(big)):
            return False
        if p != k:
            for j in range(n):
                tmp = M[k, j]
                M[k, j] = M[p, j]
                M[p, j] = tmp
        inv = 1.0 / M[k, k]
        for i in range(k + 1, n):
            lik = M[i, k] * inv
            M[i, k] = lik
            if lik != 0.0:
                for j in range(k + 1, n):
                    M[i, j] -= lik * M[k, j]
    return True


@_jit
def _lu_solve(M, piv, b):
    """Solve ``M x = b`` in place from :func:`_lu_factor`'s factors."""
    n = M.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= M[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= M[i, j] * b[j]
        b[i] = acc / M[i, i]


@_jit
def rosenbrock_carry(
    S, t_grid, rec, C, Y, F, t_stop, rtol, atol, max_step, bound, max_nfev, tab, band
):
    """Integrate with ROS34PW2 from the carry ``(C, Y, F)`` until the first accepted step
    that reaches ``t_stop``; same contract as ``integrate_carry`` (see the module docstring).

    ``tab = (A, CM, m, me, a, g, gamma, error_order, jac_age)`` (:mod:`.rosenbrock`).
    """
    A, CM, mw, me, ai, gi, gamma, err_order, jac_age = tab
    ns = mw.size
    n = Y.size
    N = S.layout.shape[0]
    u = np.zeros(N)
    phi = np.zeros(N)
    scratch = np.empty(n)
    f = F[:n]
    W = F[n : n + n * n].reshape((n, n))
    ft = F[n + n * n :]
    M = np.empty((n, n))
    piv = np.zeros(n, dtype=np.int64)
    U = np.empty((ns, n))
    K = np.empty(n)
    fnew = np.empty(n)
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
    age = int(C[C_JAGE])
    last_rejected = C[C_LASTREJ] != 0.0
    exponent = -1.0 / (err_order + 1.0)
    if C[C_STARTED] == 0.0:
        C[C_STARTED] = 1.0
        t = t_grid[0]
        _sample(t, y, S, 0, rec, u, phi, scratch, band)
        filled = 1
        h_abs, calls, status, fidx, ftime, fval = _first_step(
            t, t_end, y, f, K, ytmp, S, u, phi, rtol, atol, max_step, err_order
        )
        nfev += calls
    elif status != ST_OK:
        return
    while t_end > t and status == ST_OK and t < t_stop:
        if age < 0:  # (re)build W at the current point
            nfev += _fd_jacobian(t, y, f, S, u, phi, W, ft, ytmp, K, rtol, atol)
            age = 0
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h_abs > max_step:
            h_abs = max_step
        elif h_abs < min_step:
            h_abs = min_step
        accepted = False
        rejected = False
        h = 0.0
        t_new = t
        bad_idx = -1
        bad_t = t
        bad_v = 0.0
        while not accepted:
            if h_abs < min_step:
                if bad_idx >= 0:
                    status, fidx, ftime, fval = ST_NONFINITE, bad_idx, bad_t, bad_v
                else:
                    status, ftime = ST_SMALL_STEP, t
                break
            t_new = t + h_abs
            if t_new > t_end:
                t_new = t_end
            h = t_new - t
            h_abs = abs(h)
            inv = 1.0 / (h * gamma)
            for q in range(n):
                for r in range(n):
                    M[q, r] = -W[q, r]
                M[q, q] += inv
            err = math.inf
            if _lu_factor(M, piv):
                ok = True
                for i in range(ns):
                    if i == 0:
                        for q in range(n):
                            K[q] = f[q]
                    else:
                        for q in range(n):
                            acc = 0.0
                            for j in range(i):
                                acc += A[i, j] * U[j, q]
                            ytmp[q] = y[q] + acc
                        ts = t + ai[i] * h
                        _rhs(ts, ytmp, K, S, u, phi)  # the one inlined call site
                        nfev += 1
                        bad = _first_bad(K)
                        if bad >= 0:
                            bad_idx, bad_t, bad_v = bad, ts, K[bad]
                            ok = False
                            break
                    for q in range(n):
                        acc = 0.0
                        for j in range(i):
                            acc += CM[i, j] * U[j, q]
                        U[i, q] = K[q] + acc / h + gi[i] * h * ft[q]
                    _lu_solve(M, piv, U[i])
                if ok:
                    acc2 = 0.0
                    for q in range(n):
                        a1 = 0.0
                        e1 = 0.0
                        for i in range(ns):
                            a1 += mw[i] * U[i, q]
                            e1 += me[i] * U[i, q]
                        ynew[q] = y[q] + a1
                        sc = atol + max(abs(y[q]), abs(ynew[q])) * rtol
                        acc2 += (e1 / sc) ** 2
                    err = math.sqrt(acc2 / n)
                    if err <= 1.0:  # f at the new point: the dense output and next stage 1
                        _rhs_call(t_new, ynew, fnew, S, u, phi)
                        nfev += 1
                        bad = _first_bad(fnew)
                        if bad >= 0:
                            bad_idx, bad_t, bad_v = bad, t_new, fnew[bad]
                            err = math.inf
            if not math.isfinite(err):
                err = 1e10
            if err <= 1.0:
                if err == 0.0:
                    factor = ROS_MAX_FACTOR
                else:
                    factor = min(ROS_MAX_FACTOR, ROS_SAFETY * err**exponent)
                if rejected or last_rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(ROS_MIN_FACTOR, ROS_SAFETY * err**exponent)
                rejected = True
                rejected_steps += 1
                if age > 0:  # W older than this point: rebuild it here
                    nfev += _fd_jacobian(t, y, f, S, u, phi, W, ft, ytmp, K, rtol, atol)
                    age = 0
            if max_nfev >= 0 and nfev > max_nfev and not accepted:
                status, ftime = ST_NFEV, t
                break
        if status != ST_OK:
            break
        last_rejected = rejected
        steps += 1
        if max_nfev >= 0 and nfev > max_nfev:
            status, ftime = ST_NFEV, t_new
            t = t_new
            y, ynew = ynew, y
            break
        hi = filled
        while hi < G and t_grid[hi] <= t_new:
            hi += 1
        for g in range(filled, hi):  # cubic Hermite on the grid points of (t, t_new]
            x = (t_grid[g] - t) / h
            xm = 1.0 - x
            h00 = (1.0 + 2.0 * x) * xm * xm
            h10 = x * xm * xm * h
            h01 = x * x * (3.0 - 2.0 * x)
            h11 = -x * x * xm * h
            for q in range(n):
                ytmp[q] = h00 * y[q] + h10 * f[q] + h01 * ynew[q] + h11 * fnew[q]
            _sample(t_grid[g], ytmp, S, g, rec, u, phi, scratch, band)
        filled = hi
        kmax = -1
        big = -1.0
        for q in range(n):
            v = abs(ynew[q])
            if math.isnan(v):
                kmax = q
                break
            if v > big:
                big = v
                kmax = q
        t = t_new
        y, ynew = ynew, y
        for q in range(n):
            f[q] = fnew[q]
        if not abs(y[kmax]) <= bound:
            status = ST_DIVERGED if math.isfinite(y[kmax]) else ST_NONFINITE_STATE
            fidx, ftime, fval = kmax, t, y[kmax]
            break
        age += 1
        if age >= jac_age:
            age = -1  # rebuilt at the start of the next step
        if t >= t_end:
            break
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
    C[C_JAGE] = age
    C[C_LASTREJ] = 1.0 if last_rejected else 0.0


@_jit
def run_record_rosenbrock(S, x0, t_grid, rec, rtol, atol, max_step, bound, max_nfev, tab, band):
    """``run_record`` with ROS34PW2: one whole run into ``rec``; returns ``(C, Y)``."""
    C, Y, F = new_carry_rosenbrock(initial_state(S, x0, t_grid[0]))
    rosenbrock_carry(
        S, t_grid, rec, C, Y, F, math.inf, rtol, atol, max_step, bound, max_nfev, tab, band
    )
    return C, Y


@_jit_parallel
def run_batch_rosenbrock(
    S, x0s, CPs, PHs, t_grid, rtol, atol, max_step, bound, max_nfev, tab, band, window
):
    """``run_batch`` with ROS34PW2 (same arguments and results)."""
    R = x0s.shape[0]
    si = S.layout
    N = si.shape[0]
    metrics = np.empty((R, N, 5))
    info = np.empty((R, 7))
    none = np.empty(0, dtype=np.int64)
    G = t_grid.size
    ring = _window_rows(t_grid, window)
    for r in prange(R):
        Sr = _run_system(S, CPs[r], PHs[r])
        rec = new_record(G, 0, none, none, none, none, N, ring)
        C, Y = run_record_rosenbrock(
            Sr, x0s[r], t_grid, rec, rtol, atol, max_step, bound, max_nfev, tab, band
        )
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
