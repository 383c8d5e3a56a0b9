"""Compiled fast path: the whole closed loop and its integrator under Numba.

``simulate(..., backend="compiled")`` calls :func:`integrate_compiled`. What gets compiled:

* the plant psi_{i,j} and phi_i(t): an evaluator of the programs that :mod:`._fast.codegen`
  makes of the scenario's safe expression trees (one program per distinct expression shape,
  numbers and neighbour indices in tables, so interconnections are sparse); a plant is data
  and compiles nothing;
* the local controllers: the functions of :mod:`resilient_dsc.control.laws` themselves
  (``dsc_rhs``, ``dsc_init``, ``domination_rhs``), compiled by Numba — the same code the
  reference path runs;
* the integrator: SciPy's explicit Runge–Kutta pairs (RK23, RK45 = Dormand–Prince 5(4), DOP853;
  Tsitouras's Tsit5 as tableau data, :mod:`.tsit5`) re-implemented in Numba with SciPy's
  step-size control, error norms and dense output, the Rosenbrock-W method ROS34PW2 and a port
  of SciPy's LSODA (Adams/BDF), all steppers of one step loop with the reference path's checks
  (divergence bound, non-finite values, RHS budget, partial trajectory); the methods and their
  entry points are the registry's (:mod:`resilient_dsc.integrators`).

The engine is one module, cached on disk keyed by a hash of its source (see
:mod:`._fast.modules`): it compiles once per engine and Numba version (each entry point on its
first call), and every plant of every later process loads the same machine code.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
import weakref
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache
from types import ModuleType

import numpy as np

from .._gcpause import gc_paused
from ..errors import InputError
from ..integrators import check_dense_size, driver_entry
from ..model.plant import Plant
from ._fast import codegen, contract
from ._fast.contract import (
    BATCH_INFO_SIZE,
    C_FIDX,
    C_FTIME,
    C_FVAL,
    C_NFEV,
    C_ROWS,
    C_STATUS,
    C_T,
    L_NJE,
    L_NSWITCH,
    METRICS_SIZE,
    ST_BOUND,
    ST_NFEV,
    ST_OK,
    batch_info_row,
    carry_counters,
)
from ._fast.modules import engine_module
from ._fast.system import (
    COMPILED_METHODS,
    Layout,
    gain_array,
    layout,
    sensitivity_overrides,
    system_tuple,
    tableau_record,
)
from .closed_loop import ClosedLoop
from .options import SolverOptions
from .reference import RawTrajectory

#: driver status code -> (status, cause) in the reference path's vocabulary (the contract's)
STATUS_CODES = contract.STATUS_CODES


@dataclass(frozen=True)
class CompiledPlant:
    """The engine module and a plant's tables."""

    module: ModuleType
    psi: codegen.PlantTables
    phi: codegen.PlantTables
    n_shapes: int


@lru_cache(maxsize=16)
def compile_plant(plant: Plant) -> CompiledPlant:
    """The engine module (compiled once, from the disk cache) and the tables of ``plant``."""
    psi_g = codegen.psi_groups(plant)
    phi_g = codegen.phi_groups(plant)
    module = engine_module()
    return CompiledPlant(
        module, codegen.tables(psi_g), codegen.tables(phi_g), len(psi_g) + len(phi_g)
    )


#: closed loops with at least this many states evaluate their subsystems on every core
#: (the parallel twins of the driver); below it one thread is faster (measured on the ring)
PARALLEL_MIN_STATES = 3000


def parallel_threads(n_states: int) -> int:
    """Threads the compiled driver uses for a loop of ``n_states`` states (1: serial)."""
    if n_states < PARALLEL_MIN_STATES:
        return 1
    import numba

    return int(numba.get_num_threads())


def require_method(method: str) -> None:
    if method not in COMPILED_METHODS:
        raise InputError(
            f"method: the compiled backend runs {', '.join(COMPILED_METHODS)} (explicit "
            f"Runge-Kutta pairs, Rosenbrock-W, LSODA), got {method!r}; use backend='reference' for "
            f"{method}"
        )


