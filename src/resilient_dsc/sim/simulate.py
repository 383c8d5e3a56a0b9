"""``simulate``: scenario in, :class:`SimulationResult` out."""

from __future__ import annotations

import importlib.util
from dataclasses import replace
from functools import lru_cache, partial
from pathlib import Path

import numpy as np

from .._gcpause import gc_paused
from ..control import DominationGains, Gains, ProposedGains, make_controller
from ..errors import InputError
from ..integrators import REGISTRY, driver_entry
from ..scenarios import Scenario, load_scenario
from ..scenarios.schema import ScenarioError
from .choice import PathChoice, choose_method, explicit_choice, fallback
from .choice import fast_filter_rate as fast_filter_rate  # re-exported
from .closed_loop import ClosedLoop
from .fmu_path import run_fmu_loop
from .gain_rule import L_GRID, smallest_stabilising_L
from .options import SolverOptions
from .options import solver_options as _options
from .reference import RawTrajectory, integrate_reference
from .result import STATUS_MESSAGES, SimulationResult

BACKENDS = ("reference", "compiled")


def resolve_gains(scenario: Scenario, controller: str | None) -> list[Gains]:
    """Per-subsystem gains after the ``controller`` override (docs/method.md §6).

    ``proposed``/``nonadaptive`` need the subsystem's proposed gains (``nonadaptive`` sets
    rho = 0, Pihat = 0); ``domination`` keeps a subsystem's own domination gains or builds the
    defaults, with ``L`` from the gain rule where it is not given.
    """
    out: list[Gains] = []
    for i, s in enumerate(scenario.subsystems, 1):
        g = s.controller
        if controller is None:
            out.append(g)
        elif controller in ("proposed", "nonadaptive"):
            if not isinstance(g, ProposedGains):
                raise InputError(
                    f"{scenario.source}: controller: --controller {controller}: subsystem {i} "
                    "has domination gains only; give it a proposed controller table "
                    "(D, b, alpha, ...) in the scenario"
                )
            out.append(replace(g, adaptive=controller == "proposed"))
        elif controller == "domination":
            out.append(g if isinstance(g, DominationGains) else DominationGains(n=g.n))
        else:
            raise InputError(
                f"controller must be proposed, nonadaptive or domination, got {controller!r}"
            )
    if any(isinstance(g, DominationGains) and g.L is None for g in out):
        L = choose_domination_L(scenario.with_gains(out))
        out = [
            replace(g, L=L) if isinstance(g, DominationGains) and g.L is None else g for g in out
        ]
    return out


@lru_cache(maxsize=64)
def choose_domination_L(scenario: Scenario, grid: tuple[float, ...] = L_GRID) -> float:
    """Smallest L on ``grid`` that stabilises the nominal (phi = 1) domination loop
    (docs/method.md §6: :func:`.gain_rule.smallest_stabilising_L` on the reference path)."""
    return smallest_stabilising_L(scenario, simulate_loop, grid)


def simulate_loop(
    scenario: Scenario | str | Path,
    *,
    controller: str | None = None,
    horizon: float | None = None,
    output_step: float | None = None,
    backend: str | None = None,
    method: str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    max_step: float | None = None,
    divergence_bound: float | None = None,
    max_nfev: int | None = None,
    signals: list[str] | None = None,
    progress=None,
) -> SimulationResult:
    """The continuous-time closed loop of ``scenario`` (controllers in continuous time, ideal
    devices): :func:`resilient_dsc.simulate` without the real loop; same parameters."""
    if not isinstance(scenario, Scenario):
        scenario = cached_scenario(scenario)
    if backend is not None and backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    require_ideal(scenario)
    t_grid, opts = run_settings(
        scenario,
        horizon,
        output_step,
        method=method,
        rtol=rtol,
        atol=atol,
        max_step=max_step,
        divergence_bound=divergence_bound,
        max_nfev=max_nfev,
    )
    return run_loop(
        scenario,
        t_grid,
        opts,
        method_given=method is not None,
        controller=controller,
        backend=backend,
        signals=signals,
        progress=progress,
    )


def run_loop(
    scenario: Scenario,
    t_grid: np.ndarray,
    opts: SolverOptions,
    *,
    method_given: bool,
    controller: str | None = None,
    backend: str | None = None,
    signals: list[str] | None = None,
    progress=None,
) -> SimulationResult:
    """:func:`simulate_loop` on the grid ``t_grid`` with the settings ``opts`` (the one
    options value); ``method_given``: ``opts.method`` was named by the caller (else, with
    ``backend`` unset, the automatic choice takes the method)."""
    with gc_paused():  # one controller per subsystem (and gains, names) for large loops
        gains = resolve_gains(scenario, controller)
    if scenario.plant_fmu is not None:  # a plant FMU: sim/fmu_path.py (reference integrators)
        return _fmu_loop(
            scenario, gains, t_grid, opts, not method_given, signals, progress, backend
        )
    with gc_paused():
        loop = ClosedLoop(scenario.plant, [make_controller(g) for g in gains])
    choice = None
    if backend is None:
        choice = choose_path(scenario, loop, opts, t_grid, method_given=method_given)
        backend = choice.backend
        if choice.method != opts.method:
            opts = replace(opts, method=choice.method)
    check_start = partial(_require_finite_start, scenario, loop)
    if backend == "compiled":
        from .progress import reporter

        with reporter(progress) as report:
            raw = _compiled_backend()(
                loop, t_grid, opts, signals=signals, progress=report, check_start=check_start
            )
    else:
        X0 = loop.initial_state(float(t_grid[0]))
        check_start(X0)
        if signals is not None:
            raise InputError("signals: selecting signals needs backend='compiled'")
        from .progress import reporter

        with reporter(progress) as report:
            raw = integrate_reference(
                loop.rhs,
                X0,
                t_grid,
                opts,
                locate=loop.locate_error,
                progress=report,
            )
    if choice is not None:
        raw.stats["choice"] = choice.reason
        if choice.note is not None:
            raw.stats["note"] = choice.note
    info = {}
    Ls = [g.L for g in gains if isinstance(g, DominationGains)]
    if Ls:
        info["domination_L"] = [g.L if isinstance(g, DominationGains) else None for g in gains]
    return assemble_result(scenario, loop, raw, info)


def require_ideal(scenario: Scenario) -> None:
    """Refuse a scenario with real-loop devices (they run through ``resilient_dsc.simulate``)."""
    if dict(scenario.options).get("realloop") is not None:
        raise InputError(
            f"{scenario.source}: the scenario has real-loop devices (sample_period, sensor, "
            "actuator or fault tables): run it with resilient_dsc.simulate"
        )


def _fmu_loop(scenario, gains, t_grid, opts, auto, signals, progress, backend) -> SimulationResult:
    """A run of a scenario whose plant is an FMU (:func:`.fmu_path.run_fmu_loop`); with no
    method named, the explicit pair of the automatic choice for ``opts.rtol``; the compiled
    right-hand side (:mod:`.fmu_fast`) unless ``backend="reference"`` or Numba is missing."""
    why = "as given"
    if auto:
        opts = replace(opts, method=explicit_choice(opts))
        why = f"auto: FMU plant on the reference integrators, {opts.method} for rtol {opts.rtol:g}"
    from .progress import reporter

    with reporter(progress) as report:
        result = run_fmu_loop(
            scenario,
            gains,
            t_grid,
            opts,
            assemble_result,
            progress=report,
            compiled=backend != "reference" and numba_available(),
        )
    result.stats["choice"] = why
    if signals is not None:  # summary() needs the full per-subsystem signals: all are kept
        result.stats["note"] = "signals: an FMU-plant run stores every signal"
    return result


def _require_finite_start(scenario: Scenario, loop: ClosedLoop, X0: np.ndarray) -> None:
    """An :class:`InputError` naming the subsystem and signal when X(0) is not finite (a
    controller initialised from y_i(0) with gains that overflow, or an overflowing x0)."""
    bad = np.flatnonzero(~np.isfinite(X0))
    if bad.size == 0:
        return
    k = int(bad[0])
    i = loop.subsystem_of(k)
    name = loop.state_names()[k]
    plant_state = k < loop.plant.n_states
    raise ScenarioError(
        scenario.source,
        f"subsystems[{i}].{'x0' if plant_state else 'controller'}",
        f"{name}(0) = {X0[k]!r}: the initial state is not finite"
        + ("" if plant_state else " (the controller starts from y_i(0) and its gains)")
        + "; choose smaller values",
    )


def numba_available() -> bool:
    """Whether the compiled backend can run here (Numba importable)."""
    return importlib.util.find_spec("numba") is not None


#: with the engine's entry point not yet compiled on this machine (once, for every plant), the
#: automatic choice runs loops up to this many states on the reference path (the first
#: compiled run of Example 2 from an empty cache takes ~57 s on a quiet 2-core machine,
#: docs/performance.md, against ~1-2 s for a reference run at rtol 1e-6); larger loops compile
COLD_MAX_STATES = 200


