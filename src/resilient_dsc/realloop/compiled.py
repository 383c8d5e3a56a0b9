"""The real loop on the compiled (Numba) engine.

* sampled data (:func:`integrate_sampled_compiled`): the loop of
  :func:`~resilient_dsc.realloop.loop.integrate_sampled` in compiled code
  (``sim/_fast/sampled_src.py``): measurement chain, faults, RK4 period update of the
  controllers and the hold intervals, each integrated by the ordinary compiled driver in hold
  mode. The noise sequences come from the reference path's own generator
  (:meth:`NoiseModel.sequence`), so both backends see the same samples.
* continuous time with saturation and faults (:func:`integrate_device_compiled`): the
  ordinary compiled run with the actuator limit ``UMAX`` in the system tuple; faults become
  part of the sensitivity expression trees (:func:`faulted_plant`).

Tables are built from the numeric parameters of the devices only (no user text).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ..errors import InputError
from ..expr import Binary, Call, Expr, Num, Var
from ..model.plant import Plant
from ..sim._fast.contract import (
    C_FIDX,
    C_FTIME,
    C_FVAL,
    C_H,
    C_NFEV,
    C_ROWS,
    C_STATUS,
    C_STEPS,
    C_T,
    FAULT_COLUMNS,
    LY_PLANT,
    METRICS_SIZE,
    ST_NFEV,
    ST_OK,
)
from ..sim.closed_loop import ClosedLoop
from ..sim.options import SolverOptions
from ..sim.reference import failure_record
from .faults import DropoutFault, RampFault, StepFault
from .loop import SampledTrajectory, sample_times
from .options import RealLoopSpec

#: most dropout windows a continuous-time run turns into an expression (beyond: reference)
MAX_DROPOUT_WINDOWS = 200


def fault_table(spec: RealLoopSpec) -> np.ndarray:
    """``FH`` (N, 6): the row ``[kind, time, p1..p4]`` of each subsystem's fault
    (:meth:`~.faults.StepFault.table_row`; no fault: zeros), read by ``fault_health``."""
    fh = np.zeros((spec.N, len(FAULT_COLUMNS)))
    for i, f in enumerate(spec.faults):
        if f is not None:
            fh[i] = f.table_row()
    return fh


def quantum_vector(spec: RealLoopSpec) -> np.ndarray:
    """Quantisation step per subsystem, 0 for an exact sensor."""
    return np.array([0.0 if s.quantum is None else float(s.quantum) for s in spec.sensors])


def umax_vector(spec: RealLoopSpec) -> np.ndarray:
    return np.array([float(a.u_max) for a in spec.actuators])


def noise_matrix(spec: RealLoopSpec, K: int, Ts: float) -> np.ndarray:
    """``(K, N)`` noise samples, column i from subsystem i's seeded generator."""
    cols = [s.noise.sequence(K, Ts) if s.noise is not None else np.zeros(K) for s in spec.sensors]
    return np.ascontiguousarray(np.column_stack(cols)) if cols else np.zeros((K, 0))


def _prepared(plant: Plant, gains: list, u_max: np.ndarray):
    from ..sim.compiled import prepare

    return prepare(plant, gains, u_max=u_max)


def _hold_system(S: tuple, N: int) -> tuple:
    """``S`` with its own HOLD array (the sampled run writes into it)."""
    return S._replace(hold=np.zeros(N + 1))