def failure_dict(code: int, fidx: float, ftime: float, fval: float, opts: SolverOptions):
    """The reference path's ``failure`` dict for a driver outcome (None when ok)."""
    status, cause = STATUS_CODES[code]
    if status == "ok":
        return None
    if code in ST_BOUND:
        cause = f"|value| exceeded the divergence bound {opts.divergence_bound:g}"
    if code == ST_NFEV:
        cause = f"more than max_nfev = {opts.max_nfev} right-hand-side calls"
    idx = int(fidx) if fidx >= 0 else None
    value = float(fval) if idx is not None else None
    return {"index": idx, "time": float(ftime), "value": value, "cause": cause}


@dataclass(frozen=True)
class Prepared:
    """Everything the driver needs for one closed loop."""

    plant: CompiledPlant
    layout: Layout
    S: tuple
    x0: np.ndarray


#: the parts of :func:`prepare` that no run writes (the plant's tables, the layout, the gain
#: vector ``CP``), kept for the last few (plant, gains) by *identity*: a repeated call of
#: ``simulate`` on a cached scenario finds them without hashing the plant's expression trees
#: (~60 us) or rebuilding the layout and ``CP`` (~150 us). Weak references make a hit certain
#: (the very objects, still alive) and keep nothing alive.
_STATIC_PARTS: dict[tuple[int, ...], tuple] = {}
_STATIC_PARTS_SIZE = 8
_STATIC_LOCK = threading.Lock()


def _static_parts(plant: Plant, gains: list) -> tuple[CompiledPlant, Layout, np.ndarray]:
    """``(compile_plant(plant), layout(plant, gains), gain_array(gains))``, memoised by the
    identity of ``plant`` and of every gains object."""
    key = (id(plant), *map(id, gains))
    hit = _STATIC_PARTS.get(key)
    if hit is not None:
        refs, parts = hit
        if all(r() is o for r, o in zip(refs, (plant, *gains), strict=True)):
            return parts
    parts = (compile_plant(plant), layout(plant, gains), gain_array(gains))
    try:
        refs = tuple(weakref.ref(o) for o in (plant, *gains))
    except TypeError:  # an object without weak references: not kept
        return parts
    with _STATIC_LOCK:
        while len(_STATIC_PARTS) >= _STATIC_PARTS_SIZE:
            _STATIC_PARTS.pop(next(iter(_STATIC_PARTS)))  # the oldest
        _STATIC_PARTS[key] = (refs, parts)
    return parts


@gc_paused()  # the programs of a large plant: many small acyclic objects
def prepare(plant: Plant, gains: list, u_max: np.ndarray | None = None) -> Prepared:
    """Compile ``plant`` and pack it with ``gains``; ``u_max`` (N,) saturates the plant input.

    The system record's scratch (the evaluator's stack, the sampled hold, the sensitivity
    overrides) is new on every call; its read-only parts may be shared (:func:`_static_parts`)."""
    cp, lay, cp_vector = _static_parts(plant, gains)
    umax = np.full(plant.N, np.inf) if u_max is None else np.asarray(u_max, dtype=np.float64)
    S = system_tuple(cp.psi, cp.phi, lay, cp_vector, sensitivity_overrides(plant.N), umax)
    return Prepared(cp, lay, S, np.asarray(plant.x0, dtype=np.float64))


def driver_args(opts: SolverOptions) -> tuple:
    """``(rtol, atol, max_step, bound, max_nfev, tab)`` for the compiled driver (``tab``: the
    method's tableau record, :data:`._fast.contract.TABLEAU_RECORDS`)."""
    require_method(opts.method)
    max_nfev = -1 if opts.max_nfev is None else int(opts.max_nfev)
    return (
        float(opts.rtol),
        float(opts.atol),
        float(opts.max_step),
        float(opts.divergence_bound),
        max_nfev,
        tableau_record(opts.method),
    )


