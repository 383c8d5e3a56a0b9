"""Figures of a falsification folder: the worst trajectory against the nominal one, and the
violation measure of every trial with the worst so far."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .spec import FalsifySpec

COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]


def trajectory_figure(spec: FalsifySpec, scenario, gains, worst, setup) -> Figure:
    """x_{i,1}(t) and phi_i(t): the scenario's own profile (dashed) vs the worst one (solid)."""
    from ..front import simulate

    solver = {k: v for k, v in dict(setup.solver).items() if k != "max_nfev"}
    nominal = simulate(
        scenario.with_gains(gains), backend="reference", horizon=setup.horizon, **solver
    )
    bad = simulate(worst, backend="reference", horizon=setup.horizon, **solver)
    fig = Figure(figsize=(7.2, 6.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for label, r, style in (("nominal", nominal, "--"), ("worst", bad, "-")):
        for i in range(1, scenario.N + 1):
            c = COLOURS[(i - 1) % len(COLOURS)]
            ax1.plot(r.t, r[f"x{i}_1"], style, color=c, lw=1.1, label=f"$x_{{{i},1}}$ {label}")
            ax2.plot(r.t, r[f"phi{i}"], style, color=c, lw=1.1, label=rf"$\phi_{{{i}}}$ {label}")
    b = spec.violation.stable_bound
    if b is not None:
        ax1.axhspan(-b, b, color="0.85", zorder=0, label=f"|x| < bound {b:g}")
    ax1.set_ylabel("$x_{i,1}$ (scenario units)")
    ax2.set_ylabel(r"sensitivity $\phi_i(t)$")
    ax2.set_xlabel("t (s)")
    ax1.set_title(
        f"{scenario.name}: worst profile found (solid) vs the scenario's own (dashed)", fontsize=9
    )
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    return fig


def violation_figure(spec: FalsifySpec, hist: list[dict], first: int | None) -> Figure:
    """The violation measure of every trial (by segment) and the largest so far."""
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    done = [h for h in hist if h["violation"] is not None]
    if done:
        x = np.array([h["index"] for h in done])
        y = np.array([h["violation"] for h in done])
        seg = np.array([h["segment"] for h in done])
        for k in np.unique(seg):
            m = seg == k
            name = "trials" if k == 0 else f"trials, restart {k}"
            ax.scatter(x[m], y[m], s=12, alpha=0.7, color=COLOURS[k % len(COLOURS)], label=name)
        ax.step(x, np.maximum.accumulate(y), where="post", color="k", lw=1.4, label="worst so far")
    ax.axhline(0.0, color="tab:red", lw=1.0, ls="--", label="requirement (0: at the bound)")
    if first is not None:
        ax.axvline(first, color="tab:red", lw=0.8, ls=":", label=f"first violation (trial {first})")
    ax.set_xlabel("trial (1-based, ask order)")
    if spec.violation.stl is None:
        ax.set_ylabel("violation measure (decades past the bound)")
    else:
        ax.set_ylabel("violation measure: minus the STL robustness")
    ax.set_title(f"{spec.name}: sampler {spec.sampler}, batch {spec.batch}", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig
