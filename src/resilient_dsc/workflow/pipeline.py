"""``design(plant, out=...)``: plant -> starting gains -> tune + falsify -> exports -> report.

Stages (each timed; the times are in ``DIR/design.json`` and the report):

1. *start*: read the plant (controller tables optional, :mod:`.plant`), derive the starting
   gains (:mod:`.start`), check them (Theorem 1, A2, A3: :func:`resilient_dsc.theory.check`)
   and write ``DIR/start.toml``;
2. *tune*: :func:`resilient_dsc.tune` on a generated spec (``DIR/tune/spec.json``) over the
   uncertainty box (the user's or :func:`.start.default_uncertainty`), the falsifier in the
   loop, the starting gains as trial #0, then the held-out validation with its
   Clopper-Pearson bound; a choice the starting gains dominate is not handed over;
3. *exports* (only when the handed-over gains hold on every held-out profile):
   ``DIR/tuned.toml``, the C99 controllers ``DIR/c/controller_<i>.{c,h}``, the closed-loop
   FMU and one controller FMU per subsystem in ``DIR/fmu/``;
4. *map*: a robustness map of the result (:func:`resilient_dsc.sweep`, ``DIR/map/``);
5. *report*: ``DIR/report.html`` (:mod:`.html`).

Everything stored is resumable: rerunning the same command on the same folder continues the
study (its journal), the falsifier rounds and the map where they stopped.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._atomic import write_text
from ..errors import InputError
from .plant import load_plant
from .start import default_uncertainty, starting_gains, with_start

_KEYS = (
    "trials",
    "batch",
    "samples",
    "falsify_trials",
    "rounds",
    "add",
    "retune_trials",
    "validation",
    "horizon",
    "map_amplitudes",
    "map_frequencies",
    "map_samples",
    "rtol",
    "a2_samples",
)
#: budget presets: search trials (and batch), training profiles, falsifier rounds (trials, worst
#: profiles added, retune trials), held-out profiles, horizon, map size, rtol, A2 samples
BUDGETS: dict[str, dict[str, float]] = {
    name: dict(zip(_KEYS, values, strict=True))
    for name, values in {
        "tiny": (4, 2, 2, 4, 1, 1, 2, 4, 8.0, 3, 2, 1, 1e-4, 64),  # a test: seconds
        "quick": (16, 8, 6, 16, 1, 2, 8, 50, 20.0, 5, 4, 2, 1e-6, 1024),
        "standard": (48, 8, 8, 48, 2, 3, 16, 200, 20.0, 8, 6, 2, 1e-6, 1024),
    }.items()
}  # fmt: skip
DEFAULT_BUDGET = "standard"
DEFAULT_BOUND = 0.05  #: ultimate bound every run must end below (stable_bound)
EXIT_NOT_HELD = 5  #: design does not hold on the held-out profiles


@dataclass(frozen=True)
class DesignResult:
    """What :func:`design` leaves in ``out``."""

    out: Path
    holds: bool  #: the handed-over gains break no constraint on any held-out profile
    start_stands: bool | None  #: the starting gains dominated the search's choice
    verdict: dict | None
    tuned_path: Path | None  #: DIR/tuned.toml (only when ``holds``)
    report_path: Path
    timings: dict[str, float]
    files: list[str] = field(default_factory=list)
    summary: dict = field(default_factory=dict)


def parse_budget(text: str | Mapping | None) -> dict[str, float]:
    """A preset name, ``key=value,...`` overrides of the default preset, or both
    (``quick,validation=200``); a mapping overrides the default preset."""
    out = dict(BUDGETS[DEFAULT_BUDGET])
    if text is None:
        return out
    items: list[tuple[str, object]]
    if isinstance(text, Mapping):
        items = list(text.items())
    else:
        items = []
        for part in str(text).split(","):
            part = part.strip()
            if not part:
                continue
            if "=" not in part:
                if part not in BUDGETS:
                    raise InputError(
                        f"--budget: unknown preset {part!r} (known: {', '.join(BUDGETS)}; or "
                        "key=value with keys " + ", ".join(out) + ")"
                    )
                out = dict(BUDGETS[part])
                continue
            k, v = (s.strip() for s in part.split("=", 1))
            items.append((k, v))
    for k, v in items:
        if k not in out:
            raise InputError(f"--budget: unknown key {k!r} (known: {', '.join(out)})")
        try:
            val = float(v)
        except (TypeError, ValueError):
            raise InputError(f"--budget: {k}: expected a number, got {v!r}") from None
        if not (math.isfinite(val) and val > 0):
            raise InputError(f"--budget: {k}: must be > 0, got {v!r}")
        out[k] = val
    if out["horizon"] <= 5.0:
        raise InputError(f"--budget: horizon: must exceed 5 s, got {out['horizon']}")
    return out


def tune_spec(
    *,
    scenario: Path,
    start,
    axes: Mapping,
    budget: Mapping[str, float],
    bound: float,
    u_max_constraint: float | None,
    requirement: str | None,
    name: str,
) -> dict:
    """The tuning spec (the TOML layout, as a dict) design hands to :func:`resilient_dsc.tune`.

    Free gains around the starting ones (every bound contains the start, so it is trial #0):
    ``D`` in ``[1, 10 D0]``, ``alpha`` (every entry) in ``[alpha0 / 10, 10 alpha0]``, ``rho``
    in ``[rho0 / 100, 10 rho0]``, all log-scaled and shared by the subsystems; a Pareto front
    of the worst peak ``|u|`` and the worst IAE of ``x_{i,1}``.
    """
    g0 = start.gains
    D0 = max(g.D for g in g0)
    a0 = max(max(g.alpha) for g in g0)
    r0 = max(g.rho for g in g0)
    constraints: dict[str, object] = {"stable_bound": float(bound)}
    if u_max_constraint is not None:
        constraints["max_abs_u"] = float(u_max_constraint)
    if requirement is not None:
        constraints["stl"] = str(requirement)  # tune's [constraints] stl (requirements layer)
    b = budget
    rtol = float(b["rtol"])
    return {
        "name": name,
        "scenario": str(scenario),
        "controller": "proposed",
        "horizon": float(b["horizon"]),
        "trials": int(b["trials"]),
        "batch": int(b["batch"]),
        "seed": 1,
        "sampler": "tpe",
        "rtol": rtol,
        "atol": rtol * 1e-3,
        "max_nfev": 400_000,
        "free": {
            "per_subsystem": False,
            "D": {"low": 1.0, "high": max(10.0, 10.0 * D0), "log": True},
            "alpha": {"low": a0 / 10.0, "high": 10.0 * a0, "log": True},
            "rho": {"low": r0 / 100.0, "high": 10.0 * r0, "log": True},
        },
        "uncertainty": {"samples": int(b["samples"]), "seed": 1, **dict(axes)},
        "objective": {"minimize": ["max_abs_u", "iae_x1"], "risk": "worst"},
        "constraints": constraints,
        "falsify": {
            "rounds": int(b["rounds"]),
            "trials": int(b["falsify_trials"]),
            "add": int(b["add"]),
            "retune_trials": int(b["retune_trials"]),
        },
        "validation": {
            "samples": int(b["validation"]),
            "seed": 1000,
            "suggest": False,
            "rtol": rtol,
            "atol": rtol * 1e-3,
        },
    }


def map_spec(tuned: Path, axes: Mapping, budget: Mapping[str, float], bound: float) -> dict:
    """The robustness map: amplitude x frequency of phi_i, a little beyond the tuning box."""
    amp = axes.get("phi_amplitude", {"uniform": [0.0, 0.45]})
    frq = axes.get("phi_frequency", {"loguniform": [0.5, 10.0]})
    a_hi = min(0.95, 1.5 * float(list(amp.values())[0][1]))
    w_lo, w_hi = (float(v) for v in list(frq.values())[0])
    w_lo = max(w_lo, 1e-3)
    nw = int(budget["map_frequencies"])
    freqs = [round(float(w), 4) for w in np.geomspace(w_lo, max(w_hi, w_lo * 1.01), nw)]
    rtol = float(budget["rtol"])
    return {
        "name": "map",
        "scenario": str(tuned),
        "controllers": ["proposed"],
        "horizon": float(budget["horizon"]),
        "stable_bound": float(bound),
        "rtol": rtol,
        "atol": rtol * 1e-3,
        "max_nfev": 400_000,
        "grid": {
            "phi_amplitude": {
                "start": 0.0,
                "stop": round(a_hi, 4),
                "num": int(budget["map_amplitudes"]),
            },
            "phi_frequency": {"values": freqs},
        },
        "random": {
            "samples": int(budget["map_samples"]),
            "seed": 7,
            "x0_scale": {"uniform": [0.5, 1.5]},
            "phi_phase": {"uniform": [0.0, 6.283185307179586]},
        },
    }


def design(
    plant: str | Path,
    *,
    out: str | Path,
    bound: float | None = None,
    requirement: str | None = None,
    u_max: float | None = None,
    budget: str | Mapping | None = None,
    uncertainty: Mapping | None = None,
    progress: bool = True,
    exports: bool = True,
    binary: bool = True,
) -> DesignResult:
    """Design trusted gains for ``plant`` and write them, their exports and a report to ``out``.

    Parameters
    ----------
    plant : a plant/scenario ``.toml`` (``[subsystems.controller]`` tables optional) or a
        shipped name
    out : output folder (rerun the same call to resume)
    bound : the ultimate bound every run must end below (default 0.05)
    requirement : an STL requirement, passed to the tuning spec as ``[constraints] stl``
    u_max : a bound on every ``|u_i|``: the A2 box of the starting gains and a constraint
    budget : a preset (``tiny``, ``quick``, ``standard``) and/or ``key=value`` overrides
        (:data:`BUDGETS`)
    uncertainty : the ``[uncertainty]`` axes (tune-spec layout); default: around the plant's
        own ``phi_i`` (:func:`.start.default_uncertainty`)
    progress : stage lines and progress bars on stderr
    exports : write the C99 controllers and FMUs of a design that holds
    binary : compile the FMUs' binaries (a C compiler is needed)
    """
    from ..robust_tune import tune

    out = Path(out)
    say = (lambda m: print(m, file=sys.stderr, flush=True)) if progress else (lambda m: None)
    b = parse_budget(budget)
    bound = DEFAULT_BOUND if bound is None else float(bound)
    if not (math.isfinite(bound) and bound > 0):
        raise InputError(f"--bound: must be > 0, got {bound}")
    if u_max is not None and not (math.isfinite(float(u_max)) and float(u_max) > 0):
        raise InputError(f"--u-max: must be > 0, got {u_max}")
    _preflight(bound, u_max, requirement, uncertainty)
    timings: dict[str, float] = {}
    t_all = time.perf_counter()

    # 1. start
    t0 = time.perf_counter()
    say("design [1/5] starting gains from the plant (A2 estimate, pole placement) ...")
    pin = load_plant(plant)
    sc = pin.scenario
    out.mkdir(parents=True, exist_ok=True)  # after the input is read: bad input leaves nothing
    a2n = int(b["a2_samples"])
    a2s = 4 if a2n >= 1024 else 1  # local maximisations per psi_i,m of the A2 estimate
    start = starting_gains(sc, pin.given, u_max=u_max, samples=a2n, starts=a2s)
    start_sc = with_start(sc, start)
    if uncertainty is None:
        axes, box_why = default_uncertainty(sc)
        box_origin = "derived from the plant's sensitivities"
    else:
        axes = {k: v for k, v in dict(uncertainty).items() if k not in ("samples", "seed")}
        box_why = tuple(f"{k} = {v}" for k, v in axes.items())
        box_origin = "given by the user"
    from ..theory import check, write_scenario

    start_path = write_scenario(
        start_sc,
        out / "start.toml",
        "Starting gains derived by resilient-dsc design (the rule: report.html)",
    )
    umax_box = float(u_max) if u_max is not None else start.u_max
    check_start = check(start_sc, u_max=umax_box, samples=a2n, starts=a2s)
    timings["start"] = time.perf_counter() - t0

    # 2. tune + falsify + held-out validation
    t0 = time.perf_counter()
    spec = tune_spec(
        scenario=start_path.resolve(),
        start=start,
        axes=axes,
        budget=b,
        bound=bound,
        u_max_constraint=u_max,
        requirement=requirement,
        name=sc.name,
    )
    (out / "tune").mkdir(exist_ok=True)
    write_text(out / "tune" / "spec.json", json.dumps(spec, indent=2) + "\n")
    say(
        f"design [2/5] tune: {spec['trials']} trials x {spec['uncertainty']['samples']} "
        f"profiles, falsifier in the loop, then {spec['validation']['samples']} held-out "
        "profiles ..."
    )
    # no PNGs: report.html draws the same figures, interactive (matplotlib would cost ~1/4)
    # the held-out runs go to the choice and the start only (front_points=0): the report shows
    # the whole front on the training set
    res = tune(spec, out=out / "tune", progress=progress, plots=False, workers=None, front_points=0)
    rep = res.report
    timings["tune"] = time.perf_counter() - t0
    timings["tune_search"] = float(rep.get("search_wall_s", 0.0))
    timings["tune_validation"] = float(rep.get("validation_wall_s", 0.0))
    verdict = rep.get("verdict")
    holds = bool(verdict and verdict["passed"])
    files = ["start.toml", "tune/"]

    # 3. exports
    t0 = time.perf_counter()
    tuned_path = None
    final_sc = None
    if holds and res.gains is not None:
        say("design [3/5] tuned.toml, C99 controllers, FMUs ...")
        final_sc = sc.with_gains(res.gains).replace(
            name=f"{sc.name}-designed",
            description=f"{sc.name} with gains designed by resilient-dsc design",
        )
        head = (
            f"Designed by resilient-dsc design: 0 of {verdict['runs']} held-out profiles break "
            f"the constraints (95% upper bound on the failure rate "
            f"{verdict['failure_rate_upper_bound']:.3g})"
            + ("; the starting gains stand" if res.start_stands else "")
            + "\nThe story of the design: report.html in this folder"
        )
        tuned_path = write_scenario(final_sc, out / "tuned.toml", head)
        files.append("tuned.toml")
        if exports:
            files += _exports(final_sc, out, binary, say)
    else:
        (out / "tuned.toml").unlink(missing_ok=True)  # a stale file would mislead
        say("design [3/5] no exports: the design does not hold on the held-out profiles")
    timings["exports"] = time.perf_counter() - t0

    # 4. map
    t0 = time.perf_counter()
    map_dir = None
    if tuned_path is not None:
        from ..sweeps import sweep

        mspec = map_spec(tuned_path.resolve(), axes, b, bound)
        n = mspec["grid"]["phi_amplitude"]["num"] * len(mspec["grid"]["phi_frequency"]["values"])
        say(f"design [4/5] robustness map: {n} cells x {mspec['random']['samples']} runs ...")
        map_dir = out / "map"
        sweep(mspec, out=map_dir, workers=None, progress=progress, plots=False)
        files.append("map/")
    timings["map"] = time.perf_counter() - t0

    # 5. report
    t0 = time.perf_counter()
    say("design [5/5] report.html ...")
    from .html import design_page

    summary = {
        "plant": str(plant),
        "scenario": sc.name,
        "orders": list(sc.orders),
        "given_gains": list(pin.given),
        "rule": list(start.rule),
        "k_estimated": [list(r) for r in start.k_estimated],
        "bandwidth": start.bandwidth,
        "u_max_box": umax_box,
        "a2_samples": a2n,
        "uncertainty": dict(axes),
        "uncertainty_origin": box_origin,
        "uncertainty_rule": list(box_why),
        "bound": bound,
        "requirement": requirement,
        "u_max": u_max,
        "budget": b,
        "holds": holds,
        "start_stands": res.start_stands,
        "start_comparison": rep.get("start_comparison"),
        "verdict": verdict,
        "timings": {},
        "files": files,
    }
    timings["total"] = time.perf_counter() - t_all
    summary["timings"] = {k: round(v, 2) for k, v in timings.items()}
    files += ["design.json", "report.html"]
    write_text(out / "design.json", json.dumps(summary, indent=2, default=str) + "\n")
    page = design_page(
        out,
        summary=summary,
        plant=sc,
        start=start,
        start_check=check_start,
        final=final_sc,
        final_check=check(final_sc, u_max=umax_box, samples=a2n, starts=a2s)
        if final_sc is not None
        else None,
        tune_dir=out / "tune",
        map_dir=map_dir,
    )
    timings["report"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_all
    summary["timings"] = {k: round(v, 2) for k, v in timings.items()}
    write_text(out / "design.json", json.dumps(summary, indent=2, default=str) + "\n")
    return DesignResult(
        out=out,
        holds=holds,
        start_stands=res.start_stands,
        verdict=verdict,
        tuned_path=tuned_path,
        report_path=page,
        timings=summary["timings"],
        files=files,
        summary=summary,
    )


def _preflight(bound, u_max, requirement, uncertainty) -> None:
    """Refuse bad constraints or axes before the first second of work (tune's own reader)."""
    from ..tuning import tune_spec_from_dict

    cons: dict[str, object] = {"stable_bound": float(bound)}
    if u_max is not None:
        cons["max_abs_u"] = float(u_max)
    if requirement is not None:
        cons["stl"] = str(requirement)
    axes = {"phi_amplitude": {"uniform": [0.0, 0.5]}, "phi_frequency": {"uniform": [1.0, 2.0]}}
    if uncertainty is not None:
        axes = {k: v for k, v in dict(uncertainty).items() if k not in ("samples", "seed")}
    tune_spec_from_dict(
        {
            "scenario": "preflight",
            "trials": 1,
            "free": {"D": {"low": 1.0, "high": 2.0}},
            "uncertainty": {"samples": 1, **axes},
            "objective": {"minimize": ["max_abs_u", "iae_x1"]},
            "constraints": cons,
        },
        source="design",
    )


def _exports(final_sc, out: Path, binary: bool, say) -> list[str]:
    """C99 controllers and FMUs of the designed scenario; returns the files written."""
    from ..export_c import export_c
    from ..fmi import export_fmu

    files = []
    for i in range(1, final_sc.N + 1):
        for p in export_c(final_sc, i, out / "c"):
            files.append(f"c/{p.name}")
    res = export_fmu(final_sc, out / "fmu", binary=binary)
    files.append(f"fmu/{res.path.name}")
    if res.note:
        say(f"design: note: {res.note}")
    for i in range(1, final_sc.N + 1):
        r = export_fmu(final_sc, out / "fmu", subsystem=i, binary=binary)
        files.append(f"fmu/{r.path.name}")
    return files
