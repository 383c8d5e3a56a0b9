"""After the search: choose, validate, write ``tuned.toml``, ``report.json``/``report.md`` and
the figures (``pareto.png``, ``convergence.png``, ``trajectories.png``)."""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .._atomic import write_text
from . import study as st
from .evaluate import RunSetup, run_jobs
from .objective import summarize
from .space import gain_table, gains_of, param_names
from .spec import TuneSpec
from .training import variation
from .validate import (
    compare_with_start,
    nominal_probe,
    run_candidates,
    suggested_gains,
    table_row,
    theorem_summary,
)
from .verdict import constraint_text, verdict

_TRIAL_KEYS = ("objective", "constraints", "own_gains", "requeued_from", "retry_of")
MAX_PARETO = 8  #: Pareto points validated (spread along the front)
_LABEL = {"tuned": "tuned", "own": "scenario's own", "suggest": "check --suggest"}


def write_outputs(
    *,
    spec: TuneSpec,
    out: Path,
    study,
    scenario,
    base,
    setup: RunSetup,
    train,
    val_draws,
    client,
    plots: bool,
    rounds: list[dict] | None = None,
    validate: bool,
    progress: bool,
    start_trial: str | None = None,
    front_points: int = MAX_PARETO,
) -> dict:
    """Everything after the search; returns the report dict (``_gains``: the chosen gains)."""
    say = (lambda m: print(m, file=sys.stderr)) if progress else (lambda m: None)
    trials = st.counted(study)
    complete = [t for t in trials if t.user_attrs.get("objective") is not None]
    feas = [t for t in complete if st.feasible(t)]
    best = st.best_trials(spec, trials)
    chosen = choose_trial(spec, best)
    sessions = study.user_attrs.get("sessions", [])
    report: dict = {
        "name": spec.name,
        "scenario": spec.scenario,
        "controller": spec.controller,
        "sampler": spec.sampler,
        "batch": spec.batch,
        "objectives": list(spec.objective_names),
        "risk": spec.risk_label,
        "stable_bound": spec.stable_bound,
        "max_abs_u": spec.max_abs_u,
        "training": {
            "samples": len(train),
            "drawn": spec.samples,
            "counterexamples": len(train) - spec.samples,
            "seed": spec.training_seed,
            "solver": spec.solver.kwargs(),
        },
        "trials": {
            "counted": len(trials),
            "complete": len(complete),
            "feasible": len(feas),
            "failed": len(trials) - len(complete),
            "target": spec.trials,
        },
        "sessions": sessions,
        # sessions that evaluated trials (a resume with nothing left only validates)
        "search_wall_s": round(
            sum(s.get("wall_s", 0.0) for s in sessions if s.get("trials_run")), 3
        ),
        "files": [st.JOURNAL],
        # the starting gains as a trial of the study (enqueued first), or why they are not
        "start_trial": start_trial or "trial #0 of the study (enqueued first)",
    }
    if rounds:
        report["falsify_rounds"] = rounds
        report["files"] += [r["folder"] for r in rounds if "folder" in r]
    # the scenario's own gains on the training set (marked in pareto.png)
    own_train = run_jobs(setup, [(gain_table(base), train)], client)[0]
    ok = not isinstance(own_train, str)
    report["own_training"] = _clean(summarize(own_train)) if ok else None
    if chosen is None:
        report["chosen"] = None
        report["note"] = (
            "no trial met every constraint on the training set; the Pareto front of the "
            "complete trials is in pareto.png"
        )
    else:
        report["chosen"] = {
            "trial": chosen.number,
            "study": study.study_name,
            "params": dict(chosen.params),
            "objective": chosen.user_attrs["objective"],
            "training": _clean(
                {k: v for k, v in st.summary_of(chosen).items() if k not in _TRIAL_KEYS}
            ),
        }
    gains = gains_of(spec, base, chosen.params) if chosen is not None else None
    report["_gains"] = gains
    if gains is not None:
        report["chosen"]["gains"] = gain_table(gains)
    val_rows: dict[str, list[dict]] = {}
    if validate:
        t0 = time.perf_counter()
        N = scenario.N
        vset = [variation(d, N) for d in val_draws]
        vsetup = replace(setup, solver=tuple(sorted(spec.validation_solver.kwargs().items())))
        cands: dict[str, list] = {}
        if gains is not None:
            cands["tuned"] = gains
        cands["own"] = base
        sugg_note = None
        if not spec.validation_suggest:
            sugg_note = "not run (validation.suggest = false)"
        elif spec.controller in ("proposed", "nonadaptive"):
            say("tune: check --suggest gains ...")
            umax = _nominal_u(vsetup, base, client)
            report["own_nominal_u_max"] = umax
            sugg, sugg_note = suggested_gains(scenario, base, umax)
            if sugg is not None:
                why = nominal_probe(vsetup, sugg, client)
                if why is None:
                    cands["suggest"] = sugg
                else:
                    sugg_note = f"not validated: {why}"
                    report["suggest_gains"] = gain_table(sugg)
        else:
            sugg_note = "check --suggest concerns the proposed controller only"
        report["suggest_note"] = sugg_note
        if spec.pareto:
            for t in _spread(best, front_points) if front_points > 0 else []:
                if chosen is None or t.number != chosen.number:
                    cands[f"pareto #{t.number}"] = gains_of(spec, base, t.params)
        say(f"tune: validating {len(cands)} gain set(s) on {len(vset)} held-out profiles ...")
        val_rows = run_candidates(vsetup, cands, vset, client)
        report["validation"] = [table_row(_LABEL.get(k, k), rows) for k, rows in val_rows.items()]
        report["validation_set"] = {
            "samples": spec.validation_samples,
            "seed": spec.validation_seed,
            "disjoint_from_training": True,
            "solver": spec.validation_solver.kwargs() or "the scenario's own",
        }
        report["validation_wall_s"] = round(time.perf_counter() - t0, 3)
        if "tuned" in val_rows:
            # never worse than the start: a choice the starting gains dominate is not handed over
            cmp = compare_with_start(spec, val_rows["tuned"], val_rows["own"])
            report["start_comparison"] = cmp
            stands = cmp["start_dominates"]
            report["handed_over"] = "start" if stands else "tuned"
            handed = base if stands else gains
            report["_gains"] = handed
            if stands:
                say(f"tune: the starting gains stand: {cmp['why']}")
            if spec.validation_suggest:
                say("tune: check on the handed-over gains ...")
                report["theorem"] = theorem_summary(
                    scenario, handed, _nominal_u(vsetup, handed, client)
                )
            report["targets"] = _targets(spec, val_rows)
            report["verdict"] = verdict(
                val_rows["own" if stands else "tuned"], spec.stable_bound, spec.max_abs_u
            )
            tuned_path = _write_tuned(spec, scenario, handed, out, report)
            report["files"].append(tuned_path.name)
    if plots:
        from ..plots import save_figure
        from .figures import convergence_figure, pareto_figure, trajectories_figure

        pareto = pareto_figure(spec, complete, best, chosen, report)
        save_figure(pareto, out / "pareto.png", dpi=110, tight=False)
        save_figure(convergence_figure(spec, trials), out / "convergence.png", dpi=110, tight=False)
        report["files"] += ["pareto.png", "convergence.png"]
        if "tuned" in val_rows:
            k = _worst_profile(spec, val_rows["tuned"])
            fig = trajectories_figure(
                scenario, base, gains, variation(val_draws[k], scenario.N), val_draws[k], vsetup
            )
            save_figure(fig, out / "trajectories.png", dpi=110, tight=False)
            report["trajectories_profile"] = {"index": k + 1, **val_draws[k]}
            report["files"].append("trajectories.png")
    report["files"] += ["report.json", "report.md"]
    public = {k: v for k, v in report.items() if not k.startswith("_")}
    write_text(out / "report.json", json.dumps(public, indent=2, allow_nan=False) + "\n")
    write_text(out / "report.md", markdown(spec, public))
    return report


