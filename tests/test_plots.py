"""Tests of resilient_dsc.plots and resilient_dsc.experiments.figures on synthetic results."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

import resilient_dsc.plots as plots
from resilient_dsc.experiments.figures import paper_figures, pendulum_schematic
from resilient_dsc.plots import (
    controller_label,
    plot_estimates,
    plot_inputs,
    plot_pihat,
    plot_run,
    plot_states,
    signal_symbol,
)
from resilient_dsc.sim.result import SimulationResult

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
T_FAIL = 3.21


@pytest.fixture
def low_dpi(monkeypatch):
    """Save at a lower resolution: same figures, faster tests."""
    monkeypatch.setattr(plots, "DPI", 50)


def synthetic(
    controller: str,
    orders: tuple[int, ...],
    *,
    horizon: float = 20.0,
    growth: float = -0.4,
    fail_at: float | None = None,
    points: int = 401,
) -> SimulationResult:
    """Decaying (``growth < 0``) or growing sinusoids with every signal of a run.

    ``fail_at`` cuts the grid there and marks the run ``diverged`` with a failure dict.
    """
    t = np.linspace(0.0, horizon, points)
    if fail_at is not None:
        t = t[t <= fail_at]
    sig: dict[str, np.ndarray] = {}
    for i, n in enumerate(orders, start=1):
        for j in range(1, n + 1):
            x = (0.5 / j) * np.exp(growth * t) * np.cos((1.0 + 0.3 * j) * t + 0.4 * i)
            sig[f"x{i}_{j}"] = x
            sig[f"xhat{i}_{j}"] = x - (0.5 / j) * np.exp(-3.0 * t) * np.cos(0.4 * i)
            if j >= 2 and controller != "domination":
                sig[f"nubar{i}_{j}"] = 0.9 * x
        if controller != "domination":
            sig[f"Pihat{i}"] = (0.3 * i if controller == "proposed" else 0.0) * (1 - np.exp(-t))
        sig[f"u{i}"] = -4.0 * sig[f"x{i}_1"] - 2.0 * sig[f"x{i}_2"]
        sig[f"phi{i}"] = 1.0 + 0.3 * np.sin((9.0 + i) * t)
        sig[f"y{i}"] = sig[f"phi{i}"] * sig[f"x{i}_1"]
    kwargs = {}
    if fail_at is not None:
        kwargs = {
            "status": "diverged",
            "message": f"subsystem 1: x1_1 left the divergence bound at t = {fail_at}",
            "failure": {
                "subsystem": 1,
                "signal": "x1_1",
                "time": fail_at,
                "value": float(sig["x1_1"][-1]),
                "cause": "diverged",
            },
        }
    info = {"domination_L": [6.0] * len(orders)} if controller == "domination" else {}
    return SimulationResult(
        scenario="synthetic",
        controllers=(controller,) * len(orders),
        orders=orders,
        t=t,
        signals=sig,
        info=info,
        **kwargs,
    )


def comparison(orders: tuple[int, ...], diverged: bool = True) -> dict[str, SimulationResult]:
    """proposed + domination (diverging at T_FAIL if asked) + nonadaptive."""
    dom = (
        synthetic("domination", orders, growth=2.5, fail_at=T_FAIL)
        if diverged
        else synthetic("domination", orders, growth=-0.2)
    )
    return {
        "proposed": synthetic("proposed", orders),
        "domination": dom,
        "nonadaptive": synthetic("nonadaptive", orders, growth=-0.3),
    }


def assert_png(path: Path) -> None:
    assert path.exists(), path
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 5_000, f"{path} is suspiciously small ({len(data)} bytes)"


def assert_labelled(fig) -> None:
    axes = fig.axes if isinstance(fig, Figure) else fig.get_axes()
    assert axes
    for ax in axes:
        assert ax.get_xlabel() == "time t (s)"
        assert ax.get_ylabel().startswith("$")
        assert ax.get_legend() is not None


def test_signal_symbol_is_one_based_mathtext():
    assert signal_symbol("x1_2") == "$x_{1,2}$"
    assert signal_symbol("xhat2_3") == r"$\hat{x}_{2,3}$"
    assert signal_symbol("Pihat1") == r"$\hat{\Pi}_1$"
    assert signal_symbol("u12") == "$u_{12}$"


def test_controller_label_names_domination_gain():
    dom = synthetic("domination", (2, 2))
    assert controller_label("domination", dom, 2) == "domination (ref. [27]), $L_2$ = 6"
    assert controller_label("domination", dom) == "domination (ref. [27]), L = 6"
    assert controller_label("proposed", synthetic("proposed", (2,))) == "proposed"


def test_plot_states_labels_units_and_legend():
    runs = comparison((2, 2, 2), diverged=False)
    fig = plot_states(runs, 2, units={"x{i}_1": "rad", "x{i}_2": "rad/s"})
    assert_labelled(fig)
    assert fig.axes[0].get_ylabel() == "$x_{2,1}$ (rad)"
    assert fig.axes[1].get_ylabel() == "$x_{2,2}$ (rad/s)"
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["proposed", "domination (ref. [27]), $L_2$ = 6", "nonadaptive"]
    assert fig.get_suptitle() == "Subsystem 2"


def test_diverged_run_does_not_squash_the_good_curves():
    runs = comparison((3, 3))
    fig = plot_states(runs, 1)
    for j, ax in enumerate(fig.axes, start=1):
        ok_peak = max(np.abs(runs[k][f"x1_{j}"]).max() for k in ("proposed", "nonadaptive"))
        dom_peak = np.abs(runs["domination"][f"x1_{j}"]).max()
        assert dom_peak > 100 * ok_peak  # the synthetic run really blew up
        lo, hi = ax.get_ylim()
        assert max(abs(lo), abs(hi)) < 4 * ok_peak
        texts = [t.get_text() for t in ax.texts]
        assert any("domination: diverged at t = 3.21 s" in s for s in texts), texts
        assert any(
            np.allclose(line.get_xdata(), T_FAIL) for line in ax.lines if line.get_ls() == ":"
        )
        assert ax.get_xlim() == pytest.approx((0.0, 20.0))


def test_ok_outlier_is_clipped_and_marked_off_scale():
    runs = {"proposed": synthetic("proposed", (2,)), "big": synthetic("big", (2,), growth=0.3)}
    fig = plot_inputs(runs)
    ax = fig.axes[0]
    assert max(map(abs, ax.get_ylim())) < 4 * np.abs(runs["proposed"]["u1"]).max()
    assert any("big: off scale" in t.get_text() for t in ax.texts)


def test_nonfinite_run_is_drawn_without_breaking_the_range():
    runs = comparison((2, 2))
    bad = runs["domination"]
    bad.signals["x1_1"][-1] = np.inf
    bad.signals["x1_2"][-1] = np.nan
    runs["domination"] = SimulationResult(
        **{**bad.__dict__, "status": "nonfinite", "failure": {"time": None}}
    )
    fig = plot_states(runs, 1)
    for ax in fig.axes:
        assert np.all(np.isfinite(ax.get_ylim()))
        assert any("became non-finite at t = 3.20 s" in t.get_text() for t in ax.texts)


def test_plot_estimates_failed_panel_keeps_reference_scale():
    runs = comparison((2, 2))
    fig = plot_estimates(runs["domination"], 1, reference=runs["proposed"])
    assert_labelled(fig)
    assert fig.axes[0].get_ylabel() == r"$x_{1,1}$, $\hat{x}_{1,1}$"
    ref_peak = np.abs(runs["proposed"]["x1_1"]).max()
    assert max(map(abs, fig.axes[0].get_ylim())) < 4 * ref_peak
    styles = [line.get_ls() for line in fig.axes[0].lines[:2]]
    assert styles == ["-", "--"]


def test_plot_inputs_and_pihat():
    runs = comparison((2, 2, 2))
    fig = plot_inputs(runs, units={"u": "N·m"})
    assert_labelled(fig)
    assert len(fig.axes) == 3
    assert fig.axes[2].get_ylabel() == "$u_3$ (N·m)"
    fig = plot_pihat(runs["proposed"])
    assert_labelled(fig)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == [r"$\hat{\Pi}_1$", r"$\hat{\Pi}_2$", r"$\hat{\Pi}_3$"]
    with pytest.raises(ValueError, match="no Pihat"):
        plot_pihat(runs["domination"])


def test_bad_subsystem_is_refused():
    with pytest.raises(ValueError, match="1-based"):
        plot_states(comparison((2, 2)), 3)


def test_plot_run_writes_pngs(tmp_path, low_dpi):
    paths = plot_run(synthetic("proposed", (3, 2)), tmp_path)
    assert [p.name for p in paths] == ["states.png", "estimates.png", "inputs.png", "pihat.png"]
    for p in paths:
        assert_png(p)
    dom = plot_run(synthetic("domination", (2, 2), growth=2.5, fail_at=T_FAIL), tmp_path / "d")
    assert [p.name for p in dom] == ["states.png", "estimates.png", "inputs.png"]


def test_pendulum_schematic_is_labelled():
    fig = pendulum_schematic()
    texts = " ".join(t.get_text() for t in fig.axes[0].texts)
    for label in ("$K_1$", "$K_2$", "$l_m$", "$l_p$", r"$\theta_3$", "$u_1$", "$m_2$ = 0.4 kg"):
        assert label in texts
    with pytest.raises(ValueError, match="spring constants"):
        pendulum_schematic(masses=(1.0, 1.0), springs=(1.0, 1.0))


def test_paper_figures_writes_fourteen_pngs(tmp_path, low_dpi):
    ex1 = comparison((3, 3))
    ex2 = comparison((2, 2, 2))
    paths = paper_figures(ex1, ex2, tmp_path)
    assert [p.name for p in paths] == [f"fig{k:02d}.png" for k in range(1, 15)]
    for p in paths:
        assert_png(p)


def test_paper_figures_requires_both_controllers(tmp_path):
    with pytest.raises(KeyError, match="domination"):
        paper_figures({"proposed": synthetic("proposed", (3, 3))}, comparison((2, 2, 2)), tmp_path)
