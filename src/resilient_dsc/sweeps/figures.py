"""Robustness maps and stability boundaries from a sweep's results table.

A map cell is one (phi_amplitude, phi_frequency) grid point; it aggregates every run in it
(the Monte Carlo samples and any other grid axis) by the **worst case**: the largest
ultimate bound, and the cell is stable only if every run in it is ``stable``.
With a requirement (an STL formula) a cell also has the smallest robustness of its runs and
``robustness_<controller>.png`` colours the map by it (diverging at 0: the requirement's
edge); "stable" then means the requirement holds.
The boundary of a controller at a frequency is the largest grid amplitude a* such that
every cell with amplitude <= a* is stable (the contiguous stable range from the smallest
amplitude); ``first_failing`` is the next grid amplitude, or None when the whole column is
stable (the boundary lies beyond the grid).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from .._atomic import atomic_write
from ..plots import save_figure
from .plan import Plan

_MARKERS = {"proposed": "o", "nonadaptive": "s", "domination": "D"}
_STYLES = {"proposed": "-", "nonadaptive": "--", "domination": ":"}
_COLOURS = {"proposed": "tab:blue", "nonadaptive": "tab:orange", "domination": "tab:red"}


@dataclass(frozen=True)
class Cells:
    """Worst-case aggregate of one controller over the amplitude x frequency grid."""

    amplitudes: np.ndarray  #: shape (A,), increasing
    frequencies: np.ndarray  #: shape (W,), increasing
    bound: np.ndarray  #: (A, W) worst ultimate bound over finished runs (nan if none)
    status: np.ndarray  #: (A, W) "stable" | "unstable" | "diverged" | "failed" | "" (no runs)
    runs: np.ndarray  #: (A, W) rows in the cell
    robustness: np.ndarray | None = None  #: (A, W) least robustness (-inf: unfinished run)


_RANK = {"stable": 0, "unstable": 1, "diverged": 2, "failed": 3}


def cells(table: pa.Table, controller: str) -> Cells:
    """Aggregate the rows of ``controller`` per (amplitude, frequency) cell, worst case."""
    rows = table.filter(pc.equal(table["controller"], controller))
    amp = np.asarray(rows["phi_amplitude"].to_numpy(zero_copy_only=False), float)
    freq = np.asarray(rows["phi_frequency"].to_numpy(zero_copy_only=False), float)
    ub = rows["ultimate_bound"].to_pylist()
    st = rows["status"].to_pylist()
    has_rho = "robustness" in rows.column_names
    rho_rows = rows["robustness"].to_pylist() if has_rho else None
    A = np.unique(table["phi_amplitude"].to_numpy(zero_copy_only=False))
    W = np.unique(table["phi_frequency"].to_numpy(zero_copy_only=False))
    bound = np.full((A.size, W.size), np.nan)
    status = np.full((A.size, W.size), "", dtype=object)
    count = np.zeros((A.size, W.size), int)
    rho = np.full((A.size, W.size), np.inf) if has_rho else None
    ia, iw = np.searchsorted(A, amp), np.searchsorted(W, freq)
    for r in range(len(st)):
        i, j = ia[r], iw[r]
        count[i, j] += 1
        if rho is not None:  # unfinished: -inf; a null of a finished run is +-inf by status
            v = rho_rows[r] if st[r] in ("stable", "unstable") else -np.inf
            if v is None:
                v = np.inf if st[r] == "stable" else -np.inf
            rho[i, j] = min(rho[i, j], v)
        if status[i, j] == "" or _RANK[st[r]] > _RANK[status[i, j]]:
            status[i, j] = st[r]
        if st[r] in ("stable", "unstable") and ub[r] is not None:
            bound[i, j] = ub[r] if math.isnan(bound[i, j]) else max(bound[i, j], ub[r])
    if rho is not None:
        rho[count == 0] = np.nan
    return Cells(A, W, bound, status, count, rho)


def boundary(c: Cells) -> list[dict]:
    """Per frequency: largest contiguously stable amplitude and the first failing one."""
    out = []
    for j, w in enumerate(c.frequencies):
        largest, failing, how = None, None, ""
        for i, a in enumerate(c.amplitudes):
            if c.status[i, j] == "stable":
                largest = float(a)
            else:
                failing, how = float(a), c.status[i, j] or "no runs"
                break
        out.append(
            {
                "frequency": float(w),
                "largest_stable_amplitude": largest,
                "first_failing_amplitude": failing,
                "failing_status": how,
            }
        )
    return out


def _title_scope(table: pa.Table, plan: Plan) -> str:
    n_cells = len(set(table["phi_amplitude"].to_pylist())) * len(
        set(table["phi_frequency"].to_pylist())
    )
    per_cell = len(table) // max(1, len(plan.spec.controllers)) // max(1, n_cells)
    return f"worst case over the {per_cell} run(s) per cell"


def colour_range(all_cells: list[Cells]) -> tuple[float, float]:
    """One log colour range for every map of a sweep, so equal colours mean equal bounds."""
    finite = np.concatenate([c.bound[np.isfinite(c.bound) & (c.bound > 0)] for c in all_cells])
    lo = max(float(finite.min()), 1e-14) if finite.size else 1e-6
    hi = max(float(finite.max()), lo * 10) if finite.size else 1.0
    return lo, hi


def map_figure(c: Cells, controller: str, plan: Plan, scope: str, lo: float, hi: float) -> Figure:
    """Ultimate bound over amplitude x frequency, log colours on [lo, hi]; unstable cells
    hatched, diverged/failed cells grey with an x."""
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.add_subplot()
    shown = np.where(np.isin(c.status, ["stable", "unstable"]), np.clip(c.bound, lo, hi), np.nan)
    W, A = c.frequencies.size, c.amplitudes.size
    mesh = ax.pcolormesh(
        np.arange(W + 1) - 0.5,
        np.arange(A + 1) - 0.5,
        np.ma.masked_invalid(shown),
        norm=LogNorm(lo, hi),
        cmap="viridis",
        shading="flat",
    )
    ax.set_facecolor("0.8")
    bar = fig.colorbar(mesh, ax=ax)
    bar.set_label("worst ultimate bound max_i |x_i,1| over the last 5 s\n(same scale in every map)")
    sb = plan.spec.stable_bound
    if sb is not None and lo <= sb <= hi:
        bar.ax.axhline(sb, color="red", lw=2)
        bar.ax.text(
            -0.1,
            sb,
            "stable_bound",
            color="red",
            ha="right",
            va="center",
            fontsize=8,
            transform=bar.ax.get_yaxis_transform(),
        )
    for i in range(A):
        for j in range(W):
            s = c.status[i, j]
            if s == "unstable":
                ax.add_patch(_hatch(j, i))
            elif s in ("diverged", "failed"):
                ax.plot(j, i, marker="x", color="black", ms=8, mew=2)
    ax.set_xticks(range(W), [f"{w:g}" for w in c.frequencies])
    step = max(1, A // 12)
    ax.set_yticks(range(0, A, step), [f"{a:.3g}" for a in c.amplitudes[::step]])
    ax.set_xlabel("phi frequency w (rad/s)")
    ax.set_ylabel("phi amplitude a (-)")
    ax.set_title(
        f"{plan.base.name}, {controller}: phi_i = 1 + a sin(w t + p_i)\n"
        f"{scope}; hatched = unstable, x = diverged/failed",
        fontsize=10,
    )
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    ax.legend(
        handles=[
            Patch(
                facecolor="0.45",
                edgecolor="white",
                hatch="///",
                label=f"unstable (bound >= {sb:g})"
                if plan.spec.requirement is None
                else "requirement violated",
            ),
            Line2D([], [], marker="x", color="black", ls="", mew=2, label="diverged / failed"),
        ],
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12),
        ncol=2,
        fontsize=8,
    )
    return fig


def robustness_figure(
    c: Cells, controller: str, plan: Plan, scope: str, all_cells: dict[str, Cells]
) -> Figure:
    """Least robustness of the requirement over amplitude x frequency: diverging colours
    centred on 0 (blue: met with margin, red: violated) on a symmetric log scale (linear
    within 1e-3 of the largest |robustness|), one scale for every controller; unfinished runs
    (robustness -inf) grey with an x."""
    from matplotlib.colors import SymLogNorm

    vals = np.concatenate(
        [k.robustness[np.isfinite(k.robustness)] for k in all_cells.values()]
        if all_cells
        else [np.zeros(0)]
    )
    span = float(np.max(np.abs(vals))) if vals.size else 1.0
    span = span if span > 0 else 1.0
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.add_subplot()
    W, A = c.frequencies.size, c.amplitudes.size
    shown = np.where(np.isfinite(c.robustness), c.robustness, np.nan)
    mesh = ax.pcolormesh(
        np.arange(W + 1) - 0.5,
        np.arange(A + 1) - 0.5,
        np.ma.masked_invalid(shown),
        norm=SymLogNorm(linthresh=span * 1e-3, vmin=-span, vmax=span),
        cmap="RdBu",
        shading="flat",
    )
    ax.set_facecolor("0.8")
    bar = fig.colorbar(mesh, ax=ax)
    bar.set_label(
        "least robustness of the requirement in the cell\n(< 0: violated; same scale in every map)"
    )
    for i in range(A):
        for j in range(W):
            if c.robustness[i, j] == -np.inf:
                ax.plot(j, i, marker="x", color="black", ms=8, mew=2)
    ax.set_xticks(range(W), [f"{w:g}" for w in c.frequencies])
    step = max(1, A // 12)
    ax.set_yticks(range(0, A, step), [f"{a:.3g}" for a in c.amplitudes[::step]])
    ax.set_xlabel("phi frequency w (rad/s)")
    ax.set_ylabel("phi amplitude a (-)")
    text = plan.spec.requirement or ""
    text = text if len(text) <= 70 else text[:67] + "..."
    ax.set_title(
        f"{plan.base.name}, {controller}: robustness of {text}\n{scope}; x = diverged/failed",
        fontsize=9,
    )
    return fig


def _hatch(j: int, i: int):
    from matplotlib.patches import Rectangle

    return Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///", edgecolor="white", lw=0)


def boundary_figure(bounds: dict[str, list[dict]], plan: Plan, amax: float) -> Figure:
    """Largest stabilised amplitude per frequency, every controller on one plot."""
    fig = Figure(figsize=(7.5, 4.8), layout="constrained")
    ax = fig.add_subplot()
    n = len(bounds)
    for k, (controller, rows) in enumerate(bounds.items()):
        w = np.array([r["frequency"] for r in rows])
        a = np.array(
            [
                np.nan if r["largest_stable_amplitude"] is None else r["largest_stable_amplitude"]
                for r in rows
            ]
        )
        beyond = np.array([r["first_failing_amplitude"] is None for r in rows])
        x = w * (1 + 0.08 * (k - (n - 1) / 2))  # small offsets so markers do not hide
        colour = _COLOURS.get(controller)
        ax.plot(
            x,
            a,
            marker=_MARKERS.get(controller, "o"),
            color=colour,
            label=controller,
            ls=_STYLES.get(controller, "-"),
            lw=2 - 0.4 * k,
        )
        if beyond.any():
            ax.plot(x[beyond], a[beyond], ls="", marker="^", ms=11, mfc="none", color=colour)
        none = np.isnan(a)
        if none.any():
            ax.plot(x[none], np.zeros(none.sum()), ls="", marker="v", ms=9, color=colour)
    ax.set_xscale("log" if (plan.spec.grid_values("phi_frequency") or [1])[0] > 0 else "linear")
    ax.set_ylim(-0.05, max(1.0, amax + 0.05))
    ax.axhline(1.0, color="0.5", ls=":", lw=1)
    ax.set_xlabel("phi frequency w (rad/s)")
    ax.set_ylabel("largest amplitude a stabilised for all runs (-)")
    rule = (
        f"ultimate bound < {plan.spec.stable_bound:g}"
        if plan.spec.requirement is None
        else "the requirement holds"
    )
    ax.set_title(
        f"{plan.base.name}: stability boundary (stable = {rule} "
        "for every sample)\nopen ^ = stable up to the "
        "largest amplitude on the grid; v at 0 = not even the smallest",
        fontsize=10,
    )
    ax.legend(fontsize=9)
    ax.grid(True, alpha=0.3)
    return fig


def write_figures(table: pa.Table, plan: Plan, out: Path) -> list[Path]:
    """``map_<controller>.png``, ``boundary.png`` and ``boundary.csv`` in ``out``.

    Needs ``phi_amplitude`` and ``phi_frequency`` axes; without them nothing is drawn.
    """
    if table.num_rows == 0 or not {"phi_amplitude", "phi_frequency"} <= set(table.column_names):
        return []
    out = Path(out)
    written, bounds = [], {}
    scope = _title_scope(table, plan)
    all_cells = {controller: cells(table, controller) for controller in plan.spec.controllers}
    lo, hi = colour_range(list(all_cells.values()))
    for controller, c in all_cells.items():
        fig = map_figure(c, controller, plan, scope, lo, hi)
        path = out / f"map_{controller}.png"
        save_figure(fig, path, dpi=110, tight=False)
        written.append(path)
        bounds[controller] = boundary(c)
        if c.robustness is not None:
            path = out / f"robustness_{controller}.png"
            save_figure(robustness_figure(c, controller, plan, scope, all_cells), path, dpi=110)
            written.append(path)
    amax = float(np.max(table["phi_amplitude"].to_numpy(zero_copy_only=False)))
    path = out / "boundary.png"
    save_figure(boundary_figure(bounds, plan, amax), path, dpi=110, tight=False)
    written.append(path)
    with atomic_write(out / "boundary.csv", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "controller",
                "frequency",
                "largest_stable_amplitude",
                "first_failing_amplitude",
                "failing_status",
            ]
        )
        for controller, rows in bounds.items():
            for r in rows:
                w.writerow(
                    [
                        controller,
                        repr(r["frequency"]),
                        _fmt(r["largest_stable_amplitude"]),
                        _fmt(r["first_failing_amplitude"]),
                        r["failing_status"],
                    ]
                )
    written.append(out / "boundary.csv")
    return written


def _fmt(v):
    return "" if v is None else repr(v)