def compiled_cached(loop: ClosedLoop, method: str) -> bool:
    """Whether the compiled entry point of ``loop`` and ``method`` is already compiled in this
    process or in Numba's disk cache (so a run costs no compile)."""
    from .compiled import compile_plant

    mod = compile_plant(loop.plant).module
    entry = driver_entry(mod, method, "integrate_carry")
    if entry.overloads:
        return True
    folder = Path(mod.__file__).parent / "__pycache__"
    stem = Path(mod.__file__).stem
    return any(folder.glob(f"{stem}.{entry.__name__}-*.nbi"))


def _cached_or_false(loop: ClosedLoop, method: str) -> bool:
    """:func:`compiled_cached`, False when the cache cannot be read or written."""
    try:
        return compiled_cached(loop, method)
    except OSError:
        return False


def choose_path(
    scenario: Scenario,
    loop: ClosedLoop,
    opts: SolverOptions,
    t_grid: np.ndarray,
    *,
    method_given: bool = False,
) -> PathChoice:
    """The automatic choice of ``simulate(backend=None)``, measured on this project's
    examples (docs/performance.md).

    Backend: compiled when Numba is importable, the compiled path runs the method and its
    code for this scenario's expression shapes is compiled already (in this process or in
    the disk cache, :func:`compiled_cached`; the cache is shared by every later process,
    gain, initial state and tolerance) or the loop has more than 200 states; otherwise the
    reference path, with a ``note`` saying why. Measured here (docs/performance.md): the first
    compiled run of Example 2 from an empty cache takes ~57 s on a quiet 2-core machine, a
    reference run at rtol 1e-6 ~1-2 s, so a
    small cold loop runs once on the reference path rather than wait; a warm process loads
    the cached code in ~1 s and then runs in milliseconds.

    Method, when the call names none (the scenario's ``[solver]`` method is its reproduction
    setting for the reference path, used when ``backend`` is given): the explicit pair RK45
    (DOP853 for ``rtol < 1e-8``), unless the loop is so stiff that an explicit pair would be
    step-limited by stability, ``T * lambda_fast / 3.3 > 2000`` steps with
    ``lambda_fast = max 1/kappa`` (:func:`fast_filter_rate`) and at most 64 states: then the
    Rosenbrock-W method ROS34PW2. On Example 2 (1/kappa = 100, T = 20 s: ~600 such steps)
    the explicit pair is as fast at equal accuracy, since its steps are set by accuracy for
    the first ~8 s, where ROS34PW2 (order 3) needs as many; with 1/kappa = 1000 ROS34PW2 is
    ~2.4x faster. A stiff plant (psi) is not detected: name the method for it. The rule and
    its numbers live in :mod:`.choice`; the methods' backends in the registry
    (:mod:`resilient_dsc.integrators`).
    """
    named = method_given
    if named:
        method, why = opts.method, "as given"
    else:
        method, why = choose_method(loop, opts, t_grid)
    note = None
    if not numba_available():
        note = "reference backend: Numba is not installed (pip install 'resilient-dsc[fast]')"
    elif not REGISTRY[method].compiled:
        note = f"reference backend: the compiled backend does not run {method}"
    elif loop.n_states <= COLD_MAX_STATES and not _cached_or_false(loop, method):
        note = (
            f"reference backend: the compiled engine's {method} is not cached yet on this machine "
            "(compiled once for every plant, in about a minute: run once with "
            "backend='compiled', or resilient_dsc.warm_engine() for every entry point)"
        )
    stand_in = fallback(method, opts) if note is not None else None
    if stand_in is not None:
        if named:  # asked for by name: the compiled backend's own error says what is missing
            note = None
        else:
            method, why = stand_in
    backend = "reference" if note is not None else "compiled"
    return PathChoice(backend, method, f"auto: {backend} backend, {method}: {why}", note)


def cached_scenario(name_or_path: str | Path) -> Scenario:
    """:func:`load_scenario`, memoised (Scenario objects are immutable): by name for shipped
    scenarios, by (resolved path, mtime, size) for files; ``ring:N`` is built every time."""
    key = str(name_or_path)
    if key.startswith("ring:"):
        return load_scenario(key)
    path = Path(key)
    if path.is_file():
        st = path.stat()
        return _cached_load(key, (str(path.resolve()), st.st_mtime_ns, st.st_size))
    return _cached_load(key, None)


@lru_cache(maxsize=16)
def _cached_load(key: str, stamp) -> Scenario:
    return load_scenario(key)


