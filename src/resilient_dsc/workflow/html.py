"""One self-contained HTML page per output folder: ``report.html``.

The figures are Plotly's (its ``plotly.min.js`` ships inside the Python wheel and is inlined
once in the page's ``<head>``), so the page makes no request outside itself: open it from disk,
offline. Interactive where looking helps: hover a robustness-map cell for its runs, zoom a
trajectory, hover a trial of the Pareto front for its gains.

Page builders: :func:`design_page` (the story of a ``design`` folder), and
:func:`folder_page` for a ``tune``, ``falsify`` or ``sweep`` output folder (``resilient-dsc
report DIR``). Sections read what the runs stored (``report.json``, ``study.journal``,
``results.parquet``); the one exception is a falsifier's worst profile, whose trajectory is
one run of its stored ``worst.toml`` (a scenario file), since no trajectory is stored.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np

from .._atomic import write_text

REPORT = "report.html"
_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0;color:#1b1f24;
background:#f6f7f9}
main{max-width:1180px;margin:0 auto;padding:24px 28px 60px;background:#fff}
h1{font-size:1.7rem;margin:.2em 0 .1em}h2{font-size:1.25rem;margin-top:2.2em;
border-bottom:2px solid #e3e6ea;padding-bottom:.25em}h3{font-size:1.05rem;margin-top:1.4em}
table{border-collapse:collapse;margin:.6em 0 1em;font-size:.88rem}
th,td{border:1px solid #d6d9de;padding:4px 8px;text-align:left;vertical-align:top}
th{background:#f0f2f5}td.num{text-align:right;font-variant-numeric:tabular-nums}
.verdict{padding:12px 16px;border-radius:6px;font-size:1.05rem;margin:1em 0}
.holds{background:#e6f4ea;border:1px solid #34a853}.fails{background:#fce8e6;
border:1px solid #d93025}.stands{background:#fef7e0;border:1px solid #f9ab00}
.muted{color:#5f6368;font-size:.9rem}code{background:#f1f3f4;padding:1px 4px;border-radius:3px}
.figure{margin:.5em 0 1.2em}nav a{margin-right:14px;font-size:.9rem}
ul.files li{font-family:ui-monospace,monospace;font-size:.88rem}
"""
_CONFIG = {"displaylogo": False, "responsive": True}
_COLOURS = ("#1a73e8", "#d93025", "#188038", "#f9ab00", "#9334e6", "#12b5cb", "#e8710a", "#5f6368")
_LABELS = {"scenario's own": "starting gains (the scenario's)"}


# ----------------------------------------------------------------------------- helpers
def _e(text) -> str:
    return html.escape(str(text))


def _g(v, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.{digits}g}"
    if isinstance(v, list | tuple):
        return "(" + ", ".join(_g(x, digits) for x in v) + ")"
    return _e(v)


