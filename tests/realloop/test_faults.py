"""Sensitivity faults: shapes, their A3 bounds (checked against dense sampling), loop effect."""

from __future__ import annotations

import math

import numpy as np
import pytest

from resilient_dsc import simulate
from resilient_dsc.realloop import DropoutFault, RampFault, StepFault, base_bounds, fault_bounds

from .helpers import scenario_with


def _sampled(fault, T, n=200_001):
    t = np.linspace(0.0, T, n)
    h = np.array([fault.health(float(s)) for s in t])
    dh = np.abs(np.diff(h) / np.diff(t))
    return h.min(), h.max(), dh.max()


@pytest.mark.parametrize(
    "fault",
    [
        StepFault(time=2.0, value=0.4, width=0.5),
        RampFault(time=1.0, rate=0.2, floor=0.3),
        RampFault(time=1.0, rate=0.05),
        DropoutFault(time=1.0, period=2.0, duration=0.5, floor=0.1, width=0.1),
    ],
    ids=["step-smoothed", "ramp-floor", "ramp-free", "dropout-smoothed"],
)
def test_bounds_match_dense_sampling(fault):
    T = 8.0
    lo, hi, d = _sampled(fault, T)
    b = fault_bounds(fault, T)
    assert b.phi_lo == pytest.approx(lo, abs=1e-9)
    assert b.phi_hi == pytest.approx(hi, abs=1e-9)
    assert b.dphi_hi == pytest.approx(d, rel=1e-6)
    assert b.a3_holds


def test_ideal_jumps_have_infinite_rate_and_violate_a3():
    for f in (StepFault(time=1.0, value=0.5), DropoutFault(time=1.0, period=1.0, duration=0.2)):
        b = fault_bounds(f, 5.0)
        assert math.isinf(b.dphi_hi) and not b.a3_holds
    assert (
        fault_bounds(DropoutFault(time=1.0, period=1.0, duration=0.2, floor=0.0), 5.0).phi_lo == 0
    )


def test_shapes():
    s = StepFault(time=1.0, value=0.4)
    assert s.health(0.999) == 1.0 and s.health(1.0) == 0.4
    r = RampFault(time=1.0, rate=0.1, floor=0.5)
    assert r.health(3.0) == pytest.approx(0.8) and r.health(100.0) == 0.5
    d = DropoutFault(time=1.0, period=2.0, duration=0.5, floor=0.2)
    assert [d.health(t) for t in (0.5, 1.1, 1.6, 3.2, 3.6)] == [1.0, 0.2, 1.0, 0.2, 1.0]
    assert fault_bounds(s, 0.5).dphi_hi == 0.0  # before the fault nothing happens


def test_product_rule_with_a_base_sensitivity():
    f = RampFault(time=0.0, rate=0.1, floor=0.5)
    b = fault_bounds(f, 10.0, base=(0.5, 1.5, 2.0))
    assert (b.phi_lo, b.phi_hi) == (0.25, 1.5)
    assert b.dphi_hi == pytest.approx(0.1 * 1.5 + 1.0 * 2.0)


def test_base_bounds_of_example2():
    from resilient_dsc import load_scenario

    lo, hi, d = base_bounds(load_scenario("example2").plant, 3, 2 * math.pi, samples=20_001)
    assert (lo, hi) == (pytest.approx(0.43, abs=1e-6), pytest.approx(1.57, abs=1e-6))
    assert d == pytest.approx(0.57, abs=1e-6)


def test_fault_from_the_scenario_scales_phi_in_both_loops():
    sc = scenario_with(sub2={"fault": {"type": "step", "time": 0.5, "value": 0.3}})
    ideal = simulate("example2", backend="reference", horizon=1.0)
    for kw in ({}, {"sample_period": 0.005}):
        r = simulate(sc, horizon=1.0, **kw)
        assert r.ok and "fault2 = step" in r.info["realloop"]
        after = r.t >= 0.5
        np.testing.assert_allclose(r["phi2"][after], 0.3 * ideal["phi2"][after], rtol=1e-14)
        np.testing.assert_allclose(r["phi2"][~after], ideal["phi2"][~after], rtol=1e-14)
        np.testing.assert_allclose(r["phi1"], ideal["phi1"], rtol=1e-14)


def test_a_fault_at_time_zero_initialises_the_controllers_from_the_faulted_output():
    sc = scenario_with(sub1={"fault": {"type": "step", "time": 0.0, "value": 0.5}})
    for kw in ({}, {"sample_period": 0.005}):
        r = simulate(sc, horizon=0.05, **kw)
        # nubar_{1,2}(0) = nu_{1,2}(0) = -alpha_{1,1} y_1(0), y_1(0) = 0.5 * phi_1(0) * x_{1,1}(0)
        assert r["nubar1_2"][0] == pytest.approx(-4.0 * 0.5 * 1.0 * 0.7, rel=1e-14)
        assert r["y1"][0] == pytest.approx(0.35, rel=1e-14)
