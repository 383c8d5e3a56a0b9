"""Sweep runs: base scenario + axis values -> simulations -> one result row per run.

Everything here runs on a worker and is independent of Dask: a task is a plain call of
:func:`run_task` on a list of (run, controller) units. On the compiled backend a task groups
its units by controller and runs each group in one :func:`~resilient_dsc.sim.batch.simulate_batch`
call: every axis (phi amplitude, frequency and phases, x0 scale, gains) is a per-run parameter
of the one compiled kernel of the scenario, so no point recompiles anything
(:func:`variation_of`). The reference backend runs unit by unit through
:func:`~resilient_dsc.simulate` (:func:`run_one`).

Metric aggregation over the subsystems of a run (from :meth:`SimulationResult.summary`):

==================  =======================================================================
``ultimate_bound``  max_i  max |x_{i,1}| over the last 5 s
``settling_time``   max_i  settling time (None if any subsystem never settles)
``iae_x1``          sum_i  integral of |x_{i,1}| (the total IAE of the network)
``max_abs_u``       max_i  max |u_i|
``final_Pihat_max`` max_i  final Pihat_i (None for controllers without adaptation)
==================  =======================================================================
"""

from __future__ import annotations

import math
import time
import tomllib
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from typing import Any

from ..control.gains import DominationGains, GainError, Gains, ProposedGains
from ..errors import InputError
from ..requirements import Requirement
from ..scenarios.schema import Scenario
from ..sim.batch import sine_sensitivity

#: result columns after the axis columns, in table order
METRICS = ("ultimate_bound", "settling_time", "max_abs_u", "iae_x1", "final_Pihat_max")
STATUSES = ("stable", "unstable", "diverged", "failed")


@dataclass(frozen=True)
class ScenarioRef:
    """How a worker gets the base scenario: the TOML text itself, or a generated name."""

    label: str  #: what the spec said (``example2``, a path, ``ring:4``)
    text: str | None  #: the scenario file's text (None: ``ring:N``, built on the worker)
    source: str  #: file name used in messages
    stem: str = "scenario"


@dataclass(frozen=True)
class RunSettings:
    """Everything a run needs besides its axis values (same for every run of a sweep)."""

    horizon: float
    output_step: float
    stable_bound: float | None  #: None: only the requirement decides 'stable'
    backend: str
    solver: tuple[tuple[str, Any], ...]
    divergence_bound: float
    max_nfev: int | None
    domination_L: float | None  #: L for domination runs without their own L or gain.L
    replaces_phi: bool
    #: Numba threads of a compiled batch call: 1 on a Dask worker (a process per core),
    #: None in process (all cores: a sweep without Dask)
    threads: int | None = 1
    #: (controller, method) chosen once for the whole sweep when the spec names no method
    #: (:func:`choose_methods`), so that every task of a controller runs the same integrator
    methods: tuple[tuple[str, str], ...] = ()
    #: the spec's STL requirement: 'stable' iff it holds; rows get a robustness column
    requirement: Requirement | None = None

    @property
    def columns(self) -> tuple[str, ...]:
        """The metric columns of this sweep's rows (``robustness`` with a requirement)."""
        return METRICS + (("robustness",) if self.requirement is not None else ())

    def solver_for(self, controller: str) -> dict[str, Any]:
        """The solver keywords of ``controller``'s batches: the spec's, plus the method chosen
        for the sweep when the spec names none."""
        solver = dict(self.solver)
        chosen = dict(self.methods).get(controller)
        if chosen is not None and "method" not in solver:
            solver["method"] = chosen
        return solver


@dataclass(frozen=True)
class RunPoint:
    """One parameter point: a stable id, its Monte Carlo sample index and its axis values."""

    run_id: str
    sample: int
    values: tuple[tuple[str, float], ...]  #: (column, value), e.g. ("phi_phase_2", 1.3)

    def get(self, name: str, default: float | None = None) -> float | None:
        for k, v in self.values:
            if k == name:
                return v
        return default


@lru_cache(maxsize=8)
def load_base(ref: ScenarioRef) -> Scenario:
    """The base scenario of a sweep (cached per process)."""
    if ref.text is None:
        from ..scenarios import load_scenario

        return load_scenario(ref.label)
    from ..scenarios.schema import scenario_from_dict

    return scenario_from_dict(tomllib.loads(ref.text), source=ref.source, default_name=ref.stem)


