"""A2 estimation: known tight constants, counterexamples that really violate A2."""

import math

import numpy as np
import pytest

from resilient_dsc.expr import evaluate
from resilient_dsc.model.plant import psi_variables
from resilient_dsc.scenarios import load_scenario, parse
from resilient_dsc.theory import check, estimate_k
from resilient_dsc.theory.a2 import DEN_FLOOR, denominator_names
from resilient_dsc.theory.vector import evaluate_array


def _box(i, orders, r=1.0, u=1.0, T=1.0):
    box = {}
    for name in psi_variables(i, orders):
        box[name] = (0.0, T) if name == "t" else ((-u, u) if name.startswith("u") else (-r, r))
    return box


def _psi(text, i, orders):
    return parse(text, psi_variables(i, orders))


@pytest.mark.parametrize("c", [0.3, 1.0, 2.7])
def test_c_sin_x_recovers_c(c):
    orders = (2,)
    e = estimate_k(_psi(f"{c}*sin(x1_1)", 1, orders), 1, 1, orders, _box(1, orders), k_given=c)
    assert e.k_estimated == pytest.approx(c, rel=0.01)
    assert e.k_estimated <= c * (1 + 1e-9)  # a lower bound: never above the true constant
    assert e.holds is True and e.counterexample is None


def test_rational_recovers_5():
    """x/((1-2x)^2 + x^2): 5x^2 - 4x + 1 has its minimum 0.2 at x = 0.4, so k = 5."""
    orders = (2,)
    psi = _psi("x1_1/((1 - 2*x1_1)**2 + x1_1**2)", 1, orders)
    e = estimate_k(psi, 1, 1, orders, _box(1, orders), k_given=5.0)
    assert e.k_estimated == pytest.approx(5.0, rel=0.01)
    assert e.argmax["x1_1"] == pytest.approx(0.4, abs=1e-3)
    assert e.holds is True


def test_interconnected_tight_constant():
    """psi_{2,2} = 0.5 x1_1 cos(t) + 2 x2_2: sup ratio 2 on den |x1_1|+|x2_1|+|x2_2|."""
    orders = (2, 2)
    psi = _psi("0.5*x1_1*cos(t) + 2*x2_2*cos(u2)", 2, orders)
    e = estimate_k(psi, 2, 2, orders, _box(2, orders, T=5.0), k_given=2.0)
    assert e.k_estimated == pytest.approx(2.0, rel=0.01)
    assert e.holds is True


@pytest.mark.parametrize(
    "text, k",
    [
        ("3*sin(x1_1)", 2.0),  # true constant 3
        ("x1_1/((1 - 2*x1_1)**2 + x1_1**2)", 4.0),  # true 5
        ("x1_2*sin(t + u1**2) + 0.1", 10.0),  # psi(0) != 0: A2 cannot hold for any k
    ],
)
def test_counterexample_really_violates(text, k):
    orders = (2,)
    psi = _psi(text, 1, orders)
    e = estimate_k(psi, 1, 2, orders, _box(1, orders, T=3.0), k_given=k)
    assert e.holds is False
    ce = e.counterexample
    assert ce is not None
    point = ce["point"]
    assert set(point) == set(psi_variables(1, orders))
    # independent re-evaluation with the scalar interpreter
    lhs = abs(evaluate(psi, point))
    rhs = k * sum(abs(point[n]) for n in denominator_names(1, 2, 1))
    assert lhs > rhs
    assert ce["abs_psi"] == pytest.approx(lhs) and ce["bound"] == pytest.approx(rhs)


def test_offset_psi_estimate_is_huge():
    orders = (2,)
    e = estimate_k(_psi("0.1 + x1_1", 1, orders), 1, 1, orders, _box(1, orders))
    assert e.k_estimated >= 0.1 / DEN_FLOOR * 0.99
    assert e.holds is None  # no k given


