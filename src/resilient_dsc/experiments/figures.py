"""The paper's Figs. 1-14 (Jeong & Yoo 2020, Section 4) from simulation results.

:func:`paper_figures` takes the runs of Example 1 (51)-(53) and Example 2 (54)-(56), keyed by
controller name (at least ``proposed`` and ``domination``; ``nonadaptive`` is drawn as a thin
third line where runs are compared) and writes ``fig01.png`` ... ``fig14.png`` in the paper's
numbering. Fig. 6 is a schematic drawn by :func:`pendulum_schematic`; the others are composed
from :mod:`resilient_dsc.plots`. Plots read results; nothing is simulated here.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Arc, Circle, FancyArrowPatch, Polygon

from resilient_dsc.plots import (
    FigureLike,
    new_figure,
    plot_estimates,
    plot_inputs,
    plot_pihat,
    plot_states,
    save_figure,
    signal_symbol,
)
from resilient_dsc.sim.result import SimulationResult

__all__ = ["EX1_UNITS", "EX2_UNITS", "paper_figures", "pendulum_schematic"]

Runs = Mapping[str, SimulationResult]

EX1_UNITS: dict[str, str] = {}  #: Example 1 is dimensionless
#: Example 2: x_{i,1} = theta_i, x_{i,2} = dtheta_i/dt, u_i a torque (docs/method.md §5)
EX2_UNITS: dict[str, str] = {"x{i}_1": "rad", "x{i}_2": "rad/s", "u{i}": "N·m"}

#: Example 2 pendulum parameters (54): end masses (kg), rod length and spring height (m),
#: spring constants
EX2_MASSES = (0.2, 0.4, 0.3)
EX2_L_M = 9.0
EX2_L_P = 3.0
EX2_SPRINGS = (1.0, 1.2)

_REQUIRED = ("proposed", "domination")
_REF = "domination [27]"


# ---------------------------------------------------------------------------- entry point
def paper_figures(ex1: Runs, ex2: Runs, out_dir: str | Path) -> list[Path]:
    """Write Figs. 1-14 of the paper as ``out_dir/fig01.png`` ... ``fig14.png``.

    Parameters
    ----------
    ex1, ex2 : mapping of str -> SimulationResult
        Runs of Example 1 (N = 2, n_i = 3) and Example 2 (N = 3, n_i = 2) keyed by controller
        name; ``proposed`` and ``domination`` are required, ``nonadaptive`` is optional.
    out_dir : path
        Output folder (created if missing).

    Returns
    -------
    list of Path
        The 14 written files, in figure order.
    """
    _require(ex1, "ex1", 2)
    _require(ex2, "ex2", 3)
    out_dir = Path(out_dir)
    return [
        save_figure(fig, out_dir / f"fig{k:02d}.png")
        for k, fig in enumerate(_all_figures(ex1, ex2), start=1)
    ]


def _all_figures(ex1: Runs, ex2: Runs) -> Iterator[FigureLike]:
    """Figs. 1-14 in order, one at a time."""
    # Example 1 (51)-(53): Figs. 1-5
    yield _states_figure(ex1, [1, 2], EX1_UNITS, f"Fig. 1 — Example 1: states, {_vs(ex1)}")
    for i in (1, 2):
        yield _estimates_figure(ex1, i, EX1_UNITS, f"Fig. {1 + i} — Example 1")
    yield _inputs_figure(ex1, EX1_UNITS, f"Fig. 4 — Example 1: control inputs, {_vs(ex1)}", True)
    yield _pihat_figure(ex1, "Fig. 5 — Example 1")
    # Example 2 (54)-(56): Figs. 6-14
    fig = pendulum_schematic()
    fig.suptitle("Fig. 6 — Example 2: three inverted pendulums connected by springs")
    yield fig
    for i in (1, 2, 3):
        caption = f"Fig. {6 + i} — Example 2: states of pendulum {i}, {_vs(ex2)}"
        yield _states_figure(ex2, [i], EX2_UNITS, caption)
    for i in (1, 2, 3):
        yield _estimates_figure(ex2, i, EX2_UNITS, f"Fig. {9 + i} — Example 2")
    yield _inputs_figure(ex2, EX2_UNITS, f"Fig. 13 — Example 2: control inputs, {_vs(ex2)}")
    yield _pihat_figure(ex2, "Fig. 14 — Example 2")


def _require(runs: Runs, name: str, n_subsystems: int) -> None:
    missing = [k for k in _REQUIRED if k not in runs]
    if missing:
        raise KeyError(
            f"{name} lacks the run(s) {missing}; pass a mapping with keys "
            f"{list(_REQUIRED)} (optionally 'nonadaptive'), got {list(runs)}"
        )
    for key, result in runs.items():
        if result.N != n_subsystems:
            raise ValueError(
                f"{name}[{key!r}] has N = {result.N} subsystems, the paper's example has "
                f"{n_subsystems}: pass the runs of the right example"
            )


def _vs(runs: Runs) -> str:
    return f"proposed vs {_REF}"


def _panels(
    count: int, figsize: tuple[float, float], suptitle: str
) -> tuple[FigureLike, list[FigureLike]]:
    """A figure with ``count`` side-by-side subfigures (panels (a), (b), ...)."""
    fig = new_figure(figsize)
    fig.suptitle(suptitle, fontsize=12, fontweight="bold")
    return fig, list(np.atleast_1d(fig.subfigures(1, count, wspace=0.04)))


def _letter(k: int) -> str:
    return f"({chr(ord('a') + k)})"


# ---------------------------------------------------------------------------- figure types
def _states_figure(
    runs: Runs, subsystems: Sequence[int], units: Mapping[str, str], suptitle: str
) -> FigureLike:
    """Figs. 1, 7-9: states per subsystem, runs compared; one panel per subsystem."""
    n = max(runs["proposed"].orders[i - 1] for i in subsystems)
    height = max(4.8, 2.2 * n)
    if len(subsystems) == 1:
        fig = new_figure((8.0, height))
        plot_states(runs, subsystems[0], units=units, fig=fig)
        fig.suptitle(suptitle, fontsize=12, fontweight="bold")
        return fig
    fig, subs = _panels(len(subsystems), (6.2 * len(subsystems), height), suptitle)
    for k, (sub, i) in enumerate(zip(subs, subsystems, strict=True)):
        plot_states(runs, i, units=units, fig=sub, title=f"{_letter(k)} subsystem {i}")
    return fig


def _estimates_figure(runs: Runs, i: int, units: Mapping[str, str], prefix: str) -> FigureLike:
    """Figs. 2-3, 10-12: x_{i,j} vs xhat_{i,j}, (a) proposed, (b) domination [27]."""
    n = runs["proposed"].orders[i - 1]
    x, xh = f"$x_{{{i},j}}$", rf"$\hat{{x}}_{{{i},j}}$"
    suptitle = f"{prefix}: estimates {x} vs {xh}, j = 1..{n}, subsystem {i}"
    fig, (sub_a, sub_b) = _panels(2, (12.4, max(4.8, 2.2 * n)), suptitle)
    proposed, domination = runs["proposed"], runs["domination"]
    plot_estimates(proposed, i, units=units, fig=sub_a, title="(a) proposed")
    plot_estimates(domination, i, units=units, fig=sub_b, title=f"(b) {_REF}", reference=proposed)
    return fig


INPUT_ZOOM = 1.0  #: seconds shown in the inset of Figs. 4 and 13 (the peaking of u_i)


def _inputs_figure(
    runs: Runs, units: Mapping[str, str], suptitle: str, lettered: bool = False
) -> FigureLike:
    """Figs. 4, 13: control inputs u_i, runs compared."""
    n_sub = runs["proposed"].N
    fig = new_figure((8.0, max(4.8, 2.2 * n_sub)))
    titles = [f"{_letter(k)} {signal_symbol(f'u{k + 1}')}" for k in range(n_sub)]
    plot_inputs(
        runs,
        units=units,
        fig=fig,
        title=suptitle,
        panel_titles=titles if lettered else None,
        zoom=INPUT_ZOOM,
    )
    fig.suptitle(suptitle, fontsize=12, fontweight="bold")
    return fig


def _pihat_figure(runs: Runs, prefix: str) -> FigureLike:
    """Figs. 5, 14: Pihat_i of (26), proposed run."""
    fig = new_figure((8.0, 4.5))
    n_sub = runs["proposed"].N
    names = ", ".join(signal_symbol(f"Pihat{i}") for i in range(1, n_sub + 1))
    plot_pihat(runs["proposed"], fig=fig)
    fig.suptitle(
        f"{prefix}: parameter estimates {names} (proposed)", fontsize=12, fontweight="bold"
    )
    return fig


# ---------------------------------------------------------------------------- Fig. 6
def pendulum_schematic(
    masses: Sequence[float] = EX2_MASSES,
    l_m: float = EX2_L_M,
    l_p: float = EX2_L_P,
    springs: Sequence[float] = EX2_SPRINGS,
    thetas: Sequence[float] | None = None,
    *,
    fig: FigureLike | None = None,
) -> FigureLike:
    """Schematic of inverted pendulums joined by springs (Fig. 6 of the paper, model (54)).

    Rods of length ``l_m`` stand on pivots on a ground line; spring ``K_k`` joins rods ``k``
    and ``k + 1`` at height ``l_p`` along the rods; the end masses are circles whose area is
    proportional to ``m_i``; angles ``theta_i`` are measured from the vertical; ``u_i`` is the
    torque at pivot ``i``. The drawing is to scale in ``l_p / l_m`` only.

    Parameters
    ----------
    masses : sequence of float
        End masses m_i (kg); their number is the number of pendulums.
    l_m, l_p : float
        Rod length and spring height (m).
    springs : sequence of float
        Spring constants K_1..K_{N-1}.
    thetas : sequence of float, optional
        Drawn tilt angles (rad, clockwise from vertical); by default the rods lean right
        and the last one left, so the dimensions fit on its right.
    fig : Figure or SubFigure, optional
        Where to draw; a new 8 x 6 in figure by default.
    """
    count = len(masses)
    if count < 1 or len(springs) != count - 1:
        raise ValueError(
            f"need {max(count - 1, 0)} spring constants for {count} pendulums, got {len(springs)}"
        )
    if not 0 < l_p <= l_m:
        raise ValueError(f"need 0 < l_p <= l_m, got l_p = {l_p}, l_m = {l_m}")
    if thetas is None:
        thetas = [(0.26, 0.14)[k % 2] for k in range(count - 1)] + [-0.16]
    if len(thetas) != count:
        raise ValueError(f"need {count} angles thetas, got {len(thetas)}")
    fig = new_figure((8.0, 6.0)) if fig is None else fig
    ax = fig.subplots()
    ax.set_aspect("equal")
    ax.axis("off")

    pivots = [np.array([k * _SPACING, 0.0]) for k in range(count)]
    dirs = [np.array([math.sin(th), math.cos(th)]) for th in thetas]
    radii = [0.85 * math.sqrt(m / max(masses)) for m in masses]  # area ~ mass
    h_spring = _ROD * l_p / l_m

    _ground(ax, -1.8, pivots[-1][0] + 2.2)
    for k in range(count - 1):
        _spring(ax, pivots[k] + h_spring * dirs[k], pivots[k + 1] + h_spring * dirs[k + 1], k + 1)
    for k, (p, e, th, r, m) in enumerate(zip(pivots, dirs, thetas, radii, masses, strict=True)):
        tip = p + _ROD * e
        ax.plot(*np.column_stack([p, tip]), color="0.3", lw=4, solid_capstyle="round", zorder=3)
        ax.add_patch(Circle(tuple(tip), r, fc="#9ecae1", ec="k", lw=1.3, zorder=4))
        ax.text(tip[0], tip[1] + r + 0.2, f"$m_{k + 1}$ = {m:g} kg", ha="center", fontsize=11)
        ax.add_patch(Circle(tuple(p), 0.12, fc="white", ec="k", lw=1.3, zorder=5))
        _angle(ax, p, th, k + 1)
        _torque(ax, p, k + 1)
    # dimensions on the right of the last rod: l_p (pivot to spring), l_m (pivot to mass)
    last, tip = pivots[-1], pivots[-1] + _ROD * dirs[-1]
    _dimension(ax, last, last + h_spring * dirs[-1], 0.55, "$l_p$")
    _dimension(ax, last, tip, radii[-1] + 0.55, "$l_m$", gap_b=radii[-1] + 0.1)
    caption = ",   ".join(
        ["m = (" + ", ".join(f"{m:g}" for m in masses) + ") kg"]
        + [f"$l_m$ = {l_m:g} m", f"$l_p$ = {l_p:g} m"]
        + [f"$K_{k + 1}$ = {c:g}" for k, c in enumerate(springs)]
    )
    ax.text(0.5, 0.0, caption, transform=ax.transAxes, ha="center", va="top", fontsize=10)
    ax.set_xlim(-2.0, pivots[-1][0] + 2.4)
    ax.set_ylim(-1.0, _ROD + max(radii) + 1.0)
    return fig


_ROD = 6.0  #: drawn rod length (drawing units)
_SPACING = 4.6  #: drawn distance between pivots
_GROUND = -0.42  #: height of the ground line below the pivots


def _normal(v: np.ndarray) -> np.ndarray:
    """Unit normal of ``v`` pointing up."""
    n = np.array([-v[1], v[0]]) / np.hypot(*v)
    return n if n[1] >= 0 else -n


def _spring(ax: Axes, a: np.ndarray, b: np.ndarray, k: int, coils: int = 7) -> None:
    """Zigzag spring K_k from ``a`` to ``b`` with straight leads and its label above."""
    d = b - a
    length = np.hypot(*d)
    e, n = d / length, _normal(d)
    s = np.linspace(0.18, 0.82, 2 * coils + 1)
    offsets = np.zeros(s.size)
    offsets[1::2] = 0.22 * np.where(np.arange(coils) % 2 == 0, 1.0, -1.0)
    middle = a + np.outer(s * length, e) + np.outer(offsets, n)
    pts = np.vstack([a, middle, b])
    ax.plot(*pts.T, color="0.15", lw=1.3, zorder=2)
    ax.text(*(0.5 * (a + b) + 0.42 * n), f"$K_{k}$", ha="center", va="bottom", fontsize=13)


def _ground(ax: Axes, x0: float, x1: float) -> None:
    """Ground line with hatching below it."""
    ax.plot([x0, x1], [_GROUND, _GROUND], color="k", lw=1.6, zorder=1)
    for x in np.arange(x0 + 0.1, x1, 0.35):
        ax.plot([x, x - 0.25], [_GROUND, _GROUND - 0.25], color="0.35", lw=0.9, zorder=1)


def _angle(ax: Axes, pivot: np.ndarray, theta: float, i: int, radius: float = 1.45) -> None:
    """Dashed vertical, arc from the vertical to the rod, label theta_i just beyond the rod."""
    px, py = pivot
    ax.plot([px, px], [py, py + 1.8], color="0.4", ls="--", lw=1.0, zorder=2)
    rod_deg = 90.0 - math.degrees(theta)
    lo, hi = sorted((rod_deg, 90.0))
    ax.add_patch(Arc((px, py), 2 * radius, 2 * radius, theta1=lo, theta2=hi, lw=1.3, zorder=2))
    beyond = math.radians(rod_deg - 16.0 * math.copysign(1.0, theta))
    label = pivot + (radius + 0.1) * np.array([math.cos(beyond), math.sin(beyond)])
    ax.text(*label, rf"$\theta_{i}$", ha="center", va="center", fontsize=12)


def _torque(ax: Axes, pivot: np.ndarray, i: int, radius: float = 0.55) -> None:
    """Curved arrow on the left of the pivot with its label: the input torque u_i."""
    start, end = (pivot + radius * np.array([math.cos(a), math.sin(a)]) for a in (3.5, 1.9))
    arrow = FancyArrowPatch(
        tuple(start),
        tuple(end),
        connectionstyle="arc3,rad=-0.45",
        arrowstyle="-|>",
        mutation_scale=12,
        color="C3",
        lw=1.5,
        zorder=5,
    )
    ax.add_patch(arrow)
    ax.text(
        pivot[0] - radius - 0.2,
        pivot[1] + 0.45,
        f"$u_{i}$",
        color="C3",
        ha="right",
        va="center",
        fontsize=12,
    )
    support = [(pivot[0] - 0.3, _GROUND), (pivot[0] + 0.3, _GROUND), tuple(pivot)]
    ax.add_patch(Polygon(support, closed=True, fc="0.85", ec="k", lw=1.0, zorder=1.5))


def _dimension(
    ax: Axes,
    a: np.ndarray,
    b: np.ndarray,
    offset: float,
    label: str,
    gap_a: float = 0.12,
    gap_b: float = 0.12,
) -> None:
    """Dimension arrow parallel to ``a``-``b`` at ``offset`` to its right, with extension lines.

    ``gap_a``/``gap_b``: distance from ``a``/``b`` at which each extension line starts.
    """
    d = b - a
    n = np.array([d[1], -d[0]]) / np.hypot(*d)  # right-hand normal
    a2, b2 = a + offset * n, b + offset * n
    for p, gap in ((a, gap_a), (b, gap_b)):
        seg = np.column_stack([p + gap * n, p + (offset + 0.15) * n])
        ax.plot(*seg, color="0.45", lw=0.8, zorder=1)
    arrow = FancyArrowPatch(
        tuple(a2), tuple(b2), arrowstyle="<|-|>", mutation_scale=10, color="0.2", lw=1.0, zorder=2
    )
    ax.add_patch(arrow)
    ax.text(*(0.5 * (a2 + b2) + 0.32 * n), label, ha="center", va="center", fontsize=13)
