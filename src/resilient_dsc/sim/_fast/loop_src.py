"""The one step loop ``_drive`` and what every stepper shares (engine source text).

Every integrator of the engine is a *stepper* plugged into ``_drive`` (the protocol:
:mod:`.stepper`; the explicit pairs in ``rk_src``, ROS34PW2 in ``rosenbrock_src``, LSODA in
``multistep_src``), so the sampling of the grid, the counters, the carry, the budget and the
checks of the reference path are one piece of code: non-finite derivatives, divergence
``|X| > bound`` after every accepted step, the RHS budget, and too-small steps. The helpers
here are SciPy's: ``select_initial_step`` (``_first_step``) and the smallest step
(``_clip_step``).
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names this source uses of the contract and the earlier sources
    from .carry_src import _loop_scratch, _save_carry
    from .contract import (
        C_FIDX,
        C_FILLED,
        C_FTIME,
        C_FVAL,
        C_H,
        C_NFEV,
        C_REJ,
        C_STARTED,
        C_STATUS,
        C_STEPS,
        C_T,
        ST_DIVERGED,
        ST_NFEV,
        ST_NONFINITE,
        ST_NONFINITE_STATE,
        ST_OK,
    )
    from .head_src import STEPPER_PARTS, _inline, math, np
    from .record_src import _sample
    from .rhs_src import _rhs_call
    from .stepper import (
        _stepper_accepted,
        _stepper_dense,
        _stepper_dense_prepare,
        _stepper_finish,
        _stepper_start,
        _stepper_step,
        _stepper_work,
    )


@_inline
def _first_bad(v):
    """Index of the first non-finite entry of ``v``, or -1 (a sum of ``v - v``, which is 0
    exactly unless some entry is inf or NaN, runs first: one branch-free pass; its verdict, 0
    or not, is the same in any order of addition)."""
    chk = 0.0
    for k in range(v.size):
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
def _clip_step(t, h_abs, max_step):
    """``(h_abs, min_step)``: the step bounded by ``max_step`` and by SciPy's smallest step
    at ``t`` (ten spacings of the floating-point numbers there)."""
    min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
    if h_abs > max_step:
        h_abs = max_step
    elif h_abs < min_step:
        h_abs = min_step
    return h_abs, min_step


def _drive(S, t_grid, rec, C, Y, F, t_stop, rtol, atol, max_step, bound, max_nfev, tab, band):
    """Integrate the closed loop from the carry ``(C, Y, F)`` over ``t_grid`` until the first
    accepted step that reaches ``t_stop`` (inf: the horizon), recording rows into ``rec``
    through :func:`_sample`; see the module docstring for the checks. Updates the carry in
    place (rows past ``C[C_ROWS]`` are unused). Compiled once per stepper (see above), as a
    leaf (``_jit_leaf``): every array it and its stepper work in is a view of the carry ``F``
    (carry_src), so no reference is counted on any step or grid row."""
    n = Y.size
    N = S.layout.shape[0]
    u, phi, scratch, y, ynew, ytmp = _loop_scratch(F, n, N)
    for i in range(N):
        u[i] = 0.0
        phi[i] = 0.0
    for q in range(n):
        y[q] = Y[q]
    W = _stepper_work(S, n, F, tab)
    G = t_grid.size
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
        # np.int64: a literal 0 would compile _sample a second time (a Literal[int] signature)
        _sample(t, y, S, np.int64(0), rec, u, phi, scratch, band)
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


def _stepper(prefix):
    """The stepper whose functions are ``_<prefix>_<part>``: the names ``_drive`` calls ->
    those functions (the callees of its ``_twin``)."""
    env = globals()
    return {f"_stepper_{part}": env[f"_{prefix}_{part}"] for part in STEPPER_PARTS}
