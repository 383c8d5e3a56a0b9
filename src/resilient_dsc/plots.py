"""Time-response plots of :class:`~resilient_dsc.sim.result.SimulationResult` objects.

Generic over ``N`` subsystems and orders ``n_i >= 2``; the paper's figures (Figs. 1-14 of
Jeong & Yoo 2020) are composed from these functions in
:mod:`resilient_dsc.experiments.figures`.

Every function builds a :class:`matplotlib.figure.Figure` directly (no pyplot, no global
state) or draws into a ``fig`` it is given (a ``Figure`` or a ``SubFigure``), so that figures
can be composed panel by panel. Every name a reader sees is 1-based (docs/method.md).

A run that did not reach the horizon (``result.status != "ok"``), or whose curves are far
larger than the others on the same axes, does not set the y-range: the range is fitted to the
well-behaved curves, the outlier is allowed a little beyond it and then leaves the axes, and
the axes say so ("domination: diverged at t = 3.21 s", with a dotted line at that time).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure, SubFigure
from matplotlib.transforms import blended_transform_factory

from resilient_dsc.sim.result import SimulationResult

__all__ = [
    "CONTROLLER_LABELS",
    "controller_label",
    "new_figure",
    "plot_estimates",
    "plot_inputs",
    "plot_pihat",
    "plot_run",
    "plot_states",
    "save_figure",
    "signal_symbol",
]

FigureLike = Figure | SubFigure

DPI = 130  #: resolution of saved PNGs
FIGSIZE = (8.0, 6.0)  #: default figure size, inches
TIME_LABEL = "time t (s)"

#: legend label per controller name (docs/method.md §6)
CONTROLLER_LABELS: dict[str, str] = {
    "proposed": "proposed",
    "domination": "domination (ref. [27])",
    "nonadaptive": "nonadaptive",
}

#: line style per controller name; the proposed law is drawn on top, the ablation thin
_STYLES: dict[str, dict[str, Any]] = {
    "proposed": {"color": "C0", "lw": 1.6, "ls": "-", "zorder": 3},
    "domination": {"color": "C3", "lw": 1.4, "ls": "--", "zorder": 2},
    "nonadaptive": {"color": "C2", "lw": 0.9, "ls": "-.", "zorder": 2.5},
}
_EXTRA_COLORS = ("C1", "C4", "C5", "C6", "C7", "C8", "C9")
_DRAW_ORDER = ("proposed", "domination", "nonadaptive")

#: a run's curves are "far beyond" the others when its peak exceeds this multiple of the
#: smallest peak of the other well-behaved runs on the same axes
_OUTLIER_RATIO = 100.0
#: an outlier may extend the y-range by this fraction of the well-behaved span, no more
_OUTLIER_ROOM = 0.5
_Y_PAD = 0.06  #: margin around the fitted y-range, fraction of its span

_STATUS_PHRASES = {
    "diverged": "diverged",
    "nonfinite": "became non-finite",
    "failed": "integrator failed",
}

_NAME = re.compile(r"^([A-Za-z]+?)(\d+)(?:_(\d+))?$")
_SYMBOLS = {
    "x": "x",
    "xhat": r"\hat{x}",
    "nubar": r"\bar{\nu}",
    "Pihat": r"\hat{\Pi}",
    "u": "u",
    "y": "y",
    "phi": r"\phi",
}


# ---------------------------------------------------------------------------- naming
def signal_symbol(name: str) -> str:
    """Mathtext symbol of a 1-based signal name: ``"xhat1_2"`` -> ``"$\\hat{x}_{1,2}$"``."""
    m = _NAME.match(name)
    if not m or m.group(1) not in _SYMBOLS:
        return name
    base, i, j = _SYMBOLS[m.group(1)], m.group(2), m.group(3)
    sub = f"{{{i},{j}}}" if j else (f"{{{i}}}" if len(i) > 1 else i)
    return f"${base}_{sub}$"


def _unit(name: str, units: Mapping[str, str] | None) -> str:
    """Unit of ``name`` from ``units``.

    Keys may be exact names (``"x1_1"``), patterns with ``{i}``/``{j}`` wildcards
    (``"x{i}_1"``) or a bare signal group (``"u"`` matches ``u1, u2, ...``). An estimate
    ``xhat{i}_{j}`` takes the unit of ``x{i}_{j}`` when it has none of its own.
    """
    if not units:
        return ""
    if name in units:
        return units[name]
    m = _NAME.match(name)
    for key, unit in units.items():
        if "{" in key:
            pattern = re.escape(key).replace(r"\{i\}", r"\d+").replace(r"\{j\}", r"\d+")
            if re.fullmatch(pattern, name):
                return unit
        elif m and key == m.group(1):
            return unit
    if m and m.group(1) == "xhat":
        return _unit("x" + name[len("xhat") :], units)
    return ""


def _ylabel(names: Sequence[str], units: Mapping[str, str] | None) -> str:
    unit = _unit(names[0], units)
    label = ", ".join(signal_symbol(n) for n in names)
    return f"{label} ({unit})" if unit else label


def controller_label(key: str, result: SimulationResult, subsystem: int | None = None) -> str:
    """Legend label of a run: ``"domination (ref. [27]), L = 6"``.

    ``key`` is the controller name used as mapping key; the gain ``L_i`` chosen by the
    domination rule is added when ``result.info["domination_L"]`` holds it (per subsystem,
    or one value).
    """
    label = CONTROLLER_LABELS.get(key, key)
    gains = result.info.get("domination_L") if result.info else None
    if gains is None or key != "domination":
        return label
    if np.ndim(gains) == 0:
        return f"{label}, L = {float(gains):.3g}"
    gains = [float(g) for g in gains]
    if subsystem is not None and 1 <= subsystem <= len(gains):
        return f"{label}, $L_{subsystem}$ = {gains[subsystem - 1]:.3g}"
    if len(set(gains)) == 1:
        return f"{label}, L = {gains[0]:.3g}"
    return f"{label}, L = ({', '.join(f'{g:.3g}' for g in gains)})"


def _style(key: str, position: int) -> dict[str, Any]:
    if key in _STYLES:
        return dict(_STYLES[key])
    return {"color": _EXTRA_COLORS[position % len(_EXTRA_COLORS)], "lw": 1.2, "ls": "-"}


def _ordered(results: Mapping[str, SimulationResult]) -> list[str]:
    known = [k for k in _DRAW_ORDER if k in results]
    return known + [k for k in results if k not in known]


def _run_name(result: SimulationResult) -> str:
    names = set(result.controllers)
    return result.controllers[0] if len(names) == 1 else "closed loop"


def _failure_note(key: str, result: SimulationResult) -> tuple[float, str] | None:
    """``(time, "domination: diverged at t = 3.21 s")`` for a failed run, else ``None``."""
    if result.ok:
        return None
    failure = result.failure or {}
    time = failure.get("time")
    if time is None or not np.isfinite(time):
        time = float(result.t[-1]) if result.t.size else 0.0
    phrase = _STATUS_PHRASES.get(result.status, result.status)
    note = f"{key}: {phrase} at t = {float(time):.2f} s"
    if failure.get("signal"):
        note += f" ({signal_symbol(str(failure['signal']))})"
    return float(time), note


# ---------------------------------------------------------------------------- y-range
@dataclass(frozen=True)
class _Curve:
    """One drawn line and the run it belongs to (for the outlier rule)."""

    y: np.ndarray
    run: str
    ok: bool


def _finite(y: np.ndarray) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    return y[np.isfinite(y)]


def _peak(ys: Sequence[np.ndarray]) -> float:
    vals = [np.abs(f).max() for f in map(_finite, ys) if f.size]
    return float(max(vals)) if vals else 0.0


def _robust_ylim(
    curves: Sequence[_Curve], reference: Sequence[np.ndarray] = ()
) -> tuple[tuple[float, float] | None, set[str]]:
    """Y-limits that keep well-behaved curves readable, and the runs that are off scale.

    Runs that failed, or whose peak is more than ``_OUTLIER_RATIO`` times the smallest peak of
    the other successful runs, are outliers; ``reference`` arrays count as a well-behaved run
    that is not drawn (e.g. the proposed run's panel for a diverged domination panel).
    Returns ``(None, set())`` when matplotlib's autoscaling is fine (no outlier, or nothing
    well-behaved to fit to).
    """
    runs: dict[str, list[_Curve]] = {}
    for c in curves:
        runs.setdefault(c.run, []).append(c)
    peaks = {r: _peak([c.y for c in cs]) for r, cs in runs.items() if all(c.ok for c in cs)}
    if reference:
        peaks["\0reference"] = _peak(reference)
    positive = [p for p in peaks.values() if p > 0]
    smallest = min(positive) if positive else 0.0
    good = {r for r, p in peaks.items() if smallest == 0 or p <= _OUTLIER_RATIO * smallest}
    outliers = set(runs) - good
    if not outliers or not good:
        return None, set()
    good_y = [_finite(c.y) for c in curves if c.run in good] + [_finite(r) for r in reference]
    good_y = [g for g in good_y if g.size]
    if not good_y:
        return None, set()
    lo = min(float(g.min()) for g in good_y)
    hi = max(float(g.max()) for g in good_y)
    span = max(hi - lo, 0.1 * max(abs(lo), abs(hi)), 1e-9)
    cap_lo, cap_hi = lo - _OUTLIER_ROOM * span, hi + _OUTLIER_ROOM * span
    for c in curves:
        if c.run in outliers:
            f = np.clip(_finite(c.y), cap_lo, cap_hi)
            if f.size:
                lo, hi = min(lo, float(f.min())), max(hi, float(f.max()))
    pad = _Y_PAD * (hi - lo)
    clipped = {r for r in outliers if any(_peak([c.y]) > max(abs(lo), abs(hi)) for c in runs[r])}
    return (lo - pad, hi + pad), clipped


# ---------------------------------------------------------------------------- drawing
def new_figure(figsize: tuple[float, float] = FIGSIZE) -> Figure:
    """A pyplot-free figure with constrained layout."""
    return Figure(figsize=figsize, layout="constrained")


def save_figure(fig: Figure, path: str | Path, *, dpi: int = DPI, tight: bool = True) -> Path:
    """Save ``fig`` (format from the suffix, PNG by default; ``tight``: tight bounding box)
    and return the path.

    Atomic (:mod:`resilient_dsc._atomic`): never a half-written image under ``path``.
    """
    from ._atomic import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(
            tmp,
            dpi=dpi,
            bbox_inches="tight" if tight else None,
            format=path.suffix[1:] or "png",
        )
    return path


@dataclass(frozen=True)
class _Line:
    """What to draw: a signal of a run with a label and a style."""

    run: str
    result: SimulationResult
    name: str
    label: str
    style: dict[str, Any]


def _draw_axes(
    ax: Axes,
    lines: Sequence[_Line],
    ylabel: str,
    reference: Sequence[np.ndarray] = (),
    title: str | None = None,
    t_span: tuple[float, float] | None = None,
) -> None:
    """Draw ``lines`` into ``ax`` with labels, legend, grid, robust y-range and failure marks.

    The x-range covers every line (a failed run is shorter) and ``t_span`` if given.
    """
    curves: list[_Curve] = []
    t_lo, t_hi = t_span if t_span is not None else (math.inf, -math.inf)
    for line in lines:
        t, y = line.result.t, np.asarray(line.result[line.name], dtype=float)
        if t.size:
            t_lo, t_hi = min(t_lo, float(t[0])), max(t_hi, float(t[-1]))
        ax.plot(t, np.where(np.isfinite(y), y, np.nan), label=line.label, **line.style)
        curves.append(_Curve(y, line.run, line.result.ok))
    ylim, off_scale = _robust_ylim(curves, reference)
    if ylim is not None:
        ax.set_ylim(*ylim)
    if t_hi > t_lo:
        ax.set_xlim(t_lo, t_hi)
    notes: dict[str, tuple[float | None, str, str]] = {}
    for line in lines:
        if line.run in notes:
            continue
        failure = _failure_note(line.run, line.result)
        if failure is not None:
            notes[line.run] = (failure[0], failure[1], line.style.get("color", "k"))
        elif line.run in off_scale:
            peak = _peak([line.result[ln.name] for ln in lines if ln.run == line.run])
            notes[line.run] = (None, f"{line.run}: off scale (peak {peak:.3g})", "k")
    _annotate(ax, list(notes.values()), (t_lo, t_hi))
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.35)
    ax.legend(loc="best", fontsize=8, framealpha=0.85)
    if title:
        ax.set_title(title, fontsize=10)


def _annotate(
    ax: Axes, notes: Sequence[tuple[float | None, str, str]], t_range: tuple[float, float]
) -> None:
    """Dotted line at each failure time and a note next to it, stacked from the top."""
    mid = 0.5 * (t_range[0] + t_range[1]) if math.isfinite(t_range[0]) else 0.0
    blend = blended_transform_factory(ax.transData, ax.transAxes)
    for k, (time, text, color) in enumerate(notes):
        y = 0.96 - 0.12 * k
        box = {"boxstyle": "round,pad=0.2", "fc": "white", "ec": color, "alpha": 0.85}
        if time is None:
            ax.text(
                0.01, y, text, transform=ax.transAxes, ha="left", va="top", fontsize=8, bbox=box
            )
            continue
        ax.axvline(time, color=color, ls=":", lw=1.3, zorder=1)
        right = time > mid
        ax.annotate(
            text,
            xy=(time, y),
            xycoords=blend,
            xytext=(-5 if right else 5, 0),
            textcoords="offset points",
            ha="right" if right else "left",
            va="top",
            fontsize=8,
            bbox=box,
        )


def _target(fig: FigureLike | None, figsize: tuple[float, float]) -> FigureLike:
    return new_figure(figsize) if fig is None else fig


def _column_height(rows: int) -> float:
    return max(4.5, 2.0 * rows)


# ---------------------------------------------------------------------------- public plots
def plot_states(
    results: Mapping[str, SimulationResult],
    subsystem: int,
    *,
    units: Mapping[str, str] | None = None,
    fig: FigureLike | None = None,
    title: str | None = None,
) -> FigureLike:
    """States ``x_{i,1..n_i}`` of subsystem ``i`` (1-based), one axes each, one line per run.

    The comparison of Figs. 1 and 7-9 of the paper.

    Parameters
    ----------
    results : mapping of str -> SimulationResult
        Runs keyed by controller name (``proposed``, ``domination``, ``nonadaptive``...).
    subsystem : int
        1-based subsystem index ``i``.
    units : mapping of str -> str, optional
        Units per signal (``{"x{i}_1": "rad"}``); dimensionless by default.
    fig : Figure or SubFigure, optional
        Where to draw; a new 8 in wide figure by default.
    title : str, optional
        (Sub)figure title; ``"Subsystem i"`` by default.
    """
    order = _check_results(results, subsystem)
    n = results[order[0]].orders[subsystem - 1]
    fig = _target(fig, (8.0, _column_height(n)))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for j, ax in enumerate(axes, start=1):
        name = f"x{subsystem}_{j}"
        lines = [
            _Line(k, results[k], name, controller_label(k, results[k], subsystem), _style(k, p))
            for p, k in enumerate(order)
            if name in results[k]  # a plant FMU records x_{i,1} (its output) only
        ]
        if not lines:
            ax.text(
                0.5,
                0.5,
                f"{name}: not an output of the plant FMU",
                ha="center",
                va="center",
                transform=ax.transAxes,
            )
            continue
        _draw_axes(ax, lines, _ylabel([name], units))
        ax.tick_params(labelbottom=True)
    fig.suptitle(title if title is not None else f"Subsystem {subsystem}")
    return fig


def plot_estimates(
    result: SimulationResult,
    subsystem: int,
    *,
    units: Mapping[str, str] | None = None,
    fig: FigureLike | None = None,
    title: str | None = None,
    reference: SimulationResult | None = None,
) -> FigureLike:
    """``x_{i,j}`` (solid) against the observer estimate ``xhat_{i,j}`` (dashed), per state.

    The estimation panels of Figs. 2-3 and 10-12 of the paper.

    Parameters
    ----------
    result : SimulationResult
        One run.
    subsystem : int
        1-based subsystem index ``i``.
    units, fig, title
        As in :func:`plot_states`.
    reference : SimulationResult, optional
        The companion run (e.g. the proposed one): its time span is included in the x-range,
        and when ``result`` failed its ``x_{i,j}``, ``xhat_{i,j}`` fix the y-range, so that a
        diverged panel keeps the scales of its companion.
    """
    _check_results({"run": result}, subsystem)
    n = result.orders[subsystem - 1]
    run = _run_name(result)
    span = None
    if reference is not None and reference.t.size:
        span = (float(reference.t[0]), float(reference.t[-1]))
    fig = _target(fig, (8.0, _column_height(n)))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for j, ax in enumerate(axes, start=1):
        x, xh = f"x{subsystem}_{j}", f"xhat{subsystem}_{j}"
        lines = [
            _Line(run, result, x, signal_symbol(x), {"color": "C0", "lw": 1.6, "ls": "-"}),
            _Line(run, result, xh, signal_symbol(xh), {"color": "C1", "lw": 1.4, "ls": "--"}),
        ]
        if x not in result:  # a plant FMU records x_{i,1} (its output) only
            lines = lines[1:]
        ref: list[np.ndarray] = []
        if reference is not None and not result.ok:
            ref = [reference[nm] for nm in (x, xh) if nm in reference]
        _draw_axes(ax, lines, _ylabel([x, xh], units), reference=ref, t_span=span)
        ax.tick_params(labelbottom=True)
    fig.suptitle(title if title is not None else f"Subsystem {subsystem}: estimates")
    return fig


def plot_inputs(
    results: Mapping[str, SimulationResult],
    *,
    units: Mapping[str, str] | None = None,
    fig: FigureLike | None = None,
    title: str | None = None,
    subsystems: Sequence[int] | None = None,
    panel_titles: Sequence[str] | None = None,
    zoom: float | None = None,
) -> FigureLike:
    """Control inputs ``u_i`` (one axes per subsystem), one line per run.

    The comparison of Figs. 4 and 13 of the paper.

    Parameters
    ----------
    results : mapping of str -> SimulationResult
        Runs keyed by controller name.
    units, fig, title
        As in :func:`plot_states`; title ``"Control inputs"`` by default.
    subsystems : sequence of int, optional
        1-based subsystems to show; all by default.
    panel_titles : sequence of str, optional
        One axes title per shown subsystem (e.g. ``"(a) $u_1$"``).
    zoom : float, optional
        Add an inset showing the first ``zoom`` seconds (where the peaking happens).
    """
    order = _check_results(results, 1)
    shown = list(subsystems) if subsystems is not None else list(range(1, results[order[0]].N + 1))
    fig = _target(fig, (8.0, _column_height(len(shown))))
    axes = fig.subplots(len(shown), 1, sharex=True, squeeze=False)[:, 0]
    for k, (ax, i) in enumerate(zip(axes, shown, strict=True)):
        name = f"u{i}"
        lines = [
            _Line(r, results[r], name, controller_label(r, results[r], i), _style(r, p))
            for p, r in enumerate(order)
        ]
        _draw_axes(
            ax, lines, _ylabel([name], units), title=panel_titles[k] if panel_titles else None
        )
        ax.tick_params(labelbottom=True)
        if zoom is not None:
            _zoom_inset(ax, results, order, name, zoom)
    fig.suptitle(title if title is not None else "Control inputs")
    return fig


def _zoom_inset(
    ax: Axes, results: Mapping[str, SimulationResult], order: list[str], name: str, zoom: float
) -> None:
    """Inset on the first ``zoom`` seconds of signal ``name`` (finite values only)."""
    inset = ax.inset_axes([0.56, 0.42, 0.42, 0.52])
    for p, key in enumerate(order):
        r = results[key]
        keep = (r.t <= zoom) & np.isfinite(r[name])
        style = {k: v for k, v in _style(key, p).items() if k in ("color", "ls", "lw")}
        inset.plot(r.t[keep], r[name][keep], **style)
    inset.set_xlim(0.0, zoom)
    inset.set_title(f"first {zoom:g} s", fontsize=7, pad=2)
    inset.tick_params(labelsize=7)
    inset.grid(alpha=0.3)


def plot_pihat(
    result: SimulationResult,
    *,
    fig: FigureLike | None = None,
    title: str | None = None,
) -> FigureLike:
    """Adaptive estimates ``Pihat_i`` of (26), one line per subsystem (Figs. 5 and 14).

    Raises
    ------
    ValueError
        If the run carries no ``Pihat{i}`` signal (e.g. a ``domination`` run).
    """
    names = [f"Pihat{i}" for i in range(1, result.N + 1) if f"Pihat{i}" in result]
    if not names:
        raise ValueError(
            f"result of controllers {result.controllers} has no Pihat signals; "
            "plot a 'proposed' or 'nonadaptive' run"
        )
    fig = _target(fig, (8.0, 4.5))
    ax = fig.subplots()
    run = _run_name(result)
    lines = [
        _Line(run, result, nm, signal_symbol(nm), {"color": f"C{k}", "lw": 1.6})
        for k, nm in enumerate(names)
    ]
    _draw_axes(ax, lines, r"$\hat{\Pi}_i$")
    fig.suptitle(title if title is not None else "Adaptive parameter estimates")
    return fig


def plot_run(
    result: SimulationResult,
    out_dir: str | Path,
    *,
    units: Mapping[str, str] | None = None,
) -> list[Path]:
    """Write the figures of one run (CLI ``run``) and return their paths.

    ``states.png`` and ``estimates.png`` (one column per subsystem), ``inputs.png`` and,
    when the run has them, ``pihat.png``.
    """
    out_dir = Path(out_dir)
    key = _run_name(result)
    cols = result.N
    height = _column_height(max(result.orders))
    paths = []
    for stem, draw in (
        ("states", lambda sf, i: plot_states({key: result}, i, units=units, fig=sf)),
        ("estimates", lambda sf, i: plot_estimates(result, i, units=units, fig=sf)),
    ):
        fig = new_figure((4.6 * cols + 0.6, height))
        for i, sub in enumerate(np.atleast_1d(fig.subfigures(1, cols)), start=1):
            draw(sub, i)
        fig.suptitle(f"{result.scenario}: {stem} ({key}, {result.status})", fontweight="bold")
        paths.append(save_figure(fig, out_dir / f"{stem}.png"))
    fig = plot_inputs({key: result}, units=units, title=f"{result.scenario}: control inputs")
    paths.append(save_figure(fig, out_dir / "inputs.png"))
    if any(f"Pihat{i}" in result for i in range(1, result.N + 1)):
        fig = plot_pihat(result, title=f"{result.scenario}: adaptive parameter estimates")
        paths.append(save_figure(fig, out_dir / "pihat.png"))
    return paths


def _check_results(results: Mapping[str, SimulationResult], subsystem: int) -> list[str]:
    """Validate a comparison and return its keys in drawing order."""
    if not results:
        raise ValueError("results is empty: pass at least one SimulationResult")
    order = _ordered(results)
    first = results[order[0]]
    for k in order:
        if results[k].orders != first.orders:
            raise ValueError(
                f"results[{k!r}] has orders {results[k].orders}, expected {first.orders}: "
                "compare runs of the same scenario"
            )
    if not 1 <= subsystem <= first.N:
        raise ValueError(f"subsystem must be in 1..{first.N} (1-based), got {subsystem}")
    return order
