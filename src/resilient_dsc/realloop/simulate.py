"""``simulate_realloop``: a scenario with sample period, sensors, actuators or faults.

:func:`resilient_dsc.sim.simulate` dispatches here when the scenario (or its keywords) asks for
anything beyond the ideal continuous loop; the result is an ordinary
:class:`~resilient_dsc.sim.result.SimulationResult` with the same signals (``u{i}`` is the
*applied* input, piecewise constant for sampled data), plus ``ucmd{i}`` (commanded input) and,
for sampled data, ``ymeas{i}`` (the sample the controller read).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..control import DominationGains, make_controller
from ..errors import InputError
from ..integrators import method_names
from ..scenarios import Scenario, load_scenario
from ..sim.options import SolverOptions
from ..sim.reference import integrate_reference
from ..sim.result import SimulationResult
from ..sim.simulate import assemble_result, resolve_gains, run_settings
from .fmu_sampled import simulate_fmu_realloop
from .loop import DeviceClosedLoop, integrate_sampled
from .options import RealLoopSpec, realloop_spec

#: the explicit pairs the sampled loop integrates its hold intervals with (both backends):
#: the registry's methods with the ``sampled`` capability
EXPLICIT_METHODS = method_names("sampled")


def ideal_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` without its real-loop options (used for the domination gain rule, which
    designs for the ideal continuous loop)."""
    opts = tuple((k, v) for k, v in scenario.options if k != "realloop")
    return scenario.replace(options=opts)


def effective_spec(
    scenario: Scenario,
    *,
    sample_period: float | None = None,
    u_max: float | None = None,
    quantum: float | None = None,
    noise: Mapping[str, Any] | None = None,
) -> RealLoopSpec:
    """The scenario's :class:`RealLoopSpec` after the global overrides; errors name the field."""
    try:
        return realloop_spec(scenario).with_overrides(
            sample_period=sample_period, u_max=u_max, quantum=quantum, noise=noise
        )
    except ValueError as exc:
        raise InputError(f"{scenario.source}: {exc}") from None


def simulate_realloop(
    scenario: Scenario | str | Path,
    *,
    controller: str | None = None,
    horizon: float | None = None,
    output_step: float | None = None,
    method: str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    max_step: float | None = None,
    divergence_bound: float | None = None,
    max_nfev: int | None = None,
    sample_period: float | None = None,
    u_max: float | None = None,
    quantum: float | None = None,
    noise: Mapping[str, Any] | None = None,
    backend: str | None = None,
) -> SimulationResult:
    """Run ``scenario`` with its devices (see :mod:`resilient_dsc.realloop`).

    Arguments as :func:`resilient_dsc.sim.simulate`, plus global overrides for every
    subsystem: ``sample_period`` (s), ``u_max``, ``quantum`` and ``noise``
    (``{"std": ..., "seed": ..., "kind": "white"|"colored", "tau": ...}``; subsystem i gets
    seed ``seed + i - 1``). Noise and quantisation act at the samples, so they need a sample
    period. ``backend``: ``"reference"`` (SciPy), ``"compiled"`` (Numba, see
    :mod:`resilient_dsc.realloop.compiled`) or ``None``/``"auto"`` (compiled when it can run
    the options, else the reference with a note in ``result.info["backend_note"]``). Never
    raises on divergence: check ``result.status``.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    spec = effective_spec(
        scenario, sample_period=sample_period, u_max=u_max, quantum=quantum, noise=noise
    )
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
    return run_realloop(scenario, spec, t_grid, opts, controller=controller, backend=backend)


def run_realloop(
    scenario: Scenario,
    spec: RealLoopSpec,
    t_grid: np.ndarray,
    opts: SolverOptions,
    *,
    controller: str | None = None,
    backend: str | None = None,
) -> SimulationResult:
    """:func:`simulate_realloop` with the devices ``spec`` (:func:`effective_spec`), the grid
    ``t_grid`` and the integrator settings ``opts`` (the one options value)."""
    base = ideal_scenario(scenario)
    gains = resolve_gains(base, controller)
    controllers = [make_controller(g) for g in gains]
    info: dict[str, Any] = {
        "realloop": spec.describe(),
        "sample_period": spec.sample_period,
        "u_max": [a.u_max for a in spec.actuators],
    }
    if any(isinstance(g, DominationGains) for g in gains):
        info["domination_L"] = [g.L if isinstance(g, DominationGains) else None for g in gains]
    if spec.sample_period is None and not all(s.ideal for s in spec.sensors):
        raise InputError(
            f"{scenario.source}: sample_period: noise and quantisation act at the samples; "
            "give sample_period (or --sample-period) to use them"
        )
    if scenario.plant_fmu is not None:  # a plant FMU: realloop/fmu_sampled.py
        return simulate_fmu_realloop(scenario, gains, controllers, spec, t_grid, opts, info)
    engine, note = choose_backend(scenario, spec, backend, opts.method, float(t_grid[-1]))
    if note:
        info["backend_note"] = note
    if engine == "compiled":
        return _compiled_run(scenario, controllers, spec, t_grid, opts, info)
    if spec.sample_period is None:
        loop = DeviceClosedLoop(scenario.plant, controllers, spec)
        raw = integrate_reference(loop.rhs, loop.initial_state(), t_grid, opts)
        result = assemble_result(scenario, loop, raw, info)
        ucmd = _commanded(loop, raw.t, raw.X)
        result.signals.update({f"ucmd{i + 1}": ucmd[:, i] for i in range(loop.plant.N)})
        return result
    from ..sim.closed_loop import ClosedLoop

    loop = ClosedLoop(scenario.plant, controllers)
    raw = integrate_sampled(loop, spec, t_grid, opts)
    return _sampled_result(scenario, loop, raw, info)


def _commanded(loop: DeviceClosedLoop, t: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Commanded (unsaturated) inputs on the output grid of a continuous device run."""
    return np.array([loop.commanded(float(t[r]), X[r]) for r in range(t.size)])