# ----------------------------------------------------------------------------- sampled data
def integrate_sampled_compiled(
    loop: ClosedLoop, spec: RealLoopSpec, t_grid: np.ndarray, opts: SolverOptions
) -> SampledTrajectory:
    """Compiled twin of :func:`~resilient_dsc.realloop.loop.integrate_sampled` (same
    contract: states on the grid, the held signals, cut at a failure)."""
    from ..sim.compiled import STATUS_CODES, driver_args, failure_dict, run_stats

    plant = loop.plant
    N, nx = plant.N, plant.n_states
    args = driver_args(opts)
    Ts = float(spec.sample_period)
    t_grid = np.ascontiguousarray(t_grid, dtype=np.float64)
    T = float(t_grid[-1])
    tk_all = sample_times(T, Ts)
    K = tk_all.size
    tb = np.empty(K + 1)
    tb[:K] = tk_all
    tb[K] = T
    for k in range(K - 1):  # the reference's interval ends, min((k + 1) Ts, T)
        tb[k + 1] = min(float(k + 1) * Ts, T)
    kidx = np.minimum(np.floor(t_grid / Ts + 1e-9).astype(np.int64), K - 1)
    prep = _prepared(plant, [c.gains for c in loop.controllers], umax_vector(spec))
    if prep.layout.n_states != loop.n_states:
        raise RuntimeError("compiled layout disagrees with ClosedLoop (report this bug)")
    S = _hold_system(prep.S, N)
    mod = prep.plant.module
    fresh = not mod.sampled_run.overloads
    start = time.perf_counter()
    rows, C, _Y, bad_input = mod.sampled_run(
        S,
        prep.x0,
        t_grid,
        kidx,
        tb,
        Ts,
        noise_matrix(spec, K, Ts),
        quantum_vector(spec),
        fault_table(spec),
        *args,
    )
    wall = time.perf_counter() - start
    code = int(C[C_STATUS])
    filled = int(C[C_ROWS])
    status = STATUS_CODES[code][0]
    if bad_input >= 0:
        cause = f"the input u{bad_input + 1} became NaN or infinite"
        failure = failure_record(int(C[C_FIDX]), float(C[C_FTIME]), None, cause)
    else:
        failure = failure_dict(code, C[C_FIDX], C[C_FTIME], C[C_FVAL], opts)
    Tr, X = np.array(rows.T[:filled]), np.array(rows.X[:filled])
    held = {
        "u": np.array(rows.U[:filled]),
        "ucmd": np.array(rows.UCMD[:filled]),
        "ymeas": np.array(rows.YMEAS[:filled]),
        "phi": np.array(rows.PHI[:filled]),
        "y": np.array(rows.Y[:filled]),
    }
    stats = {
        **run_stats(opts, C, status, wall),
        "loop": "sampled",
        "sample_period": Ts,
        "samples": K,
        "first_call_in_process": fresh,
    }
    del nx
    return SampledTrajectory(Tr, X, status, failure, stats, held)


# ----------------------------------------------------------------------------- faults as trees
def _heaviside(arg: Expr) -> Expr:
    """1 for ``arg >= 0``, 0 below: ``min(1, sign(arg) + 1)``."""
    return Call("min", (Num(1.0), Binary("+", Call("sign", (arg,)), Num(1.0))))


def _minus(t_expr: Expr, c: float) -> Expr:
    return Binary("-", t_expr, Num(float(c)))


def health_expression(fault, horizon: float) -> Expr | None:
    """``h(t)`` of ``fault`` as a safe expression tree of ``t`` (same values as
    :meth:`fault.health` up to rounding), or None when it would be too large (a dropout with
    more than :data:`MAX_DROPOUT_WINDOWS` windows within the horizon)."""
    t = Var("t")
    if isinstance(fault, StepFault):
        v1 = fault.value - 1.0
        if fault.width > 0:
            c = Call("min", (Num(fault.width), Call("max", (Num(0.0), _minus(t, fault.time)))))
            return Binary("+", Num(1.0), Binary("/", Binary("*", Num(v1), c), Num(fault.width)))
        return Binary("+", Num(1.0), Binary("*", Num(v1), _heaviside(_minus(t, fault.time))))
    if isinstance(fault, RampFault):
        drift = Binary(
            "-",
            Num(1.0),
            Binary("*", Num(fault.rate), Call("max", (Num(0.0), _minus(t, fault.time)))),
        )
        return drift if fault.floor is None else Call("max", (Num(fault.floor), drift))
    if isinstance(fault, DropoutFault):
        count = math.ceil(max(0.0, horizon - fault.time) / fault.period + 1e-9) + 1
        if count > MAX_DROPOUT_WINDOWS:
            return None
        f1 = fault.floor - 1.0
        w, d = fault.width, fault.duration
        total: Expr | None = None
        for k in range(count):
            a = fault.time + k * fault.period
            if w > 0:  # trapezoid: rises over [a, a + w], falls over [a + d - w, a + d]
                s = _minus(t, a)
                up = Call("min", (Num(w), Call("max", (Num(0.0), s))))
                down = Call("min", (Num(w), Call("max", (Num(0.0), Binary("-", Num(d), s)))))
                g = Binary("/", Call("min", (up, down)), Num(w))
            else:
                g = Binary("-", _heaviside(_minus(t, a)), _heaviside(_minus(t, a + d)))
            total = g if total is None else Binary("+", total, g)
        return Binary("+", Num(1.0), Binary("*", Num(f1), total))
    raise TypeError(f"unknown fault {fault!r}")


