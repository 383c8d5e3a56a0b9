"""Robustness on a sampled run: known answers, and rtamt's discrete-time offline monitor as
the outside oracle on random signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from resilient_dsc.requirements import parse_requirement

T = np.round(np.arange(0, 5.0001, 0.1), 12)
SIG = {"x1_1": np.sin(T), "u1": np.cos(T), "x2_1": 0.5 * np.exp(-T)}


def rho(text, t=T, sig=SIG, horizon=None):
    return parse_requirement(text).of_arrays(t, sig, t[-1] if horizon is None else horizon)


def test_known_answers():
    # predicate at t = 0, and a bound on sin over [0, 2]: max |sin| there is sin(pi/2) = 1
    assert rho("x1_1 < 0.3") == pytest.approx(0.3)
    assert rho("always[0:2](abs(x1_1) < 1.5)") == pytest.approx(0.5, abs=2e-3)
    # cos reaches its minimum -1 at pi: eventually[0:5](u1 < -0.9) = max(-0.9 - cos) = 0.1
    assert rho("eventually[0:5](u1 < -0.9)") == pytest.approx(0.1, abs=2e-3)
    # 0.5 e^-t < 0.05 from t = ln 10 = 2.303 s on: settles within 3 s and stays
    settle = rho("eventually[0:3](always(x2_1 < 0.05))")
    assert settle == pytest.approx(0.05 - 0.5 * math.exp(-3.0), abs=1e-12)
    assert rho("eventually[0:2](always(x2_1 < 0.05))") < 0
    # T in a bound: the last second of the run
    assert rho("always[T-1:T](x2_1 < 0.01)") == pytest.approx(0.01 - 0.5 * math.exp(-4.0))
    assert rho("not (x1_1 > 1)") == pytest.approx(1.0)
    assert rho("true") == math.inf and rho("false") == -math.inf
    assert rho("x1_1 < 0 -> u1 > 0") == pytest.approx(max(-(0 - 0), 1.0))
    assert rho("t > 2.5") == pytest.approx(-2.5)


def test_windows_truncate_at_the_end_and_empty_ones_are_vacuous():
    assert rho("always[6:7](x1_1 > 5)") == math.inf  # window past the end of the run
    assert rho("eventually[6:7](x1_1 > 5)") == -math.inf
    # a last step shorter than the others (output_grid appends T): windows in seconds
    t = np.append(np.round(np.arange(0, 1.0001, 0.3), 12), 1.0)
    sig = {"x1_1": t.copy()}
    assert rho("always[0.6:1](x1_1 > 0)", t, sig) == pytest.approx(0.6)
    assert rho("eventually[0.95:1](x1_1 > 0)", t, sig) == pytest.approx(1.0)


FORMULAS = [
    "always[0:1.5](abs(x1_1) < 0.7)",
    "eventually[0.5:2](u1 - x1_1 > 0.2)",
    "(x1_1 > -0.5) until[0:2] (u1 < -0.3)",
    "(abs(u1) < 0.9) until (x1_1 > 0.8)",
    "always[0:3](x1_1 > 0.5 -> eventually[0:1](u1 < 0))",
    "eventually[1:2](always[0:0.7](x1_1 * u1 > -0.2)) or not always(x2_1 <= 0.3)",
    "always(abs(x1_1) < 2) and eventually[0:4](x1_1 + u1 > 0.1)",
]


@pytest.mark.parametrize("k", range(len(FORMULAS)))
def test_equals_rtamt_on_random_signals(k):
    rtamt = pytest.importorskip("rtamt")
    text = FORMULAS[k]
    rng = np.random.default_rng(k)
    t = np.round(np.arange(0, 4.0001, 0.1), 12)
    sig = {k: np.cumsum(rng.normal(0, 0.3, t.size)) for k in ("x1_1", "u1", "x2_1")}
    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    for k in sig:
        spec.declare_var(k, "float")
    spec.spec = text.replace(" or not ", " or not(").replace("<= 0.3)", "<= 0.3))")
    spec.set_sampling_period(0.1, "s", 0.1)
    spec.parse()
    theirs = spec.evaluate({"time": t.tolist(), **{k: v.tolist() for k, v in sig.items()}})
    ours = rho(text, t, sig)
    assert ours == pytest.approx(float(theirs[0][1]), abs=1e-12)
