"""The Optuna study: storage in ``DIR``, deterministic ask/tell, resume, retry.

Storage: Optuna's ``JournalStorage`` on a ``JournalFileBackend`` (``DIR/study.journal``), an
append-only log that survives a killed driver (every ask and tell is one appended record,
flushed at once; synced to disk once per finished trial: :mod:`.journal`).

Determinism: trials are asked ``batch`` at a time, evaluated in parallel and told **in ask
order**; before each round the sampler is rebuilt with a seed derived from ``(seed, round)``,
so the same spec gives the same trials whatever the number of workers, and a resumed study
continues exactly as an uninterrupted one would.

Trial states:

* COMPLETE: every training run finished or diverged; values and constraints stored;
* FAIL with user attr ``error``: the evaluation raised (counted as done; ``--retry-failed``
  reruns it, with its parameters, and drops the old one from the report);
* RUNNING left by a killed driver (or the batch in flight at Ctrl-C): on the next start it
  is marked FAIL (``interrupted``) and its parameters are enqueued again, in order, so no
  asked trial is lost and no finished trial is repeated.

Feasibility: TPE, NSGA-II and GP get the constraints (``Trial.set_constraint``); CMA-ES and random
sampling get them folded into the value (infeasible: ``PENALTY * (1 + violation)``).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from pathlib import Path

from ..errors import InputError
from .objective import PENALTY
from .spec import TuneSpec

JOURNAL = "study.journal"
CONSTRAINT_NAMES = ("stable", "effort")  #: Trial.set_constraint keys, objective.constraints order
SUPERSEDED = "superseded"  #: study user attr: numbers of failed trials rerun by --retry-failed


def quiet_optuna() -> None:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)


def storage(out: Path):
    """The journal storage of the study in ``out`` (created on first use)."""
    from optuna.storages import JournalStorage

    from .journal import journal_backend

    out.mkdir(parents=True, exist_ok=True)
    return JournalStorage(journal_backend(str(out / JOURNAL)))


def round_seed(seed: int, round_no: int) -> int:
    """The sampler seed of one ask round (independent of how many rounds ran before)."""
    h = hashlib.sha256(f"{seed}:{round_no}".encode()).digest()
    return int.from_bytes(h[:4], "little")


def make_sampler(spec: TuneSpec, seed: int):
    """The spec's sampler, seeded (constraints come from ``Trial.set_constraint``)."""
    import warnings

    import optuna.samplers as s
    from optuna.exceptions import ExperimentalWarning

    warnings.filterwarnings("ignore", category=ExperimentalWarning, module="optuna")
    startup = max(10, 2 * spec.batch)
    if spec.sampler == "tpe":
        return s.TPESampler(
            seed=seed, n_startup_trials=startup, multivariate=True, constant_liar=True
        )
    if spec.sampler == "nsga2":
        return s.NSGAIISampler(seed=seed, population_size=max(8, 2 * spec.batch))
    if spec.sampler == "cmaes":
        try:
            import cmaes  # noqa: F401
        except ImportError:
            raise InputError(
                f"{spec.source}: sampler: cmaes needs the cmaes package (pip install cmaes); "
                "use tpe"
            ) from None
        return s.CmaEsSampler(seed=seed, n_startup_trials=startup, warn_independent_sampling=False)
    if spec.sampler == "gp":
        try:
            import torch  # noqa: F401
        except ImportError:
            raise InputError(
                f"{spec.source}: sampler: gp needs PyTorch (pip install torch); use tpe"
            ) from None
        return s.GPSampler(seed=seed, n_startup_trials=startup)
    return s.RandomSampler(seed=seed)


def folds_constraints(spec: TuneSpec) -> bool:
    return spec.sampler in ("cmaes", "random")


def told_values(spec: TuneSpec, values: list[float], cons: list[float]) -> list[float]:
    """The values given to Optuna (constraints folded in for samplers without them)."""
    values = [min(v, PENALTY) for v in values]
    if folds_constraints(spec):
        viol = sum(max(0.0, c) for c in cons)
        if viol > 0:
            return [PENALTY * (1.0 + viol)] * len(values)
    return values


def round_name(spec: TuneSpec, r: int) -> str:
    """The study of retune round ``r`` (0: the search itself) of the falsification loop."""
    return spec.name if r == 0 else f"{spec.name}/round-{r}"


def open_study(spec: TuneSpec, out: Path, fingerprint: str, r: int = 0):
    """Create or load the study of ``spec`` (round ``r``) in ``out``; refuse another spec's."""
    import optuna

    quiet_optuna()
    store = storage(out)
    names = optuna.get_all_study_names(storage=store)
    others = [n for n in names if n != spec.name and not n.startswith(f"{spec.name}/round-")]
    if others:
        raise InputError(
            f"{out}: study: this folder holds study {others[0]!r}, not {spec.name!r}; "
            "use a new --out (one study per folder)"
        )
    directions = ["minimize"] * len(spec.objective_names)
    study = optuna.create_study(
        storage=store,
        study_name=round_name(spec, r),
        directions=directions,
        sampler=make_sampler(spec, round_seed(spec.seed, 0)),
        load_if_exists=True,
    )
    old = study.user_attrs.get("fingerprint")
    if old is None:
        study.set_user_attr("fingerprint", fingerprint)
        study.set_user_attr("objectives", list(spec.objective_names))
    elif old != fingerprint:
        raise InputError(
            f"{out}: study: this folder holds study {spec.name!r} of a different spec "
            f"(fingerprint {old}, spec {fingerprint}); use a new --out or the spec it was made with"
        )
    return study


