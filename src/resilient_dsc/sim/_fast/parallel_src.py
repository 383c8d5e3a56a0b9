"""The parallel twins (engine source text, not a module): the loops over subsystems of one
large closed loop on every core.

A whole run is one call of a stepper's ``integrate_carry`` from ``new_carry(initial_state(...))``
with ``t_stop = inf`` (the entry point of a run in pieces too: one compile serves both). A batch
of runs needs no kernel of its own: threads call those same entry points, one run each at a
time (:func:`resilient_dsc.sim.compiled.run_batch`; every engine function releases the GIL).
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names this source uses of the contract and the earlier sources
    from .head_src import _inline, _jit, _jit_leaf, _jit_parallel, _twin
    from .loop_src import _drive
    from .plant_eval_src import _run_program, phi_all, psi_all
    from .record_src import _sample
    from .rhs_src import (
        _controllers,
        _outputs,
        _phi,
        _rhs,
        _rhs_call,
    )
    from .rk_src import RK_STEPPER, _rk_dense_prepare, _rk_step


# Parallel twins for loops of many subsystems: the plant's psi and phi and the controllers
# compiled again with ``parallel=True`` (their ``prange`` loops over subsystems run on every
# core: each member writes only its own entries), the RHS and outputs calling them, and the
# step loop calling those. The step loop itself is compiled serially: its loops over states
# (the RK stages, the dense output) gained nothing on two cores in parallel (ring:10000, 2 s:
# kernel 13.6-14.5 s serial against 13.8-13.9 s in parallel) and cost 7 s of its compile. A
# run's result is bit-identical to the serial driver's whatever the number of threads.
# Compiled only when used (see sim/compiled.py ``parallel_threads``).
# the evaluator behind a real call in the parallel loops over members: inlined, its one flat
# ``if`` chain made each parallel loop body large, and their compile 7 s longer
_run_program_call = _twin(_run_program, "_run_program_call", _jit_leaf)
psi_all_par = _twin(psi_all, "psi_all_par", _jit_parallel, _run_program=_run_program_call)
_controllers_par = _twin(_controllers, "_controllers_par", _jit_parallel)
phi_all_par = _twin(phi_all, "phi_all_par", _jit_parallel, _run_program=_run_program_call)
_phi_par = _twin(_phi, "_phi_par", _inline, phi_all=phi_all_par)
_outputs_par = _twin(
    _outputs, "_outputs_par", _inline, _controllers=_controllers_par, _phi=_phi_par
)
_rhs_par = _twin(_rhs, "_rhs_par", _inline, _outputs=_outputs_par, psi_all=psi_all_par)
_rhs_call_par = _twin(_rhs_call, "_rhs_call_par", _jit, _rhs=_rhs_par)
_sample_par = _twin(_sample, "_sample_par", _jit, _outputs=_outputs_par)
_rk_step_par = _twin(_rk_step, "_rk_step_par", _inline, _rhs=_rhs_par)
_rk_dense_prepare_par = _twin(
    _rk_dense_prepare, "_rk_dense_prepare_par", _inline, _rhs_call=_rhs_call_par
)
integrate_carry_par = _twin(
    _drive,
    "integrate_carry_par",
    _jit_leaf,
    **{
        **RK_STEPPER,
        "_stepper_step": _rk_step_par,
        "_stepper_dense_prepare": _rk_dense_prepare_par,
        "_sample": _sample_par,
    },
)
