"""The stepper protocol of the engine's one step loop (a declaration: never compiled, never run).

Every integrator of the engine is a *stepper* of the step loop ``_drive`` (``loop_src.py``):
seven functions ``_<prefix>_<part>`` for the parts of :data:`STEPPER_PARTS`. ``_drive`` calls
them under the names below; ``_twin(_drive, name, _jit_leaf, **_stepper(prefix))`` compiles the loop
once per stepper with these names bound to that stepper's functions (``integrate_carry``: the
explicit pairs of ``rk_src.py``; ``rosenbrock_carry``: ROS34PW2; ``lsoda_carry``: LSODA). So the
sampling of the grid, the counters, the carry, the budget and the divergence check are one piece
of code for every method; a method supplies its step and its dense output only.

To add a stepper (SciPy's ``base.py`` guide, for this engine):

1. its tableau record: a named tuple in :mod:`.contract` (read by field, ``tab.error_order``);
   its own carry slots, if any, after the driver's ``C_*`` there too;
2. a source ``<name>_src.py`` with the seven functions ``_<prefix>_work`` ... ``_<prefix>_finish``
   (signatures below; ``@_inline``), its prelude naming what it uses of the earlier sources;
3. in that source: ``<name>_carry = _twin(_drive, "<name>_carry", _jit_leaf,
   **_stepper("<prefix>"))`` (whole runs, runs in pieces and the runs of a batch alike: a leaf,
   so nothing in the loop may allocate) and its ``new_carry_<name>(X0, S, tab)``, which sizes
   ``F`` for the method's carried arrays, its scratch and the loop's (``_loop_scratch_size``);
4. the source's place in :data:`.modules.ENGINE_SOURCES` (after every source it names);
5. its entry names in the method dispatch (:data:`resilient_dsc.integrators.STEPPER_ENTRIES`).

Arguments: ``S`` the :class:`~.system.System`, ``C`` the carry (slots of :mod:`.contract`),
``F`` the method's carry array (FSAL derivative, Jacobian, Nordsieck array ...), ``W`` the work
arrays of ``_stepper_work`` (views of ``F`` and scratch), ``tab`` the tableau record, ``u`` and
``phi`` scratch for the right-hand side, ``y``/``ynew``/``ytmp`` states of size n.
"""

from __future__ import annotations

#: the parts of a stepper, in the order of the functions below
STEPPER_PARTS = ("work", "start", "step", "dense_prepare", "dense", "accepted", "finish")


def _stepper_work(S, n, F, tab):
    """-> ``W``, the method's work arrays, all views of the carry ``F`` (its ``new_carry`` sized
    it; the loop allocates nothing): its named record in :mod:`.contract` (``RKWork``,
    ``RosenbrockWork``, ``LsodaWork``), read by field."""
    raise NotImplementedError


def _stepper_start(t, t_end, y, ytmp, C, F, W, S, u, phi, rtol, atol, max_step, tab):
    """The first derivative and step at ``t``: -> ``(h_abs, calls, status, fidx, ftime, fval)``."""
    raise NotImplementedError


def _stepper_step(
    t, t_end, y, ynew, ytmp, h_abs, nfev, max_nfev, C, F, W, S, u, phi, rtol, atol, max_step, tab
):
    """One accepted step into ``ynew`` (rejected attempts inside): -> ``(t_new, h_abs, calls,
    rejected, status, fidx, ftime, fval)``; on failure ``y`` holds the state at ``t``."""
    raise NotImplementedError


def _stepper_dense_prepare(t, t_new, y, ynew, ytmp, C, F, W, S, u, phi, tab):
    """Ready the dense output of the step ``(t, t_new]``: -> RHS calls spent."""
    raise NotImplementedError


def _stepper_dense(tg, t, t_new, y, ynew, out, C, F, W, tab):
    """The state at grid time ``tg`` in ``(t, t_new]`` into ``out``."""
    raise NotImplementedError


def _stepper_accepted(y, C, F, W, tab):
    """After an accepted step (``y`` is the new state): FSAL, Jacobian age ..."""
    raise NotImplementedError


def _stepper_finish(t, C, F, W, tab):
    """End of a piece: the method's own carry slots."""
    raise NotImplementedError
