"""A3: extremes of phi_i and |dphi_i/dt|; phi touching or crossing zero is refused."""

import math

import pytest

from resilient_dsc.errors import InputError
from resilient_dsc.scenarios import parse, scenario_from_dict
from resilient_dsc.theory import A3Error, check, sensitivity_bounds


def _phi(text):
    return parse(text, frozenset({"t"}))


def test_example1_sensitivities():
    a = sensitivity_bounds(_phi("1 + 0.28*cos(12*t)"), 1, 20.0)
    assert (a.phi_min, a.phi_max, a.dphi_max) == pytest.approx((0.72, 1.28, 3.36), abs=1e-9)
    assert math.cos(12 * a.t_phi_min) == pytest.approx(-1.0, abs=1e-9)
    b = sensitivity_bounds(_phi("1 + 0.48*sin(10*t)"), 2, 20.0)
    assert (b.phi_min, b.phi_max, b.dphi_max) == pytest.approx((0.52, 1.48, 4.8), abs=1e-9)
    assert a.holds and b.holds


def test_refinement_finds_extreme_between_grid_points():
    """phi = 1 + 0.5 sin(7 t): the refined minimum is exact, not the grid's."""
    a = sensitivity_bounds(_phi("1 + 0.5*sin(7*t)"), 1, 3.0, points=31)
    assert a.phi_min == pytest.approx(0.5, abs=1e-10)
    assert a.dphi_max == pytest.approx(3.5, abs=1e-9)


def test_example2_phi1_minimum():
    """1 + 0.44 (sin 3t + sin t): min of sin 3t + sin t is -1.7602 (check by brute force)."""
    import numpy as np

    t = np.linspace(0, 20, 2_000_001)
    brute = float(np.min(1 + 0.44 * (np.sin(3 * t) + np.sin(t))))
    a = sensitivity_bounds(_phi("1 + 0.44*(sin(3*t) + sin(t))"), 1, 20.0)
    assert a.phi_min == pytest.approx(brute, abs=1e-9)
    assert a.phi_min <= brute + 1e-12


@pytest.mark.parametrize(
    "text, t0",
    [
        ("1 + sin(t)", 3 * math.pi / 2),  # touches zero at 3 pi / 2
        ("0.5 + sin(t)", 7 * math.pi / 6),  # crosses zero
        ("cos(t)**2", math.pi / 2),  # touches zero, derivative 0 there
    ],
)
def test_phi_touching_or_crossing_zero_refused(text, t0):
    with pytest.raises(A3Error, match=r"subsystems\[2\]\.sensitivity: phi_2\(t\)") as err:
        sensitivity_bounds(_phi(text), 2, 10.0, source="my.toml")
    msg = str(err.value)
    assert msg.startswith("my.toml: ")
    assert "t = " in msg
    assert isinstance(err.value, InputError)
    # the first touch / crossing is located, not just a grid point near some later one
    first = float(msg.split("first at t = ")[1].split(" s")[0])
    assert first == pytest.approx(t0, abs=1e-4)


def test_phi_not_finite_refused():
    with pytest.raises(A3Error, match="not finite"):
        sensitivity_bounds(_phi("1/(t - 1)"), 1, 2.0, points=21)


def test_check_refuses_negative_phi_scenario():
    sc = scenario_from_dict(
        {
            "name": "neg",
            "horizon": 5.0,
            "subsystems": [
                {
                    "x0": [0.1, 0.0],
                    "sensitivity": "0.2 + cos(t)",
                    "psi": ["0", "sin(x1_1)"],
                    "controller": {
                        "type": "proposed",
                        "D": 2,
                        "b": [2, 1],
                        "alpha": [4, 1.5],
                        "kappa": 0.01,
                        "delta": 1,
                        "rho": 1,
                        "sigma": 1e-3,
                        "k": [0, 1],
                    },
                }
            ],
        },
        source="neg.toml",
    )
    with pytest.raises(A3Error, match=r"neg.toml: subsystems\[1\]\.sensitivity: phi_1"):
        check(sc, samples=8, starts=1, u_max=1.0)