def faulted_plant(plant: Plant, spec: RealLoopSpec, horizon: float) -> Plant | None:
    """``plant`` with every faulted sensitivity replaced by ``h_i(t) * phi0_i(t)`` (None if a
    fault cannot be written as an expression of reasonable size)."""
    if all(f is None for f in spec.faults):
        return plant
    subs = list(plant.subsystems)
    for i, f in enumerate(spec.faults):
        if f is None:
            continue
        h = health_expression(f, horizon)
        if h is None:
            return None
        subs[i] = replace(subs[i], sensitivity=Binary("*", h, subs[i].sensitivity))
    return replace(plant, subsystems=tuple(subs))


def check_compiled(scenario_source: str, method: str) -> None:
    """Refuse, with the reason, what the compiled real loop does not run."""
    from ..sim._fast.system import COMPILED_METHODS

    if method not in COMPILED_METHODS:
        raise InputError(
            f"{scenario_source}: method: the compiled backend runs "
            f"{', '.join(COMPILED_METHODS)}, got {method!r}; use backend='reference'"
        )


# ----------------------------------------------------------------------------- continuous time
#: a continuous run stops as "failed" (stalled) when, for STALL_PIECES pieces in a row, its
#: pace projects more than STALL_NFEV further right-hand-side calls to the horizon
STALL_NFEV = 3e6
STALL_PIECES = 2
#: where a stalled explicit run continues (the compiled stiff integrator)
STIFF_METHOD = "ROS34PW2"
PIECE_WALL_S = 0.2
#: right-hand-side budget of a continuous device run when the caller gives none: a piece whose
#: step size collapses inside it (a stiff crawl) must still end, with the budget named
DEVICE_MAX_NFEV = 10_000_000


