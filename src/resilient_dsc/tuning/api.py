"""``tune(spec, out=...)``: search, validate, report; resumable (see :mod:`.study`)."""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..control import GainError
from ..errors import InputError
from ..sweeps.execute import open_client
from ..sweeps.run import load_base
from . import study as st
from .evaluate import make_setup, run_jobs, with_requirement
from .objective import constraints, objectives, summarize
from .space import base_gains, check_space, distributions, gain_table, gains_of, own_params
from .spec import TuneSpec, load_tune_spec, tune_spec_from_dict
from .training import training_draws, validation_draws, variation


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` leaves in ``out``: the chosen gains, their validation, the files."""

    out: Path
    spec: TuneSpec
    params: dict[str, float] | None  #: the chosen trial's parameters (None: no feasible trial)
    gains: list | None  #: per-subsystem gains of the chosen trial
    trials: int  #: trials that count (complete + failed)
    feasible: int  #: complete trials meeting every constraint on the training set
    validation: list[dict]  #: rows of the validation table (tuned, own, suggest, Pareto)
    report: dict  #: the content of report.json
    tuned_path: Path | None  #: DIR/tuned.toml (only gains that passed validation)
    passed: bool | None = None  #: validation verdict (None: not validated, no chosen gains)
    failed_path: Path | None = None  #: DIR/failed-validation.toml (gains that failed)
    #: the starting gains dominate the search's choice on the held-out profiles, so they are
    #: what ``gains`` and tuned.toml hold (None: not validated)
    start_stands: bool | None = None


def as_spec(spec: TuneSpec | Mapping | str | Path) -> TuneSpec:
    if isinstance(spec, TuneSpec):
        return spec
    if isinstance(spec, Mapping):
        return tune_spec_from_dict(spec)
    return load_tune_spec(spec)


def tune(
    spec: TuneSpec | Mapping | str | Path,
    *,
    out: str | Path,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    dashboard: bool = False,
    security=None,
    trials: int | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    plots: bool = True,
    validate: bool = True,
    falsifier=None,
    front_points: int | None = None,
) -> TuneResult:
    """Tune the free gains of ``spec`` over its training set; validate; write ``out``.

    Parameters
    ----------
    spec : TuneSpec, dict (the TOML layout) or path of a spec ``.toml``
    out : folder of the study (``study.journal``), report and figures; rerun to resume
    client : a ``distributed.Client``: every trial is one task
    scheduler : address of a Dask scheduler (used when ``client`` is None)
    workers : start a LocalCluster of this many single-threaded workers (when neither
        ``client`` nor ``scheduler``); None: no Dask, one compiled batch over all cores
    dashboard : the LocalCluster's Dask dashboard on 127.0.0.1 (URL on stderr; default off)
    security : a ``distributed.security.Security`` for a ``tls://`` scheduler
        (:func:`resilient_dsc.sweeps.execute.tls_security`); None: Dask's configuration
    trials : override ``spec.trials`` (more trials continue the same study)
    retry_failed : rerun the failed trials (evaluation errors, integrator failures) first
    progress : a tqdm bar on stderr (trials done / total, best so far, ETA)
    plots : write pareto.png, convergence.png, trajectories.png
    validate : run the validation set and write tuned.toml and the report
    falsifier : with a ``[falsify]`` table, the function that falsifies the chosen gains
        between rounds; :func:`resilient_dsc.tune` passes
        :func:`resilient_dsc.falsification.rounds.falsify_round`
    front_points : Pareto specs: points of the front validated besides the choice (spread
        along it; default 8; 0: the choice and the starting gains only)
    """
    spec = as_spec(spec)
    if spec.falsify is not None and falsifier is None:  # falsify sits above tune
        raise InputError(
            f"{spec.source}: falsify: a [falsify] table needs a falsifier; call "
            "resilient_dsc.tune (which passes resilient_dsc.falsify's) or pass falsifier="
        )
    if trials is not None:
        if int(trials) < 1:
            raise InputError(f"--trials: must be >= 1, got {trials}")
        spec = replace(spec, trials=int(trials))
    out = Path(out)
    setup = make_setup(spec.scenario, spec.controller, 1.0, spec.stable_bound, spec.solver.kwargs())
    scenario = load_base(setup.ref)
    setup = with_requirement(setup, spec.requirement(scenario.N), spec.source)  # stl, if any
    horizon = spec.horizon if spec.horizon is not None else scenario.horizon
    setup = replace(setup, horizon=float(horizon))
    base = base_gains(spec, scenario)
    check_space(spec, base)
    N = scenario.N
    train_draws = training_draws(spec, N)
    train = [variation(d, N) for d in train_draws]
    val_draws = validation_draws(spec, N) if validate else []
    dists = distributions(spec, N)
    fingerprint = _fingerprint(spec, setup)

    study = st.open_study(spec, out, fingerprint)
    requeued = st.recover(study)
    retried = st.retry_failed(study) if retry_failed else []
    own = own_params(spec, base)
    if not study.get_trials(deepcopy=False) and own is not None:
        study.enqueue_trial(own, user_attrs={"own_gains": True})  # the start is trial #0
    start_trial = (
        None
        if own is not None
        else (
            "not a trial: a starting value lies outside its [free] bounds, or differs between "
            "subsystems with per_subsystem = false; still compared on the held-out profiles"
        )
    )

    def evaluate(trials_: list) -> list:
        results: list[Any] = [None] * len(trials_)
        jobs, where = [], []
        for j, t in enumerate(trials_):
            try:
                gains = gains_of(spec, base, t.params)
            except GainError as exc:
                results[j] = f"gains: {exc.field}: {exc.message}"
                continue
            jobs.append((gain_table(gains), train))
            where.append(j)
        for j, rows in zip(where, run_jobs(setup, jobs, cl), strict=True):
            results[j] = rows if isinstance(rows, str) else _trial_result(spec, rows)
        return results

    started = time.perf_counter()
    done0 = len(st.counted(study))
    with open_client(
        client, scheduler, workers, dashboard=dashboard, security=security, label="tune"
    ) as cl:
        n_workers = _n_workers(cl)
        bar = _bar(spec, study, progress)
        try:
            st.optimise(spec, study, dists, evaluate, on_told=bar.update_trial)
        except KeyboardInterrupt:
            bar.close()
            done = len(st.counted(study))
            print(
                f"interrupted: {done} trial(s) kept in {out / st.JOURNAL}; rerun the same "
                "command to resume",
                file=sys.stderr,
            )
            raise
        bar.close()
        rounds: list[dict] = []
        if spec.falsify is not None:
            say = (lambda m: print(m, file=sys.stderr)) if progress else (lambda m: None)

            def optimise_round(sub: TuneSpec, study_, draws: list[dict]) -> None:
                nonlocal train
                train = [variation(d, N) for d in draws]
                st.recover(study_)
                st.optimise(sub, study_, dists, evaluate)

            from .loop import close_loop

            study, train_draws, rounds = close_loop(
                spec=spec,
                out=out,
                study=study,
                train_draws=train_draws,
                fingerprint=fingerprint,
                gains_of_params=lambda p: gains_of(spec, base, p),
                optimise_round=optimise_round,
                falsifier=falsifier,
                client=cl,
                say=say,
            )
            train = [variation(d, N) for d in train_draws]
        search_s = time.perf_counter() - started
        session = {
            "trials_run": len(st.counted(study)) - done0,
            "wall_s": round(search_s, 3),
            "workers": n_workers,
            "requeued": requeued,
            "retried": retried,
        }
        sessions = list(study.user_attrs.get("sessions", [])) + [session]
        study.set_user_attr("sessions", sessions)
        from .report import FAILED, TUNED, write_outputs

        report = write_outputs(
            spec=spec,
            out=out,
            study=study,
            scenario=scenario,
            base=base,
            setup=setup,
            train=train,
            val_draws=val_draws,
            rounds=rounds,
            client=cl,
            plots=plots,
            validate=validate,
            progress=progress,
            start_trial=start_trial,
            **({} if front_points is None else {"front_points": int(front_points)}),
        )
    return TuneResult(
        out=out,
        spec=spec,
        params=(report.get("chosen") or {}).get("params"),
        gains=report.pop("_gains", None),
        trials=report["trials"]["counted"],
        feasible=report["trials"]["feasible"],
        validation=report.get("validation", []),
        report=report,
        tuned_path=out / TUNED if (out / TUNED).exists() else None,
        passed=(report.get("verdict") or {}).get("passed"),
        failed_path=out / FAILED if (out / FAILED).exists() else None,
        start_stands=None if "handed_over" not in report else report["handed_over"] == "start",
    )


def _fingerprint(spec: TuneSpec, setup) -> str:
    """The spec's fingerprint plus the scenario text (a changed scenario is another study)."""
    import hashlib

    text = setup.ref.text if setup.ref.text is not None else setup.ref.label
    h = hashlib.sha256((spec.fingerprint() + text).encode()).hexdigest()
    return h[:16]


def _trial_result(spec: TuneSpec, rows: list[dict]):
    """(values, constraints, attrs) of one trial, or an error string if runs failed."""
    failed = [r for r in rows if r["status"] == "failed"]
    if failed:
        return (
            f"{len(failed)} of {len(rows)} training runs: the integrator failed "
            f"(first: {failed[0]['message']})"
        )
    s = summarize(rows)
    attrs = {k: (v if not isinstance(v, float) or math.isfinite(v) else None) for k, v in s.items()}
    attrs["nfev"] = int(sum(r["nfev"] for r in rows))
    return objectives(rows, spec), constraints(rows, spec), attrs


def _n_workers(client) -> int:
    if client is None:
        import numba

        return int(numba.get_num_threads())
    from ..sweeps.execute import n_workers_of

    return n_workers_of(client)


def trial_bar(total: int, done: int, desc: str, enabled: bool):
    """A tqdm bar of trials on stderr (None when not ``enabled``); tune and falsify."""
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=min(done, total),
        desc=desc,
        unit="trial",
        file=sys.stderr,
        dynamic_ncols=True,
    )


class _Bar:
    """tqdm on stderr: trials done / total, best feasible value so far, ETA."""

    def __init__(self, spec: TuneSpec, study, enabled: bool):
        self.spec = spec
        done = st.counted(study)
        self.best = _best_value(spec, done)
        self.bar = trial_bar(spec.trials, len(done), f"tune {spec.name}", enabled)
        self._postfix()

    def _postfix(self):
        if self.bar is not None:
            text = "no feasible trial yet" if self.best is None else f"{self.best:.4g}"
            self.bar.set_postfix_str(f"best {text}")

    def update_trial(self, trial) -> None:
        if st.is_done(trial) and st.feasible(trial) and trial.user_attrs.get("objective"):
            v = trial.user_attrs["objective"][0]
            if self.best is None or v < self.best:
                self.best = v
        if self.bar is not None:
            self.bar.update(1)
            self._postfix()

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _best_value(spec: TuneSpec, trials) -> float | None:
    vals = [
        t.user_attrs["objective"][0]
        for t in trials
        if t.user_attrs.get("objective") is not None and st.feasible(t)
    ]
    return min(vals) if vals else None


def _bar(spec, study, enabled) -> _Bar:
    return _Bar(spec, study, enabled)


def read_report(out: str | Path) -> dict:
    """The report.json of a finished tuning folder."""
    return json.loads((Path(out) / "report.json").read_text(encoding="utf-8"))
