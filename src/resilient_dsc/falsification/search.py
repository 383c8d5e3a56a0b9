"""The search: Optuna maximises the violation measure over the box, in batches, resumably.

Parameters are the axis values of one profile (``phi_phase`` one parameter per subsystem,
``phi_phase_1..N``), on the box of each axis' distribution (``loguniform``: a log scale).

Samplers (all seeded, rebuilt before each round with a seed of ``(seed, segment, round)``,
so a resumed search asks exactly what an uninterrupted one would):

* ``cmaes`` (default): Optuna's ``CmaEsSampler`` with population = ``batch``, one generation
  per round, with **IPOP restarts**: when a run of CMA-ES stalls (its best has not risen by
  0.01 decade over :data:`PATIENCE` generations, or a generation's values all lie within
  1e-3) a new CMA-ES starts from a random point of the box with twice the population, up to
  ``restarts`` times. Each run is one Optuna study of the journal (``NAME``,
  ``NAME/restart-1``, ...): CMA-ES keeps its state in its own study's trials.
* ``tpe``: multivariate TPE with constant liar (one study);
* ``random``: uniform (log-uniform) draws (one study).

Storage: one ``JournalStorage`` file ``DIR/study.journal`` (append-only, synced), as
:mod:`resilient_dsc.tuning.study`; a killed driver's RUNNING trials are requeued on the next
start. Each trial records its 1-based ``index`` over the whole search (ask order), its
segment, the violation measure (its value) and the run's metrics.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..tuning import study as tst
from .spec import FalsifySpec

PATIENCE = 4  #: CMA-ES generations without a 0.01-decade gain before a restart
GAIN_TOL = 0.01
SPREAD_TOL = 1e-3
MAX_POPSIZE = 256


def param_names(spec: FalsifySpec, N: int) -> list[str]:
    """Search parameters in a fixed order (the keys of a sweep draw)."""
    out: list[str] = []
    for a in spec.axes:
        if a.name == "phi_phase":
            out.extend(f"phi_phase_{i}" for i in range(1, N + 1))
        else:
            out.append(a.name)
    return out


def box(spec: FalsifySpec, N: int) -> dict:
    """Optuna distributions of every parameter: the axis' interval, log for loguniform."""
    from optuna.distributions import FloatDistribution

    out = {}
    for a in spec.axes:
        d = FloatDistribution(a.low, a.high, log=a.dist == "loguniform")
        if a.name == "phi_phase":
            out.update({f"phi_phase_{i}": d for i in range(1, N + 1)})
        else:
            out[a.name] = d
    return out


def segment_name(spec: FalsifySpec, k: int) -> str:
    return spec.name if k == 0 else f"{spec.name}/restart-{k}"


def popsize(spec: FalsifySpec, k: int) -> int:
    return min(MAX_POPSIZE, spec.batch * 2**k) if spec.sampler == "cmaes" else spec.batch


def open_segments(spec: FalsifySpec, out: Path, fingerprint: str) -> list:
    """The studies of the search in ``out`` (segment 0 first); refuse another spec's folder."""
    import optuna

    tst.quiet_optuna()
    store = tst.storage(out)
    names = optuna.get_all_study_names(storage=store)
    others = [n for n in names if n != spec.name and not n.startswith(f"{spec.name}/restart-")]
    if others:
        raise InputError(
            f"{out}: study: this folder holds study {others[0]!r}, not {spec.name!r}; "
            "use a new --out (one search per folder)"
        )
    first = _create(spec, store, 0)
    old = first.user_attrs.get("fingerprint")
    if old is None:
        first.set_user_attr("fingerprint", fingerprint)
    elif old != fingerprint:
        raise InputError(
            f"{out}: study: this folder holds search {spec.name!r} of a different spec "
            f"(fingerprint {old}, spec {fingerprint}); use a new --out or the spec it was made with"
        )
    segments = [first]
    while segment_name(spec, len(segments)) in names:
        segments.append(_create(spec, store, len(segments)))
    return segments


def _create(spec: FalsifySpec, store, k: int):
    import optuna

    return optuna.create_study(
        storage=store,
        study_name=segment_name(spec, k),
        direction="maximize",
        sampler=optuna.samplers.RandomSampler(seed=0),
        load_if_exists=True,
    )


