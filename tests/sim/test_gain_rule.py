"""The domination gain rule (sim/gain_rule.py): paper values and the stiffness stop."""

from __future__ import annotations

import math

import pytest

from resilient_dsc.control.gains import DominationGains
from resilient_dsc.scenarios.schema import scenario_from_dict
from resilient_dsc.sim import choose_domination_L
from resilient_dsc.sim.gain_rule import GainRuleError, fastest_linear_mode


def _chain(a, horizon=1.0):
    return scenario_from_dict(
        {
            "name": "stiffchain",
            "horizon": horizon,
            "subsystems": [
                {
                    "x0": [0.1, 0.0, 0.0],
                    "sensitivity": 1,
                    "psi": ["0", "0", "0"],
                    "controller": {"type": "domination", "a": a, "c": [1.0, 3.0, 3.0]},
                }
            ],
        }
    )


def test_fastest_linear_mode_is_L_times_the_polynomial_roots():
    g = DominationGains(n=3, L=2.0)  # a, c binomial: every pole at -L
    assert fastest_linear_mode([g]) == pytest.approx(2.0, rel=1e-4)
    g = DominationGains(n=2, L=3.0, a=(5.0, 6.0), c=(1.0, 2.0))  # s^2+5s+6: -2, -3
    assert fastest_linear_mode([g]) == pytest.approx(9.0)


def test_a_loop_too_stiff_for_the_budget_stops_at_once():
    with pytest.raises(GainRuleError, match="too stiff for the gain rule from L = 1 on") as e:
        choose_domination_L(_chain([1e6, 1e6, 1e6]))
    assert "give L explicitly" in str(e.value) and "\n" not in str(e.value)


def test_the_binomial_chain_still_gets_its_L():
    L = choose_domination_L(_chain([3.0, 3.0, 1.0], horizon=20.0))
    assert math.isfinite(L) and L >= 1.0