def _sampled_result(scenario: Scenario, loop, raw, info: dict) -> SimulationResult:
    held = {k: raw.held[k] for k in ("u", "y", "phi", "ucmd", "ymeas")}
    return assemble_result(scenario, loop, raw, info, outputs=held)


def choose_backend(
    scenario: Scenario, spec: RealLoopSpec, backend: str | None, method: str, horizon: float
) -> tuple[str, str | None]:
    """``(engine, note)``: ``"compiled"`` or ``"reference"``, and why the reference runs when
    the compiled engine was asked for or would have been chosen (None: no note).

    ``backend="compiled"`` that cannot run raises an :class:`InputError` with the reason.
    """
    if backend == "reference":
        return "reference", None
    if backend not in ("compiled", "auto", None):
        raise InputError(
            f"{scenario.source}: backend: must be reference, compiled or auto, got {backend!r}"
        )
    reason = _compiled_obstacle(scenario, spec, method, horizon)
    if reason is None:
        return "compiled", None
    if backend == "compiled":
        raise InputError(f"{scenario.source}: backend: {reason}; use backend='reference'")
    return "reference", f"reference backend: {reason}"


def _compiled_obstacle(scenario, spec: RealLoopSpec, method: str, horizon: float) -> str | None:
    """Why the compiled real loop cannot run this (None: it can)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return "the compiled real loop needs Numba (pip install 'resilient-dsc[fast]')"
    compiled = method_names("compiled")
    if method not in compiled:
        return f"the compiled backend runs {', '.join(compiled)}, not {method}"
    if spec.sample_period is not None and method not in EXPLICIT_METHODS:
        return f"sampled-data runs integrate the hold intervals with {', '.join(EXPLICIT_METHODS)}"
    if spec.sample_period is None:
        from .compiled import MAX_DROPOUT_WINDOWS, faulted_plant

        if faulted_plant(scenario.plant, spec, horizon) is None:
            return (
                "a continuous-time dropout fault with more than "
                f"{MAX_DROPOUT_WINDOWS} windows in the horizon runs on the reference only "
                "(or give a sample_period)"
            )
    return None


def _compiled_run(scenario, controllers, spec, t_grid, opts, info) -> SimulationResult:
    """The real loop on the compiled engine (:mod:`resilient_dsc.realloop.compiled`)."""
    from ..sim.closed_loop import ClosedLoop
    from .compiled import faulted_plant, integrate_device_compiled, integrate_sampled_compiled

    if spec.sample_period is not None:
        loop = ClosedLoop(scenario.plant, controllers)
        raw = integrate_sampled_compiled(loop, spec, t_grid, opts)
        return _sampled_result(scenario, loop, raw, info)
    plant = faulted_plant(scenario.plant, spec, float(t_grid[-1]))
    loop = DeviceClosedLoop(scenario.plant, controllers, spec)  # faults applied once, here
    raw = integrate_device_compiled(loop, spec, t_grid, opts, plant=plant)
    result = assemble_result(scenario, loop, raw, info)
    ucmd = _commanded(loop, raw.t, raw.X)
    result.signals.update({f"ucmd{i + 1}": ucmd[:, i] for i in range(loop.plant.N)})
    return result
