"""Into the real loop: ultimate bound vs sample period and vs actuator limit.

Both examples, each controller (proposed, nonadaptive, domination with the gain-rule ``L``):

* **sample period sweep** — continuous controllers, then sampled-data controllers with ZOH at
  ``Ts`` = 1, 2, 5, 10 ms (no saturation);
* **saturation sweep** — ``|u_i| <= u_max`` for ``u_max`` = inf, 200, 100, 50, 20, 10, 5 with
  the controllers sampled at ``Ts = 1 ms`` (the deployment setting; also the affordable one:
  in continuous time Example 1's ``sin(t + u_1^2)`` under a saturated high-gain input forces
  the integrator into tiny steps, e.g. > 4e5 RHS calls for 0.4 s at ``u_max = 200``).

"Stabilises" (:func:`stabilises`): the run reaches the horizon and every ``|x_{i,1}|`` stays
within :data:`STABLE_BOUND` over the last 5 s. Results are saved as JSON, the Markdown table and
the figures are made from that file (results are data; plots never rerun simulations).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from .._atomic import write_text
from ..plots import save_figure

EXAMPLES = ("example1", "example2")
CONTROLLERS = ("proposed", "nonadaptive", "domination")
SAMPLE_PERIODS: tuple[float | None, ...] = (None, 0.001, 0.002, 0.005, 0.01)
U_MAXES = (math.inf, 200.0, 100.0, 50.0, 20.0, 10.0, 5.0)
UMAX_SAMPLE_PERIOD = 0.001  #: Ts of the saturation sweep, s
STABLE_BOUND = 0.05  #: max |x_{i,1}| over the last 5 s for a run to count as stabilised
#: extra sweep values per example, where every standard value stabilises (cheap for Example 2)
EXTRA: dict[str, dict[str, tuple]] = {
    "example2": {"sample_periods": (0.02, 0.03, 0.05), "u_maxes": (2.0, 1.0)},
}
MAX_NFEV = 6_000_000  #: RHS budget per run (continuous Example 1 needs ~1.3e6 per 10 s)


def stabilises(row: dict) -> bool:
    """Finished, and ``max_i`` ultimate bound <= :data:`STABLE_BOUND`."""
    return row["status"] == "ok" and row["ultimate_bound"] <= STABLE_BOUND


def _row(example, controller, sweep, Ts, u_max, result, wall) -> dict:
    summ = result.summary()
    return {
        "example": example,
        "controller": controller,
        "sweep": sweep,
        "sample_period": Ts,
        "u_max": u_max,
        "status": result.status,
        "message": result.message,
        "ultimate_bound": max(s["ultimate_bound"] for s in summ),
        "ultimate_bounds": [s["ultimate_bound"] for s in summ],
        "max_abs_u": max(s["max_abs_u"] for s in summ),
        "horizon": float(result.t[-1]) if result.t.size else 0.0,
        "nfev": result.stats.get("nfev"),
        "wall_s": wall,
        "domination_L": (result.info.get("domination_L") or [None])[0],
    }


def run_study(
    examples: Sequence[str] = EXAMPLES,
    controllers: Sequence[str] = CONTROLLERS,
    sample_periods: Sequence[float | None] = SAMPLE_PERIODS,
    u_maxes: Sequence[float] = U_MAXES,
    *,
    horizons: dict[str, float] | None = None,
    extra: dict[str, dict[str, tuple]] | None = None,
    progress: Callable[[str], None] | None = print,
) -> list[dict]:
    """Run both sweeps (plus ``extra`` values per example, default :data:`EXTRA`); return one
    row per run (see :func:`_row` for the keys)."""
    from ..front import simulate

    horizons = horizons or {}
    extra = EXTRA if extra is None else extra
    jobs = []
    for ex in examples:
        more = extra.get(ex, {})
        for c in controllers:
            for Ts in (*sample_periods, *more.get("sample_periods", ())):
                jobs.append((ex, c, "sample_period", Ts, math.inf))
            for um in (*u_maxes, *more.get("u_maxes", ())):
                jobs.append((ex, c, "u_max", UMAX_SAMPLE_PERIOD, um))
    rows = []
    for k, (ex, c, sweep, Ts, um) in enumerate(jobs, 1):
        start = time.perf_counter()
        result = simulate(
            ex,
            controller=c,
            horizon=horizons.get(ex),
            sample_period=Ts,
            u_max=None if math.isinf(um) else um,
            max_nfev=MAX_NFEV,
        )
        wall = time.perf_counter() - start
        row = _row(ex, c, sweep, Ts, um, result, wall)
        rows.append(row)
        if progress:
            ts = "cont." if Ts is None else f"{Ts * 1e3:g} ms"
            progress(
                f"[{k}/{len(jobs)}] {ex} {c} Ts={ts} u_max={um:g}: {result.status}, "
                f"bound {row['ultimate_bound']:.3g}, max|u| {row['max_abs_u']:.3g} "
                f"({wall:.1f} s)"
            )
    return rows


def save_rows(rows: list[dict], path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def fix(v):
        if isinstance(v, float) and not math.isfinite(v):
            return "inf" if v > 0 else ("-inf" if v < 0 else "nan")
        if isinstance(v, list):
            return [fix(x) for x in v]
        return v

    write_text(path, json.dumps([{k: fix(v) for k, v in r.items()} for r in rows], indent=1))
    return path


def load_rows(path: str | Path) -> list[dict]:
    def unfix(v):
        if v in ("inf", "-inf", "nan"):
            return float(v)
        if isinstance(v, list):
            return [unfix(x) for x in v]
        return v

    return [{k: unfix(v) for k, v in r.items()} for r in json.loads(Path(path).read_text())]


# ----------------------------------------------------------------------------- reporting
def _fmt_bound(row: dict) -> str:
    if row["status"] != "ok":
        return "diverged" if row["status"] in ("diverged", "nonfinite") else row["status"]
    return f"{row['ultimate_bound']:.2g}"


def _ts_label(Ts) -> str:
    return "continuous" if Ts is None else f"{Ts * 1e3:g} ms"


def stability_limits(rows: list[dict]) -> list[dict]:
    """Per (example, controller): the largest ``Ts`` and the smallest ``u_max`` that stabilise.

    Monotone reading: the largest ``Ts`` such that it *and every smaller* ``Ts`` stabilise
    (likewise for ``u_max``), so an isolated lucky run does not count.
    """
    out = []
    for ex in dict.fromkeys(r["example"] for r in rows):
        for c in dict.fromkeys(r["controller"] for r in rows):
            ts_rows = [
                r
                for r in rows
                if r["example"] == ex and r["controller"] == c and r["sweep"] == "sample_period"
            ]
            ts_rows.sort(key=lambda r: -1.0 if r["sample_period"] is None else r["sample_period"])
            best_ts = "none"
            for k, r in enumerate(ts_rows):
                if not stabilises(r):
                    break
                best_ts = _ts_label(r["sample_period"])
                if k == len(ts_rows) - 1:
                    best_ts = f">= {best_ts} (largest tested)"
            um_rows = [
                r
                for r in rows
                if r["example"] == ex and r["controller"] == c and r["sweep"] == "u_max"
            ]
            um_rows.sort(key=lambda r: -r["u_max"])
            best_um = "none"
            for k, r in enumerate(um_rows):
                if not stabilises(r):
                    break
                best_um = "inf" if math.isinf(r["u_max"]) else f"{r['u_max']:g}"
                if k == len(um_rows) - 1:
                    best_um = f"<= {best_um} (smallest tested)"
            out.append(
                {"example": ex, "controller": c, "largest_Ts": best_ts, "smallest_u_max": best_um}
            )
    return out


def study_tables(rows: list[dict]) -> str:
    """Markdown: ultimate bound per sweep value, per example and controller, and the limits."""
    lines = []
    for sweep, key, label in (
        ("sample_period", "sample_period", "sample period Ts (u_max = inf)"),
        ("u_max", "u_max", f"u_max (Ts = {UMAX_SAMPLE_PERIOD * 1e3:g} ms)"),
    ):
        sel = [r for r in rows if r["sweep"] == sweep]
        values = list(dict.fromkeys(r[key] for r in sel))
        head = [_ts_label(v) if sweep == "sample_period" else f"{v:g}" for v in values]
        lines.append(f"Ultimate bound max_i max_(t >= T-5 s) |x_i1| vs {label}:")
        lines.append("")
        lines.append("| example | controller | " + " | ".join(head) + " |")
        lines.append("|---|---|" + "---|" * len(head))
        for ex in dict.fromkeys(r["example"] for r in sel):
            for c in dict.fromkeys(r["controller"] for r in sel):
                cells = []
                for v in values:
                    match = [
                        r
                        for r in sel
                        if r["example"] == ex and r["controller"] == c and r[key] == v
                    ]
                    cells.append(_fmt_bound(match[0]) if match else "")
                lines.append(f"| {ex} | {c} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append(
        f"Stability limits (run finished and bound <= {STABLE_BOUND:g}, for the value "
        "and every milder one):"
    )
    lines.append("")
    lines.append("| example | controller | largest Ts | smallest u_max |")
    lines.append("|---|---|---|---|")
    for r in stability_limits(rows):
        lines.append(
            f"| {r['example']} | {r['controller']} | {r['largest_Ts']} | {r['smallest_u_max']} |"
        )
    return "\n".join(lines) + "\n"


_MARK = {"proposed": "o-", "nonadaptive": "s--", "domination": "^:"}


def _plot_sweep(rows, sweep: str, path: Path) -> Path:
    from matplotlib.figure import Figure

    from ..plots import CONTROLLER_LABELS

    examples = list(dict.fromkeys(r["example"] for r in rows))
    fig = Figure(figsize=(5.2 * len(examples), 4.2), layout="constrained")
    axes = fig.subplots(1, len(examples), squeeze=False)[0]
    for ax, ex in zip(axes, examples, strict=True):
        sel = [r for r in rows if r["sweep"] == sweep and r["example"] == ex]
        finite = [r["ultimate_bound"] for r in sel if r["status"] == "ok"]
        ceiling = 10 ** math.ceil(math.log10(max(finite + [1.0]))) * 3
        floor = min([v for v in finite if v > 0] + [1e-6]) / 3  # only exact zeros are lifted
        for c in dict.fromkeys(r["controller"] for r in sel):
            cr = [r for r in sel if r["controller"] == c]
            if sweep == "sample_period":
                xs = [0.5 if r["sample_period"] is None else r["sample_period"] * 1e3 for r in cr]
            else:
                xs = [1000.0 if math.isinf(r["u_max"]) else r["u_max"] for r in cr]
            ys = [r["ultimate_bound"] if r["status"] == "ok" else ceiling for r in cr]
            ys = [max(y, floor) for y in ys]
            line = ax.plot(xs, ys, _MARK.get(c, "o-"), label=CONTROLLER_LABELS.get(c, c))[0]
            bad = [(x, y) for x, y, r in zip(xs, ys, cr, strict=True) if r["status"] != "ok"]
            if bad:
                ax.plot(
                    *zip(*bad, strict=True),
                    "x",
                    color=line.get_color(),
                    markersize=11,
                    markeredgewidth=2,
                )
        ax.axhline(STABLE_BOUND, color="0.5", lw=0.8, ls="--")
        ax.axhline(ceiling, color="0.8", lw=0.8)
        ax.text(
            0.02,
            0.02,
            f"x: diverged or RHS budget exceeded (drawn at {ceiling:g}); dashed: {STABLE_BOUND:g}",
            transform=ax.transAxes,
            va="bottom",
            fontsize=8,
            color="0.3",
        )
        ax.set_yscale("log")
        ax.set_ylim(floor / 30, ceiling * 4)  # room for the note at the bottom
        ax.set_xscale("log")
        if sweep == "sample_period":
            ticks = sorted(
                {0.5 if r["sample_period"] is None else r["sample_period"] * 1e3 for r in sel}
            )
            labels = ["cont." if v == 0.5 else f"{v:g}" for v in ticks]
            ax.set_xlabel("sample period Ts (ms); cont. = continuous controller")
        else:
            ticks = sorted({1000.0 if math.isinf(r["u_max"]) else r["u_max"] for r in sel})
            labels = ["inf" if v == 1000.0 else f"{v:g}" for v in ticks]
            ax.set_xlabel(f"actuator limit u_max (Ts = {UMAX_SAMPLE_PERIOD * 1e3:g} ms)")
        ax.set_xticks(ticks, labels)
        ax.minorticks_off()
        ax.set_ylabel("ultimate bound max_i |x_i1| over last 5 s")
        ax.set_title(ex)
        ax.legend(fontsize=8, loc="best")
    save_figure(fig, path, dpi=130, tight=False)
    return path


def _plot_saturated_run(path: Path, example: str = "example1", u_max: float = 50.0) -> Path:
    """x_{1,1} and u_1 of ``example`` under the proposed law: continuous vs Ts = 1 ms with
    and without ``u_max`` (first 6 s)."""
    from matplotlib.figure import Figure

    from ..front import simulate

    runs = [
        ("continuous, no limit", simulate(example, backend="reference", horizon=6.0)),
        (
            f"Ts = {UMAX_SAMPLE_PERIOD * 1e3:g} ms, no limit",
            simulate(example, horizon=6.0, sample_period=UMAX_SAMPLE_PERIOD),
        ),
        (
            f"Ts = {UMAX_SAMPLE_PERIOD * 1e3:g} ms, u_max = {u_max:g}",
            simulate(example, horizon=6.0, sample_period=UMAX_SAMPLE_PERIOD, u_max=u_max),
        ),
    ]
    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for label, r in runs:
        ax1.plot(r.t, r["x1_1"], label=label)
        ax2.plot(r.t, r["u1"], label=label, drawstyle="steps-post")
    ax1.set_ylabel("state x_1,1 (dimensionless)")
    ax2.set_ylabel("applied input u_1 (dimensionless)")
    ax2.set_xlabel("time t (s)")
    ax2.set_yscale("symlog", linthresh=10)
    ax1.set_title(f"{example}, proposed controller")
    ax1.legend(fontsize=8)
    save_figure(fig, path, dpi=130, tight=False)
    return path


def study_figures(rows: list[dict], out_dir: str | Path) -> list[Path]:
    out = Path(out_dir)
    return [
        _plot_sweep(rows, "sample_period", out / "realloop_sample_period.png"),
        _plot_sweep(rows, "u_max", out / "realloop_u_max.png"),
        _plot_saturated_run(out / "realloop_example1_u_max50.png"),
    ]


def write_study(
    out_dir: str | Path = "docs/img",
    *,
    from_json: bool = False,
    quick: bool = False,
    progress: Callable[[str], None] | None = print,
) -> list[Path]:
    """Run the study (unless ``from_json``), write ``realloop_study.{json,md}`` and the figures
    into ``out_dir``; ``quick``: Example 2 only, 5 s horizon (a smoke test). Returns the paths."""
    out = Path(out_dir)
    data = out / "realloop_study.json"
    if not from_json:
        kw = {"examples": ("example2",), "horizons": {"example2": 5.0}} if quick else {}
        save_rows(run_study(progress=progress, **kw), data)
    rows = load_rows(data)
    table = out / "realloop_study.md"
    write_text(table, study_tables(rows))
    if progress:
        progress(study_tables(rows))
    return [data, table, *study_figures(rows, out)]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m resilient_dsc.experiments.realloop_study [--quick] [--from-json]``."""
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("docs/img"))
    p.add_argument("--from-json", action="store_true", help="only redo table and figures")
    p.add_argument("--quick", action="store_true", help="Example 2 only, 5 s (smoke test)")
    a = p.parse_args(argv)
    for path in write_study(
        a.out, from_json=a.from_json, quick=a.quick, progress=lambda m: print(m, flush=True)
    ):
        print("wrote", path)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
