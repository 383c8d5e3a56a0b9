"""Recording a run: the output record, its rows and the running metrics (engine source text).

Every integrator records its rows through ``_sample`` (called by the step loop), so all of
them return the same signals; the per-subsystem metrics of ``SimulationResult.summary()`` are
accumulated while the grid is sampled (``finish_metrics`` completes them), so a run needs no
trajectory for its summary (a batch keeps none).
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names this source uses of the contract and the earlier sources
    from .contract import (
        KIND_DSC,
        LY_CEND,
        LY_KIND,
        LY_PLANT,
        M_IAE,
        M_LAST_OUT,
        M_MAX_U,
        M_PREV,
        MET_IAE,
        MET_MAX_U,
        MET_PIHAT,
        MET_SETTLING,
        MET_UB,
        RUNNING_SIZE,
    )
    from .head_src import Record, _jit, _jit_leaf, math, np
    from .rhs_src import _outputs

# Output record ``rec`` of one run: a :class:`~.contract.Record` of arrays (``new_record``),
#
#     rec = Record(T, Xs, U, Yo, PHo, store_idx, u_idx, y_idx, phi_idx, M, RB)
#
# T (G + 1,) times; Xs (G + 1, store_idx.size) the stored states; U / Yo / PHo
# (G + 1, *_idx.size): u_i as applied to the plant, y_i = phi_i x_{i,1}, phi_i of the selected
# subsystems; M (4, N) running metrics (rows ``M_*``: last row outside the band, iae,
# max |u_i|, previous |x_{i,1}|) and RB (R, N) a ring buffer of |x_{i,1}| over the last R
# rows (enough rows for the ultimate-bound window); ``RB.shape[0] == 0`` switches the metrics
# off. Every integrator of the engine records its rows through ``_sample`` (the step loop
# ``_drive`` calls it), so all of them return the same signals.


@_jit_leaf
def _sample(t, y, S, row, rec, u, phi, scratch, band):
    """Record output row ``row``: time, the stored states, u_i, y_i, phi_i (as
    ClosedLoop.outputs) and the running per-subsystem metrics of SimulationResult.summary().

    Runs :func:`_outputs` inlined (u_i, phi_i without the plant's psi evaluation): behind a
    real call a row cost about 0.3 us more (Example 2, a third of the row).
    """
    T = rec.T
    Xs = rec.Xs
    store_idx = rec.store_idx
    u_idx = rec.u_idx
    y_idx = rec.y_idx
    phi_idx = rec.phi_idx
    RB = rec.RB
    T[row] = t
    for m in range(store_idx.size):
        Xs[row, m] = y[store_idx[m]]
    metrics = RB.shape[0] > 0
    if not (metrics or u_idx.size > 0 or y_idx.size > 0 or phi_idx.size > 0):
        return
    _outputs(t, y, scratch, S, u, phi)
    si = S.layout
    U = rec.U
    Yo = rec.Yo
    PHo = rec.PHo
    M = rec.M
    for m in range(u_idx.size):
        U[row, m] = u[u_idx[m]]
    for m in range(y_idx.size):
        i = y_idx[m]
        Yo[row, m] = phi[i] * y[si[i, LY_PLANT]]
    for m in range(phi_idx.size):
        PHo[row, m] = phi[phi_idx[m]]
    if metrics:
        R = RB.shape[0]
        dt = T[row] - T[row - 1] if row > 0 else 0.0
        slot = row % R
        for i in range(si.shape[0]):
            v = abs(y[si[i, LY_PLANT]])
            RB[slot, i] = v
            if v > band:
                M[M_LAST_OUT, i] = row
            if row > 0:
                M[M_IAE, i] += 0.5 * dt * (v + M[M_PREV, i])
            M[M_PREV, i] = v
            w = abs(u[i])
            if w > M[M_MAX_U, i] or math.isnan(w):
                M[M_MAX_U, i] = w


@_jit
def new_record(G, n_store, store_idx, u_idx, y_idx, phi_idx, N, ring_rows):
    """Allocate the output record of a run on a grid of ``G`` points (one spare row for the
    failure state); ``ring_rows = 0``: no metrics."""
    T = np.empty(G + 1)
    Xs = np.empty((G + 1, n_store))
    U = np.empty((G + 1, u_idx.size))
    Yo = np.empty((G + 1, y_idx.size))
    PHo = np.empty((G + 1, phi_idx.size))
    M = np.zeros((RUNNING_SIZE, N))
    M[M_LAST_OUT, :] = -1.0
    M[M_MAX_U, :] = -math.inf
    RB = np.empty((ring_rows, N))
    return Record(T, Xs, U, Yo, PHo, store_idx, u_idx, y_idx, phi_idx, M, RB)


@_jit
def finish_metrics(rec, rows, ok, y_last, si, window, out):
    """Per-subsystem metrics of SimulationResult.summary() from the running ones of ``rec``.

    ``out[i]``: the columns ``MET_*`` (ultimate_bound, settling_time, iae_x1, max_abs_u,
    final_Pihat), NaN for "None"; the ultimate bound is the max of |x_{i,1}| over the rows
    within ``window`` of the last row (read from the ring buffer).
    """
    T = rec.T
    M = rec.M
    RB = rec.RB
    R = RB.shape[0]
    N = si.shape[0]
    t_last = T[rows - 1]
    ub = np.full(N, -math.inf)
    for r in range(max(0, rows - R), rows):
        if T[r] >= t_last - window:
            slot = r % R
            for i in range(N):
                v = RB[slot, i]
                if v > ub[i] or math.isnan(v):
                    ub[i] = v
    for i in range(N):
        last_out = int(M[M_LAST_OUT, i])
        if not ok:
            st = math.nan
        elif last_out < 0:
            st = T[0]
        elif last_out + 1 < rows:
            st = T[last_out + 1]
        else:
            st = math.nan
        out[i, MET_UB] = ub[i]
        out[i, MET_SETTLING] = st
        out[i, MET_IAE] = M[M_IAE, i]
        out[i, MET_MAX_U] = M[M_MAX_U, i]
        out[i, MET_PIHAT] = y_last[si[i, LY_CEND] - 1] if si[i, LY_KIND] == KIND_DSC else math.nan


@_jit
def _window_rows(t_grid, window):
    """Ring-buffer rows for the ultimate-bound window: the most grid points within any
    ``window`` ending at a grid point, plus the failure row and one spare."""
    G = t_grid.size
    best = 1
    lo = 0
    for g in range(G):
        while t_grid[lo] < t_grid[g] - window:
            lo += 1
        if g - lo + 1 > best:
            best = g - lo + 1
    return min(G + 1, best + 2)
