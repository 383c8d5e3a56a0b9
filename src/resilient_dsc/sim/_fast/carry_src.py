"""The carry of a run split into calls (engine source text, not a module).

``C`` (float; the slots ``C_*`` of :mod:`.contract`: time, step size, counters, rows filled,
status, failure, started flag, rows), the state ``Y`` (n,) and the method's array ``F``. A
stepper with slots of its own puts them after the driver's (``ROS_CARRY_SIZE``,
``LSODA_CARRY_SIZE``). A run split at any stop times takes exactly the steps of one call
(progress reporting, the stall watch of the real loop).

``F`` = [what the method carries from call to call (the explicit pairs: the FSAL derivative,
n) | the method's scratch (stages, LU ...) | the step loop's scratch (:func:`_loop_scratch`,
the last ``2 N + 4 n``)]: every array a run works in is made once, by ``new_carry*``, so the
step loop and its steppers allocate nothing and run without reference counting
(``_jit_leaf``).
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names this source uses of the contract and the earlier sources
    from .contract import (
        C_FIDX,
        C_FILLED,
        C_FTIME,
        C_FVAL,
        C_H,
        C_NFEV,
        C_REJ,
        C_ROWS,
        C_STATUS,
        C_STEPS,
        C_T,
        ST_OK,
    )
    from .head_src import _inline, math, np
    from .record_src import _sample


@_inline
def _loop_scratch_size(n, N):
    """The step loop's scratch at the tail of ``F``: u, phi (N each), a row's scratch and the
    states y, y_new, y_tmp (n each)."""
    return 2 * N + 4 * n


@_inline
def _loop_scratch(F, n, N):
    """``(u, phi, scratch, y, ynew, ytmp)``: views of the tail of ``F``."""
    d = F.size - _loop_scratch_size(n, N)
    return (
        F[d : d + N],
        F[d + N : d + 2 * N],
        F[d + 2 * N : d + 2 * N + n],
        F[d + 2 * N + n : d + 2 * N + 2 * n],
        F[d + 2 * N + 2 * n : d + 2 * N + 3 * n],
        F[d + 2 * N + 3 * n : d + 2 * N + 4 * n],
    )


@_inline
def _new_carry(X0, S, slots, method_size):
    """``(C, Y, F)``: ``slots`` carry slots, the state ``X0`` and ``F`` of the method's
    ``method_size`` entries (carried and scratch) followed by the loop's scratch, zeroed."""
    F = np.zeros(method_size + _loop_scratch_size(X0.size, S.layout.shape[0]))
    return _carry_slots(slots), X0.copy(), F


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
        if t > rec.T[filled - 1]:  # keep the failure state as the last row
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
