"""Saturation, quantisation and noise: properties that hold exactly, and measured statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from resilient_dsc import simulate
from resilient_dsc.errors import InputError
from resilient_dsc.realloop import ActuatorModel, NoiseModel, SensorModel


def test_sampled_saturation_holds_exactly_and_is_active():
    r = simulate("example2", horizon=1.0, sample_period=0.002, u_max=5.0)
    assert r.ok
    for i in (1, 2, 3):
        u, ucmd = r[f"u{i}"], r[f"ucmd{i}"]
        assert np.abs(u).max() <= 5.0  # exactly, no tolerance
        assert np.any(np.abs(u) == 5.0) and np.abs(ucmd).max() > 5.0
        np.testing.assert_array_equal(u, np.clip(ucmd, -5.0, 5.0))


def test_continuous_saturation_holds_and_changes_the_run():
    free = simulate("example2", backend="reference", horizon=1.0)
    sat = simulate("example2", backend="reference", horizon=1.0, u_max=5.0)
    assert sat.ok and sat.stats["backend"] == "reference"
    assert np.abs(sat["u1"]).max() <= 5.0 < np.abs(free["u1"]).max()
    assert np.abs(sat["ucmd1"]).max() > 5.0
    assert np.abs(sat["x1_1"] - free["x1_1"]).max() > 1e-2


def test_quantised_samples_are_multiples_of_the_quantum():
    q = 0.01
    Ts = 0.005
    r = simulate("example2", horizon=0.5, output_step=Ts, sample_period=Ts, quantum=q)
    for i in (1, 2, 3):
        ym = r[f"ymeas{i}"][:-1]  # sample instants (the last point repeats the last hold)
        k = np.round(ym / q)
        np.testing.assert_allclose(ym, k * q, rtol=0, atol=1e-15)
        err = ym - r[f"y{i}"][:-1]  # y = true phi x1 at the same instants
        assert np.abs(err).max() <= q / 2 + 1e-15
        assert np.abs(err).max() > q / 10  # it does quantise


def test_noise_is_reproducible_and_enters_the_samples():
    Ts = 0.002
    kw = dict(horizon=0.4, output_step=Ts, sample_period=Ts)
    a = simulate("example2", noise={"std": 0.01, "seed": 7}, **kw)
    b = simulate("example2", noise={"std": 0.01, "seed": 7}, **kw)
    c = simulate("example2", noise={"std": 0.01, "seed": 8}, **kw)
    np.testing.assert_array_equal(a["x1_1"], b["x1_1"])
    assert np.abs(a["x1_1"] - c["x1_1"]).max() > 0
    for i in (1, 2, 3):  # subsystem i uses seed 7 + i - 1
        expected = NoiseModel(0.01, seed=7 + i - 1).sequence(a.t.size - 1, Ts)
        np.testing.assert_allclose(a[f"ymeas{i}"][:-1] - a[f"y{i}"][:-1], expected, atol=1e-15)


def test_white_noise_std_and_independence_measured():
    n = NoiseModel(0.3, seed=1).sequence(40_000, 0.001)
    assert n.std() == pytest.approx(0.3, rel=0.02)
    assert abs(np.corrcoef(n[:-1], n[1:])[0, 1]) < 0.02


def test_colored_noise_is_stationary_gauss_markov():
    Ts, tau = 0.001, 0.02
    n = NoiseModel(0.3, seed=2, kind="colored", tau=tau).sequence(200_000, Ts)
    assert n.std() == pytest.approx(0.3, rel=0.05)
    rho = np.corrcoef(n[:-1], n[1:])[0, 1]
    assert rho == pytest.approx(math.exp(-Ts / tau), abs=0.01)
    lag = 20
    assert np.corrcoef(n[:-lag], n[lag:])[0, 1] == pytest.approx(math.exp(-1.0), abs=0.05)


def test_noise_and_quantum_need_a_sample_period():
    with pytest.raises(InputError, match="sample_period: noise and quantisation"):
        simulate("example2", horizon=0.1, quantum=0.01)


def test_device_models_validate_their_fields():
    with pytest.raises(ValueError, match="u_max: must be > 0"):
        ActuatorModel(0.0)
    with pytest.raises(ValueError, match="quantum: must be > 0"):
        SensorModel(quantum=-1.0)
    with pytest.raises(ValueError, match="tau: colored noise needs"):
        NoiseModel(0.1, kind="colored")
    with pytest.raises(ValueError, match="kind: must be one of"):
        NoiseModel(0.1, kind="pink")
    assert SensorModel(quantum=0.5).measure(0.76, 0.0) == 1.0
    assert ActuatorModel(2.0).apply(-3.0) == -2.0