# ----------------------------------------------------------------------------- building
def gain_overrides(point: RunPoint) -> dict[str, dict[int | None, float]]:
    """``gain.alpha[2] = v`` -> ``{"alpha": {2: v}}``; ``gain.D = v`` -> ``{"D": {None: v}}``."""
    out: dict[str, dict[int | None, float]] = {}
    for col, v in point.values:
        if col.startswith("gain."):
            name = col[5:]
            index = None
            if name.endswith("]"):
                name, idx = name[:-1].split("[")
                index = int(idx)
            out.setdefault(name, {})[index] = v
    return out


def apply_gain(g: Gains, name: str, entries: dict[int | None, float], subsystem: int) -> Gains:
    """``g`` with gain ``name`` set (all entries for key None, else entry j, 1-based)."""
    if not hasattr(g, name):
        return g  # e.g. gain.L on a proposed controller: not this controller's gain
    current = getattr(g, name)
    if isinstance(current, tuple):
        vec = list(current)
        for j in sorted(entries, key=lambda k: -1 if k is None else k):
            if j is None:
                vec = [entries[None]] * len(vec)
            elif j > len(vec):
                raise GainError(
                    f"{name}[{j}]", f"subsystem {subsystem} has only {len(vec)} entries of {name}"
                )
            else:
                vec[j - 1] = entries[j]
        return replace(g, **{name: tuple(vec)})
    return replace(g, **{name: entries[None]})


def controller_gains(
    base: Scenario, controller: str, overrides: dict, L: float | None
) -> list[Gains]:
    """Per-subsystem gains of ``controller`` with the sweep's gain axes applied.

    ``domination``: the subsystem's own domination gains or the defaults of docs/method.md §6, with
    ``L`` (from the gain rule, computed once per sweep on the driver) where none is given.
    """
    out: list[Gains] = []
    for i, s in enumerate(base.subsystems, 1):
        g = s.controller
        if controller == "domination":
            g = g if isinstance(g, DominationGains) else DominationGains(n=s.model.n)
            if g.L is None and L is not None:
                g = replace(g, L=L)
        else:
            if not isinstance(g, ProposedGains):
                raise InputError(
                    f"{base.source}: subsystems[{i}].controller: has domination gains only; "
                    f"the {controller} controller needs D, b, alpha, ... in the scenario"
                )
            g = replace(g, adaptive=controller == "proposed")
        for name, entries in overrides.items():
            g = apply_gain(g, name, entries, i)
        out.append(g)
    return out


def run_scenario(base: Scenario, point: RunPoint, controller: str, settings: RunSettings):
    """The scenario of one (run, controller): phi_i, x0 and gains replaced."""
    scenario = base
    if settings.replaces_phi:
        a, w = point.get("phi_amplitude"), point.get("phi_frequency")
        exprs = [
            sine_sensitivity(a, w, point.get(f"phi_phase_{i}", 0.0)) for i in range(1, base.N + 1)
        ]
        scenario = scenario.with_sensitivities(exprs)
    scale = point.get("x0_scale")
    if scale is not None:
        subs = tuple(
            replace(s, model=replace(s.model, x0=tuple(scale * v for v in s.model.x0)))
            for s in scenario.subsystems
        )
        scenario = scenario.replace(subsystems=subs)
    gains = controller_gains(base, controller, gain_overrides(point), settings.domination_L)
    return scenario.with_gains(gains)


# ----------------------------------------------------------------------------- metrics
def aggregate(summary: list[dict]) -> dict[str, float | None]:
    """Network metrics of one run from its per-subsystem summary (module docstring)."""
    settling = [s["settling_time"] for s in summary]
    pihat = [s["final_Pihat"] for s in summary if s["final_Pihat"] is not None]
    return {
        "ultimate_bound": float(max(s["ultimate_bound"] for s in summary)),
        "settling_time": None if any(v is None for v in settling) else float(max(settling)),
        "max_abs_u": float(max(s["max_abs_u"] for s in summary)),
        "iae_x1": float(sum(s["iae_x1"] for s in summary)),
        "final_Pihat_max": float(max(pihat)) if pihat else None,
    }


def classify(
    result_status: str,
    ultimate_bound: float,
    stable_bound: float | None,
    robustness: float | None = None,
) -> str:
    """``stable`` / ``unstable`` / ``diverged`` / ``failed`` of a finished simulation; with a
    requirement's ``robustness``: stable iff it is >= 0."""
    if result_status == "ok":
        if robustness is not None:
            return "stable" if robustness >= 0 else "unstable"
        return "stable" if ultimate_bound < stable_bound else "unstable"
    if result_status in ("diverged", "nonfinite"):
        return "diverged"
    return "failed"


def base_row(point: RunPoint, controller: str) -> dict[str, Any]:
    return {
        "run_id": point.run_id,
        "controller": controller,
        "sample": point.sample,
        **dict(point.values),
    }


def failed_row(
    point: RunPoint, controller: str, message: str, wall_s: float = 0.0, columns=METRICS
) -> dict:
    """The row of a run that produced no result (exception, worker death)."""
    row = base_row(point, controller)
    row.update(status="failed", message=message, wall_s=wall_s)
    row.update({m: None for m in columns})
    return row


def run_one(
    base: Scenario, point: RunPoint, controller: str, settings: RunSettings
) -> dict[str, Any]:
    """Simulate one (run, controller) and return its result row (never raises)."""
    from ..front import simulate

    t0 = time.perf_counter()
    try:
        scenario = run_scenario(base, point, controller, settings)
        result = simulate(
            scenario,
            horizon=settings.horizon,
            output_step=settings.output_step,
            backend=settings.backend,
            divergence_bound=settings.divergence_bound,
            max_nfev=settings.max_nfev,
            requirement=settings.requirement,
            **settings.solver_for(controller),
        )
        metrics = aggregate(result.summary())
    except Exception as exc:  # a failed run is data, never a crashed sweep
        return failed_row(
            point,
            controller,
            f"{type(exc).__name__}: {exc}",
            time.perf_counter() - t0,
            settings.columns,
        )
    rho = None
    if settings.requirement is not None:
        rho = metrics["robustness"] = result.info["requirement"]["robustness"]
    status = classify(result.status, metrics["ultimate_bound"], settings.stable_bound, rho)
    row = base_row(point, controller)
    row.update(status=status, message="" if result.ok else result.message)
    row.update({k: _finite_or_none(v) for k, v in metrics.items()})
    row["wall_s"] = time.perf_counter() - t0
    return row


def _finite_or_none(v):
    return None if v is None or not math.isfinite(v) else v


# ----------------------------------------------------------------------------- batches
def gain_fields(g: Gains) -> dict[str, Any]:
    """The settable fields of ``g`` (what a ``gains`` variation may override)."""
    return {f.name: getattr(g, f.name) for f in fields(g) if f.name not in ("adaptive", "n")}


def variation_of(
    base: Scenario, point: RunPoint, controller: str, settings: RunSettings, gains0: list[Gains]
) -> dict[str, Any]:
    """The :func:`~resilient_dsc.sim.batch.simulate_batch` variation of one (run, controller).

    The same scenario as :func:`run_scenario`: ``phi_sine`` for the phi axes (phases default
    0), ``x0_scale``, and ``gains`` as per-subsystem dicts of the fields where the gains of
    this point (:func:`controller_gains`, i.e. :func:`apply_gain`) differ from ``gains0``,
    the gains the batch's scenario carries.
    """
    var: dict[str, Any] = {}
    if settings.replaces_phi:
        var["phi_sine"] = {
            "amplitude": point.get("phi_amplitude"),
            "frequency": point.get("phi_frequency"),
            "phase": [point.get(f"phi_phase_{i}", 0.0) for i in range(1, base.N + 1)],
        }
    scale = point.get("x0_scale")
    if scale is not None:
        var["x0_scale"] = scale
    overrides = gain_overrides(point)
    if overrides:
        gains = controller_gains(base, controller, overrides, settings.domination_L)
        per_sub = []
        for g, g0 in zip(gains, gains0, strict=True):
            new, old = gain_fields(g), gain_fields(g0)
            per_sub.append({k: v for k, v in new.items() if v != old[k]} or None)
        if any(per_sub):
            var["gains"] = per_sub
    return var