def _superseded(study) -> set[int]:
    return set(study.user_attrs.get(SUPERSEDED, []))


def is_done(t) -> bool:
    """A trial that counts toward ``trials``: complete, or failed by its evaluation."""
    from optuna.trial import TrialState

    return t.state == TrialState.COMPLETE or (
        t.state == TrialState.FAIL and "error" in t.user_attrs
    )


def counted(study) -> list:
    """Trials that count, minus failed ones superseded by a retry."""
    sup = _superseded(study)
    return [t for t in study.get_trials(deepcopy=False) if is_done(t) and t.number not in sup]


def recover(study) -> list[int]:
    """RUNNING trials (a killed driver) -> FAIL ``interrupted`` + the same params enqueued."""
    from optuna.trial import TrialState

    stale = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
    requeue(study, stale)
    return [t.number for t in stale]


def requeue(study, trials) -> None:
    from optuna.trial import TrialState

    st = study._storage  # the study's own storage object (public methods only)
    for t in trials:
        st.set_trial_user_attr(t._trial_id, "interrupted", True)
        st.set_trial_state_values(t._trial_id, TrialState.FAIL)
    for t in trials:
        study.enqueue_trial(dict(t.params), user_attrs={"requeued_from": t.number})


def retry_failed(study) -> list[int]:
    """Enqueue every failed (``error``) trial again and mark it superseded."""
    from optuna.trial import TrialState

    sup = _superseded(study)
    failed = [
        t
        for t in study.get_trials(deepcopy=False, states=(TrialState.FAIL,))
        if "error" in t.user_attrs and t.number not in sup
    ]
    for t in failed:
        study.enqueue_trial(dict(t.params), user_attrs={"retry_of": t.number})
    if failed:
        study.set_user_attr(SUPERSEDED, sorted(sup | {t.number for t in failed}))
    return [t.number for t in failed]


def waiting(study) -> int:
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.WAITING,)))


def optimise(
    spec: TuneSpec,
    study,
    dists: dict,
    evaluate: Callable[[list], list],
    on_told: Callable[[object], None] | None = None,
) -> None:
    """Ask / evaluate / tell in rounds until ``spec.trials`` trials count.

    ``evaluate(trials)`` returns, per trial, ``(values, constraints, attrs)`` or an error
    string. On KeyboardInterrupt the round in flight is re-enqueued and the interrupt raised.
    """
    from optuna.trial import TrialState

    while True:
        done = len(counted(study))
        todo = spec.trials - done
        if todo <= 0:
            return
        k = min(spec.batch, todo)
        study.sampler = make_sampler(spec, round_seed(spec.seed, done // spec.batch))
        trials = [study.ask(dists) for _ in range(k)]
        try:
            results = evaluate(trials)
        except KeyboardInterrupt:
            requeue(study, [study._storage.get_trial(t._trial_id) for t in trials])
            raise
        for t, res in zip(trials, results, strict=True):
            if isinstance(res, str):
                t.set_user_attr("error", res)
                frozen = study.tell(t, state=TrialState.FAIL)
            else:
                values, cons, attrs = res
                t.set_user_attr("summary", attrs)  # one journal record, not one per metric
                t.set_user_attr("objective", values)
                t.set_user_attr("constraints", cons)
                for name, c in zip(CONSTRAINT_NAMES, cons, strict=False):
                    t.set_constraint(name, c)
                told = told_values(spec, values, cons)
                frozen = study.tell(t, told if len(told) > 1 else told[0])
            if on_told is not None:
                on_told(frozen)


def summary_of(t) -> dict:
    """A trial's training summary (worst / mean of each metric, counts)."""
    return t.user_attrs.get("summary", t.user_attrs)


def feasible(t) -> bool:
    return all(c <= 0 for c in t.user_attrs.get("constraints", [1.0]))


def best_trials(spec: TuneSpec, trials: list) -> list:
    """Single objective: the best feasible trial; Pareto: the feasible non-dominated ones."""
    ok = [t for t in trials if t.user_attrs.get("objective") is not None and feasible(t)]
    if not ok:
        return []
    if not spec.pareto:
        return [min(ok, key=lambda t: (t.user_attrs["objective"][0], t.number))]
    return pareto_front(ok, lambda t: t.user_attrs["objective"])


def _dominates(w, v) -> bool:
    return all(a <= b for a, b in zip(w, v, strict=True)) and any(
        a < b for a, b in zip(w, v, strict=True)
    )


def pareto_front(items: list, key: Callable) -> list:
    """Non-dominated items (minimisation of every entry of ``key(item)``), in input order."""
    vals = [key(x) for x in items]
    out = []
    for i, v in enumerate(vals):
        dominated = any(_dominates(w, v) for j, w in enumerate(vals) if j != i)
        if not dominated and not any(vals[j] == v for j in range(i)):
            out.append(items[i])
    return out


def finite(v: float) -> float | None:
    return v if v is not None and math.isfinite(v) else None
