"""Figures of a tuning folder: effort vs performance, convergence, trajectories."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from . import study as st
from .spec import TuneSpec


def _xy(attrs: dict) -> tuple[float, float] | None:
    u, e = attrs.get("worst_max_abs_u"), attrs.get("worst_iae_x1")
    if u is None or e is None or not (math.isfinite(u) and math.isfinite(e)):
        return None
    return float(u), float(e)


def pareto_figure(spec: TuneSpec, complete: list, best: list, chosen, report: dict) -> Figure:
    """Worst peak |u| (effort) vs worst IAE of x_{i,1} (performance) on the training set."""
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.add_subplot()
    feas = [(t, _xy(st.summary_of(t))) for t in complete if st.feasible(t)]
    feas = [(t, p) for t, p in feas if p is not None]
    infeas = [p for t in complete if not st.feasible(t) and (p := _xy(st.summary_of(t)))]
    if infeas:
        a = np.array(infeas)
        ax.scatter(a[:, 0], a[:, 1], s=12, marker="x", color="0.7", label="infeasible trials")
    if feas:
        a = np.array([p for _, p in feas])
        ax.scatter(a[:, 0], a[:, 1], s=14, color="tab:blue", alpha=0.6, label="feasible trials")
        front = st.pareto_front(feas, lambda tp: list(tp[1]))
        f = np.array(sorted(p for _, p in front))
        ax.plot(
            f[:, 0],
            f[:, 1],
            "-o",
            color="tab:green",
            ms=4,
            lw=1.2,
            label="non-dominated (effort vs IAE)",
        )
    if chosen is not None and (p := _xy(st.summary_of(chosen))):
        ax.scatter(
            [p[0]],
            [p[1]],
            s=180,
            marker="*",
            color="gold",
            edgecolor="k",
            zorder=5,
            label=f"chosen (trial {chosen.number})",
        )
    own = report.get("own_training")
    if own and (p := _xy(own)):
        ax.scatter(
            [p[0]],
            [p[1]],
            s=90,
            marker="D",
            color="tab:red",
            edgecolor="k",
            zorder=5,
            label="scenario's own (paper) gains",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("effort: worst peak $|u_i|$ over the training set")
    ax.set_ylabel("performance: worst IAE of $x_{i,1}$")
    ax.set_title(
        f"{spec.name}: {spec.samples} training profiles, {len(complete)} trials", fontsize=10
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def convergence_figure(spec: TuneSpec, trials: list) -> Figure:
    """First objective of every trial in ask order, and the best feasible value so far."""
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    xs, ys, ok, best, run = [], [], [], [], math.inf
    for k, t in enumerate(trials, 1):
        obj = t.user_attrs.get("objective")
        if obj is None:
            continue
        v, f = float(obj[0]), st.feasible(t)
        xs.append(k)
        ys.append(v)
        ok.append(f)
        if f:
            run = min(run, v)
        best.append(run)
    xs, ys, ok = np.array(xs), np.array(ys), np.array(ok, dtype=bool)
    if xs.size:
        ax.scatter(xs[ok], ys[ok], s=10, color="tab:blue", label="feasible trial")
        if (~ok).any():
            cap = np.nanmax(ys[ok]) * 3 if ok.any() else np.nanmax(ys)
            ax.scatter(
                xs[~ok],
                np.minimum(ys[~ok], cap),
                s=10,
                marker="x",
                color="0.6",
                label="infeasible (clipped)",
            )
        b = np.array(best)
        good = np.isfinite(b)
        ax.step(
            xs[good], b[good], where="post", color="tab:red", lw=1.5, label="best feasible so far"
        )
    ax.set_yscale("log")
    ax.set_xlabel("trial (1-based, ask order)")
    ax.set_ylabel(f"objective: {spec.objective_names[0]} ({spec.risk_label})")
    ax.set_title(f"{spec.name}: sampler {spec.sampler}, batch {spec.batch}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def trajectories_figure(scenario, own, tuned, var: dict, draw: dict, setup) -> Figure:
    """x_{i,1}(t) and u_i(t): the scenario's own gains (dashed) vs tuned (solid), one profile."""
    from ..front import simulate
    from ..sim.batch import apply_variation

    solver = dict(setup.solver)
    res = {}
    for label, gains in (("own", own), ("tuned", tuned)):
        sc = apply_variation(scenario.with_gains(gains), var)
        res[label] = simulate(
            sc, backend="reference", horizon=setup.horizon, **solver
        )  # the reference path
    fig = Figure(figsize=(7.2, 6.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
    for label, style in (("own", "--"), ("tuned", "-")):
        r = res[label]
        for i in range(1, scenario.N + 1):
            c = colours[(i - 1) % len(colours)]
            name = "own (paper)" if label == "own" else "tuned"
            ax1.plot(r.t, r[f"x{i}_1"], style, color=c, lw=1.1, label=f"$x_{{{i},1}}$ {name}")
            ax2.plot(r.t, r[f"u{i}"], style, color=c, lw=1.1, label=f"$u_{{{i}}}$ {name}")
    ax1.set_ylabel("$x_{i,1}$ (scenario units)")
    ax2.set_ylabel("$u_i$ (scenario units, symlog)")
    ax2.set_yscale("symlog", linthresh=1.0)
    ax2.set_xlabel("t (s)")
    desc = ", ".join(f"{k} = {v:.3g}" for k, v in draw.items() if not k.startswith("phi_phase"))
    ax1.set_title(
        f"{scenario.name}: worst validation profile for the tuned gains "
        f"(dashed: scenario's own gains, solid: tuned)\n{desc}",
        fontsize=9,
    )
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    return fig