@dataclass
class CompiledTrajectory(RawTrajectory):
    """A :class:`RawTrajectory` whose columns the compiled driver already named and filled.

    ``X`` holds only the stored states; ``signals`` maps every stored name (states and the
    outputs ``u{i}``, ``y{i}``, ``phi{i}``) to its column on the grid, and ``metrics`` (N, 5)
    carries the per-subsystem metrics of every subsystem, computed in compiled code while the
    grid was sampled (``ultimate_bound, settling_time, iae_x1, max_abs_u, final_Pihat``, NaN
    for "None"), so :meth:`SimulationResult.summary` works without the signals.
    """

    signals: dict[str, np.ndarray] | None = None
    metrics: np.ndarray | None = None


_OUTPUT_GROUPS = ("u", "y", "phi")
_NO_INDEX = np.empty(0, dtype=np.int64)


def select_signals(loop: ClosedLoop, signals) -> tuple[list[str], np.ndarray, dict]:
    """``(state names, state indices, {"u": idx, "y": idx, "phi": idx})`` to store.

    ``signals=None``: everything; else the named signals of the result (``x1_1``, ``u2``,
    ``Pihat3``, ...), in the order given; an unknown name is an :class:`InputError`.
    """
    names = loop.state_names()
    N = loop.plant.N
    if signals is None:
        full = np.arange(len(names), dtype=np.int64)
        out = {g: np.arange(N, dtype=np.int64) for g in _OUTPUT_GROUPS}
        return names, full, out
    if isinstance(signals, str):
        signals = [s for s in signals.split(",") if s.strip()]
    index = {name: k for k, name in enumerate(names)}
    states: list[int] = []
    out: dict[str, list[int]] = {g: [] for g in _OUTPUT_GROUPS}
    seen = set()
    for raw_name in signals:
        name = str(raw_name).strip()
        if name in seen:
            continue
        seen.add(name)
        if name in index:
            states.append(index[name])
            continue
        group = name.rstrip("0123456789")
        digits = name[len(group) :]
        if group in out and digits.isdigit() and 1 <= int(digits) <= N and digits[0] != "0":
            out[group].append(int(digits) - 1)
            continue
        raise InputError(
            f"signals: no signal {name!r} in this closed loop (N = {N}); names look like "
            f"x1_1, xhat1_2, nubar1_2, Pihat1, u1, y1, phi1 (1-based, up to subsystem {N})"
        )
    return (
        [names[k] for k in states],
        np.asarray(states, dtype=np.int64),
        {g: np.asarray(v, dtype=np.int64) for g, v in out.items()},
    )


def new_record_for(mod, t_grid: np.ndarray, store: np.ndarray, out_idx: dict, N: int) -> tuple:
    """The driver's output record for the states ``store`` and outputs ``out_idx`` of
    :func:`select_signals` on ``t_grid``, with the metrics of every subsystem."""
    from .result import ULTIMATE_WINDOW

    return mod.new_record(
        t_grid.size,
        store.size,
        store,
        out_idx["u"],
        out_idx["y"],
        out_idx["phi"],
        N,
        mod._window_rows(t_grid, ULTIMATE_WINDOW),
    )


def run_stats(opts: SolverOptions, C: np.ndarray, status: str, wall: float) -> dict:
    """``result.stats`` of a compiled run from its carry ``C`` (the counters of the contract;
    LSODA also reports its Jacobians and its switches between Adams and BDF)."""
    from ._fast.multistep import MULTISTEP_METHODS

    extra = {}
    if opts.method in MULTISTEP_METHODS and C.size > L_NSWITCH:
        extra = {"jacobians": int(C[L_NJE]), "switches": int(C[L_NSWITCH])}
    return {
        "backend": "compiled",
        "method": opts.method,
        "rtol": opts.rtol,
        "atol": opts.atol,
        "max_step": opts.max_step,
        **carry_counters(C),
        "status": status,
        "wall_s": wall,
        **extra,
    }


