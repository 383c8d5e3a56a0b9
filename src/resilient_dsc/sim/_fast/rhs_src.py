"""The closed loop's right-hand side and its outputs (engine source text, not a module).

System ``S``: a :class:`~resilient_dsc.sim._fast.system.System`, a named tuple of NumPy
arrays (see :mod:`.system`)::

    S.psi_ints, S.psi_floats, S.psi_meta    the psi programs and tables (see .codegen)
    S.phi_ints, S.phi_floats, S.phi_meta    the phi programs and tables
    S.layout (N, 6): columns ``LY_*`` of the contract (n_i, plant offset, controller start,
            controller end, kind, CP offset)
    S.controller_params: the controllers' parameters ``CP`` (fields ``CP_*`` of the contract)
    S.phi_overrides (N, 4): per-subsystem sensitivity override ``[mode, a, w, p]``: mode
            ``PH_SCALE`` scales the scenario's phi_i about 1 by ``a`` (a = 1: unchanged); mode
            ``PH_SINE`` replaces it by ``1 + a sin(w t + p)`` (the sweep and tuning axes)
    S.u_max (N,): actuator limit, the plant gets ``sat(u_i)`` at ``u_max[i]`` (inf: none);
            each controller's observer keeps its commanded u_i
    S.stack: scratch of the plant evaluator (one stack slice per member of the largest group)
    S.hold (N + 1,): ``hold[HOLD_ON] = 0`` continuous-time controllers; ``= 1`` the
            sampled-data hold: u_i = ``hold[HOLD_U + i]`` (already saturated) and the
            controller states stay constant (zero derivative) between samples
    S.jac_col_ptr, S.jac_col_rows, S.jac_colour_ptr, S.jac_colour_cols: the Jacobian's
            structural pattern (rows per column) and its column colouring (.sparsity), read
            by the coloured finite differences of the stiff methods

The control laws are those of :mod:`resilient_dsc.control.laws` (the single source of the
law, compiled by :mod:`.jitlaws`); same layout and order of operations as ``ClosedLoop.rhs``.
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names this source uses of the contract and the earlier sources
    from .contract import (
        CP_DOM_A_C,
        CP_DOM_A_N,
        CP_DOM_C_C,
        CP_DOM_C_N,
        CP_DOM_END_C,
        CP_DOM_END_N,
        CP_DOM_L_C,
        CP_DOM_XHAT0_C,
        CP_DOM_XHAT0_N,
        CP_DSC_ALPHA_C,
        CP_DSC_ALPHA_N,
        CP_DSC_B_C,
        CP_DSC_B_N,
        CP_DSC_D_C,
        CP_DSC_DELTA_C,
        CP_DSC_END_C,
        CP_DSC_END_N,
        CP_DSC_KAPPA_C,
        CP_DSC_KAPPA_N,
        CP_DSC_KBAR_C,
        CP_DSC_KBAR_N,
        CP_DSC_PIHAT0_C,
        CP_DSC_RHO_C,
        CP_DSC_SIGMA_C,
        CP_DSC_XHAT0_C,
        CP_DSC_XHAT0_N,
        HOLD_ON,
        HOLD_U,
        KIND_DSC,
        LY_CEND,
        LY_CP,
        LY_CSTART,
        LY_KIND,
        LY_N,
        LY_PLANT,
        PH_AMP,
        PH_FREQ,
        PH_MODE,
        PH_PHASE,
        PH_SINE,
    )
    from .head_src import (
        _inline,
        _jit,
        _jit_leaf,
        domination_init,
        domination_rhs,
        dsc_init,
        dsc_rhs,
        math,
        np,
        prange,
    )
    from .plant_eval_src import phi_all, psi_all


@_inline
def _phi(t, S, phi):
    """phi_i(t) of (1), with the per-subsystem override ``S.phi_overrides`` (batch variations).

    The scenario's phi_i(t) (before the overrides) is cached by ``t`` in the tail of
    ``S.stack`` (``[t, tag, phi_1..phi_N]``, see ``PlantTables.stack_size``): the integrators
    call the RHS at one ``t`` several times (LSODA's corrector and Jacobian columns, the
    Rosenbrock Jacobian), and the values read back are the very doubles computed before. The
    tag (the last entry of ``S.phi_floats``, a number >= 2 naming the phi tables) keeps a stale
    tail of another plant's stack (``np.empty``) from ever matching. When every phi_i is
    replaced (``PH_SINE``, the sweep and tuning axes) the scenario's programs are not run:
    their values would be overwritten."""
    ph = S.phi_overrides
    N = ph.shape[0]
    replaced = 0
    for i in range(N):
        if ph[i, PH_MODE] == PH_SINE:
            replaced += 1
    if replaced < N:
        stk = S.stack
        c0 = stk.size - N - 2
        tag = S.phi_floats[S.phi_floats.size - 1]
        if stk[c0] == t and stk[c0 + 1] == tag:
            for i in range(N):
                phi[i] = stk[c0 + 2 + i]
        else:
            phi_all(t, phi, S.phi_ints, S.phi_floats, S.phi_meta, stk)
            stk[c0] = t
            stk[c0 + 1] = tag
            for i in range(N):
                stk[c0 + 2 + i] = phi[i]
    for i in range(N):
        if ph[i, PH_MODE] == PH_SINE:
            phi[i] = 1.0 + ph[i, PH_AMP] * math.sin(ph[i, PH_FREQ] * t + ph[i, PH_PHASE])
        elif ph[i, PH_AMP] != 1.0:
            phi[i] = 1.0 + ph[i, PH_AMP] * (phi[i] - 1.0)


@_inline
def _law_of(S, i, y, s, ds):
    """u_i of controller ``i`` at its state ``s`` and measurement ``y``; writes d s/dt into
    ``ds`` (the controller's gains are its slice of ``CP``: ``CP_*`` of the contract)."""
    return _law_at(S.layout, S.controller_params, i, y, s, ds)


@_inline
def _law_at(si, CP, i, y, s, ds):
    """:func:`_law_of` from the layout ``si`` and the parameters ``CP`` alone."""
    n = si[i, LY_N]
    o = si[i, LY_CP]
    if si[i, LY_KIND] == KIND_DSC:
        b = o + CP_DSC_B_N * n + CP_DSC_B_C
        alpha = o + CP_DSC_ALPHA_N * n + CP_DSC_ALPHA_C
        kappa = o + CP_DSC_KAPPA_N * n + CP_DSC_KAPPA_C
        kbar = o + CP_DSC_KBAR_N * n + CP_DSC_KBAR_C
        return dsc_rhs(
            n,
            CP[o + CP_DSC_D_C],
            CP[b:alpha],
            CP[alpha:kappa],
            CP[kappa:kbar],
            CP[o + CP_DSC_DELTA_C],
            CP[o + CP_DSC_RHO_C],
            CP[o + CP_DSC_SIGMA_C],
            CP[kbar : o + CP_DSC_XHAT0_N * n + CP_DSC_XHAT0_C],
            y,
            s,
            ds,
        )
    a = o + CP_DOM_A_N * n + CP_DOM_A_C
    c = o + CP_DOM_C_N * n + CP_DOM_C_C
    return domination_rhs(
        n, CP[o + CP_DOM_L_C], CP[a:c], CP[c : o + CP_DOM_XHAT0_N * n + CP_DOM_XHAT0_C], y, s, ds
    )


@_inline
def _law_init_of(S, i, y0, s):
    """Controller ``i``'s state from its first measurement ``y0`` (docs/method.md §3)."""
    si = S.layout
    CP = S.controller_params
    n = si[i, LY_N]
    o = si[i, LY_CP]
    if si[i, LY_KIND] == KIND_DSC:
        b = o + CP_DSC_B_N * n + CP_DSC_B_C
        alpha = o + CP_DSC_ALPHA_N * n + CP_DSC_ALPHA_C
        xhat0 = o + CP_DSC_XHAT0_N * n + CP_DSC_XHAT0_C
        dsc_init(
            n,
            CP[o + CP_DSC_D_C],
            CP[b:alpha],
            CP[alpha : o + CP_DSC_KAPPA_N * n + CP_DSC_KAPPA_C],
            y0,
            CP[xhat0 : o + CP_DSC_END_N * n + CP_DSC_END_C],
            CP[o + CP_DSC_PIHAT0_C],
            s,
        )
    else:
        xhat0 = o + CP_DOM_XHAT0_N * n + CP_DOM_XHAT0_C
        domination_init(n, CP[xhat0 : o + CP_DOM_END_N * n + CP_DOM_END_C], s)


@_jit_leaf
def _controllers(X, dX, si, CP, u, phi):
    """u_i and d(controller state)/dt for every subsystem, from y_i = phi_i x_{i,1} only.

    A real call, compiled once (with the laws inlined in its loop): the call costs less at
    run time than inlining it at each of the engine's RHS sites costs compile time (its
    ``prange`` runs on every core in the twin ``_controllers_par``)."""
    for i in prange(si.shape[0]):
        a = si[i, LY_CSTART]
        e = si[i, LY_CEND]
        u[i] = _law_at(si, CP, i, phi[i] * X[si[i, LY_PLANT]], X[a:e], dX[a:e])


@_inline
def _outputs(t, X, dX, S, u, phi):
    """phi_i(t), the inputs u_i the plant gets (saturated) and, for continuous-time
    controllers, d(controller state)/dt: every part of :func:`_rhs` but the plant's."""
    _phi(t, S, phi)
    hold = S.hold
    if hold[HOLD_ON] == 0.0:
        _controllers(X, dX, S.layout, S.controller_params, u, phi)
    else:  # sampled-data hold: u_i held, controller states frozen between samples
        si = S.layout
        for k in range(si[0, LY_CSTART], si[si.shape[0] - 1, LY_CEND]):
            dX[k] = 0.0
        for i in range(u.size):
            u[i] = hold[HOLD_U + i]
    umax = S.u_max
    for i in range(u.size):  # actuator saturation: the plant gets sat(u_i)
        if u[i] > umax[i]:
            u[i] = umax[i]
        elif u[i] < -umax[i]:
            u[i] = -umax[i]


@_inline
def _rhs(t, X, dX, S, u, phi):
    """dX/dt of the closed loop (same layout and order of operations as ClosedLoop.rhs)."""
    _outputs(t, X, dX, S, u, phi)
    psi_all(t, X, u, dX, S.psi_ints, S.psi_floats, S.psi_meta, S.stack)
    si = S.layout
    for i in range(si.shape[0]):
        n = si[i, LY_N]
        b = si[i, LY_PLANT]
        for j in range(n - 1):
            dX[b + j] += X[b + j + 1]
        dX[b + n - 1] += u[i]


@_jit_leaf
def _rhs_call(t, X, dX, S, u, phi):
    """:func:`_rhs` behind a real call (cold call sites; the stage loop inlines ``_rhs``)."""
    _rhs(t, X, dX, S, u, phi)


@_jit_leaf
def _outputs_call(t, X, dX, S, u, phi):
    """:func:`_outputs` behind a real call (tests and ``benchmarks/bench_rhs.py``; the grid
    rows of ``_sample`` run it inlined)."""
    _outputs(t, X, dX, S, u, phi)


@_jit
def _initial_state(t0, x0, S, X):
    """X(0): plant x0, controllers initialised from their own y_i(0) (docs/method.md §3)."""
    si = S.layout
    N = si.shape[0]
    phi = np.empty(N)
    _phi(t0, S, phi)
    for k in range(x0.size):
        X[k] = x0[k]
    for i in range(N):
        _law_init_of(S, i, phi[i] * x0[si[i, LY_PLANT]], X[si[i, LY_CSTART] : si[i, LY_CEND]])


@_jit
def initial_state(S, x0, t0):
    """The full closed-loop X(0) from the plant ``x0`` (controllers initialised inside)."""
    X0 = np.empty(S.layout[S.layout.shape[0] - 1, LY_CEND])
    _initial_state(t0, x0, S, X0)
    return X0
