"""Stiff integrator of the compiled path: the Rosenbrock-W method ROS34PW2 (source text).

This file is *never imported*: :mod:`.modules` joins its text into the engine module after
the sources its prelude names (the right-hand side, the step loop's helpers, the carry, whole
runs; the contract's status codes ``ST_*`` and carry slots ``C_*``). It is a *stepper*
(:mod:`.stepper`) of the one step loop ``_drive`` (``rosenbrock_carry`` is ``_drive`` with
the functions below), which samples the grid, keeps the counters and the carry and runs the
budget and divergence checks for every integrator.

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

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names this source uses of the contract and the earlier sources
    from .carry_src import _new_carry
    from .contract import (
        C_JAGE,
        C_LASTREJ,
        ROS_CARRY_SIZE,
        ST_NFEV,
        ST_NONFINITE,
        ST_OK,
        ST_SMALL_STEP,
    )
    from .head_src import RosenbrockWork, _inline, _jit, _jit_leaf, _twin, math, np
    from .loop_src import _clip_step, _drive, _first_bad, _first_step, _stepper
    from .rhs_src import _rhs, _rhs_call

ROS_SAFETY = 0.9
ROS_MIN_FACTOR = 0.2
ROS_MAX_FACTOR = 6.0


@_jit
def new_carry_rosenbrock(X0, S, tab):
    """Carry ``(C, Y, F)`` of a Rosenbrock run (tableau ``tab``) of the system ``S`` from the
    full closed-loop state ``X0``: ``F = [f, J, df/dt | M, piv, U, K, fnew | the loop's]``."""
    n = X0.size
    C, Y, F = _new_carry(X0, S, ROS_CARRY_SIZE, n + n * n + n + _ros_scratch_size(n, tab))
    C[C_JAGE] = -1.0  # no Jacobian yet
    return C, Y, F


@_inline
def _ros_scratch_size(n, tab):
    """``M`` (n n), the pivots (n), the stage increments ``U`` (stages n), ``K``, ``fnew``."""
    return n * n + n + tab.m.size * n + 2 * n


@_jit_leaf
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


@_jit_leaf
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


@_jit_leaf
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


# ROS34PW2 as a stepper of the one step loop ``_drive`` (loop_src). ``tab``: a
# :class:`~.contract.RosenbrockTableau` (:mod:`.rosenbrock`); ``F = [f (n), W (n n), df/dt (n)]``.


@_inline
def _ros_work(S, n, F, tab):
    """``f``, ``W``, ``df/dt``, the LU and the stage arrays: views of the carry ``F``."""
    ns = tab.m.size
    f = F[:n]
    Wj = F[n : n + n * n].reshape((n, n))
    o = n + n * n + n
    ft = F[n + n * n : o]
    M = F[o : o + n * n].reshape((n, n))
    o += n * n
    piv = F[o : o + n].view(np.int64)  # integers in the carry's memory (zeros at the start)
    o += n
    U = F[o : o + ns * n].reshape((ns, n))
    o += ns * n
    K = F[o : o + n]
    fnew = F[o + n : o + 2 * n]
    return RosenbrockWork(f, Wj, ft, M, piv, U, K, fnew)


@_inline
def _ros_start(t, t_end, y, ytmp, C, F, W, S, u, phi, rtol, atol, max_step, tab):
    """f(t0, y0) and SciPy's initial step (as the explicit pairs)."""
    f, K = W.f, W.K
    return _first_step(t, t_end, y, f, K, ytmp, S, u, phi, rtol, atol, max_step, tab.error_order)


@_jit_leaf
def _ros_step(
    t, t_end, y, ynew, ytmp, h_abs, nfev, max_nfev, C, F, W, S, u, phi, rtol, atol, max_step, tab
):
    """One accepted ROS34PW2 step; W (re)built when due (``C[C_JAGE] < 0``) and after a
    rejected step; a non-finite stage is a rejected step until the step can shrink no more."""
    A = tab.A
    CM = tab.CM
    mw = tab.m
    me = tab.me
    ai = tab.a
    gi = tab.g
    gamma = tab.gamma
    err_order = tab.error_order
    f = W.f
    Wj = W.J
    ft = W.ft
    M = W.M
    piv = W.piv
    U = W.U
    K = W.K
    fnew = W.fnew
    ns = mw.size
    n = y.size
    exponent = -1.0 / (err_order + 1.0)
    age = int(C[C_JAGE])
    last_rejected = C[C_LASTREJ] != 0.0
    calls = 0
    rejected_steps = 0
    status, fidx, ftime, fval = ST_OK, -1, math.nan, math.nan
    if age < 0:  # (re)build W at the current point
        calls += _fd_jacobian(t, y, f, S, u, phi, Wj, ft, ytmp, K, rtol, atol)
        age = 0
    h_abs, min_step = _clip_step(t, h_abs, max_step)
    accepted = False
    rejected = False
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
                M[q, r] = -Wj[q, r]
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
                    calls += 1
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
                    calls += 1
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
                calls += _fd_jacobian(t, y, f, S, u, phi, Wj, ft, ytmp, K, rtol, atol)
                age = 0
        if max_nfev >= 0 and nfev + calls > max_nfev and not accepted:
            status, ftime = ST_NFEV, t
            break
    if status == ST_OK:
        C[C_LASTREJ] = 1.0 if rejected else 0.0
    C[C_JAGE] = age
    return t_new, h_abs, calls, rejected_steps, status, fidx, ftime, fval


@_inline
def _ros_dense_prepare(t, t_new, y, ynew, ytmp, C, F, W, S, u, phi, tab):
    """Nothing: the cubic Hermite needs only both ends of the step."""
    return 0


@_inline
def _ros_dense(tg, t, t_new, y, ynew, out, C, F, W, tab):
    """Cubic Hermite of (y, f) at both ends of the step, at ``tg``."""
    f, fnew = W.f, W.fnew
    h = t_new - t
    x = (tg - t) / h
    xm = 1.0 - x
    h00 = (1.0 + 2.0 * x) * xm * xm
    h10 = x * xm * xm * h
    h01 = x * x * (3.0 - 2.0 * x)
    h11 = -x * x * xm * h
    for q in range(y.size):
        out[q] = h00 * y[q] + h10 * f[q] + h01 * ynew[q] + h11 * fnew[q]


@_inline
def _ros_accepted(y, C, F, W, tab):
    """f at the new point becomes the next step's first stage; W ages by one step."""
    f, fnew = W.f, W.fnew
    for q in range(y.size):
        f[q] = fnew[q]
    age = C[C_JAGE] + 1.0
    C[C_JAGE] = -1.0 if age >= tab.jac_age else age  # rebuilt at the start of the next step


@_inline
def _ros_finish(t, C, F, W, tab):
    """Nothing: the Jacobian's age and the last rejection are already in ``C``."""
    return


#: the ROS34PW2 stepper of ``_drive``
ROS_STEPPER = _stepper("ros")

rosenbrock_carry = _twin(_drive, "rosenbrock_carry", _jit_leaf, **ROS_STEPPER)