def integrate_compiled(
    loop: ClosedLoop,
    t_grid: np.ndarray,
    opts: SolverOptions,
    *,
    signals=None,
    progress=None,
    check_start=None,
) -> CompiledTrajectory:
    """Integrate ``loop`` on ``t_grid`` with the compiled driver.

    Same contract as :func:`~resilient_dsc.sim.reference.integrate_reference` (the states on
    the grid, cut at a failure with the failure state appended, ``status`` in ``ok /
    diverged / nonfinite / failed``, ``failure`` naming the state index, time, value and
    cause), plus the outputs u_i, y_i, phi_i and the per-subsystem metrics recorded by the
    driver (see :class:`CompiledTrajectory`).

    ``check_start(X0)``: called with the closed-loop X(0) before the run (it may raise).
    ``signals``: names to store (None: all). ``progress(t, t_end, nfev)``: called between
    calls of the driver on pieces of the horizon (the run is split only when it is given;
    the steps are exactly those of one call).
    """
    from .result import SETTLING_THRESHOLD, ULTIMATE_WINDOW

    args = driver_args(opts)
    gains = [c.gains for c in loop.controllers]
    prep = prepare(loop.plant, gains)
    if prep.layout.n_states != loop.n_states:
        raise RuntimeError("compiled layout disagrees with ClosedLoop (report this bug)")
    check_dense_size(opts.method, loop.n_states)
    t_grid = np.ascontiguousarray(t_grid, dtype=np.float64)
    names, store, out_idx = select_signals(loop, signals)
    mod = prep.plant.module
    threads = parallel_threads(loop.n_states)
    # the one method dispatch: the stepper's step loop, for a whole run and a run in pieces
    integrate_carry = driver_entry(mod, opts.method, "integrate_carry", threads > 1)
    fresh = not integrate_carry.overloads  # (``.signatures`` builds a list: ~60 us)
    N = loop.plant.N
    X0 = mod.initial_state(prep.S, prep.x0, t_grid[0])
    if check_start is not None:
        check_start(X0)
    start = time.perf_counter()
    rec = new_record_for(mod, t_grid, store, out_idx, N)
    band = SETTLING_THRESHOLD
    C, Y, F = driver_entry(mod, opts.method, "new_carry")(X0, prep.S, args[-1])
    if progress is None:
        integrate_carry(prep.S, t_grid, rec, C, Y, F, math.inf, *args, band)
    else:
        _run_in_pieces(integrate_carry, prep, t_grid, rec, (C, Y, F), args, band, progress)
    wall = time.perf_counter() - start
    code = int(C[C_STATUS])
    rows = int(C[C_ROWS])
    metrics = np.empty((N, METRICS_SIZE))
    mod.finish_metrics(rec, rows, code == ST_OK, Y, prep.layout.sysint, ULTIMATE_WINDOW, metrics)
    status = STATUS_CODES[code][0]
    stats = {**run_stats(opts, C, status, wall), "first_call_in_process": fresh}
    stats["threads"] = threads
    failure = failure_dict(code, C[C_FIDX], C[C_FTIME], C[C_FVAL], opts)
    T, Xs, U, Yo, PHo = rec.T, rec.Xs, rec.U, rec.Yo, rec.PHo
    # one transpose per block (rows of the copy are contiguous columns), not a strided copy
    # per signal: 2 x 10^4 columns of a ring cost one pass over memory
    Xt = Xs[:rows].T.copy()
    cols: dict[str, np.ndarray] = dict(zip(names, Xt, strict=True))
    for group, arr in zip(_OUTPUT_GROUPS, (U, Yo, PHo), strict=True):
        At = arr[:rows].T.copy()
        for m, i in enumerate(out_idx[group].tolist()):
            cols[f"{group}{i + 1}"] = At[m]
    return CompiledTrajectory(
        T[:rows].copy(), Xt.T, status, failure, stats, signals=cols, metrics=metrics
    )