# ----------------------------------------------------------------------------- choosing
def choose_trial(spec: TuneSpec, best: list):
    """Single objective: the best trial; Pareto: the point nearest the ideal, each objective
    normalised to [0, 1] over the front on a log scale (the metrics are positive and a front
    spans decades: on a linear scale the point nearest the ideal is pulled to the far end of
    the objective that spans most)."""
    if not best:
        return None
    if not spec.pareto or len(best) == 1:
        return best[0]
    vals = np.log10(np.maximum([t.user_attrs["objective"] for t in best], 1e-300))
    lo, hi = vals.min(axis=0), vals.max(axis=0)
    norm = (vals - lo) / np.where(hi > lo, hi - lo, 1.0)
    return best[int(np.argmin(np.linalg.norm(norm, axis=1)))]


def _spread(front: list, k: int) -> list:
    if len(front) <= k:
        return front
    order = sorted(front, key=lambda t: t.user_attrs["objective"][0])
    idx = np.unique(np.round(np.linspace(0, len(order) - 1, k)).astype(int))
    return [order[i] for i in idx]


def _nominal_u(setup: RunSetup, gains, client) -> list[float]:
    """Peak |u_i| per subsystem of ``gains`` on the scenario's own profile (the A2 box)."""
    from ..sim.batch import simulate_batch
    from ..sweeps.run import load_base

    run = simulate_batch(
        load_base(setup.ref),
        [{"gains": gain_table(gains)}],
        controller=setup.controller,
        horizon=setup.horizon,
        **dict(setup.solver),
    )[0]
    return [float(s["max_abs_u"]) for s in run["subsystems"]]


