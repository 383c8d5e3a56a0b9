"""The scenario TOML writer: load_scenario reads back an equal Scenario."""

import tomllib
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from resilient_dsc.control import DominationGains
from resilient_dsc.design import scenario_to_toml, write_scenario
from resilient_dsc.design.toml_writer import toml_string, toml_value, unparse
from resilient_dsc.scenarios import load_scenario, parse, scenario_from_dict
from resilient_dsc.scenarios.expr import Num


def _same(a, b):
    assert a.replace(source="x") == b.replace(source="x")
    assert a.solver == b.solver


@pytest.mark.parametrize("name", ["example1", "example2"])
def test_round_trip_shipped(name, tmp_path):
    sc = load_scenario(name)
    path = write_scenario(sc, tmp_path / f"{name}.toml", header="a header\nsecond line")
    back = load_scenario(path)
    _same(sc, back)
    assert path.read_text().startswith("# a header\n# second line\n")


def test_round_trip_mixed_controllers_and_odd_strings(tmp_path):
    sc = load_scenario("example2")
    subs = sc.subsystems
    gains = [
        replace(subs[0].controller, adaptive=False, rho=0.0, Pihat0=0.0),
        DominationGains(n=2, L=3.5),
        replace(subs[2].controller, xhat0=(0.1, -0.2), Pihat0=0.25, kappa=(0.02,)),
    ]
    sc = sc.with_gains(gains).replace(
        description='quotes " and \\ backslash, tab\there, unicode ϕ, newline\nend',
        horizon=3.25,
        output_step=1e-3,
    )
    back = load_scenario(write_scenario(sc, tmp_path / "mixed.toml"))
    _same(sc, back)


def test_replaced_sensitivity_written_from_tree(tmp_path):
    sc = load_scenario("example1").nominal()
    tree = parse("1 + 0.3*sin(2*t) - (-0.1)*cos(t)**2", {"t"})
    sc = sc.with_sensitivities([tree, Num(1.0)])
    back = load_scenario(write_scenario(sc, tmp_path / "nom.toml"))
    assert [s.model.sensitivity for s in back.subsystems] == [tree, Num(1.0)]


@settings(max_examples=200, deadline=None)
@given(st.text())
def test_toml_string_round_trip(s):
    assert tomllib.loads(f"v = {toml_string(s)}")["v"] == s


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(allow_nan=False), max_size=5))
def test_toml_floats_exact(xs):
    assert tomllib.loads(f"v = {toml_value(xs)}")["v"] == xs


def test_unparse_parses_back():
    for text in ["-x1_1**2 + 3", "x1_1/((1 - 2*x1_3)**2 + x1_3**2)", "atan2(t, -1.5e-3)"]:
        names = {"x1_1", "x1_3", "t"}
        e = parse(text, names)
        assert parse(unparse(e), names) == e


def test_constants_kept(tmp_path):
    data = {
        "name": "c",
        "constants": {"a": 2.0, "b": "a*3"},
        "subsystems": [
            {
                "x0": [0.1, 0.0],
                "sensitivity": "1 + 0*a",
                "psi": ["0", "b*sin(x1_1)"],
                "controller": {"type": "domination"},
            }
        ],
    }
    sc = scenario_from_dict(data)
    text = scenario_to_toml(sc)
    assert "[constants]" in text and "b = 6.0" in text
    _same(sc, load_scenario(write_scenario(sc, tmp_path / "c.toml")))