def integrate_device_compiled(
    loop: ClosedLoop,
    spec: RealLoopSpec,
    t_grid: np.ndarray,
    opts: SolverOptions,
    progress=None,
    plant: Plant | None = None,
):
    """Continuous-time loop with saturation ``S.u_max`` and faults on the compiled driver
    (``plant``: the plant to compile, default ``loop.plant``; the faulted one of
    :func:`faulted_plant`), run in pieces of ~0.2 s so that a run whose step size collapses
    (the loop turned stiff: explicit Runge-Kutta steps are capped by stability) ends as
    ``"failed"`` with the cause instead of crawling for hours. Returns a
    :class:`~resilient_dsc.sim.compiled.CompiledTrajectory` (``u{i}`` applied)."""
    from ..sim._fast.multistep import MULTISTEP_METHODS
    from ..sim._fast.rosenbrock import ROSENBROCK_METHODS, driver_entry
    from ..sim.compiled import (
        STATUS_CODES,
        CompiledTrajectory,
        driver_args,
        failure_dict,
        new_record_for,
        run_stats,
        select_signals,
    )
    from ..sim.result import SETTLING_THRESHOLD, ULTIMATE_WINDOW

    default_budget = opts.max_nfev is None
    if default_budget:
        opts = replace(opts, max_nfev=DEVICE_MAX_NFEV)
    args = driver_args(opts)
    plant = loop.plant if plant is None else plant
    prep = _prepared(plant, [c.gains for c in loop.controllers], umax_vector(spec))
    if prep.layout.n_states != loop.n_states:
        raise RuntimeError("compiled layout disagrees with ClosedLoop (report this bug)")
    mod = prep.plant.module
    fresh = not mod.integrate_carry.overloads
    t_grid = np.ascontiguousarray(t_grid, dtype=np.float64)
    names, store, out_idx = select_signals(loop, None)
    N = loop.plant.N
    start = time.perf_counter()
    rec = new_record_for(mod, t_grid, store, out_idx, N)
    band = SETTLING_THRESHOLD
    X0 = mod.initial_state(prep.S, prep.x0, t_grid[0])
    # only an explicit pair is handed to the stiff method when stalled (LSODA switches itself)
    stiff = opts.method in ROSENBROCK_METHODS or opts.method in MULTISTEP_METHODS
    C, Y, F = driver_entry(mod, opts.method, "new_carry")(X0, prep.S, args[-1])
    advance = driver_entry(mod, opts.method, "integrate_carry")
    switched = None
    t0, t_end = float(t_grid[0]), float(t_grid[-1])
    piece = (t_end - t0) / 1000.0
    t_stop = t0
    slow = 0
    stall = None
    while True:
        t_before, nfev_before, steps_before = float(C[C_T]), float(C[C_NFEV]), float(C[C_STEPS])
        t_stop = min(t_end, max(t_stop, t_before) + piece)
        began = time.perf_counter()
        advance(prep.S, t_grid, rec, C, Y, F, t_stop, *args, band)
        spent = time.perf_counter() - began
        if progress is not None:
            progress(float(C[C_T]), t_end, int(C[C_NFEV]))
        if C[C_STATUS] != ST_OK or C[C_T] >= t_end:
            break
        advanced = float(C[C_T]) - t_before
        calls = float(C[C_NFEV]) - nfev_before
        projected = calls / advanced * (t_end - float(C[C_T])) if advanced > 0 else 0.0
        slow = slow + 1 if projected > STALL_NFEV else 0
        if slow >= STALL_PIECES and not stiff:
            # explicit steps capped by stability: hand the carry to the stiff method
            switched = (float(C[C_T]), advanced / max(1.0, float(C[C_STEPS]) - steps_before))
            args = driver_args(replace(opts, method=STIFF_METHOD))
            C, F = _to_rosenbrock(mod, C, Y, F, prep.S, args[-1])
            advance = mod.rosenbrock_carry
            stiff, slow = True, 0
            continue
        if slow >= STALL_PIECES:
            stall = (
                float(C[C_T]),
                advanced / max(1.0, float(C[C_STEPS]) - steps_before),
                projected,
            )
            break
        piece *= min(4.0, PIECE_WALL_S / spent) if spent > 0 else 4.0
        piece = max(piece, (t_end - t0) * 1e-9)
    wall = time.perf_counter() - start
    code = int(C[C_STATUS])
    rows = int(C[C_ROWS])
    metrics = np.empty((N, METRICS_SIZE))
    ok = code == ST_OK and stall is None
    mod.finish_metrics(rec, rows, ok, Y, prep.layout.sysint, ULTIMATE_WINDOW, metrics)
    status = STATUS_CODES[code][0]
    failure = failure_dict(code, C[C_FIDX], C[C_FTIME], C[C_FVAL], opts)
    budget_spent = stall is None and code == ST_NFEV and default_budget
    if budget_spent:
        # the step size collapsed inside one piece: the same diagnosis as a stall
        h, t_now = float(C[C_H]), float(C[C_T])
        pace = float(C[C_NFEV]) / max(1.0, float(C[C_STEPS]))
        stall = (t_now, h, pace * (t_end - t_now) / h)
        rows = rows - 1 if rows > 0 and rec.T[rows - 1] == C[C_T] else rows
    if stall is not None:
        status, failure = _stall_failure(
            loop, prep, mod, Y, stall, t_end, rec.T[:rows], rec.Xs[:rows]
        )
        if budget_spent:
            failure["cause"] += f"; stopped after the budget of {DEVICE_MAX_NFEV:.0e} calls"
    stats = {
        **run_stats(opts, C, status, wall),
        "loop": "continuous",
        "switched": None
        if switched is None
        else (
            f"{opts.method} -> {STIFF_METHOD} at t = {switched[0]:.6g} s (explicit steps of "
            f"{switched[1]:.2g} s, capped by stability)"
        ),
        "first_call_in_process": fresh,
    }
    T, Xs, U, Yo, PHo = rec.T, rec.Xs, rec.U, rec.Yo, rec.PHo
    cols: dict[str, np.ndarray] = {}
    for k, name in enumerate(names):
        cols[name] = Xs[:rows, k].copy()
    for group, arr in zip(("u", "y", "phi"), (U, Yo, PHo), strict=True):
        for m, i in enumerate(out_idx[group].tolist()):
            cols[f"{group}{i + 1}"] = arr[:rows, m].copy()
    if stall is not None:  # append the stalled state (not on the grid) as the last row
        row = _row_at(mod, prep.S, float(C[C_T]), Y, N)
        T = np.append(T[:rows], C[C_T])
        for k, name in enumerate(names):
            cols[name] = np.append(cols[name], Y[store[k]])
        for group in ("u", "y", "phi"):
            for i in range(N):
                cols[f"{group}{i + 1}"] = np.append(cols[f"{group}{i + 1}"], row[group][i])
        X = np.vstack([Xs[:rows], Y[None, :]])
        rows += 1
    else:
        T, X = T[:rows], Xs[:rows]
    return CompiledTrajectory(
        np.array(T[:rows]), X, status, failure, stats, signals=cols, metrics=metrics
    )