def _worst_profile(spec: TuneSpec, rows: list[dict]) -> int:
    """Index of the validation profile worst for the tuned gains (per-run objective)."""

    def cost(r):
        if r["status"] not in ("stable", "unstable"):
            return math.inf
        return sum(w * float(r[m]) for m, w in spec.minimize)

    return int(np.argmax([cost(r) for r in rows]))


def _targets(spec: TuneSpec, rows: dict[str, list[dict]]) -> dict:
    t, o = table_row("tuned", rows["tuned"]), table_row("own", rows["own"])
    ratio = None
    if t["worst_max_abs_u"] and o["worst_max_abs_u"]:
        ratio = o["worst_max_abs_u"] / t["worst_max_abs_u"]
    ub = t["worst_ultimate_bound"]
    sb = math.inf if spec.stable_bound is None else spec.stable_bound  # None: STL only
    return {
        "zero_not_stable": t["not_stable"] == 0,
        "worst_ultimate_bound_below_stable_bound": ub is not None and ub <= sb,
        "peak_u_reduction_vs_own": ratio,
        "peak_u_reduction_at_least_5x": ratio is not None and ratio >= 5.0,
    }


TUNED = "tuned.toml"  #: only gains that passed validation get this name
FAILED = "failed-validation.toml"


def _write_tuned(spec: TuneSpec, scenario, gains, out: Path, report: dict) -> Path:
    """``tuned.toml`` for gains that passed validation, else ``failed-validation.toml``."""
    from ..theory import write_scenario

    v = report["verdict"]
    ch = report["chosen"]
    passed = v["passed"]
    stands = report.get("handed_over") == "start"
    what = (
        f"the starting gains of {scenario.name}, which stand: resilient-dsc tune ({spec.name}) "
        "found no improvement on them"
        if stands
        else f"gains tuned by resilient-dsc tune ({spec.name})"
    )
    tuned = scenario.with_gains(gains).replace(
        name=f"{scenario.name}-{'tuned' if passed else 'failed-validation'}",
        description=f"{scenario.name} with {what}" + ("" if passed else ": FAILED VALIDATION"),
    )
    head = (
        f"Passed validation: 0 of {v['runs']} held-out profiles break the constraints "
        f"(95% upper bound on the failure rate {v['failure_rate_upper_bound']:.3g})"
        if passed
        else f"FAILED VALIDATION: {v['failures']} of {v['runs']} held-out profiles break the "
        "constraints; do not use these gains as they are"
    )
    if stands:
        head += (
            f"\nThe starting gains stand, not the search's choice (trial {ch['trial']}): "
            f"{report['start_comparison']['why']}"
        )
    header = (
        f"{head}\n"
        f"Tuned by: resilient-dsc tune (spec {spec.name}, trial {ch['trial']}, sampler "
        f"{spec.sampler}, {report['training']['samples']} training profiles, risk "
        f"{spec.risk_label})\n"
        f"Validation and comparison: report.md in this folder"
    )
    keep, drop = (TUNED, FAILED) if passed else (FAILED, TUNED)
    (out / drop).unlink(missing_ok=True)  # a stale file of an earlier verdict would mislead
    return write_scenario(tuned, out / keep, header)  # atomic