def _table(head: list[str], rows: list[list], cls: str = "") -> str:
    out = [f'<table class="{cls}"><tr>' + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        cells = []
        for v in r:
            num = isinstance(v, int | float) and not isinstance(v, bool)
            cells.append(f'<td class="num">{_g(v)}</td>' if num else f"<td>{_g(v)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "".join(out)


class Page:
    """Sections of HTML and Plotly figures, written as one file."""

    def __init__(self, title: str):
        self.title = title
        self.parts: list[str] = []
        self.nav: list[tuple[str, str]] = []
        self.n_figures = 0

    def h2(self, anchor: str, text: str) -> None:
        self.nav.append((anchor, text))
        self.parts.append(f'<h2 id="{anchor}">{_e(text)}</h2>')

    def add(self, text: str) -> None:
        self.parts.append(text)

    def p(self, text: str, cls: str = "") -> None:
        self.parts.append(f'<p class="{cls}">{text}</p>')

    def figure(self, fig, name: str) -> None:
        import plotly.io as pio

        self.n_figures += 1
        div = pio.to_html(
            fig,
            full_html=False,
            include_plotlyjs=False,
            div_id=f"fig-{self.n_figures}-{name}",
            config=_CONFIG,
        )
        self.parts.append(f'<div class="figure" data-figure="{_e(name)}">{div}</div>')

    def write(self, path: Path) -> Path:
        from plotly.offline import get_plotlyjs

        nav = "".join(f'<a href="#{a}">{_e(t)}</a>' for a, t in self.nav)
        text = (
            '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>{_e(self.title)}</title>"
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<style>{_CSS}</style>"
            f'<script type="text/javascript">{get_plotlyjs()}</script></head><body><main>'
            f"<h1>{_e(self.title)}</h1><nav>{nav}</nav>" + "\n".join(self.parts) + "</main>"
            "</body></html>\n"
        )
        write_text(path, text)
        return path


def _layout(fig, title: str, height: int = 420, **kw) -> None:
    fig.update_layout(
        title={"text": title, "x": 0.01},
        height=height,
        margin={"l": 60, "r": 20, "t": 50, "b": 50},
        template="plotly_white",
        **kw,
    )


# ----------------------------------------------------------------------------- plant
def plant_section(page: Page, plant, check_report, summary: dict | None = None) -> None:
    from ..expr import variables_of

    page.h2("plant", "The plant")
    N = plant.N
    rows = []
    for i, s in enumerate(plant.subsystems, 1):
        others = set()
        for e in s.model.psi:
            for v in variables_of(e):
                if v.startswith("x") and v.endswith("_1") and v != f"x{i}_1":
                    others.add(int(v[1:].split("_")[0]))
        a3 = check_report.subsystems[i - 1].a3 if check_report is not None else None
        rows.append(
            [
                i,
                s.model.n,
                ", ".join(f"x{l},1" for l in sorted(others)) or "none",
                s.sensitivity_text or "-",
                None if a3 is None else a3.phi_min,
                None if a3 is None else a3.phi_max,
                None if a3 is None else a3.dphi_max,
            ]
        )
    page.p(
        f"{N} subsystems of orders {', '.join(str(n) for n in plant.orders)}; each is measured "
        "through its own sensitivity y_i = phi_i(t) x_i,1 (A3) and coupled to the others only "
        "through their first states (A2)."
    )
    page.add(
        _table(
            [
                "subsystem",
                "order n_i",
                "coupled to",
                "sensitivity phi_i(t)",
                "min phi_i",
                "max phi_i",
                "max |dphi_i/dt|",
            ],
            rows,
        )
    )
    rows = []
    for i, s in enumerate(plant.subsystems, 1):
        for m, text in enumerate(s.psi_text, 1):
            k_est = None
            if check_report is not None:
                k_est = check_report.subsystems[i - 1].a2[m - 1].k_estimated
            rows.append([f"psi_{i},{m}", f"<code>{_e(text)}</code>", k_est])
    page.add("<h3>Interconnections psi_i,m and their A2 estimates</h3>")
    t = _table(["term", "expression", "A2 estimate of k_i,m"], [[r[0], "@", r[2]] for r in rows])
    for r in rows:  # the expressions are escaped already
        t = t.replace("<td>@</td>", f"<td>{r[1]}</td>", 1)
    page.add(t)
    page.figure(_sensitivity_figure(plant), "sensitivities")


def _sensitivity_figure(plant):
    import plotly.graph_objects as go

    from ..theory.vector import evaluate_array

    t = np.linspace(0.0, plant.horizon, 800)
    fig = go.Figure()
    for i, s in enumerate(plant.subsystems, 1):
        phi = evaluate_array(s.model.sensitivity, {"t": t}, t.size)
        fig.add_trace(
            go.Scatter(x=t, y=np.broadcast_to(phi, t.shape), name=f"phi_{i}", mode="lines")
        )
    _layout(fig, "Sensitivities phi_i(t) as given", 320, xaxis_title="t (s)", yaxis_title="phi_i")
    return fig


# ----------------------------------------------------------------------------- gains
_GAIN_KEYS = ("D", "b", "alpha", "kappa", "delta", "rho", "sigma", "k")


def gains_section(page: Page, start, final, start_check, final_check, summary: dict) -> None:
    page.h2("gains", "Starting and final gains")
    page.p("The starting-gain rule, applied to this plant:")
    page.add("<ol>" + "".join(f"<li>{_e(r)}</li>" for r in summary["rule"]) + "</ol>")
    given = summary.get("given_gains") or []
    if any(given):
        which = ", ".join(str(i) for i, g in enumerate(given, 1) if g)
        page.p(f"Subsystem(s) {which} came with gains of their own: those are kept as the start.")
    rows = []
    fin = list(final.subsystems) if final is not None else [None] * len(start.gains)
    for i, (g0, s1) in enumerate(zip(start.gains, fin, strict=True), 1):
        g1 = None if s1 is None else s1.controller
        for key in _GAIN_KEYS:
            v0, v1 = getattr(g0, key), None if g1 is None else getattr(g1, key)
            rows.append(
                [i, key, v0, "-" if g1 is None else v1, "" if v0 == v1 or g1 is None else "changed"]
            )
    page.add(_table(["subsystem", "gain", "starting", "final", ""], rows))
    page.h2("theory", "What the theory says (check)")
    page.p(
        "Theorem 1's conditions are sufficient, not necessary: a condition that fails means the "
        "theorem does not cover these gains, not that the loop is unstable. The held-out "
        "runs below are the evidence that counts."
    )
    for label, rep in (("starting gains", start_check), ("final gains", final_check)):
        if rep is None:
            continue
        rows = []
        for s in rep.subsystems:
            failing = [
                f"{c.name} ({c.value:.3g} vs {c.required:.3g})"
                for c in s.conditions
                if c.holds is False
            ]
            rows.append(
                [
                    s.index,
                    s.omega1,
                    s.D,
                    s.D_min_theorem,
                    s.a2_holds,
                    bool(s.a3.holds),
                    "; ".join(failing) or "none",
                ]
            )
        page.add(f"<h3>{_e(label)}: every evaluable condition holds: {_g(rep.all_hold)}</h3>")
        page.add(
            _table(
                [
                    "subsystem",
                    "omega_i,1 (12)",
                    "D_i",
                    "Theorem 1 D >= 4 omega_i,1",
                    "A2 holds",
                    "A3 holds",
                    "failing conditions",
                ],
                rows,
            )
        )


# ----------------------------------------------------------------------------- tune
def _load_trials(tune_dir: Path) -> list[tuple[str, list]]:
    """(study name, trials) of every study of a tune folder's journal, rounds in order."""
    import optuna

    from ..tuning import study as st

    st.quiet_optuna()
    store = st.storage(tune_dir)
    out = []
    for name in sorted(
        optuna.get_all_study_names(storage=store), key=lambda n: (n.count("/round-"), n)
    ):
        s = optuna.load_study(study_name=name, storage=store)
        out.append((name, st.counted(s)))
    return out


def tune_sections(page: Page, tune_dir: Path, verdict_anchor: bool = True) -> dict:
    """Pareto front, falsification rounds, held-out verdict of a tune folder; its report."""
    rep = json.loads((tune_dir / "report.json").read_text(encoding="utf-8"))
    page.h2("tuning", "The tuning trade-off")
    tr = rep["trials"]
    page.p(
        f"{tr['counted']} trials ({tr['feasible']} feasible on the training set, {tr['failed']} "
        f"failed), sampler {_e(rep['sampler'])}, objectives {_e(', '.join(rep['objectives']))} "
        f"with risk <code>{_e(rep['risk'])}</code> over {rep['training']['samples']} training "
        f"profiles ({rep['training']['counterexamples']} of them found by the falsifier). "
        f"Starting gains: {_e(rep.get('start_trial', 'trial #0'))}. Search wall time "
        f"{rep['search_wall_s']:.1f} s."
    )
    studies = _load_trials(tune_dir)
    page.figure(_pareto_figure(rep, studies), "pareto")
    rounds = [r for r in rep.get("falsify_rounds", []) if "folder" in r]
    if rep.get("falsify_rounds"):
        falsify_rounds_section(page, tune_dir, rep)
    del rounds
    verdict_section(page, rep)
    return rep


def _pareto_figure(rep: dict, studies):
    import plotly.graph_objects as go

    from ..tuning import study as st

    names = rep["objectives"]
    two = len(names) >= 2
    fig = go.Figure()
    chosen = (rep.get("chosen") or {}).get("trial")
    chosen_study = (rep.get("chosen") or {}).get("study")
    symbols = ["circle", "diamond", "square", "triangle-up", "cross"]
    for k, (sname, trials) in enumerate(studies):
        done = [t for t in trials if t.user_attrs.get("objective") is not None]
        for feas in (True, False):
            sel = [t for t in done if st.feasible(t) == feas]
            if not sel:
                continue
            vals = np.array([t.user_attrs["objective"] for t in sel], dtype=float)
            vals = np.minimum(vals, 1e6)
            text = [
                f"trial #{t.number}<br>"
                + "<br>".join(f"{p} = {v:.4g}" for p, v in t.params.items())
                + ("<br>starting gains" if t.user_attrs.get("own_gains") else "")
                for t in sel
            ]
            x = vals[:, 0]
            y = vals[:, 1] if two else np.array([t.number for t in sel], dtype=float)
            fig.add_trace(
                go.Scatter(
                    x=x,
                    y=y,
                    mode="markers",
                    text=text,
                    hoverinfo="text",
                    name=f"{sname}: {'feasible' if feas else 'infeasible'}",
                    marker={
                        "symbol": symbols[k % len(symbols)],
                        "size": 8,
                        "color": "#1a73e8" if feas else "#bdc1c6",
                        "opacity": 0.85,
                    },
                )
            )
        front = st.best_trials(_spec_like(rep), done) if two else []
        if front:
            front = sorted(front, key=lambda t: t.user_attrs["objective"][0])
            fv = np.array([t.user_attrs["objective"] for t in front], dtype=float)
            fig.add_trace(
                go.Scatter(
                    x=fv[:, 0],
                    y=fv[:, 1],
                    mode="lines",
                    name=f"{sname}: Pareto front",
                    line={"color": "#1a73e8", "dash": "dot"},
                    hoverinfo="skip",
                )
            )
        for t in done:
            v = t.user_attrs["objective"]
            yy = v[1] if two else t.number
            if t.user_attrs.get("own_gains"):
                fig.add_trace(
                    go.Scatter(
                        x=[v[0]],
                        y=[yy],
                        mode="markers",
                        name="starting gains (trial)",
                        marker={
                            "symbol": "star",
                            "size": 16,
                            "color": "#f9ab00",
                            "line": {"width": 1, "color": "#000"},
                        },
                    )
                )
            if t.number == chosen and sname == chosen_study:
                fig.add_trace(
                    go.Scatter(
                        x=[v[0]],
                        y=[yy],
                        mode="markers",
                        name="the search's choice",
                        marker={"symbol": "x", "size": 15, "color": "#d93025"},
                    )
                )
    _layout(
        fig,
        "Trials on the training set (hover a point for its gains)",
        480,
        xaxis_title=names[0],
        yaxis_title=names[1] if two else "trial number",
        xaxis_type="log",
        yaxis_type="log" if two else "linear",
    )
    return fig


class _spec_like:
    """What :func:`resilient_dsc.tuning.study.best_trials` reads of a spec."""

    def __init__(self, rep: dict):
        self.pareto = len(rep["objectives"]) >= 2


def falsify_rounds_section(page: Page, tune_dir: Path, rep: dict) -> None:
    page.h2("falsify", "Falsification rounds")
    rows = []
    for fr in rep["falsify_rounds"]:
        if "folder" not in fr:
            rows.append([fr["round"], "-", "-", fr.get("note", ""), "-", "-"])
            continue
        found = (
            f"violated: {fr['violating_trials']} violating trials, first at trial "
            f"{fr['first_violation']}"
            if fr["violated"]
            else f"nothing found (margin {_g(fr['margin'])})"
        )
        worst = ", ".join(f"{k} = {v:.3g}" for k, v in (fr.get("worst") or {}).items())
        rows.append(
            [
                fr["round"],
                f"#{fr['trial']} ({fr['study']})",
                fr["training_profiles"],
                found,
                fr.get("worst_ultimate_bound"),
                worst or "-",
            ]
        )
    page.p(
        "After the search, the chosen gains are falsified over the whole uncertainty box; the "
        "worst violating profiles join the training set and the study goes on, until a round "
        "finds nothing."
    )
    page.add(
        _table(
            [
                "round",
                "gains of trial",
                "training profiles",
                "falsifier found",
                "worst ultimate bound",
                "worst profile",
            ],
            rows,
        )
    )
    for fr in rep["falsify_rounds"]:
        if "folder" not in fr:
            continue
        worst = tune_dir / fr["folder"] / "worst.toml"
        if worst.is_file():
            page.add(f"<h3>Round {fr['round']}: the worst profile it found</h3>")
            page.figure(
                trajectory_figure(worst, f"round {fr['round']}: worst profile"),
                f"worst-{fr['round']}",
            )


def trajectory_figure(scenario_path: Path, title: str):
    """x_i,1(t) and u_i(t) of one run of a stored scenario (zoom: drag; reset: double-click)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    from ..front import simulate
    from ..scenarios import load_scenario

    sc = load_scenario(scenario_path)
    N = sc.N
    sig = [f"x{i}_1" for i in range(1, N + 1)] + [f"u{i}" for i in range(1, N + 1)]
    res = simulate(sc, backend="compiled", signals=sig, rtol=1e-6, atol=1e-9)
    fig = make_subplots(
        rows=2,
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.08,
        subplot_titles=("x_i,1(t)", "u_i(t)"),
    )
    colours = _COLOURS
    for i in range(1, N + 1):
        c = colours[(i - 1) % len(colours)]
        for row, name, label in ((1, f"x{i}_1", f"subsystem {i}"), (2, f"u{i}", None)):
            fig.add_trace(
                go.Scatter(
                    x=res.t,
                    y=res[name],
                    name=label or f"u{i}",
                    legendgroup=f"s{i}",
                    showlegend=label is not None,
                    mode="lines",
                    line={"color": c},
                ),
                row=row,
                col=1,
            )
    fig.update_xaxes(title_text="t (s)", row=2, col=1)
    _layout(fig, f"{title} (status {res.status}; drag to zoom)", 520)
    return fig


def verdict_section(page: Page, rep: dict) -> None:
    page.h2("verdict", "Held-out verdict")
    vs = rep.get("validation_set")
    if not vs:
        page.p("Not validated (validate = false).")
        return
    page.p(
        f"{vs['samples']} held-out profiles (seed {vs['seed']}), drawn like the training set "
        "but never seen by the search; solver "
        f"{_e(vs['solver'])}. Validation wall time {rep.get('validation_wall_s', 0):.1f} s."
    )
    rows = [
        [
            _LABELS.get(r["gains"], r["gains"]),
            f"{r['not_stable']} of {r['runs']}",
            r["worst_ultimate_bound"],
            r["worst_max_abs_u"],
            r["mean_max_abs_u"],
            r["worst_iae_x1"],
            r["mean_iae_x1"],
        ]
        for r in rep.get("validation", [])
    ]
    page.add(
        _table(
            [
                "gains",
                "not stable",
                "worst ultimate bound",
                "worst peak |u|",
                "mean peak |u|",
                "worst IAE x1",
                "mean IAE x1",
            ],
            rows,
        )
    )
    sc = rep.get("start_comparison")
    stands = bool(sc and sc["start_dominates"])
    if sc:
        rows = [[m, a, b] for m, a, b in zip(sc["measures"], sc["start"], sc["tuned"], strict=True)]
        page.add("<h3>The search's choice against the starting gains (held-out)</h3>")
        page.add(_table(["measure", "starting gains", "search's choice"], rows))
    v = rep.get("verdict")
    if v is None:
        page.add(
            '<div class="verdict fails">No gains to validate: ' + _e(rep.get("note", "")) + "</div>"
        )
        return
    who = "The starting gains stand" if stands else "The tuned gains"
    bound = v["failure_rate_upper_bound"]
    text = (
        f"{who}: {v['failures']} of {v['runs']} held-out runs break the constraints; the "
        f"one-sided {v['confidence']:.0%} Clopper-Pearson upper bound on the failure rate is "
        f"{bound:.3g} ({v['runs_needed_for_target']} held-out runs with no failure would bring "
        f"it under {v['target']:.0%})."
    )
    if stands:
        text += f" The search's choice is not handed over: {sc['why']}."
    cls = "stands" if stands and v["passed"] else ("holds" if v["passed"] else "fails")
    verdict = (
        "HOLDS on the held-out profiles"
        if v["passed"]
        else "DOES NOT HOLD on the held-out profiles"
    )
    page.add(
        f'<div class="verdict {cls}" id="verdict-text"><b>Verdict: the design {verdict}.</b> '
        f"{_e(text)}</div>"
    )


# ----------------------------------------------------------------------------- map
def map_section(page: Page, map_dir: Path, anchor: str = "map") -> None:
    from ..sweeps import store

    table = store.read_results(map_dir)
    page.h2(anchor, "Robustness map")
    if table is None or table.num_rows == 0:
        page.p("No runs stored.")
        return
    meta = store.read_meta(map_dir) or {}
    cols = set(table.column_names)
    if not {"phi_amplitude", "phi_frequency"} <= cols:
        page.p("The sweep has no phi_amplitude x phi_frequency grid: no map.")
        return
    d = table.to_pylist()
    bound = meta.get("stable_bound")
    page.p(
        "Every phi_i(t) replaced by 1 + a sin(w t + p_i); each cell holds the runs at that "
        "(a, w) (random phases p_i and initial-state scales). Colour: the worst ultimate bound "
        f"of the cell over the bound {_g(bound)} (log scale: below 0 is inside the bound), then "
        "its worst peak |u|; a cell is stable only if every run in it is. Hover a cell to see "
        "its runs. "
        f"{len(d)} runs, backend {_e(meta.get('backend', '?'))}."
    )
    for controller in sorted({r["controller"] for r in d}):
        mine = [r for r in d if r["controller"] == controller]
        page.figure(map_figure(mine, controller, bound), f"map-{controller}")
        page.figure(map_figure(mine, controller, bound, "max_abs_u"), f"map-u-{controller}")


MAP_DECADES = (-6.0, 1.0)  #: colour range of the map: log10(worst ultimate bound / bound)
_MAP_TITLES = {
    "ultimate_bound": "log10(worst ultimate<br>bound / bound)",
    "max_abs_u": "log10 worst<br>peak |u|",
}


def map_figure(
    rows: list[dict], controller: str, bound: float | None = None, metric: str = "ultimate_bound"
):
    """A heatmap of the worst ``metric`` of each (a, w) cell; hover: the cell's runs.

    ``ultimate_bound``: log10 of the worst over ``bound`` (fixed range :data:`MAP_DECADES`);
    ``max_abs_u``: log10 of the worst peak |u| (the range of the map).
    """
    import plotly.graph_objects as go

    amps = sorted({r["phi_amplitude"] for r in rows})
    freqs = sorted({r["phi_frequency"] for r in rows})
    Z = np.full((len(amps), len(freqs)), np.nan)
    text = [["" for _ in freqs] for _ in amps]
    for a_i, a in enumerate(amps):
        for w_i, w in enumerate(freqs):
            cell = [r for r in rows if r["phi_amplitude"] == a and r["phi_frequency"] == w]
            ubs = [r[metric] for r in cell if r[metric] is not None]
            worst = max(ubs) if ubs else np.nan
            ok = all(r["status"] == "stable" for r in cell)
            ref = (bound or 1.0) if metric == "ultimate_bound" else 1.0
            Z[a_i, w_i] = (
                math.log10(max(worst / ref, 1e-300)) if ubs and math.isfinite(worst) else np.nan
            )
            lines = [
                f"a = {a:.3g}, w = {w:.3g} rad/s: {'stable' if ok else 'NOT stable'} "
                f"({len(cell)} runs)"
            ]
            for r in cell[:12]:
                lines.append(
                    f"run {r['run_id']}: {r['status']}, ultimate bound "
                    f"{_g(r['ultimate_bound'], 3)}, "
                    f"peak |u| {_g(r['max_abs_u'], 3)}"
                )
            text[a_i][w_i] = "<br>".join(lines)
    fig = go.Figure(
        go.Heatmap(
            z=Z,
            x=[f"{w:.3g}" for w in freqs],
            y=[f"{a:.3g}" for a in amps],
            text=text,
            hovertemplate="%{text}<extra></extra>",
            colorscale="Viridis",
            zmin=MAP_DECADES[0] if bound and metric == "ultimate_bound" else None,
            zmax=MAP_DECADES[1] if bound and metric == "ultimate_bound" else None,
            colorbar={"title": _MAP_TITLES[metric]},
        )
    )
    for a in amps:  # mark the cells that are not stable
        for w in freqs:
            cell = [r for r in rows if r["phi_amplitude"] == a and r["phi_frequency"] == w]
            if not all(r["status"] == "stable" for r in cell):
                fig.add_annotation(
                    x=f"{w:.3g}",
                    y=f"{a:.3g}",
                    text="x",
                    showarrow=False,
                    font={"color": "red", "size": 18},
                )
    what = "worst ultimate bound" if metric == "ultimate_bound" else "worst peak |u|"
    _layout(
        fig,
        f"Robustness map, {what}: {controller} (x: a cell that is not stable)",
        460,
        xaxis_title="phi frequency w (rad/s)",
        yaxis_title="phi amplitude a",
    )
    fig.update_xaxes(type="category")
    fig.update_yaxes(type="category")
    return fig


# ----------------------------------------------------------------------------- files
def files_section(page: Page, folder: Path, files: list[str]) -> None:
    page.h2("files", "Files written")
    items = []
    for f in files:
        p = folder / f.rstrip("/")
        if p.is_dir():
            inner = sorted(x.name for x in p.iterdir() if not x.name.startswith("."))[:12]
            items.append(
                f'<li><a href="{_e(f)}">{_e(f)}</a> '
                f'<span class="muted">{_e(", ".join(inner))}</span></li>'
            )
        elif p.exists():
            items.append(
                f'<li><a href="{_e(f)}">{_e(f)}</a> '
                f'<span class="muted">{p.stat().st_size:,} bytes</span></li>'
            )
        else:
            items.append(f"<li>{_e(f)}</li>")
    page.add('<ul class="files">' + "".join(items) + "</ul>")


def timings_section(page: Page, timings: dict) -> None:
    page.h2("time", "Where the time went")
    total = timings.get("total") or 1.0
    names = {
        "start": "starting gains and their check (A2 estimates)",
        "tune": "tune: search, falsifier rounds, held-out validation",
        "tune_search": "  of which the search and the falsifier rounds",
        "tune_validation": "  of which the held-out validation",
        "exports": "tuned.toml, C99 controllers, FMUs (compiled)",
        "map": "robustness map",
    }
    rows = [
        [names[k], timings[k], f"{100 * timings[k] / total:.0f}%"] for k in names if k in timings
    ]
    rows.append(["total (before this page)", timings.get("total"), "100%"])
    page.add(_table(["stage", "wall time (s)", "share"], rows))


# ----------------------------------------------------------------------------- pages
def design_page(
    out: Path, *, summary, plant, start, start_check, final, final_check, tune_dir, map_dir
) -> Path:
    """``out/report.html``: the story of a design (see :mod:`resilient_dsc.workflow.pipeline`)."""
    page = Page(f"Design report: {plant.name}")
    v = summary.get("verdict")
    if v is None:
        head = '<div class="verdict fails">No gains were validated.</div>'
    else:
        holds = "holds" if summary["holds"] else "does not hold"
        stands = (
            " The starting gains stand (the search found nothing better on the held-out profiles)."
            if summary.get("start_stands")
            else ""
        )
        head = (
            f'<div class="verdict {"holds" if summary["holds"] else "fails"}">The design '
            f"<b>{holds}</b> on {v['runs']} held-out profiles: {v['failures']} break the "
            f"constraints, 95% upper bound on the failure rate "
            f"{v['failure_rate_upper_bound']:.3g}.{stands}</div>"
        )
    page.add(head)
    page.p(
        f"Plant <code>{_e(summary['plant'])}</code>; requirement: every run stable with ultimate "
        f"bound below {summary['bound']:g}"
        + (f", |u_i| <= {summary['u_max']:g}" if summary.get("u_max") else "")
        + (f", STL <code>{_e(summary['requirement'])}</code>" if summary.get("requirement") else "")
        + f". Uncertainty box ({_e(summary['uncertainty_origin'])}):",
    )
    page.add("<ul>" + "".join(f"<li>{_e(r)}</li>" for r in summary["uncertainty_rule"]) + "</ul>")
    plant_section(page, plant, start_check, summary)
    gains_section(page, start, final, start_check, final_check, summary)
    tune_sections(page, tune_dir)
    if map_dir is not None:
        map_section(page, map_dir)
    timings_section(page, summary["timings"])
    files_section(page, out, summary["files"])
    return page.write(out / REPORT)


def folder_kind(folder: Path) -> str:
    """``tune``, ``falsify``, ``sweep`` or ``design`` from the files of an output folder."""
    from ..sweeps import store

    if (folder / "design.json").is_file():
        return "design"
    if (folder / store.META).is_file():
        return "sweep"
    rep = folder / "report.json"
    if rep.is_file():
        data = json.loads(rep.read_text(encoding="utf-8"))
        if "history" in data:
            return "falsify"
        if "objectives" in data:
            return "tune"
    from ..errors import InputError

    raise InputError(
        f"{folder}: folder: not a tune, falsify, sweep or design output folder (no report.json, "
        "sweep.json or design.json)"
    )


def folder_page(folder: str | Path) -> Path:
    """``folder/report.html`` for a tune, falsify or sweep output folder (or a design's)."""
    folder = Path(folder)
    kind = folder_kind(folder)
    if kind == "design":
        raise_design = json.loads((folder / "design.json").read_text(encoding="utf-8"))
        return _redo_design_page(folder, raise_design)
    if kind == "tune":
        page = Page(f"Tuning report: {folder.name}")
        rep = tune_sections(page, folder)
        _tune_gains(page, rep)
        files_section(page, folder, rep.get("files", []))
    elif kind == "falsify":
        page = Page(f"Falsification report: {folder.name}")
        files = falsify_page(page, folder)
        files_section(page, folder, files)
    else:
        page = Page(f"Sweep report: {folder.name}")
        map_section(page, folder)
        files_section(
            page, folder, sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))
        )
    return page.write(folder / REPORT)


def _tune_gains(page: Page, rep: dict) -> None:
    ch = rep.get("chosen")
    if not ch or "gains" not in ch:
        return
    page.h2("gains", "The chosen gains")
    rows = []
    for i, g in enumerate(ch["gains"], 1):
        for k, v in g.items():
            rows.append([i, k, v])
    page.add(_table(["subsystem", "gain", f"trial #{ch['trial']}"], rows))


def falsify_page(page: Page, folder: Path) -> list[str]:
    import plotly.graph_objects as go

    rep = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    page.h2("search", "The search")
    v = "violated" if rep["violated"] else "nothing violated"
    page.add(
        f'<div class="verdict {"fails" if rep["violated"] else "holds"}" id="verdict-text">'
        f"<b>Verdict: {v}</b> in {rep['trials']['counted']} trials "
        f"({rep['trials']['violating']} violating); margin {_g(rep.get('margin'))}.</div>"
    )
    h = [x for x in rep["history"] if x.get("violation") is not None]
    fig = go.Figure(
        go.Scatter(
            x=[x["index"] for x in h],
            y=[x["violation"] for x in h],
            mode="markers",
            text=["<br>".join(f"{k} = {val:.3g}" for k, val in x["params"].items()) for x in h],
            hovertemplate="trial %{x}: violation %{y:.3g}<br>%{text}<extra></extra>",
            marker={"color": ["#d93025" if x["violated"] else "#1a73e8" for x in h]},
        )
    )
    fig.add_hline(y=0.0, line_dash="dot")
    _layout(
        fig,
        "Violation measure per trial (> 0: violated; hover for the profile)",
        380,
        xaxis_title="trial",
        yaxis_title="violation measure",
    )
    page.figure(fig, "history")
    if (folder / "worst.toml").is_file():
        page.h2("worst", "The worst profile")
        page.figure(trajectory_figure(folder / "worst.toml", "worst profile"), "worst")
    return rep.get("files", [])


def _redo_design_page(folder: Path, summary: dict) -> Path:
    """A design folder's page again from what it stored."""
    from ..scenarios import load_scenario
    from ..theory import check
    from .start import StartingGains

    start_sc = load_scenario(folder / "start.toml")
    final = load_scenario(folder / "tuned.toml") if (folder / "tuned.toml").is_file() else None
    umax = summary["u_max_box"]
    a2n = int(summary.get("a2_samples", 1024))
    a2s = 4 if a2n >= 1024 else 1
    start = StartingGains(
        tuple(s.controller for s in start_sc.subsystems),
        tuple(not g for g in summary["given_gains"]),
        tuple(tuple(r) for r in summary["k_estimated"]),
        summary["bandwidth"],
        umax,
        tuple(summary["rule"]),
    )
    return design_page(
        folder,
        summary=summary,
        plant=start_sc,
        start=start,
        start_check=check(start_sc, u_max=umax, samples=a2n, starts=a2s),
        final=final,
        final_check=check(final, u_max=umax, samples=a2n, starts=a2s)
        if final is not None
        else None,
        tune_dir=folder / "tune",
        map_dir=folder / "map" if (folder / "map").is_dir() else None,
    )