def run_batch(
    prep: Prepared,
    opts: SolverOptions,
    x0s: np.ndarray,
    CPs: np.ndarray,
    PHs: np.ndarray,
    t_grid: np.ndarray,
    workers: int,
    done: Callable[[int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Runs ``r = 0..R-1`` of ``prep``'s loop: plant x0 ``x0s[r]``, gains ``CPs[r]``,
    sensitivity overrides ``PHs[r]`` (N, 4); metrics only, no trajectory. Returns
    ``(metrics (R, N, METRICS_SIZE), info (R, BATCH_INFO_SIZE))`` (columns ``BI_*``).

    Each run is one whole run of the engine, through the entry points :func:`integrate_compiled`
    calls (a batch compiles nothing of its own); ``workers`` threads take the runs one at a
    time as they free up (a slow run holds one thread, not a block of runs), the engine
    releasing the GIL. ``done(k)``: called after each finished run with the count so far. A
    failing run (or an interrupt) stops the threads taking new runs and is raised."""
    from .result import SETTLING_THRESHOLD, ULTIMATE_WINDOW

    args = driver_args(opts)
    check_dense_size(opts.method, prep.layout.n_states)
    mod = prep.plant.module
    integrate_carry = driver_entry(mod, opts.method, "integrate_carry")
    new_carry = driver_entry(mod, opts.method, "new_carry")
    t_grid = np.ascontiguousarray(t_grid, dtype=np.float64)
    R, S, si = x0s.shape[0], prep.S, prep.layout.sysint
    N = si.shape[0]
    metrics = np.empty((R, N, METRICS_SIZE))
    info = np.empty((R, BATCH_INFO_SIZE))
    ring = mod._window_rows(t_grid, ULTIMATE_WINDOW)
    none = np.empty(0, dtype=np.int64)

    def one(r: int) -> None:
        stack = np.empty_like(S.stack)  # each run evaluates the plant on its own stack
        Sr = S._replace(controller_params=CPs[r], phi_overrides=PHs[r], stack=stack)
        rec = mod.new_record(t_grid.size, 0, none, none, none, none, N, ring)
        C, Y, F = new_carry(mod.initial_state(Sr, x0s[r], t_grid[0]), Sr, args[-1])
        integrate_carry(Sr, t_grid, rec, C, Y, F, math.inf, *args, SETTLING_THRESHOLD)
        code = int(C[C_STATUS])
        mod.finish_metrics(rec, int(C[C_ROWS]), code == ST_OK, Y, si, ULTIMATE_WINDOW, metrics[r])
        batch_info_row(C, info[r])

    runs = itertools.count()  # the next run to take (next() is atomic under the GIL)
    stop = threading.Event()
    finished = itertools.count(1)

    def thread() -> None:
        while not stop.is_set():
            r = next(runs)
            if r >= R:
                return
            try:
                one(r)
            except BaseException:
                stop.set()
                raise
            k = next(finished)
            if done is not None:
                done(k)

    threads = max(1, min(workers, R))
    with ThreadPoolExecutor(max_workers=threads) as pool:
        futures = [pool.submit(thread) for _ in range(threads)]
        try:
            for f in futures:
                f.result()
        except BaseException:
            stop.set()
            raise
    return metrics, info


def _run_in_pieces(integrate_carry, prep: Prepared, t_grid, rec, carry, args, band, progress):
    """The driver called on pieces of the horizon, ~0.1 s of work each, with ``progress``
    after every piece; the carry (state, step size, FSAL derivative) makes it one run."""
    C, Y, F = carry
    t0, t_end = float(t_grid[0]), float(t_grid[-1])
    piece = (t_end - t0) / 1000.0
    t_stop = t0
    while True:
        t_stop = min(t_end, t_stop + piece)
        began = time.perf_counter()
        integrate_carry(prep.S, t_grid, rec, C, Y, F, t_stop, *args, band)
        spent = time.perf_counter() - began
        progress(float(C[C_T]), t_end, int(C[C_NFEV]))
        if C[C_STATUS] != ST_OK or C[C_T] >= t_end:
            return
        # aim at ~0.1 s per piece; grow at most 4x at a time
        piece *= min(4.0, 0.1 / spent) if spent > 0 else 4.0
        piece = max(piece, (t_end - t0) * 1e-6)


__all__ = [
    "COMPILED_METHODS",
    "CompiledTrajectory",
    "compile_plant",
    "integrate_compiled",
    "run_batch",
]
