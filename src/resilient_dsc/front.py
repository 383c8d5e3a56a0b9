"""``simulate``: scenario in, :class:`~resilient_dsc.sim.SimulationResult` out.

The one entry point of both loops, above both: the continuous-time closed loop of
:mod:`resilient_dsc.sim` (:func:`~resilient_dsc.sim.simulate.simulate_loop`) and the real loop
of :mod:`resilient_dsc.realloop` (sampled-data controllers, sensors, actuators, faults), so
neither package imports the other's caller.
"""

from __future__ import annotations

from pathlib import Path

from .errors import InputError
from .realloop.simulate import effective_spec, run_realloop
from .requirements import Requirement, as_requirement, with_requirement
from .scenarios import Scenario
from .sim.result import SimulationResult
from .sim.simulate import BACKENDS, cached_scenario, run_loop, run_settings


def simulate(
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
    sample_period: float | None = None,
    u_max: float | None = None,
    quantum: float | None = None,
    noise: dict | None = None,
    signals: list[str] | None = None,
    progress=None,
    requirement: str | Requirement | None = None,
) -> SimulationResult:
    """Run the closed loop of ``scenario`` and return its result (never raises on divergence).

    Parameters
    ----------
    scenario : Scenario or str or Path
        A scenario, a shipped name (``"example1"``) or a ``.toml`` path.
    controller : {"proposed", "nonadaptive", "domination"}, optional
        Override every subsystem's controller type.
    horizon, output_step : float, optional
        Override the scenario's horizon T and output grid step (s).
    backend : {"reference", "compiled"}, optional
        ``"reference"``: SciPy method classes (see :mod:`resilient_dsc.sim.reference`), the
        oracle of the tests; ``"compiled"``: the same loop and laws compiled with Numba,
        integrated by a Numba port of SciPy's explicit pairs (RK23/RK45/DOP853, and Tsit5),
        by the Rosenbrock-W method ROS34PW2 or by a port of SciPy's LSODA (see
        :mod:`resilient_dsc.sim.compiled`; every method and its backends:
        :mod:`resilient_dsc.integrators`).
        Unset: chosen automatically, see :func:`~resilient_dsc.sim.simulate.choose_path`
        (compiled whenever Numba is importable and the compiled path can run the request;
        ``result.stats["choice"]`` says what ran and why, ``result.stats["note"]`` why the
        reference path ran instead).
    method, rtol, atol, max_step : integrator settings (SciPy semantics; ``method`` any name
        of the method registry, :mod:`resilient_dsc.integrators`). Unset values come
        from the scenario's ``[solver]`` table, then from
        :class:`~resilient_dsc.sim.SolverOptions` (DOP853, rtol 1e-11, atol 1e-13); with
        ``backend`` and ``method`` both unset the method is chosen for the problem
        (:func:`~resilient_dsc.sim.simulate.choose_path`; rtol and atol still come from
        the call, then ``[solver]``).
    divergence_bound : float
        A state beyond this magnitude ends the run with status ``"diverged"`` (default 1e6).
    max_nfev : int, optional
        Budget of right-hand-side calls; beyond it the run ends as ``"failed"``.
    sample_period, u_max, quantum, noise : optional
        Real-loop overrides for every subsystem (sampled-data controllers with ZOH, actuator
        saturation, quantisation and noise of y); with these or the scenario's
        ``sample_period``/``sensor``/``actuator``/``fault`` tables the run goes to
        :func:`resilient_dsc.realloop.simulate_realloop`.
    signals : list of str, optional
        Store only these signals (``["x1_1", "u1", ...]``; None: all). Compiled backend: the
        per-subsystem metrics of every subsystem are still computed (``result.metrics``,
        ``result.summary()``), so large closed loops need no full trajectory.
    progress : bool or callable, optional
        ``True``: a progress bar on stderr for runs longer than a couple of seconds
        (:mod:`resilient_dsc.sim.progress`); a callable ``progress(t, t_end, nfev)`` is called
        as the run advances.

    requirement : str or Requirement, optional
        An STL formula over the run's signals (docs/requirements.md): its robustness goes to
        ``result.info["requirement"]`` (``formula``, ``robustness``, ``satisfied``); with
        ``signals`` the formula's signals are stored too.

    Returns
    -------
    SimulationResult
        Check ``result.status`` or call ``result.raise_for_status()``.
    """
    if not isinstance(scenario, Scenario):
        scenario = cached_scenario(scenario)
    requirement = None if requirement is None else as_requirement(requirement)  # parse first
    if backend is not None and backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    devices = dict(sample_period=sample_period, u_max=u_max, quantum=quantum, noise=noise)
    real = dict(scenario.options).get("realloop") is not None
    if real or any(v is not None for v in devices.values()):
        if signals is not None:
            raise InputError("signals: a real-loop run stores every signal; omit signals")
        spec = effective_spec(scenario, **devices)
    else:
        spec = None
    # the one options value of the run: the call's settings, else [solver], else defaults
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
    if spec is not None:
        # backend unset: the real loop's own default (realloop decides what it can compile)
        run = run_realloop(scenario, spec, t_grid, opts, controller=controller, backend=backend)
        return _judged(run, requirement)
    if requirement is not None and signals is not None:
        signals = [*signals, *requirement.signals]
    run = run_loop(
        scenario,
        t_grid,
        opts,
        method_given=method is not None,
        controller=controller,
        backend=backend,
        signals=signals,
        progress=progress,
    )
    return _judged(run, requirement)


def _judged(result: SimulationResult, requirement) -> SimulationResult:
    """``result`` with the robustness of ``requirement`` in its info (None: as it is)."""
    if requirement is None:
        return result
    return with_requirement(result, requirement)
