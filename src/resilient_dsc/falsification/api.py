"""``falsify(spec, out=...)``: search the uncertainty box for the profile that breaks a design.

The gains are the scenario's own (``controller`` override as in :func:`simulate`; for
``domination`` without L the gain rule's L, once, on the scenario), then the spec's
``[gains]`` overrides. Every trial is one profile of the box run through the runner of
``tune`` (:func:`resilient_dsc.tuning.evaluate.run_jobs`: one compiled batch per round over
all cores, or one Dask task per trial). Resumable: rerun the same spec on the same folder.
"""

from __future__ import annotations

import hashlib
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

from ..control import GainError, Gains
from ..errors import InputError
from ..sim.simulate import resolve_gains
from ..sweeps.execute import open_client
from ..sweeps.run import apply_gain, load_base
from ..tuning.api import trial_bar
from ..tuning.evaluate import RunSetup, make_setup, run_jobs, with_requirement
from ..tuning.space import gain_table
from ..tuning.training import variation
from . import search as sr
from .measure import violated, violation
from .spec import FalsifySpec, falsify_spec_from_dict, load_falsify_spec

INF = float("inf")

#: exit code of ``resilient-dsc falsify`` when a trial violated the requirement
EXIT_VIOLATION = 4


@dataclass(frozen=True)
class FalsifyResult:
    """What :func:`falsify` leaves in ``out``."""

    out: Path
    spec: FalsifySpec
    violated: bool  #: some trial violated the requirement
    margin: float  #: -(max violation measure): > 0 when nothing violated
    first_violation: int | None  #: 1-based index of the first violating trial
    worst: dict  #: the worst trial: index, profile (axis values), metrics, violation
    trials: int
    report: dict  #: the content of report.json
    worst_path: Path  #: DIR/worst.toml


def as_spec(spec: FalsifySpec | Mapping | str | Path) -> FalsifySpec:
    if isinstance(spec, FalsifySpec):
        return spec
    if isinstance(spec, Mapping):
        return falsify_spec_from_dict(spec)
    return load_falsify_spec(spec)


def design_gains(spec: FalsifySpec, scenario, gains: list[Gains] | None = None) -> list[Gains]:
    """The gains under test: ``gains`` or the scenario's (controller override), then [gains]."""
    if gains is None:
        try:
            gains = resolve_gains(scenario, spec.controller)
        except InputError as exc:
            raise InputError(f"{spec.source}: controller: {exc}") from None
    out = []
    for i, g in enumerate(gains, 1):
        for o in spec.gains:
            if not hasattr(g, o.field):
                raise InputError(
                    f"{spec.source}: gains.{o.name}: subsystem {i} has no gain {o.field!r} "
                    f"({type(g).__name__})"
                )
            try:
                g = apply_gain(g, o.field, {o.index: o.value}, i)
            except GainError as exc:
                raise InputError(f"{spec.source}: gains.{o.name}: {exc.message}") from None
        out.append(g)
    return out


def setup_of(spec: FalsifySpec) -> tuple[RunSetup, object]:
    """The run setup (scenario text, controller, horizon, solver) and the loaded scenario."""
    setup = make_setup(
        spec.scenario, spec.controller, 1.0, spec.violation.stable_bound, spec.solver.kwargs()
    )
    scenario = load_base(setup.ref)
    req = spec.violation.requirement(scenario.N)
    setup = with_requirement(setup, req, f"{spec.source}: violation.stl")
    horizon = spec.horizon if spec.horizon is not None else scenario.horizon
    if horizon <= 5.0:
        raise InputError(
            f"{spec.source}: horizon: must exceed the 5 s ultimate-bound window, got {horizon}"
        )
    return replace(setup, horizon=float(horizon)), scenario


