"""The automatic choice of ``simulate(backend=None, method=None)`` (sim/simulate.py)."""

from __future__ import annotations

import importlib
from dataclasses import replace

import numpy as np
import pytest

from resilient_dsc import simulate
from resilient_dsc.control import make_controller
from resilient_dsc.scenarios import load_scenario
from resilient_dsc.sim.closed_loop import ClosedLoop
from resilient_dsc.sim.simulate import (
    choose_path,
    fast_filter_rate,
    resolve_gains,
    run_settings,
)

sim_mod = importlib.import_module("resilient_dsc.sim.simulate")


def _choice(scenario, monkeypatch, cached=True, numba=True, **solver):
    monkeypatch.setattr(sim_mod, "compiled_cached", lambda loop, method: cached)
    monkeypatch.setattr(sim_mod, "numba_available", lambda: numba)
    grid, opts = run_settings(scenario, None, None, **solver)
    loop = ClosedLoop(scenario.plant, [make_controller(g) for g in resolve_gains(scenario, None)])
    return choose_path(scenario, loop, opts, grid, method_given=solver.get("method") is not None)


@pytest.fixture(scope="module")
def example2():
    return load_scenario("example2")


def stiffer(scenario, kappa):
    return scenario.with_gains(
        [
            replace(s.controller, kappa=(kappa,) * len(s.controller.kappa))
            for s in scenario.subsystems
        ]
    )


def test_examples_get_the_compiled_explicit_pair(example2, monkeypatch):
    for sc in (example2, load_scenario("example1")):
        c = _choice(sc, monkeypatch, rtol=1e-6, atol=1e-9)
        assert (c.backend, c.method, c.note) == ("compiled", "RK45", None)
        assert "not stiff enough" in c.reason
    # the scenario's [solver] method is the reference path's reproduction setting
    assert dict(load_scenario("example1").solver)["method"] == "DOP853"


def test_tight_tolerance_takes_dop853(example2, monkeypatch):
    c = _choice(example2, monkeypatch, rtol=1e-10, atol=1e-12)
    assert (c.backend, c.method) == ("compiled", "DOP853")


def test_stiff_filters_take_rosenbrock(example2, monkeypatch):
    sc = stiffer(example2, 1e-3)
    loop = ClosedLoop(sc.plant, [make_controller(g) for g in resolve_gains(sc, None)])
    assert fast_filter_rate(loop) == pytest.approx(1000.0)
    c = _choice(sc, monkeypatch, rtol=1e-6, atol=1e-9)
    assert (c.backend, c.method) == ("compiled", "ROS34PW2")
    assert "stiff loop" in c.reason
    # without Numba: the explicit pair on the reference path, with the reason
    c = _choice(sc, monkeypatch, numba=False, rtol=1e-6, atol=1e-9)
    assert (c.backend, c.method) == ("reference", "RK45")
    assert "Numba is not installed" in c.note


def test_large_stiff_loop_keeps_the_explicit_pair(monkeypatch):
    ring = load_scenario("ring:20")  # 120 states: no dense LU per step
    sc = stiffer(ring, 1e-4)
    c = _choice(sc, monkeypatch, rtol=1e-6, atol=1e-9)
    assert c.method == "RK45" and "too many for the dense LU" in c.reason


def test_method_the_compiled_path_cannot_run_goes_to_reference(example2, monkeypatch):
    c = _choice(example2, monkeypatch, method="Radau", rtol=1e-6, atol=1e-9)
    assert (c.backend, c.method) == ("reference", "Radau")
    assert "does not run Radau" in c.note


def test_cold_small_loop_runs_on_the_reference_path(example2, monkeypatch):
    c = _choice(example2, monkeypatch, cached=False, rtol=1e-6, atol=1e-9)
    assert c.backend == "reference" and "not cached" in c.note
    big = load_scenario("ring:100")  # 600 states: compiled even cold
    c = _choice(big, monkeypatch, cached=False, rtol=1e-6, atol=1e-9)
    assert c.backend == "compiled"


def test_stats_say_what_ran(example2):
    kw = {"rtol": 1e-6, "atol": 1e-9, "horizon": 2.0}
    simulate(example2, backend="compiled", method="RK45", **kw)  # compiled in this process
    auto = simulate(example2, **kw)
    assert auto.stats["backend"] == "compiled" and auto.stats["method"] == "RK45"
    assert auto.stats["choice"].startswith("auto: compiled backend, RK45")
    assert "note" not in auto.stats
    ref = simulate(example2, backend="reference", method="RK45", **kw)
    assert "choice" not in ref.stats
    # the same accuracy as the SciPy path at the same settings
    assert max(float(np.max(np.abs(auto[n] - ref[n]))) for n in ref.names) < 1e-6


def test_fallback_note_in_stats(example2):
    r = simulate(example2, method="BDF", rtol=1e-4, atol=1e-7, horizon=0.5)
    assert r.stats["backend"] == "reference" and r.stats["method"] == "BDF"
    assert "does not run BDF" in r.stats["note"]


def test_compiled_cached_sees_the_process(example2):
    loop = ClosedLoop(example2.plant, [make_controller(g) for g in resolve_gains(example2, None)])
    simulate(example2, backend="compiled", method="RK45", horizon=0.1)
    assert sim_mod.compiled_cached(loop, "RK45")