def _compiled_backend():
    """``integrate_compiled(loop, t_grid, opts) -> RawTrajectory`` of the compiled path."""
    try:
        from .compiled import integrate_compiled
    except ImportError as exc:
        raise InputError(
            f"backend: 'compiled' needs Numba ({exc}); install it with "
            "pip install 'resilient-dsc[fast]' or use backend='reference'"
        ) from None
    return integrate_compiled


def run_settings(
    scenario: Scenario, horizon: float | None, output_step: float | None, **solver
) -> tuple[np.ndarray, SolverOptions]:
    """The output grid (horizon, step overridden or the scenario's) and integrator options."""
    T = scenario.horizon if horizon is None else float(horizon)
    h = scenario.output_step if output_step is None else float(output_step)
    if not T > 0:
        raise ValueError(f"horizon must be > 0, got {T}")
    if not 0 < h <= T:
        raise ValueError(f"output_step must be in (0, horizon], got {h}")
    return output_grid(T, h), solver_options(scenario, **solver)


def solver_options(scenario: Scenario, **given) -> SolverOptions:
    """Integrator settings: explicit arguments, else the scenario's ``[solver]``, else defaults."""
    return _options(scenario.solver, **given)


def output_grid(T: float, h: float) -> np.ndarray:
    """``0, h, 2h, ..., T`` (T included even when not a multiple of h); a new array."""
    return _grid(float(T), float(h)).copy()


@lru_cache(maxsize=32)
def _grid(T: float, h: float) -> np.ndarray:
    """:func:`output_grid`, kept (never handed out: callers get a copy)."""
    k = int(np.floor(T / h + 1e-9))
    grid = np.round(np.arange(k + 1) * h, 12)
    if T - grid[-1] > 1e-9 * max(1.0, T):
        grid = np.append(grid, T)
    return grid


@gc_paused()  # the named columns of a large loop
def assemble_result(
    scenario: Scenario,
    loop: ClosedLoop,
    raw: RawTrajectory,
    info: dict,
    outputs: dict[str, np.ndarray] | None = None,
) -> SimulationResult:
    """Name the sampled states, add the per-subsystem signals, and word the outcome.

    ``outputs`` maps signal groups (``"u"``, ``"y"``, ``"phi"``, ...) to arrays of shape
    (K, N) already on the grid (e.g. the held values of a sampled-data run); without it u, y
    and phi are recomputed from the states with :meth:`ClosedLoop.outputs`.
    """
    names = loop.state_names()
    K, N = raw.t.size, loop.plant.N
    signals = getattr(raw, "signals", None)  # compiled: columns named and filled by the driver
    if signals is not None:
        outputs = {}
    else:
        signals = {name: raw.X[:, k].copy() for k, name in enumerate(names)}
    if outputs is None:
        U, Y, PHI = np.empty((K, N)), np.empty((K, N)), np.empty((K, N))
        for r in range(K):
            U[r], Y[r], PHI[r] = loop.outputs(float(raw.t[r]), raw.X[r])
        outputs = {"u": U, "y": Y, "phi": PHI}
    for group, values in outputs.items():
        for i in range(N):
            signals[f"{group}{i + 1}"] = np.array(values[:, i], dtype=float)
    failure = None
    message = STATUS_MESSAGES[raw.status]
    if raw.failure is not None:
        f = dict(raw.failure)
        idx = f.pop("index")
        sub = loop.subsystem_of(idx) if idx is not None else None
        sig = names[idx] if idx is not None else None
        failure = {"subsystem": sub, "signal": sig, **f}
        where = f"subsystem {sub}, signal {sig}" if sub is not None else "the integrator"
        value = f" = {f['value']:.4g}" if f.get("value") is not None else ""
        message = f"{raw.status}: {where}{value} at t = {f['time']:.6g} s: {f['cause']}"
    return SimulationResult(
        scenario=scenario.name,
        controllers=tuple(c.kind for c in loop.controllers),
        orders=loop.plant.orders,
        t=raw.t.copy(),
        signals=signals,
        status=raw.status,
        message=message,
        stats=raw.stats,
        info=info,
        failure=failure,
        metrics=_metrics_rows(raw, loop),
    )


def _metrics_rows(raw: RawTrajectory, loop: ClosedLoop):
    """The compiled driver's per-subsystem metrics as summary() rows (None elsewhere)."""
    values = getattr(raw, "metrics", None)
    if values is None:
        return None
    from .result import metrics_rows

    kinds = [c.kind for c in loop.controllers]
    adaptive = [isinstance(c.gains, ProposedGains) for c in loop.controllers]
    return metrics_rows(values, kinds, adaptive)