def falsify(
    spec: FalsifySpec | Mapping | str | Path,
    *,
    out: str | Path,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    dashboard: bool = False,
    security=None,
    trials: int | None = None,
    gains: list[Gains] | None = None,
    progress: bool = True,
    plots: bool = True,
) -> FalsifyResult:
    """Search ``spec``'s box for the profile of largest violation; write the report.

    Parameters
    ----------
    spec : FalsifySpec, dict (the TOML layout) or path of a falsify spec ``.toml``
    out : folder of the search (``study.journal``), report, ``worst.toml``, figures; rerun
        the same spec to resume (finished trials are kept, never rerun)
    client, scheduler, workers, dashboard, security : as :func:`resilient_dsc.tune`
        (None of them: each round is one compiled batch over all cores of this process)
    trials : override ``spec.trials`` (more trials continue the same search)
    gains : per-subsystem gains to test instead of the scenario's (``[gains]`` still applies)
    progress : a tqdm bar on stderr (trials, worst violation so far)
    plots : write ``trajectory.png`` and ``violation.png``
    """
    spec = as_spec(spec)
    if trials is not None:
        if int(trials) < 1:
            raise InputError(f"--trials: must be >= 1, got {trials}")
        spec = replace(spec, trials=int(trials))
    out = Path(out)
    setup, scenario = setup_of(spec)
    design = design_gains(spec, scenario, gains)
    table = gain_table(design)
    N = scenario.N
    dists = sr.box(spec, N)
    text = setup.ref.text if setup.ref.text is not None else setup.ref.label
    fingerprint = hashlib.sha256((spec.fingerprint() + text + repr(table)).encode()).hexdigest()[
        :16
    ]
    segments = sr.open_segments(spec, out, fingerprint)
    rule = spec.violation

    def evaluate(trials_: list) -> list:
        jobs = [(table, [variation(dict(t.params), N)]) for t in trials_]
        results = []
        for rows in run_jobs(setup, jobs, cl):
            if isinstance(rows, str):
                results.append(rows)
                continue
            row = dict(rows[0])
            attrs = {k: (v if v not in (INF, -INF) else None) for k, v in row.items()}
            attrs["violated"] = violated(row, rule)
            results.append((violation(row, rule), attrs))
        return results

    started = time.perf_counter()
    done0 = len(sr.counted(segments))
    with open_client(
        client, scheduler, workers, dashboard=dashboard, security=security, label="falsify"
    ) as cl:
        bar = _Bar(spec, segments, progress)
        try:
            sr.run_search(spec, segments, dists, evaluate, on_told=bar.update)
        except KeyboardInterrupt:
            bar.close()
            print(
                f"interrupted: {len(sr.counted(segments))} trial(s) kept in {out / 'study.journal'}"
                "; rerun the same command to resume",
                file=sys.stderr,
            )
            raise
        bar.close()
    session = {
        "trials_run": len(sr.counted(segments)) - done0,
        "wall_s": round(time.perf_counter() - started, 3),
    }
    first = segments[0]
    first.set_user_attr("sessions", list(first.user_attrs.get("sessions", [])) + [session])
    from .report import write_outputs

    report = write_outputs(
        spec=spec,
        out=out,
        segments=segments,
        scenario=scenario,
        gains=design,
        setup=setup,
        plots=plots,
    )
    w = report["worst"]
    return FalsifyResult(
        out=out,
        spec=spec,
        violated=report["violated"],
        margin=report["margin"],
        first_violation=report["first_violation"],
        worst=w,
        trials=report["trials"]["counted"],
        report=report,
        worst_path=out / "worst.toml",
    )


class _Bar:
    """tqdm on stderr: trials done / total, worst violation so far."""

    def __init__(self, spec: FalsifySpec, segments: list, enabled: bool):
        done = sr.counted(segments)
        vals = [t.value for t in done if t.value is not None]
        self.worst = max(vals) if vals else None
        self.bar = trial_bar(spec.trials, len(done), f"falsify {spec.name}", enabled)
        self._postfix()

    def _postfix(self):
        if self.bar is not None and self.worst is not None:
            self.bar.set_postfix_str(f"max violation {self.worst:+.3g}")

    def update(self, trial) -> None:
        if trial.value is not None and (self.worst is None or trial.value > self.worst):
            self.worst = float(trial.value)
        if self.bar is not None:
            self.bar.update(1)
            self._postfix()

    def close(self):
        if self.bar is not None:
            self.bar.close()
