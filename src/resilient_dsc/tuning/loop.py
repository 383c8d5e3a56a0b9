"""Closing the loop (a ``[falsify]`` table): falsify the chosen gains, add the worst profiles
to the training set, continue the study, until the falsifier finds nothing in its budget.

Round ``r`` (1, 2, ...):

1. the gains chosen so far are falsified (:func:`resilient_dsc.falsification.falsify`, folder
   ``DIR/falsify-r``) over the ``[uncertainty]`` box against the ``[constraints]``
   (``stable_bound``, ``max_abs_u``), ``falsify.trials`` trials, seed ``seed + r``;
2. nothing violated: stop, these gains are the result; or ``rounds`` retunes done: stop;
3. else the ``falsify.add`` worst violating profiles join the training set and the study
   continues as study ``NAME/round-r`` of the same journal (the training set differs, so its
   values are not mixed with the earlier rounds'), warm-started with the best ``batch``
   feasible parameter sets of the previous round, for ``falsify.retune_trials`` trials.

Every step is deterministic and stored (the journal, each falsifier's folder), so a rerun
resumes where it stopped and asks exactly what an uninterrupted run would. The falsifier
sits above ``tune`` (it reuses tune's spec reader and runner), so it comes in as an
argument: ``falsifier(spec, r, gains, out, client) -> FalsifyResult``
(:func:`resilient_dsc.falsification.rounds.falsify_round`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from . import study as st
from .spec import TuneSpec


def counterexamples(history: list[dict], k: int) -> list[dict[str, float]]:
    """The ``k`` worst violating profiles (distinct), worst first, as training draws."""
    bad = [h for h in history if h["violated"] and h["violation"] is not None]
    bad.sort(key=lambda h: (-h["violation"], h["index"]))
    out: list[dict[str, float]] = []
    for h in bad:
        if h["params"] not in out:
            out.append(dict(h["params"]))
        if len(out) == k:
            break
    return out


def choose(spec: TuneSpec, study):
    from .report import choose_trial

    return choose_trial(spec, st.best_trials(spec, st.counted(study)))


def close_loop(
    *,
    spec: TuneSpec,
    out: Path,
    study,
    train_draws: list[dict],
    fingerprint: str,
    gains_of_params: Callable[[dict], list],
    optimise_round: Callable[[TuneSpec, object, list[dict]], None],
    falsifier: Callable,
    client,
    say: Callable[[str], None],
) -> tuple[object, list[dict], list[dict]]:
    """Run the rounds; returns (the last study, its training draws, one record per round)."""
    assert spec.falsify is not None
    rounds: list[dict] = []
    draws = list(train_draws)
    r = 0
    while True:
        chosen = choose(spec, study)
        if chosen is None:
            rounds.append({"round": r + 1, "note": "no feasible trial to falsify"})
            break
        r += 1
        say(
            f"tune: falsify round {r}: {spec.falsify.trials} trials on the gains of trial "
            f"#{chosen.number}"
        )
        res = falsifier(spec, r, gains_of_params(chosen.params), out / f"falsify-{r}", client)
        rec = {
            "round": r,
            "study": study.study_name,
            "trial": chosen.number,
            "folder": f"falsify-{r}",
            "violated": res.violated,
            "violating_trials": res.report["trials"]["violating"],
            "first_violation": res.first_violation,
            "margin": res.margin,
            "margin_units": res.report.get("margin_units", "decades"),
            "worst": None if res.worst is None else res.worst["params"],
            "worst_ultimate_bound": None
            if res.worst is None
            else res.worst["metrics"].get("ultimate_bound"),
            "training_profiles": len(draws),
        }
        rounds.append(rec)
        if not res.violated or r > spec.falsify.rounds:
            break
        added = counterexamples(res.report["history"], spec.falsify.add)
        rec["added"] = added
        previous = study
        draws = draws + added
        tag = hashlib.sha256(json.dumps(draws, sort_keys=True).encode()).hexdigest()[:8]
        study = st.open_study(spec, out, fingerprint, r)
        if study.user_attrs.get("training") is None:
            study.set_user_attr("training", tag)
        if not study.get_trials(deepcopy=False):
            for t in _warm(spec, previous):
                study.enqueue_trial(dict(t.params), user_attrs={"warm_from": t.number})
        say(f"tune: retune round {r}: {len(draws)} training profiles")
        sub = replace(spec, trials=spec.falsify.retune_trials, seed=spec.seed + 7919 * r)
        optimise_round(sub, study, draws)
    return study, draws, rounds


def _warm(spec: TuneSpec, study) -> list:
    ok = [t for t in st.counted(study) if t.user_attrs.get("objective") and st.feasible(t)]
    ok.sort(key=lambda t: (t.user_attrs["objective"][0], t.number))
    return ok[: spec.batch]
