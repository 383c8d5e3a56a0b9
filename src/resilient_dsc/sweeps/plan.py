"""Driver side: spec -> base scenario, run settings and the list of runs.

Everything that can refuse the input happens here, before any worker starts: the scenario
is loaded, every gain combination is built once, the domination L is chosen once.

Determinism: the grid is the full factorial of the ``[grid]`` axes in spec order; the
``[random]`` draws come from ``numpy.random.default_rng(seed)`` in a fixed order (sample by
sample, each axis in spec order, ``phi_phase`` one value per subsystem) and the
*same* ``samples`` draws are used at every grid point (common random numbers: cells of a map
differ only by their grid values). ``run_id`` is the first 16 hex digits of the SHA-256 of
the canonical JSON of the run's axis values, so the same spec gives the same ids.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control.gains import GainError
from ..errors import InputError
from ..scenarios.schema import Scenario
from .run import RunPoint, RunSettings, ScenarioRef, controller_gains, gain_overrides, load_base
from .spec import SweepSpec


@dataclass(frozen=True)
class Plan:
    """A sweep ready to run: what the driver sends and what it expects back."""

    spec: SweepSpec
    ref: ScenarioRef
    base: Scenario
    settings: RunSettings
    runs: tuple[RunPoint, ...]
    axis_columns: tuple[str, ...]  #: value columns of the results table, in order

    @property
    def units(self) -> list[tuple[RunPoint, str]]:
        """Every (run, controller) pair in table order."""
        return [(p, c) for p in self.runs for c in self.spec.controllers]

    @property
    def n_units(self) -> int:
        return len(self.runs) * len(self.spec.controllers)


def scenario_ref(label: str) -> ScenarioRef:
    """Read the scenario text on the driver so workers need no access to its file."""
    from ..scenarios.registry import SHIPPED, shipped_path

    if label.startswith("ring:"):
        return ScenarioRef(label=label, text=None, source=label)
    path = shipped_path(label) if label in SHIPPED else Path(label)
    if label not in SHIPPED and path.suffix != ".toml" and not path.exists():
        from ..scenarios import load_scenario

        load_scenario(label)  # raises the registry's message
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{label}: scenario: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{label}: scenario: cannot be read: {exc}") from None
    return ScenarioRef(label=label, text=text, source=str(path), stem=path.stem)


def run_id(values: dict[str, float]) -> str:
    """Stable id of a parameter point: sha256 of its canonical JSON, 16 hex digits."""
    text = json.dumps(
        {k: float(v) for k, v in values.items()}, sort_keys=True, separators=(",", ":")
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def columns_of(spec: SweepSpec, N: int) -> tuple[str, ...]:
    """Result columns of the axes: ``phi_phase`` becomes ``phi_phase_1..N``."""
    cols: list[str] = []
    for name in spec.axis_names:
        if name == "phi_phase":
            cols.extend(f"phi_phase_{i}" for i in range(1, N + 1))
        else:
            cols.append(name)
    return tuple(cols)


def draw_samples(spec: SweepSpec, N: int) -> list[dict[str, float]]:
    """The ``samples`` Monte Carlo draws (same at every grid point), in a fixed order.

    Sample-major: sample 1 draws every axis (spec order; ``phi_phase`` N values), then
    sample 2, ... so raising ``samples`` keeps the earlier samples and their run ids: a
    resumed sweep with more samples only runs the new ones.
    """
    if not spec.random:
        return [{}]
    rng = np.random.default_rng(spec.seed)
    draws: list[dict[str, float]] = []
    for _ in range(spec.samples):
        draw: dict[str, float] = {}
        for axis in spec.random:
            width = N if axis.name == "phi_phase" else 1
            if axis.dist == "uniform":
                vals = rng.uniform(axis.low, axis.high, size=width)
            else:
                vals = np.exp(rng.uniform(math.log(axis.low), math.log(axis.high), size=width))
            if axis.name == "phi_phase":
                draw.update({f"phi_phase_{i + 1}": float(vals[i]) for i in range(N)})
            else:
                draw[axis.name] = float(vals[0])
        draws.append(draw)
    return draws


def expand_runs(spec: SweepSpec, N: int) -> tuple[RunPoint, ...]:
    """Every run of the spec: grid points (product, spec order) x samples."""
    columns = columns_of(spec, N)
    draws = draw_samples(spec, N)
    names = [a.name for a in spec.grid]
    runs: list[RunPoint] = []
    seen: set[str] = set()
    for combo in itertools.product(*(a.values for a in spec.grid)):
        grid_vals: dict[str, float] = {}
        for name, v in zip(names, combo, strict=True):
            if name == "phi_phase":
                grid_vals.update({f"phi_phase_{i}": v for i in range(1, N + 1)})
            else:
                grid_vals[name] = v
        for s, draw in enumerate(draws):
            vals = {**grid_vals, **draw}
            rid = run_id(vals)
            if rid in seen:  # identical parameters: one run
                continue
            seen.add(rid)
            runs.append(RunPoint(rid, s, tuple((c, vals[c]) for c in columns)))
    return tuple(runs)


def check_gains(spec: SweepSpec, base: Scenario, runs, L: float | None) -> None:
    """Build the gains of every distinct gain combination once: refuse bad ones now."""
    seen = set()
    for point in runs:
        key = tuple((c, v) for c, v in point.values if c.startswith("gain."))
        if key in seen:
            continue
        seen.add(key)
        for controller in spec.controllers:
            try:
                controller_gains(base, controller, gain_overrides(point), L)
            except GainError as exc:
                where = ", ".join(f"{c} = {v:g}" for c, v in key) or "the scenario's gains"
                raise InputError(
                    f"{spec.source}: {key[0][0] if key else 'controllers'}: {controller} with "
                    f"{where}: {exc}"
                ) from None
            except InputError as exc:
                raise InputError(f"{spec.source}: controllers: {exc}") from None


def needs_gain_rule(spec: SweepSpec, base: Scenario) -> bool:
    """True when some domination run would have no L of its own."""
    from ..control.gains import DominationGains

    if "domination" not in spec.controllers or "gain.L" in spec.axis_names:
        return False
    return any(
        not isinstance(s.controller, DominationGains) or s.controller.L is None
        for s in base.subsystems
    )


def make_plan(spec: SweepSpec, backend: str = "reference") -> Plan:
    """Load the scenario, choose L, expand and check every run (raises InputError)."""
    ref = scenario_ref(spec.scenario)
    base = load_base(ref)
    horizon = spec.horizon if spec.horizon is not None else base.horizon
    step = spec.output_step if spec.output_step is not None else base.output_step
    if step > horizon:
        raise InputError(f"{spec.source}: output_step: {step} is larger than horizon {horizon}")
    L = None
    if needs_gain_rule(spec, base):
        from ..sim import GainRuleError, choose_domination_L

        try:
            L = choose_domination_L(base)
        except GainRuleError as exc:
            raise InputError(f"{spec.source}: controllers: domination: {exc}") from None
    runs = expand_runs(spec, base.N)
    check_gains(spec, base, runs, L)
    settings = RunSettings(
        horizon=horizon,
        output_step=step,
        stable_bound=spec.stable_bound,
        backend=backend,
        solver=spec.solver,
        divergence_bound=spec.divergence_bound,
        max_nfev=spec.max_nfev,
        domination_L=L,
        replaces_phi=spec.replaces_phi,
        requirement=_requirement(spec, base),
    )
    return Plan(spec, ref, base, settings, runs, columns_of(spec, base.N))


def _requirement(spec: SweepSpec, base):
    """The spec's requirement, its signals checked against every controller's closed loop."""
    from ..requirements import loop_signal_names

    req = spec.requirement_of(base.N)
    if req is not None:
        for controller in spec.controllers:
            names = loop_signal_names(base.orders, [controller] * base.N)
            req.check_signals(names, f"{spec.source}: requirement ({controller})")
    return req


#: settings that only decide how hard the integrator tries: a ``--retry-failed`` session may
#: change them (the rows it reruns use the new values; sweep.json records the change)
RETRY_SETTINGS = ("method", "rtol", "atol", "max_step", "max_nfev")


def run_settings_of(plan: Plan) -> dict:
    """The integrator settings of :data:`RETRY_SETTINGS` (None: not given)."""
    solver = dict(plan.settings.solver)
    out = {k: solver.get(k) for k in RETRY_SETTINGS if k != "max_nfev"}
    out["max_nfev"] = plan.settings.max_nfev
    return out


def fingerprint(plan: Plan) -> str:
    """What must match for a folder's results to be resumed: scenario text, settings, axes.

    The grid values and sample count may change (new runs are added; the results of the
    current spec are the ones returned), the controller list too.
    """
    s = plan.settings
    data = {
        "scenario": plan.ref.text if plan.ref.text is not None else plan.ref.label,
        "horizon": s.horizon,
        "output_step": s.output_step,
        "stable_bound": s.stable_bound,
        "solver": [list(kv) for kv in s.solver],
        "divergence_bound": s.divergence_bound,
        "max_nfev": s.max_nfev,
        "replaces_phi": s.replaces_phi,
        "axes": list(plan.axis_columns),
    }
    if s.requirement is not None:  # sweeps without a formula keep their fingerprint
        data["requirement"] = s.requirement.text
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def identity(plan: Plan) -> str:
    """:func:`fingerprint` without the integrator settings of :data:`RETRY_SETTINGS`.

    What a row means (scenario, horizon, grid step, stable and divergence bounds, axes):
    it must match even for ``--retry-failed``.
    """
    s = plan.settings
    data = {
        "scenario": plan.ref.text if plan.ref.text is not None else plan.ref.label,
        "horizon": s.horizon,
        "output_step": s.output_step,
        "stable_bound": s.stable_bound,
        "divergence_bound": s.divergence_bound,
        "replaces_phi": s.replaces_phi,
        "axes": list(plan.axis_columns),
    }
    if s.requirement is not None:
        data["requirement"] = s.requirement.text
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]
