"""SciPy's explicit Runge-Kutta pairs RK23, RK45, DOP853 as a stepper (engine source text).

SciPy's semantics: ``select_initial_step``, the RMS error norm with ``scale = atol + max(|y|,
|y_new|) rtol``, DOP853's combined 5th/3rd-order estimate, SAFETY 0.9, factors 0.2..10, the
same dense output to sample the grid. ``integrate_carry`` is the step loop ``_drive``
compiled with these functions (:mod:`.stepper`).
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names this source uses of the contract and the earlier sources
    from .carry_src import _new_carry
    from .contract import CARRY_SIZE, ST_NONFINITE, ST_OK, ST_SMALL_STEP
    from .head_src import RKWork, _inline, _jit, _jit_leaf, _twin, math
    from .loop_src import _clip_step, _drive, _first_bad, _first_step, _stepper
    from .rhs_src import _rhs, _rhs_call

SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0


@_inline
def _combine(out, y, K, a, rows, h):
    """``out = y + h sum_{r < rows} a[r] K[r]`` (a Runge-Kutta stage): the sum runs in
    ``r`` order as a scalar loop would (same rounding), but row by row, streaming contiguous
    rows of ``K`` (every entry is its own sum)."""
    for q in range(out.size):
        out[q] = 0.0
    for r in range(rows):
        c = a[r]
        for q in range(out.size):
            out[q] += c * K[r, q]
    for q in range(out.size):
        out[q] = y[q] + out[q] * h


@_jit
def new_carry(X0, S, tab):
    """Carry ``(C, Y, F)`` of a run of an explicit pair (tableau ``tab``) of the system ``S``
    starting from the full closed-loop state ``X0``: ``F = [the FSAL derivative (n) | K, Q |
    the loop's scratch]``."""
    n = X0.size
    nK, nQ = _rk_rows(tab)
    return _new_carry(X0, S, CARRY_SIZE, n + (nK + nQ) * n)


@_inline
def _rk_rows(tab):
    """Rows of the stages ``K`` (with DOP853's extra dense-output stages) and of the dense
    coefficients ``Q``."""
    n_extra = tab.AX.shape[0] if tab.dop else 0
    return tab.n_stages + 1 + n_extra, max(tab.P.shape[1], tab.D.shape[0] + 3)


@_inline
def _rk_work(S, n, F, tab):
    """Stages ``K`` and the dense coefficients ``Q``: views of ``F`` after the FSAL
    derivative ``F[:n]`` (:func:`new_carry` sizes it)."""
    nK, nQ = _rk_rows(tab)
    K = F[n : n + nK * n].reshape((nK, n))
    Q = F[n + nK * n : n + (nK + nQ) * n].reshape((nQ, n))
    return RKWork(K, Q)


@_inline
def _rk_start(t, t_end, y, ytmp, C, F, W, S, u, phi, rtol, atol, max_step, tab):
    """f(t0, y0) into ``F`` and SciPy's initial step."""
    K = W.K
    return _first_step(t, t_end, y, F, K[1], ytmp, S, u, phi, rtol, atol, max_step, tab.error_order)


@_jit_leaf
def _rk_step(
    t, t_end, y, ynew, ytmp, h_abs, nfev, max_nfev, C, F, W, S, u, phi, rtol, atol, max_step, tab
):
    """One accepted step of the explicit pair (rejected attempts shrink ``h_abs``)."""
    dop = tab.dop
    A = tab.A
    B = tab.B
    CC = tab.C
    E = tab.E
    E3 = tab.E3
    E5 = tab.E5
    n_stages = tab.n_stages
    err_order = tab.error_order
    K = W.K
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
        for q in range(n):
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
        # the error norm's sums over states add in one order (the step loop is serial also
        # in the parallel twin), so a run's steps do not depend on the thread count
        if dop:
            e5 = 0.0
            e3 = 0.0
            for q in range(n):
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
            for q in range(n):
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
    dop = tab.dop
    P = tab.P
    DD = tab.D
    AX = tab.AX
    CX = tab.CX
    n_stages = tab.n_stages
    K, Q = W.K, W.Q
    n = y.size
    h = t_new - t
    calls = 0
    if dop:
        for s in range(AX.shape[0]):
            row = n_stages + 1 + s
            _combine(ytmp, y, K, AX[s], row, h)
            _rhs_call(t + CX[s] * h, ytmp, K[row], S, u, phi)
            calls += 1
        for q in range(n):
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
        for q in range(n):
            for m in range(nF):
                acc = 0.0
                for r in range(n_stages + 1):
                    acc += K[r, q] * P[r, m]
                Q[m, q] = acc
    return calls


@_inline
def _rk_dense(tg, t, t_new, y, ynew, out, C, F, W, tab):
    """SciPy's dense output of the explicit pair at ``tg`` in ``(t, t_new]``."""
    dop = tab.dop
    P = tab.P
    DD = tab.D
    Q = W.Q
    n = y.size
    h = t_new - t
    x = (tg - t) / h
    if dop:
        nF = DD.shape[0] + 3
        for q in range(n):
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
        for q in range(n):
            v = 0.0
            p = 1.0
            for m in range(nF):
                p *= x
                v += Q[m, q] * p
            out[q] = h * v + y[q]


@_inline
def _rk_accepted(y, C, F, W, tab):
    """FSAL: the last stage is f at the new point."""
    K = W.K
    n_stages = tab.n_stages
    for q in range(y.size):
        F[q] = K[n_stages, q]


@_inline
def _rk_finish(t, C, F, W, tab):
    """Nothing beyond the driver's carry."""
    return


RK_STEPPER = _stepper("rk")
#: the step loop of the explicit pairs: a whole run, a run in pieces and each run of a batch
integrate_carry = _twin(_drive, "integrate_carry", _jit_leaf, **RK_STEPPER)
