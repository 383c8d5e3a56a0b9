"""After the search: the worst profile, ``worst.toml`` (checked to reproduce), the report
(``report.json``, ``report.md``) and the figures (``trajectory.png``, ``violation.png``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from .._atomic import write_text
from ..tuning.space import gain_table
from ..tuning.training import variation
from . import search as sr
from .spec import FalsifySpec

_HISTORY_KEYS = ("index", "segment", "violation", "violated", "params", "error")
REPRODUCE_RTOL = 1e-2  #: worst.toml reproduces the search when its bound agrees this well


def history(segments: list) -> list[dict]:
    """Every counted trial in index order: index, segment, value, violated, params, metrics."""
    rows = []
    for t in sr.counted(segments):
        m = t.user_attrs.get("metrics") or {}
        rows.append(
            {
                "index": int(t.user_attrs.get("index", 0)),
                "segment": int(t.user_attrs.get("segment", 0)),
                "violation": None if t.value is None else float(t.value),
                "violated": bool(m.get("violated", False)),
                "error": t.user_attrs.get("error"),
                "params": dict(t.params),
                "metrics": {k: v for k, v in m.items() if k != "violated"},
            }
        )
    return sorted(rows, key=lambda r: r["index"])


def worst_of(hist: list[dict]) -> dict | None:
    """The trial of largest violation (earliest on ties); None if no trial finished."""
    done = [h for h in hist if h["violation"] is not None]
    return max(done, key=lambda h: (h["violation"], -h["index"])) if done else None


def worst_scenario(spec: FalsifySpec, scenario, gains, setup, draw: dict):
    """The scenario of the worst profile: gains, phi_i(t), x_i(0), horizon and solver fixed."""
    from ..sim.batch import apply_variation

    sc = apply_variation(scenario.with_gains(gains), variation(draw, scenario.N))
    solver = dict(scenario.solver)
    solver.update({k: v for k, v in dict(setup.solver).items() if k != "max_nfev"})
    return sc.replace(
        name=f"{scenario.name}-worst",
        description=f"{scenario.name}: the worst profile found by resilient-dsc falsify "
        f"({spec.name})",
        horizon=float(setup.horizon),
        solver=tuple(sorted(solver.items())),
    )


def write_worst(spec: FalsifySpec, sc, out: Path, worst: dict) -> Path:
    from ..theory import write_scenario

    header = (
        f"Worst profile found by: resilient-dsc falsify (spec {spec.name}, trial "
        f"{worst['index']}, violation measure {worst['violation']:+.4g})\n"
        f"Reproduce it: resilient-dsc run {out / 'worst.toml'}\n"
        "Search, margin and history: report.md in this folder"
    )
    return write_scenario(sc, out / "worst.toml", header)


def reproduce(path: Path, setup) -> dict:
    """Run ``worst.toml`` as ``resilient-dsc run`` would (its own horizon and [solver])."""
    from ..front import simulate
    from ..scenarios import load_scenario

    solver = dict(setup.solver)
    req = setup.requirement
    res = simulate(load_scenario(path), max_nfev=solver.get("max_nfev"), requirement=req)
    ubs = [s["ultimate_bound"] for s in res.summary()]
    ub = max(float(u) for u in ubs) if res.status == "ok" and None not in ubs else None
    out = {"status": res.status, "ultimate_bound": ub, "message": res.message}
    if req is not None:
        out["robustness"] = res.info["requirement"]["robustness"]
    return out


def write_outputs(
    *, spec: FalsifySpec, out: Path, segments: list, scenario, gains, setup, plots: bool
) -> dict:
    """Everything after the search; returns the report dict."""
    hist = history(segments)
    worst = worst_of(hist)
    first = next((h["index"] for h in hist if h["violated"]), None)
    sessions = segments[0].user_attrs.get("sessions", [])
    report: dict = {
        "name": spec.name,
        "scenario": spec.scenario,
        "controller": spec.controller or "the scenario's own",
        "gains": gain_table(gains),
        "sampler": spec.sampler,
        "batch": spec.batch,
        "restarts_used": len(segments) - 1,
        "box": [
            {"axis": a.name, "low": a.low, "high": a.high, "scale": _scale(a)} for a in spec.axes
        ],
        "violation_rule": {
            "stable_bound": spec.violation.stable_bound,
            "max_abs_u": spec.violation.max_abs_u,
            "stl": spec.violation.stl,
            "formula": None if setup.requirement is None else setup.requirement.text,
        },
        "margin_units": "decades" if setup.requirement is None else "robustness",
        "horizon": setup.horizon,
        "solver": dict(setup.solver),
        "trials": {
            "counted": len(hist),
            "target": spec.trials,
            "violating": sum(h["violated"] for h in hist),
            "errors": sum(h["error"] is not None for h in hist),
        },
        "sessions": sessions,
        "search_wall_s": round(sum(s.get("wall_s", 0.0) for s in sessions), 3),
        "violated": first is not None,
        "first_violation": first,
        "margin": None if worst is None else -worst["violation"],
        "worst": worst,
        "history": [{k: h[k] for k in _HISTORY_KEYS} for h in hist],
        "files": ["study.journal"],
    }
    if worst is not None:
        sc = worst_scenario(spec, scenario, gains, setup, worst["params"])
        path = write_worst(spec, sc, out, worst)
        rep = reproduce(path, setup)
        ub, ub0 = rep["ultimate_bound"], worst["metrics"].get("ultimate_bound")
        rep["search_ultimate_bound"] = ub0
        rep["agrees"] = (
            ub is not None and ub0 is not None and abs(ub - ub0) <= REPRODUCE_RTOL * abs(ub0)
        ) or (ub is None and worst["metrics"].get("status") in ("diverged", "failed"))
        if setup.requirement is not None:  # the formula's robustness, from the rerun
            rho, rho0 = rep["robustness"], worst["metrics"].get("robustness")
            rep["search_robustness"] = rho0
            rep["agrees"] = rep["agrees"] and (
                (rho0 is None and not math.isfinite(rho))
                or (rho0 is not None and abs(rho - rho0) <= REPRODUCE_RTOL * max(abs(rho0), 1e-6))
            )
        report["reproduced"] = rep
        report["files"].append("worst.toml")
        if plots:
            from ..plots import save_figure
            from .figures import trajectory_figure, violation_figure

            save_figure(
                trajectory_figure(spec, scenario, gains, sc, setup),
                out / "trajectory.png",
                dpi=110,
                tight=False,
            )
            save_figure(violation_figure(spec, hist, first), out / "violation.png", dpi=110)
            report["files"] += ["trajectory.png", "violation.png"]
    report["files"] += ["report.json", "report.md"]
    write_text(out / "report.json", json.dumps(_json(report), indent=2, allow_nan=False) + "\n")
    write_text(out / "report.md", markdown(spec, report))
    return report


def _scale(a) -> str:
    return "log" if a.dist == "loguniform" else "linear"


def _json(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json(v) for v in x]
    return x


def _g(v, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool | int | str):
        return str(v)
    return f"{v:.{digits}g}"


def markdown(spec: FalsifySpec, r: dict) -> str:
    """report.md: setup, verdict, worst profile, reproduction, files."""
    if r["violation_rule"]["formula"] is not None:
        rule = (
            f"every run meets the STL formula `{r['violation_rule']['formula']}` (robustness "
            ">= 0; the measure is minus the robustness)"
        )
    else:
        rule = f"every run ends with ultimate bound < {spec.violation.stable_bound:g}" + (
            f" and peak |u| <= {spec.violation.max_abs_u:g}" if spec.violation.max_abs_u else ""
        )
    box = ", ".join(
        f"{b['axis']} in [{b['low']:g}, {b['high']:g}] ({b['scale']})" for b in r["box"]
    )
    lines = [
        f"# Falsification report: {spec.name}",
        "",
        f"Scenario `{spec.scenario}`, controller {r['controller']}, sampler `{spec.sampler}` "
        f"(batch {spec.batch}, {r['restarts_used']} restart(s)), horizon {r['horizon']:g} s.",
        "",
        f"Requirement: {rule}. Box searched: {box}.",
        "",
        f"Trials: {r['trials']['counted']} of {r['trials']['target']} "
        f"({r['trials']['violating']} violating, {r['trials']['errors']} errors); "
        f"search wall time {r['search_wall_s']:.1f} s over {len(r['sessions'])} session(s).",
        "",
    ]
    w = r["worst"]
    if w is None:
        lines += ["**No trial finished.**", ""]
    else:
        verdict = (
            f"**Violation found**: first at trial {r['first_violation']}."
            if r["violated"]
            else f"**No violation found** within {r['trials']['counted']} trials."
        )
        m = w["metrics"]
        lines += [
            verdict,
            "",
            f"Margin (minus the largest violation measure, {r['margin_units']}): "
            f"**{r['margin']:+.4g}**.",
            "",
            f"## Worst profile (trial {w['index']}, violation measure {w['violation']:+.4g})",
            "",
            "| axis | value |",
            "|---|---|",
            *(f"| {k} | {v:.6g} |" for k, v in w["params"].items()),
            "",
            f"Status {m.get('status')}, ultimate bound {_g(m.get('ultimate_bound'))}, peak "
            f"abs(u) {_g(m.get('max_abs_u'))}, IAE x1 {_g(m.get('iae_x1'))}, settling time "
            f"{_g(m.get('settling_time'))} s"
            + (f", robustness {_g(m.get('robustness'))}." if "robustness" in m else "."),
            "",
        ]
        rep = r.get("reproduced")
        if rep:
            lines += [
                f"`resilient-dsc run worst.toml`: status {rep['status']}, ultimate bound "
                f"{_g(rep['ultimate_bound'])} (search: {_g(rep['search_ultimate_bound'])})"
                + (
                    f", robustness {_g(rep['robustness'])} (search: {_g(rep['search_robustness'])})"
                    if "robustness" in rep
                    else ""
                )
                + "; "
                f"reproduces: {'yes' if rep['agrees'] else 'no'}.",
                "",
            ]
    lines += ["Files: " + ", ".join(f"`{f}`" for f in r["files"]), ""]
    return "\n".join(lines)
