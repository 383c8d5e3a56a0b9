"""omega_{i,1} (12), omega_{i,2} (14), D_min_theorem and docs/method.md §4 conditions, against plain
hand computations (tests/theory/_hand.py) on the examples and on unseen random scenarios."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from resilient_dsc.scenarios import load_scenario, scenario_from_dict
from resilient_dsc.theory import check, omega1, omega2
from resilient_dsc.theory.observer import P_s, spectral_norm
from resilient_dsc.theory.theorem import CASE2_FACTOR, theorem_conditions

from ._hand import hand_omega1, hand_omega2, hand_subsystem


@pytest.mark.parametrize(
    "b, k, D, N",
    [
        ((2.0, 1.0), (0.0, 1.6444), 2.0, 3),
        ((1.5, 0.7), (0.3, 2.5), 7.0, 1),
        ((3.0, 3.0, 1.0), (0.7, 1.3, 5.0), 3.0, 2),
        ((6.0, 11.0, 6.0), (1.0, 0.0, 2.0), 10.0, 4),
    ],
)
def test_omega_against_hand_loops(b, k, D, N):
    Pn_hand, Bn_hand, w1_hand, w2_hand, _ = hand_subsystem(b, k, D, N)
    Pn = spectral_norm(P_s(b))
    assert Pn == pytest.approx(Pn_hand, rel=1e-10)
    assert omega1(k, Pn, N) == pytest.approx(w1_hand, rel=1e-10)
    assert omega2(D, Pn, spectral_norm(np.array(b))) == pytest.approx(w2_hand, rel=1e-10)


def test_omega1_n2_by_formula_written_out():
    """n = 2: omega1 = (k1 + k2) N p^2 + k2 p^2 + 2 k2 p."""
    k1, k2, N, p = 0.4, 1.7, 3, 2.5
    assert omega1((k1, k2), p, N) == pytest.approx((k1 + k2) * N * p**2 + k2 * p**2 + 2 * k2 * p)
    assert hand_omega1([k1, k2], p, N) == pytest.approx(omega1((k1, k2), p, N), rel=1e-14)
    assert hand_omega2(3.0, p, 1.5) == pytest.approx(omega2(3.0, p, 1.5), rel=1e-14)


def _compare(report, scenario):
    for s, spec in zip(report.subsystems, scenario.subsystems, strict=True):
        g = spec.controller
        Pn, Bn, w1, w2, dmin = hand_subsystem(g.b, g.k, g.D, scenario.N)
        assert s.P_s_norm == pytest.approx(Pn, rel=1e-6)
        assert s.B_s_norm == pytest.approx(Bn, rel=1e-6)
        assert s.omega1 == pytest.approx(w1, rel=1e-6)
        assert s.omega2 == pytest.approx(w2, rel=1e-6)
        assert s.D_min_theorem == pytest.approx(dmin, rel=1e-6)
        d = s.to_dict()
        assert d["omega1"] == pytest.approx(w1, rel=1e-6)
        assert d["D_min_theorem"] == pytest.approx(dmin, rel=1e-6)
        byname = {c["name"]: c for c in d["conditions"]}
        c = byname["D > 4*omega1"]
        assert c["value"] == g.D and c["required"] == pytest.approx(dmin, rel=1e-12)
        assert c["holds"] == (g.D > dmin)
        assert byname["alpha_1 > D + 1"]["holds"] == (g.alpha[0] > g.D + 1)


@pytest.mark.parametrize("name", ["example1", "example2"])
def test_examples_against_hand(name):
    sc = load_scenario(name)
    rep = check(sc, samples=8, starts=1, u_max=1.0)
    _compare(rep, sc)
    # the paper's own gains are not covered by Theorem 1: D_i far below 4 omega_i,1
    for s in rep.subsystems:
        cond = next(c for c in s.conditions if c.name == "D > 4*omega1")
        assert cond.holds is False and cond.required > 40 * cond.value


def test_example1_numbers():
    rep = check("example1", samples=8, starts=1, u_max=1.0)
    s1, s2 = rep.subsystems
    # (12) with N = 2: sum k = 7 and 6; sum_{m>=2} sum_{j>=m} k_j = 6.3 + 5 and 5 + 3
    p = s1.P_s_norm
    assert s1.omega1 == pytest.approx(7 * 2 * p**2 + 11.3 * p**2 + 22.6 * p)
    assert s2.omega1 == pytest.approx(6 * 2 * p**2 + 8 * p**2 + 16 * p)
    assert s1.B_s_norm == pytest.approx(np.sqrt(19))
    assert s1.case2_z_bound == pytest.approx(0.8814, abs=1e-4)


@st.composite
def random_scenario(draw):
    N = draw(st.integers(1, 3))
    subs = []
    for i in range(1, N + 1):
        n = draw(st.integers(2, 4))
        roots = [-draw(st.floats(0.3, 3.0)) for _ in range(n)]
        b = [float(v) for v in np.poly(roots)[1:]]
        k = [draw(st.floats(0.0, 5.0)) for _ in range(n)]
        D = draw(st.floats(1.0, 50.0))
        subs.append(
            {
                "x0": [draw(st.floats(-2, 2)) for _ in range(n)],
                "sensitivity": f"1 + {draw(st.floats(0, 0.9))}*sin({draw(st.floats(0.1, 5))}*t)",
                "psi": [f"{k[j]}*sin(x{i}_1)" for j in range(n)],
                "controller": {
                    "type": "proposed",
                    "D": D,
                    "b": b,
                    "alpha": [draw(st.floats(0.1, 100.0)) for _ in range(n)],
                    "kappa": draw(st.floats(0.001, 3.0)),
                    "delta": 1.0,
                    "rho": 1.0,
                    "sigma": 1e-3,
                    "k": k,
                },
            }
        )
    return scenario_from_dict({"name": "random", "horizon": 2.0, "subsystems": subs})


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_scenario())
def test_unseen_scenarios_against_hand(scenario):
    rep = check(scenario, samples=8, starts=1, u_max=1.0)
    _compare(rep, scenario)
    for s in rep.subsystems:
        for c in s.conditions:
            if c.holds is not None:
                assert c.holds == (c.value > c.required)
                assert c.margin == pytest.approx(c.value - c.required)


def test_conditions_list_for_n3():
    conds = theorem_conditions(10.0, (12.0, 1.5, 0.6), (0.01, 4.0), omega_1=2.0, max_pole_real=-1)
    byname = {c.name: c for c in conds}
    assert byname["D > 4*omega1"].holds is True  # 10 > 8
    assert byname["alpha_1 > D + 1"].holds is True  # 12 > 11
    assert byname["alpha_2 > 3/2"].holds is False  # strict: margins (*) are positive
    assert byname["alpha_3 > 1/2"].holds is True
    assert byname["1/kappa_2 > 1/2"].holds is True
    assert byname["1/kappa_3 > 1/2"].holds is False  # 1/4 < 1/2
    nev = [c for c in conds if c.holds is None]
    assert len(nev) == 2 and all("M_Phi" in c.note for c in nev)
    assert all(c.value is None and c.margin is None for c in nev)
    assert CASE2_FACTOR == pytest.approx(0.8814, abs=5e-5)
    assert np.tanh(CASE2_FACTOR) ** 2 == pytest.approx(0.5)