def run_group(
    base: Scenario, points: list[RunPoint], controller: str, settings: RunSettings
) -> list[dict[str, Any]]:
    """Rows of ``points`` under one controller from one compiled batch call (never raises).

    Numba runs ``settings.threads`` threads here (1: a Dask worker is one process per core;
    None: every core, a sweep without Dask). If the batch call
    itself raises (it checks every variation first), the points run one by one through
    :func:`run_one`, which turns each problem into that run's ``failed`` row.
    """
    from ..requirements import robustness_batch
    from ..sim.batch import simulate_batch

    t0 = time.perf_counter()
    try:
        scenario, variations = group_batch(base, points, controller, settings)
        common = dict(
            backend="compiled",
            workers=settings.threads,
            **batch_settings(settings),
            **settings.solver_for(controller),
        )
        if settings.requirement is None:
            results = simulate_batch(scenario, variations, **common)
        else:  # metrics alone when the formula is made of the kernel's fragments
            results = robustness_batch(scenario, variations, settings.requirement, **common)
    except Exception:  # the per-run path words each run's failure
        return [run_one(base, p, controller, settings) for p in points]
    wall = (time.perf_counter() - t0) / max(1, len(points))
    return [
        batch_row(p, controller, r, settings, wall) for p, r in zip(points, results, strict=True)
    ]


def group_batch(
    base: Scenario, points: list[RunPoint], controller: str, settings: RunSettings
) -> tuple[Scenario, list[dict[str, Any]]]:
    """The base scenario and the :func:`~resilient_dsc.sim.batch.simulate_batch` variations
    of ``points`` under one controller (the first point's gains: a domination L given only
    by a gain.L axis is never None)."""
    gains0 = controller_gains(base, controller, gain_overrides(points[0]), settings.domination_L)
    scenario = base.with_gains(gains0)
    return scenario, [variation_of(base, p, controller, settings, gains0) for p in points]


def batch_settings(settings: RunSettings) -> dict[str, Any]:
    """The run keywords every batch of the sweep shares (besides the solver's)."""
    return dict(
        horizon=settings.horizon,
        output_step=settings.output_step,
        divergence_bound=settings.divergence_bound,
        max_nfev=settings.max_nfev,
    )


def choose_methods(
    base: Scenario, points: list[RunPoint], controllers: list[str], settings: RunSettings
) -> dict[str, dict[str, str]]:
    """``{controller: {"method", "choice"}}`` for a compiled sweep whose spec names no
    method: the choice one batch of all its ``points`` would make
    (:func:`~resilient_dsc.sim.batch.batch_method`: LSODA where, measured on a few of these
    runs, it needs fewer right-hand-side calls), made once so that every task of a controller
    runs the same integrator and no task pays a probe of its own."""
    from ..sim.batch import batch_method

    chosen = {}
    for controller in controllers:
        scenario, variations = group_batch(base, points, controller, settings)
        method, why = batch_method(
            scenario,
            variations,
            workers=settings.threads,
            **batch_settings(settings),
            **dict(settings.solver),
        )
        chosen[controller] = {"method": method, "choice": why}
    return chosen


def batch_row(
    point: RunPoint, controller: str, result: dict, settings: RunSettings, wall_s: float
) -> dict[str, Any]:
    """The result row of one run of a batch (same columns and rules as :func:`run_one`)."""
    try:
        metrics = aggregate(result["subsystems"])
    except Exception as exc:  # a failed run is data
        msg = f"{type(exc).__name__}: {exc}"
        return failed_row(point, controller, msg, wall_s, settings.columns)
    rho = None
    if settings.requirement is not None:
        rho = metrics["robustness"] = float(result["robustness"])
    status = classify(result["status"], metrics["ultimate_bound"], settings.stable_bound, rho)
    row = base_row(point, controller)
    row.update(status=status, message="" if result["status"] == "ok" else result["message"])
    row.update({k: _finite_or_none(v) for k, v in metrics.items()})
    row["wall_s"] = wall_s
    return row


def run_task(ref: ScenarioRef, settings: RunSettings, units: list[tuple[RunPoint, str]]):
    """One Dask task: every (point, controller) of ``units``; rows in the order of ``units``.

    Compiled backend: one batch call per controller (:func:`run_group`); else one
    :func:`run_one` per unit.
    """
    base = load_base(ref)
    if settings.backend != "compiled":
        return [run_one(base, point, controller, settings) for point, controller in units]
    groups: dict[str, list[int]] = {}
    for k, (_, controller) in enumerate(units):
        groups.setdefault(controller, []).append(k)
    rows: list[dict[str, Any] | None] = [None] * len(units)
    for controller, idx in groups.items():
        for k, row in zip(
            idx, run_group(base, [units[k][0] for k in idx], controller, settings), strict=True
        ):
            rows[k] = row
    return rows
