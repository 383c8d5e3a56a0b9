"""The continuous closed loop with a plant FMU, on the reference integrators.

:func:`~resilient_dsc.sim.simulate.simulate_loop` sends a scenario with a ``[plant]`` table
here: a Model Exchange instance of the FMU (:mod:`resilient_dsc.fmuplant`), the local
controllers around it (:class:`~resilient_dsc.fmuplant.loop.FmuClosedLoop`), and the SciPy
method classes of :func:`~resilient_dsc.sim.reference.integrate_reference` integrating the FMU's
derivatives and the controllers' states together. Every run instantiates its own FMU
instance. An FMI call that fails ends the run as ``failed`` with the FMU's own log message
(the trajectory kept up to the failure); it never raises.

The result has the signals of an expression-plant run (``u{i}``, ``y{i}``, ``phi{i}``, the
controller states, ``x{i}_1`` = the FMU output that is x_{i,1}) and the FMU's continuous states
under their own names.
"""

from __future__ import annotations

import math

import numpy as np

from ..control import make_controller
from ..errors import InputError
from ..fmuplant.instance import FmuError, FmuInstance
from ..fmuplant.loop import FmuClosedLoop
from ..fmuplant.spec import scaled_start
from .options import SolverOptions
from .reference import RawTrajectory, failure_record, integrate_reference
from .result import SimulationResult

#: methods an FMU run integrates with (the reference path's, ROS34PW2 is compiled-only)
FMU_METHODS = ("RK23", "RK45", "DOP853", "Radau", "BDF", "LSODA")


def start_values(scenario) -> tuple[tuple[str, float, int], ...]:
    """The ``[plant.start]`` values of ``scenario`` after an ``x0_scale`` variation.

    An FMU scenario's subsystems carry ``x0 = (s, ..., s)`` with ``s = 1`` as loaded; the
    sweep, tuning and batch ``x0_scale`` axes multiply it, and the start values follow.
    """
    spec = scenario.plant_fmu
    values = {float(v) for s in scenario.subsystems for v in s.model.x0}
    if len(values) != 1 or not all(math.isfinite(v) for v in values):
        raise InputError(
            f"{scenario.source}: x0: the initial state of an FMU plant is its [plant.start] "
            "values; only x0_scale (one factor for all of them) applies, not per-state x0"
        )
    (scale,) = values
    if scale != 1.0 and not spec.start:
        raise InputError(
            f"{scenario.source}: x0_scale: an FMU plant's x0_scale multiplies its [plant.start] "
            "values and there are none: list the initial-state variables in [plant.start]"
        )
    return spec.start if scale == 1.0 else scaled_start(spec, scale)


def run_fmu_loop(
    scenario,
    gains,
    t_grid: np.ndarray,
    opts: SolverOptions,
    assemble,
    *,
    info: dict | None = None,
    health=None,
    u_max=None,
    progress=None,
    compiled: bool = False,
) -> SimulationResult:
    """One continuous-time run of ``scenario`` (its plant an FMU) with ``gains``.

    ``assemble``: :func:`~resilient_dsc.sim.simulate.assemble_result` (passed in: this module
    sits below ``simulate``). ``health``/``u_max``: per-subsystem sensor-fault and saturation
    hooks of the real loop's continuous devices (then ``ucmd{i}`` is recorded too).
    ``compiled``: with RK45 and no sensor faults, the whole run in one compiled call
    (:mod:`.fmu_fast`: SciPy's RK45 ported, the laws and the FMI calls from compiled code);
    otherwise, and always with other methods, SciPy driving :meth:`FmuClosedLoop.rhs`.
    """
    spec = scenario.plant_fmu
    if spec.interface != "model_exchange":
        raise InputError(
            f"{scenario.source}: plant.interface: a co_simulation plant runs in the sampled "
            'loop only: give sample_period (or use interface = "model_exchange")'
        )
    if opts.method not in FMU_METHODS:
        raise InputError(
            f"{scenario.source}: method: {opts.method} runs on the compiled backend only; an FMU "
            f"plant runs {', '.join(FMU_METHODS)}"
        )
    info = dict(info or {})
    info["plant"] = f"FMU {spec.name} (model exchange)"
    controllers = [make_controller(g) for g in gains]
    t0 = float(t_grid[0])
    failed: list[FmuError] = []
    try:
        fmu = FmuInstance(spec, start_values(scenario), t0, tolerance=opts.rtol)
    except FmuError as exc:
        return _failed_at_start(scenario, controllers, t0, str(exc), info, assemble)
    try:
        loop = FmuClosedLoop(
            fmu,
            controllers,
            [s.model.sensitivity for s in scenario.subsystems],
            scenario.orders,
            health=health,
            u_max=u_max,
        )
        try:
            X0 = loop.initial_state(t0)
        except FmuError as exc:
            return _failed_at_start(scenario, controllers, t0, str(exc), info, assemble)

        inner, signals_at = loop.rhs, loop.signals_at

        def rhs(t, X):
            try:
                return inner(t, X)
            except FmuError as exc:
                failed.append(exc)
                raise

        if compiled and health is None and opts.method == "RK45":
            raw = _whole_run_compiled(loop, scenario, t_grid, opts)
        else:
            raw = integrate_reference(rhs, X0, t_grid, opts, progress=progress)
        if failed:  # the FMU's own message, status failed (not a math error of ours)
            raw.status = raw.stats["status"] = "failed"
            raw.failure = failure_record(None, raw.failure["time"], None, str(failed[-1]))
        raw.stats["plant"] = "fmu"
        whole = raw.stats.get("backend") == "compiled"
        raw.stats["rhs"] = (
            "compiled: RK45, laws and FMI calls in one Numba call" if whole else "python"
        )
        K, N = raw.t.size, len(controllers)
        rec = {k: np.full((K, N), np.nan) for k in ("u", "ucmd", "y", "phi", "x1")}
        if getattr(raw, "recorded", None) is not None:
            rec, K = raw.recorded, 0  # recorded by the compiled run
        for r in range(K):
            try:
                values = signals_at(float(raw.t[r]), raw.X[r])
            except (FmuError, ArithmeticError, ValueError):
                continue  # the failure row: the FMU cannot evaluate it
            for key, v in zip(("u", "ucmd", "y", "phi", "x1"), values, strict=True):
                rec[key][r] = v
    finally:
        fmu.close()
    outputs = {k: rec[k] for k in ("u", "y", "phi")}
    if health is not None or u_max is not None:
        outputs["ucmd"] = rec["ucmd"]
    result = assemble(scenario, loop, raw, info, outputs=outputs)
    for i in range(N):
        result.signals.setdefault(f"x{i + 1}_1", rec["x1"][:, i].copy())
    return result