def make_sampler(spec: FalsifySpec, k: int, round_no: int, dists: dict):
    """The sampler of segment ``k``, round ``round_no`` (seeded; see the module docstring)."""
    import optuna.samplers as s
    from optuna.exceptions import ExperimentalWarning

    warnings.filterwarnings("ignore", category=ExperimentalWarning, module="optuna")
    seed = tst.round_seed(spec.seed + 100_003 * k, round_no)
    if spec.sampler == "tpe":
        return s.TPESampler(
            seed=seed,
            n_startup_trials=max(10, spec.batch),
            multivariate=True,
            constant_liar=True,
        )
    if spec.sampler == "random":
        return s.RandomSampler(seed=seed)
    try:
        import cmaes  # noqa: F401
    except ImportError:
        raise InputError(
            f"{spec.source}: sampler: cmaes needs the cmaes package (pip install cmaes, or "
            "the tune extra); or use tpe"
        ) from None
    kwargs: dict = {}
    if k > 0:  # a restart starts from a random point of the box
        kwargs["x0"] = _random_point(dists, tst.round_seed(spec.seed, 10_000 + k))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # x0 (restarts) is deprecated, works
        return s.CmaEsSampler(
            seed=seed,
            n_startup_trials=0,
            popsize=popsize(spec, k),
            warn_independent_sampling=False,
            **kwargs,
        )


def _random_point(dists: dict, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    out = {}
    for name, d in dists.items():
        if d.log:
            out[name] = float(math.exp(rng.uniform(math.log(d.low), math.log(d.high))))
        else:
            out[name] = float(rng.uniform(d.low, d.high))
    return out


def values_of(study) -> list[float]:
    """Values of the complete trials of one segment, in trial order."""
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    return [float(t.value) for t in sorted(trials, key=lambda t: t.number)]


def stalled(values: list[float], pop: int) -> bool:
    """CMA-ES run stalled: no 0.01-decade gain over PATIENCE generations, or collapsed."""
    g = len(values) // pop
    if g < 2:
        return False
    last = values[(g - 1) * pop : g * pop]
    if max(last) - min(last) < SPREAD_TOL:
        return True
    if g <= PATIENCE:
        return False
    before = max(values[: (g - PATIENCE) * pop])
    return max(values[: g * pop]) - before < GAIN_TOL


def counted(segments: list) -> list:
    """Trials that count (complete, or failed by their evaluation), every segment."""
    return [t for s in segments for t in tst.counted(s)]


def run_search(
    spec: FalsifySpec,
    segments: list,
    dists: dict,
    evaluate: Callable[[list], list],
    on_told: Callable[[object], None] | None = None,
) -> list:
    """Ask / evaluate / tell until ``spec.trials`` trials count; returns the segments.

    ``evaluate(trials)`` returns per trial ``(value, attrs)`` or an error string. On
    KeyboardInterrupt the round in flight is requeued and the interrupt raised.
    """
    from optuna.trial import TrialState

    for s in segments:
        tst.recover(s)
    while True:
        done = len(counted(segments))
        todo = spec.trials - done
        if todo <= 0:
            return segments
        k = len(segments) - 1
        study = segments[k]
        vals = values_of(study)
        if (
            spec.sampler == "cmaes"
            and k < spec.restarts
            and tst.waiting(study) == 0
            and stalled(vals, popsize(spec, k))
        ):
            segments.append(_create(spec, study._storage, k + 1))
            continue
        pop = popsize(spec, k)
        n = min(pop, todo)
        study.sampler = make_sampler(spec, k, len(tst.counted(study)) // pop, dists)
        trials = [study.ask(dists) for _ in range(n)]
        for j, t in enumerate(trials):
            t.set_user_attr("index", done + j + 1)
            t.set_user_attr("segment", k)
        try:
            results = evaluate(trials)
        except KeyboardInterrupt:
            tst.requeue(study, [study._storage.get_trial(t._trial_id) for t in trials])
            raise
        for t, res in zip(trials, results, strict=True):
            if isinstance(res, str):
                t.set_user_attr("error", res)
                frozen = study.tell(t, state=TrialState.FAIL)
            else:
                value, attrs = res
                t.set_user_attr("metrics", attrs)
                frozen = study.tell(t, value)
            if on_told is not None:
                on_told(frozen)
