"""The batch kernel and the parallel twins (engine source text, not a module).

A whole run is one call of a stepper's ``integrate_carry`` from ``new_carry(initial_state(...))``
with ``t_stop = inf`` (the entry point of a run in pieces too: one compile serves both).
``run_batch`` runs many in parallel (``prange`` over runs), metrics only (the per-run ``info``
columns ``BI_*`` of :mod:`.contract`), each run one call of the step loop; the other steppers
compile twins of it with their own carry. The parallel twins at the end run the loops over
subsystems of one large loop on every core.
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
    from .plant_eval_src import psi_all
    from .record_src import _sample, _window_rows, finish_metrics, new_record
    from .rhs_src import (
        _controllers,
        _outputs,
        _outputs_call,
        _rhs,
        _rhs_call,
        _run_system,
        initial_state,
    )
    from .rk_src import RK_STEPPER, _rk_dense_prepare, _rk_step, integrate_carry


@_jit_parallel
def run_batch(S, x0s, CPs, PHs, t_grid, rtol, atol, max_step, bound, max_nfev, tab, band, window):
    """Runs ``r = 0..R-1`` in parallel (prange): plant x0 ``x0s[r]``, gains ``CPs[r]``,
    sensitivity overrides ``PHs[r]`` (N, 4); per-run metrics, outcome and counters, no
    trajectories (the metrics are accumulated while sampling the grid). Each run is one call
    of the step loop, as a whole run of ``simulate`` is."""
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
        C, Y, F = new_carry(initial_state(Sr, x0s[r], t_grid[0]))
        integrate_carry(
            Sr, t_grid, rec, C, Y, F, math.inf, rtol, atol, max_step, bound, max_nfev, tab, band
        )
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


# Parallel twins for loops of many subsystems: the plant's psi and the controllers compiled
# again with ``parallel=True`` (their ``prange`` loops over subsystems run on every core), the
# RHS and outputs calling them, and the step loop whose RK stages (``prange`` over states) call
# those. Compiled only when used (see sim/compiled.py ``parallel_threads``).
psi_all_par = _twin(psi_all, "psi_all_par", _jit_parallel)
_controllers_par = _twin(_controllers, "_controllers_par", _jit_parallel)
_outputs_par = _twin(_outputs, "_outputs_par", _inline, _controllers=_controllers_par)
_rhs_par = _twin(_rhs, "_rhs_par", _inline, _outputs=_outputs_par, psi_all=psi_all_par)
_rhs_call_par = _twin(_rhs_call, "_rhs_call_par", _jit, _rhs=_rhs_par)
_outputs_call_par = _twin(_outputs_call, "_outputs_call_par", _jit, _outputs=_outputs_par)
_sample_par = _twin(_sample, "_sample_par", _jit, _outputs_call=_outputs_call_par)
_rk_step_par = _twin(_rk_step, "_rk_step_par", _inline, _rhs=_rhs_par)
_rk_dense_prepare_par = _twin(
    _rk_dense_prepare, "_rk_dense_prepare_par", _inline, _rhs_call=_rhs_call_par
)
integrate_carry_par = _twin(
    _drive,
    "integrate_carry_par",
    _jit_parallel,
    **{
        **RK_STEPPER,
        "_stepper_step": _rk_step_par,
        "_stepper_dense_prepare": _rk_dense_prepare_par,
        "_sample": _sample_par,
    },
)
