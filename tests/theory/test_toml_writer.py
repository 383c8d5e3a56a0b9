"""The scenario TOML writer: load_scenario reads back an equal Scenario."""

import tomllib
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from resilient_dsc.control import DominationGains
from resilient_dsc.expr import Num
from resilient_dsc.scenarios import load_scenario, parse, scenario_from_dict
from resilient_dsc.theory import scenario_to_toml, write_scenario
from resilient_dsc.theory.toml_writer import unparse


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


_EXAMPLE2 = load_scenario("example2")


@settings(max_examples=100, deadline=None)
@given(st.text())
def test_any_description_round_trips(s):
    text = scenario_to_toml(_EXAMPLE2.replace(description=s))
    assert tomllib.loads(text)["description"] == s


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=2, max_size=2),
    st.floats(min_value=1e-300, max_value=1e300),
)
def test_floats_exact(x0, horizon):
    subs = list(_EXAMPLE2.subsystems)
    subs[0] = replace(subs[0], model=replace(subs[0].model, x0=tuple(x0)))
    sc = _EXAMPLE2.replace(subsystems=tuple(subs), horizon=horizon)
    data = tomllib.loads(scenario_to_toml(sc))
    assert data["subsystems"][0]["x0"] == x0
    assert data["horizon"] == horizon


def test_header_lines_are_comments():
    text = scenario_to_toml(_EXAMPLE2, header="first\n\n# already a hash = 1\nlast")
    assert text.startswith("# first\n#\n# # already a hash = 1\n# last\n")
    assert "already" not in tomllib.loads(text)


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