def _whole_run_compiled(loop, scenario, t_grid, opts) -> RawTrajectory:
    """RK45 run of :func:`.fmu_fast.run_compiled` (one compiled call) as a trajectory."""
    import time

    from ..fmuplant.instance import STATUS
    from . import fmu_fast as ff

    start = time.perf_counter()
    exprs = [s.model.sensitivity for s in scenario.subsystems]
    status, detail, nfev, steps, t, X, t_last, y_last, signals = ff.run_compiled(
        loop, exprs, t_grid, opts
    )
    failure, name = None, "ok"
    bound = f"|value| exceeded the divergence bound {opts.divergence_bound:g}"
    if status == ff.DIVERGED:
        name, failure = "diverged", failure_record(detail, t_last, float(y_last[detail]), bound)
    elif status == ff.NONFINITE:
        name = "nonfinite"
        failure = failure_record(detail, t_last, None, "the state or its derivative became NaN")
    elif status == ff.FAILED:
        name, failure = "failed", failure_record(None, t_last, None, "step size too small")
    elif status == ff.BUDGET:
        cause = f"more than max_nfev = {opts.max_nfev} right-hand-side calls"
        name, failure = "failed", failure_record(None, t_last, None, cause)
    elif status == ff.FMI:
        call = ff.CALLS.get(detail // 10, "an FMI call")
        text = loop.fmu._text(call, f"returned {STATUS.get(detail % 10, detail % 10)}")
        name, failure = "failed", failure_record(None, t_last, None, text)
    if failure is not None and t_last > t[-1]:
        t = np.append(t, t_last)
        X = np.vstack([X, y_last])
    stats = {
        "backend": "compiled",
        "method": "RK45",
        "rtol": opts.rtol,
        "atol": opts.atol,
        "max_step": opts.max_step,
        "nfev": int(nfev),
        "steps": int(steps),
        "status": name,
        "wall_s": time.perf_counter() - start,
    }
    raw = RawTrajectory(np.asarray(t, float), np.asarray(X, float), name, failure, stats)
    raw.recorded = signals(raw.t, raw.X)
    return raw


def _failed_at_start(scenario, controllers, t0, message, info, assemble) -> SimulationResult:
    """The result of a run whose FMU failed to instantiate or initialise."""
    from ..fmuplant.loop import FmuPlantView

    class _Loop:  # the few attributes assemble_result reads
        def __init__(self):
            self.controllers = controllers
            self.plant = FmuPlantView(len(controllers), scenario.orders, 0, ())

        def state_names(self):
            names = []
            for i, c in enumerate(controllers, 1):
                names += c.state_names(i)
            return names

        def subsystem_of(self, index):
            return None

    loop = _Loop()
    n = len(loop.state_names())
    raw = RawTrajectory(
        np.array([t0]),
        np.full((1, n), np.nan),
        "failed",
        failure_record(None, t0, None, message),
        {"backend": "reference", "plant": "fmu", "nfev": 0, "steps": 0, "status": "failed"},
    )
    N = len(controllers)
    nan = np.full((1, N), np.nan)
    result = assemble(scenario, loop, raw, info, outputs={"u": nan, "y": nan, "phi": nan})
    for i in range(N):
        result.signals.setdefault(f"x{i + 1}_1", np.full(1, np.nan))
    return result