def _to_rosenbrock(mod, C: np.ndarray, Y: np.ndarray, F: np.ndarray, S, tab):
    """The explicit driver's carry as a ROS34PW2 carry of the system ``S`` (tableau ``tab``;
    the driver's slots come first in both: same time, step, counters, rows; f at the current
    state, first in both ``F``; no Jacobian yet)."""
    Cr, _, Fr = mod.new_carry_rosenbrock(Y, S, tab)
    Cr[: C.size] = C
    Fr[: Y.size] = F[: Y.size]
    return Cr, Fr


def _row_at(mod, S, t: float, Y: np.ndarray, N: int) -> dict:
    """u (applied), y, phi at one state (through the driver's right-hand side)."""
    dX = np.empty(Y.size)
    u, phi = np.zeros(N), np.zeros(N)
    mod._rhs_call(t, Y, dX, S, u, phi)
    si = S.layout
    return {"u": u, "phi": phi, "y": np.array([phi[i] * Y[si[i, LY_PLANT]] for i in range(N)])}


#: a stalled run is called "diverged" when its largest state grew at least GROWTH_FACTOR-fold
#: over the last GROWTH_WINDOW seconds to at least GROWTH_MIN (else "failed")
GROWTH_FACTOR = 10.0
GROWTH_WINDOW = 1.0
GROWTH_MIN = 1e3


def _stall_failure(loop, prep, mod, Y, stall, t_end, T, X) -> tuple[str, dict]:
    """Status and failure record of a stalled run: the fastest mode of the loop's Jacobian
    (finite differences of the compiled right-hand side) names the state that forces the
    tiny steps; ``T``, ``X`` (the rows recorded so far) tell a loop that stalls *while
    diverging* (its largest state grew :data:`GROWTH_FACTOR`-fold within
    :data:`GROWTH_WINDOW` s), which is reported as ``"diverged"``."""
    t, h, projected = stall
    n = Y.size
    N = loop.plant.N
    u, phi = np.zeros(N), np.zeros(N)
    f0 = np.empty(n)
    mod._rhs_call(t, Y, f0, prep.S, u, phi)
    J = np.empty((n, n))
    for k in range(n):
        d = 1e-7 * max(1.0, abs(Y[k]))
        Xp = Y.copy()
        Xp[k] += d
        fk = np.empty(n)
        mod._rhs_call(t, Xp, fk, prep.S, u, phi)
        J[:, k] = (fk - f0) / d
    with np.errstate(all="ignore"):
        try:
            w, V = np.linalg.eig(J)
            j = int(np.argmax(np.abs(w)))
            lam = w[j]
            idx = int(np.argmax(np.abs(V[:, j])))
            mode = f"fastest mode {lam.real:.3g}{lam.imag:+.3g}j 1/s"
        except np.linalg.LinAlgError:
            idx, mode = int(np.argmax(np.abs(Y))), "Jacobian not available"
    stalled = (
        f"the integrator stalled: steps of {h:.2g} s ({mode}: the loop became stiff), "
        f"~{projected:.2g} more right-hand-side calls to reach T = {t_end:g} s at this pace"
    )
    big = int(np.argmax(np.abs(Y)))
    earlier = np.flatnonzero(T <= t - GROWTH_WINDOW)
    if earlier.size and abs(Y[big]) >= GROWTH_MIN:
        before = float(np.max(np.abs(X[earlier[-1]])))
        if abs(Y[big]) >= GROWTH_FACTOR * before:
            cause = (
                f"diverging: the largest state grew {abs(Y[big]) / before:.3g}-fold since "
                f"t = {T[earlier[-1]]:.6g} s (max |state| {before:.3g} then); {stalled}"
            )
            return "diverged", {
                "index": big,
                "time": float(t),
                "value": float(Y[big]),
                "cause": cause,
            }
    return "failed", {"index": idx, "time": float(t), "value": float(Y[idx]), "cause": stalled}