def _clean(d: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


# ----------------------------------------------------------------------------- markdown
def _g(v, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, int):
        return str(v)
    return f"{v:.{digits}g}"


def markdown(spec: TuneSpec, r: dict) -> str:
    """report.md: setup, chosen gains, the validation table, targets, files."""
    lines = [
        f"# Tuning report: {spec.name}",
        "",
        f"Scenario `{spec.scenario}`, controller `{spec.controller}`, sampler `{spec.sampler}` "
        f"(batch {spec.batch}), objective {', '.join(r['objectives'])} with risk "
        f"`{r['risk']}`, constraints: {constraint_text(spec)}.",
        "",
        f"Trials: {r['trials']['counted']} of {r['trials']['target']} "
        f"({r['trials']['feasible']} feasible, {r['trials']['failed']} failed); "
        f"search wall time {r['search_wall_s']:.1f} s over {len(r['sessions'])} session(s); "
        f"{r['training']['samples']} training profiles (seed {spec.training_seed}"
        + (
            f"; {r['training']['counterexamples']} of them found by the falsifier)."
            if r["training"]["counterexamples"]
            else ")."
        ),
        "",
    ]
    for fr in r.get("falsify_rounds", []):
        if "folder" not in fr:
            lines += [f"Falsify round {fr['round']}: {fr['note']}.", ""]
            continue
        what = (
            f"violated (first at trial {fr['first_violation']}, {fr['violating_trials']} "
            f"violating, worst ultimate bound {_g(fr['worst_ultimate_bound'])}); "
            f"{len(fr.get('added', []))} profile(s) added"
            if fr["violated"]
            else f"nothing found, margin {_g(fr['margin'])} {fr.get('margin_units', 'decades')}"
        )
        lines += [
            f"Falsify round {fr['round']} (`{fr['folder']}`, gains of trial #{fr['trial']} of "
            f"study `{fr['study']}`, {fr['training_profiles']} training profiles): {what}.",
            "",
        ]
    ch = r.get("chosen")
    if ch is None:
        lines += [f"**{r.get('note')}**", ""]
    else:
        params = ", ".join(f"{k} = {v:.4g}" for k, v in ch["params"].items())
        lines += [
            f"Chosen trial #{ch['trial']}: {params}.",
            f"Starting gains: {r['start_trial']}.",
            "",
        ]
    if "validation" in r:
        vs = r["validation_set"]
        lines += [
            f"## Validation ({vs['samples']} held-out profiles, seed {vs['seed']}, solver "
            f"{vs['solver']})",
            "",
            "| gains | not stable | worst ultimate bound | mean ultimate bound | worst peak abs(u) "
            "| mean peak abs(u) | worst IAE x1 | mean IAE x1 | worst settling (s) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for row in r["validation"]:
            lines.append(
                f"| {row['gains']} | {row['not_stable']} of {row['runs']} | "
                f"{_g(row['worst_ultimate_bound'])} | {_g(row['mean_ultimate_bound'])} | "
                f"{_g(row['worst_max_abs_u'])} | {_g(row['mean_max_abs_u'])} | "
                f"{_g(row['worst_iae_x1'])} | {_g(row['mean_iae_x1'])} | "
                f"{_g(row['worst_settling_time'])} |"
            )
        lines += ["", f"check --suggest: {r.get('suggest_note')}", ""]
        if "targets" in r:
            t = r["targets"]
            lines += [
                "Targets: 0 runs not stable: "
                f"{'yes' if t['zero_not_stable'] else 'no'}; worst ultimate bound <= "
                f"{_g(spec.stable_bound)}: "
                f"{'yes' if t['worst_ultimate_bound_below_stable_bound'] else 'no'}; worst peak "
                f"abs(u) {_g(t['peak_u_reduction_vs_own'], 3)}x lower than the scenario's own "
                "gains.",
                "",
            ]
        sc = r.get("start_comparison")
        if sc:
            lines += [
                (
                    f"**The starting gains stand**: {sc['why']}; tuned.toml carries the "
                    "starting gains, not the choice of trial "
                    f"#{r['chosen']['trial']}."
                    if sc["start_dominates"]
                    else f"Against the starting gains on the held-out profiles: {sc['why']}."
                ),
                "",
            ]
        v = r.get("verdict")
        if v:
            lines += [
                f"Verdict: {v['failures']} of {v['runs']} held-out runs break the constraints; "
                f"one-sided {v['confidence']:.0%} Clopper-Pearson upper bound on the failure rate "
                f"{v['failure_rate_upper_bound']:.3g}; {v['runs_needed_for_target']} held-out runs "
                f"with no further failure would bring it under {v['target']:.0%}. "
                + (
                    "**Passed**: tuned.toml."
                    if v["passed"]
                    else f"**FAILED validation**: {FAILED}."
                ),
                "",
            ]
        th = r.get("theorem")
        if th and "failing" in th:
            what = "; ".join(th["failing"]) or "none"
            lines += [
                f"`resilient-dsc check tuned.toml`: all evaluable conditions hold: "
                f"{'yes' if th['all_hold'] else 'no'}; failing Theorem 1 conditions: {what}.",
                "",
            ]
        lines += [f"Validation wall time {r['validation_wall_s']:.1f} s.", ""]
    lines += ["Files: " + ", ".join(f"`{f}`" for f in r["files"]), ""]
    return "\n".join(lines)


def param_label(spec: TuneSpec, N: int) -> list[str]:
    return [n for n, _, _ in param_names(spec, N)]
