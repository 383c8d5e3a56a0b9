"""Batch variation ``phi_sine``: compiled kernel vs the reference path on the same scenario."""

import math

import pytest

from resilient_dsc import load_scenario, simulate_batch
from resilient_dsc.errors import InputError
from resilient_dsc.expr import evaluate
from resilient_dsc.sim.batch import apply_variation, sine_sensitivity

pytest.importorskip("numba")

SETTINGS = dict(horizon=3.0, output_step=0.01, method="DOP853", rtol=1e-10, atol=1e-12)


def test_sine_sensitivity_values():
    e = sine_sensitivity(0.3, 2.0, 0.5)
    for t in (0.0, 0.7, 3.1):
        assert evaluate(e, {"t": t}) == pytest.approx(1 + 0.3 * math.sin(2.0 * t + 0.5), abs=1e-15)


def test_phi_sine_compiled_matches_reference():
    sc = load_scenario("example2")
    var = {"phi_sine": {"amplitude": 0.5, "frequency": 3.0, "phase": [0.0, 1.0, 2.0]}}
    comp = simulate_batch(sc, [var, {}], **SETTINGS)
    ref = simulate_batch(sc, [var], backend="reference", **SETTINGS)
    for a, b in zip(comp[0]["subsystems"], ref[0]["subsystems"], strict=True):
        assert a["iae_x1"] == pytest.approx(b["iae_x1"], rel=1e-6)
        assert a["max_abs_u"] == pytest.approx(b["max_abs_u"], rel=1e-6)
    # the override really changed the run
    assert comp[0]["subsystems"][0]["iae_x1"] != pytest.approx(comp[1]["subsystems"][0]["iae_x1"])
    # the reference scenario carries the replaced sensitivity
    s2 = apply_variation(sc, var)
    t = 0.4
    got = evaluate(s2.subsystems[1].model.sensitivity, {"t": t})
    assert got == pytest.approx(1 + 0.5 * math.sin(3.0 * t + 1.0))


@pytest.mark.parametrize(
    "sine, field",
    [
        ({"amplitude": 1.2, "frequency": 1.0}, "phi_sine.amplitude"),
        ({"amplitude": 0.2}, "phi_sine.frequency"),
        ({"amplitude": 0.2, "frequency": 1.0, "phase": [0, 1]}, "phi_sine.phase"),
        ({"amplitude": 0.2, "frequency": 1.0, "omega": 1}, "phi_sine.omega"),
        ("big", "phi_sine"),
    ],
)
def test_phi_sine_refused(sine, field):
    with pytest.raises(InputError, match=f"variations\\[0\\]: {field.replace('.', '[.]')}"):
        simulate_batch("example2", [{"phi_sine": sine}], **SETTINGS)
