"""Whole runs, the batch kernel and the parallel twins (engine source text, not a module).

``run_record`` (one run into a record), ``run_one``/``_integrate`` (one call from a full
state), ``run_batch`` (runs in parallel, metrics only: the per-run ``info`` columns ``BI_*``
of :mod:`.contract`); the stiff steppers compile twins of ``run_record``/``run_batch`` with
their own carry. The parallel twins at the end run the loops over subsystems on every core.
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names this source uses of the contract and the earlier sources
    from .carry_src import new_carry
    from .contract import (
        BATCH_INFO_SIZE,
        BI_FIDX,
        BI_FTIME,
        BI_FVAL,
        BI_NFEV,
        BI_REJ,
        BI_STATUS,
        BI_STEPS,
        C_FIDX,
        C_FTIME,
        C_FVAL,
        C_NFEV,
        C_REJ,
        C_ROWS,
        C_STATUS,
        C_STEPS,
        METRICS_SIZE,
        ST_OK,
    )
    from .head_src import _inline, _jit, _jit_parallel, _twin, math, np, prange
    from .loop_src import _drive
    from .record_src import _sample, _window_rows, finish_metrics, new_record
    from .rhs_src import _outputs_call, _rhs_call, _run_system, initial_state
    from .rk_src import RK_STEPPER, _rk_dense_prepare, integrate_carry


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
        rec.T,
        rec.Xs,
        rec.U,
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
    metrics = np.empty((R, N, METRICS_SIZE))
    info = np.empty((R, BATCH_INFO_SIZE))  # the columns BI_* of the contract
    none = np.empty(0, dtype=np.int64)
    G = t_grid.size
    ring = _window_rows(t_grid, window)
    for r in prange(R):
        Sr = _run_system(S, CPs[r], PHs[r])
        rec = new_record(G, 0, none, none, none, none, N, ring)
        C, Y = run_record(Sr, x0s[r], t_grid, rec, rtol, atol, max_step, bound, max_nfev, tab, band)
        status = int(C[C_STATUS])
        finish_metrics(rec, int(C[C_ROWS]), status == ST_OK, Y, si, window, metrics[r])
        info[r, BI_STATUS] = status
        info[r, BI_FIDX] = C[C_FIDX]
        info[r, BI_FTIME] = C[C_FTIME]
        info[r, BI_FVAL] = C[C_FVAL]
        info[r, BI_NFEV] = C[C_NFEV]
        info[r, BI_STEPS] = C[C_STEPS]
        info[r, BI_REJ] = C[C_REJ]
    return metrics, info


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
