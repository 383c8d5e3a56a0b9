"""--suggest: gains that meet every evaluable condition; check on them is all green."""

from dataclasses import replace

import pytest

from resilient_dsc.errors import InputError
from resilient_dsc.scenarios import load_scenario
from resilient_dsc.theory import check, suggest_gains, write_scenario

from ._hand import hand_subsystem


@pytest.mark.parametrize("name, star", [("example2", 1.0), ("example1", 0.5)])
def test_suggested_gains_all_green(name, star, tmp_path):
    sc = load_scenario(name)
    rep = check(sc, samples=64, starts=2, u_max=5.0)
    assert not rep.all_hold
    sug = suggest_gains(sc, rep, star=star)
    path = write_scenario(sug.scenario, tmp_path / "s.toml", header=sug.describe())
    back = load_scenario(path)
    rep2 = check(back, samples=64, starts=2, u_max=5.0)
    assert rep2.all_hold
    for s, spec in zip(rep2.subsystems, back.subsystems, strict=True):
        g = spec.controller
        assert all(c.holds is not False for c in s.conditions)
        _, _, w1, _, _ = hand_subsystem(g.b, g.k, g.D, back.N)
        assert g.D == pytest.approx(4 * (w1 + star), rel=1e-12)  # D* = star exactly
        assert g.alpha[0] == pytest.approx(g.D + 1 + star)
        # conditions already met are kept, not lowered
        old = sc.subsystems[s.index - 1].controller
        assert g.alpha[1:] == old.alpha[1:] and g.kappa == old.kappa and g.b == old.b


def test_suggest_raises_k_where_a2_fails():
    sc = load_scenario("example2")
    subs = [s.controller for s in sc.subsystems]
    subs[1] = replace(subs[1], k=(0.0, 0.1), alpha=(4.0, 0.2), kappa=(3.0,))
    sc = sc.with_gains(subs)
    rep = check(sc, samples=128, starts=2, u_max=1.0)
    assert rep.subsystems[1].a2_holds is False
    sug = suggest_gains(sc, rep, star=1.0, k_margin=0.1)
    g = sug.scenario.subsystems[1].controller
    assert g.k[1] == pytest.approx(1.1 * rep.subsystems[1].k_estimated[1])
    assert g.alpha[1] == pytest.approx(1.5) and g.kappa[0] == pytest.approx(1 / 1.5)
    rep2 = check(sug.scenario, samples=128, starts=2, u_max=1.0)
    assert rep2.all_hold
    fields = {(i, f) for i, f, _, _ in sug.changes}
    assert {(2, "k"), (2, "D"), (2, "alpha"), (2, "kappa")} <= fields
    assert "subsystem 2: k:" in sug.describe()


def test_suggest_refuses_bad_margin():
    sc = load_scenario("example2")
    rep = check(sc, samples=8, starts=1, u_max=1.0)
    with pytest.raises(InputError, match="margin"):
        suggest_gains(sc, rep, star=0.0)