def test_zero_and_non_finite_psi():
    orders = (2,)
    zero = estimate_k(_psi("0", 1, orders), 1, 1, orders, _box(1, orders), k_given=0.0)
    assert zero.k_estimated == 0.0 and zero.holds is True
    bad = estimate_k(_psi("x1_1/x1_2", 1, orders), 1, 2, orders, _box(1, orders), k_given=1.0)
    assert bad.holds is False and (bad.k_estimated > 1e6)


def test_a_repeated_estimate_is_reused_and_judged_by_its_own_k():
    """The sampled maximum is kept per (psi, box, settings): a second check of other gains
    (another k) reuses it, equal to a fresh search, with its own verdict and counterexample."""
    from resilient_dsc.theory.a2 import _search

    orders = (2,)
    psi = _psi("3*sin(x1_1) + 0.2*x1_2*cos(t)", 1, orders)
    box = _box(1, orders, T=2.0)
    _search.cache_clear()
    fresh = estimate_k(psi, 1, 2, orders, box, k_given=5.0, samples=256, starts=2)
    again = estimate_k(psi, 1, 2, orders, box, k_given=1.0, samples=256, starts=2)
    assert _search.cache_info().hits == 1 and _search.cache_info().misses == 1
    assert again.k_estimated == fresh.k_estimated and again.argmax == fresh.argmax
    assert fresh.holds is True and fresh.counterexample is None
    assert again.holds is False and again.counterexample is not None
    _search.cache_clear()
    assert estimate_k(psi, 1, 2, orders, box, k_given=1.0, samples=256, starts=2) == again
    other_box = {**box, "x1_1": (-2.0, 2.0)}  # another box: searched again
    estimate_k(psi, 1, 2, orders, other_box, k_given=1.0, samples=256, starts=2)
    assert _search.cache_info().misses == 2


def test_box_must_cover_psi_variables():
    orders = (2,)
    box = _box(1, orders)
    del box["u1"]
    with pytest.raises(ValueError, match="lacks u1"):
        estimate_k(_psi("x1_1", 1, orders), 1, 1, orders, box)


def test_vectorised_evaluation_matches_scalar_interpreter():
    sc = load_scenario("example1")
    rng = np.random.default_rng(3)
    for i, s in enumerate(sc.subsystems, 1):
        names = sorted(psi_variables(i, sc.orders))
        for e in s.model.psi:
            X = rng.uniform(-1.5, 1.5, size=(50, len(names)))
            env = {n: X[:, c] for c, n in enumerate(names)}
            vec = evaluate_array(e, env, 50)
            ref = [evaluate(e, {n: X[r, c] for c, n in enumerate(names)}) for r in range(50)]
            np.testing.assert_allclose(vec, ref, rtol=1e-13, atol=1e-13)


def test_example1_a2_within_given_k():
    rep = check("example1", samples=1024, starts=4, u_max=50.0)
    for s in rep.subsystems:
        assert s.a2_holds is True
        assert all(e <= k for e, k in zip(s.k_estimated, s.k_given, strict=True))
    # psi_{1,2} = 1.3 ln(1 + x^2) + sin(t + u^2) x1_2: the x1_2 term alone gives ratio -> 1
    assert rep.subsystems[0].k_estimated[1] == pytest.approx(1.0, rel=1e-3)


def test_check_reports_counterexample_in_json(tmp_path):
    sc = load_scenario("example2")
    g = sc.subsystems[0].controller
    from dataclasses import replace

    low = sc.with_gains([replace(g, k=(0.0, 0.2))] + [s.controller for s in sc.subsystems[1:]])
    rep = check(low, samples=256, starts=2, u_max=1.0)
    d = rep.to_dict()["subsystems"][0]
    assert d["a2_holds"] is False
    ce = d["a2_counterexample"]
    assert ce["m"] == 2 and ce["abs_psi"] > ce["bound"]
    psi = sc.subsystems[0].model.psi[1]
    assert abs(evaluate(psi, ce["point"])) > 0.2 * ce["denominator"]
    assert math.isfinite(d["k_estimated"][1]) and d["k_estimated"][1] > 0.2
