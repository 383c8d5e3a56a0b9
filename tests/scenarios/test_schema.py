"""Scenario files: shipped examples load; malformed files give exit 2 and one line."""

from __future__ import annotations

import pytest
from _fixtures import PROPOSED_N2

from resilient_dsc import ScenarioError, load_scenario
from resilient_dsc.cli import main as cli
from resilient_dsc.scenarios import list_scenarios

BASE = (
    """
name = "two"
horizon = 2.0
output_step = 0.01
[constants]
g = 9.8
[[subsystems]]
x0 = [0.4, 0.1]
sensitivity = "1 + 0.3*sin(t)"
psi = ["0.5*sin(x2_1)", "g/9.8*x1_1 + 0.1*u1"]
"""
    + PROPOSED_N2
    + """k = [0.5, 1.1]
[[subsystems]]
x0 = [0.2, 0.0]
sensitivity = "1"
psi = ["0", "sin(x1_1)"]
[subsystems.controller]
type = "domination"
L = 3.0
"""
)

SENTINEL = "resilient_dsc_pwned"


def variant(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new, 1)


MALFORMED = {
    "missing_psi": (variant('psi = ["0.5*sin(x2_1)", "g/9.8*x1_1 + 0.1*u1"]\n', ""), "psi"),
    "missing_controller_field": (variant("rho = 50.0\n", ""), "controller.rho"),
    "wrong_length_b": (variant("b = [2.0, 1.0]", "b = [2.0, 1.0, 1.0]"), "controller.b"),
    "wrong_length_psi": (variant('psi = ["0", "sin(x1_1)"]', 'psi = ["0"]'), "psi"),
    "non_hurwitz_b": (variant("b = [2.0, 1.0]", "b = [-2.0, 1.0]"), "controller.b"),
    "negative_gain": (variant("alpha = [4.0, 1.5]", "alpha = [4.0, -1.5]"), "alpha"),
    "negative_rho": (variant("rho = 50.0", "rho = -1.0"), "rho"),
    "order_one": (variant("x0 = [0.2, 0.0]", "x0 = [0.2]"), "x0"),
    "unknown_name": (variant('"0.5*sin(x2_1)"', '"0.5*sin(q)"'), "psi[1]"),
    "import": (
        variant('"0.5*sin(x2_1)"', f"\"__import__('os').system('touch {SENTINEL}')\""),
        "psi[1]",
    ),
    "attribute": (variant('"0.5*sin(x2_1)"', '"x2_1.__class__"'), "psi[1]"),
    "lambda": (variant('"0.5*sin(x2_1)"', '"(lambda: 0)()"'), "psi[1]"),
    "subscript": (variant('"0.5*sin(x2_1)"', '"[1][0]"'), "psi[1]"),
    "other_second_state": (variant('"0.5*sin(x2_1)"', '"0.5*sin(x2_2)"'), "psi[1]"),
    "other_input": (variant('"g/9.8*x1_1 + 0.1*u1"', '"u2"'), "psi[2]"),
    "sensitivity_state": (variant('"1 + 0.3*sin(t)"', '"1 + x1_1"'), "sensitivity"),
    "unknown_field": (variant("horizon = 2.0", "horizon = 2.0\nhorizn = 3"), "horizn"),
    "bad_type": (variant('type = "proposed"', 'type = "pid"'), "controller.type"),
    "bad_toml": ("name = [", "toml"),
    "zero_horizon": (variant("horizon = 2.0", "horizon = 0.0"), "horizon"),
    "string_gain": (variant("D = 2.0", 'D = "open(1)"'), "controller.D"),
    "D_below_one": (variant("D = 2.0", "D = 0.5"), "controller.D"),
    "constant_shadow": (variant("g = 9.8", "t = 9.8"), "constants.t"),
    "no_subsystems": ('name = "x"\n', "subsystems"),
}


def test_base_file_is_valid(tmp_path):
    path = tmp_path / "base.toml"
    path.write_text(BASE)
    s = load_scenario(path)
    assert s.name == "two" and s.orders == (2, 2) and s.N == 2
    assert s.subsystems[1].controller.L == 3.0


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_file_exit_2_one_line_nothing_executed(case, tmp_path, capsys, monkeypatch):
    text, field = MALFORMED[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    monkeypatch.chdir(tmp_path)
    code = cli(["run", str(path), "--no-plots", "--out", str(tmp_path / "out")])
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"error: {path}: ")
    assert field in lines[0]
    assert "Traceback" not in captured.err
    assert not (tmp_path / SENTINEL).exists()
    assert not (tmp_path / "out").exists()


def test_error_fields_are_one_based(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(variant('"0.5*sin(x2_1)"', '"0.5*sin(x2_2)"'))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.field == "subsystems[1].psi[1]"
    assert "first states" in info.value.message


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match="not a shipped scenario"):
        load_scenario("example9")


def test_shipped_examples_are_exactly_spec_section_5():
    e1, e2 = load_scenario("example1"), load_scenario("example2")
    assert e1.orders == (3, 3) and e2.orders == (2, 2, 2)
    g = e1.subsystems[1].controller
    assert (g.D, g.b, g.alpha, g.kappa, g.delta, g.rho, g.sigma, g.k) == (
        3.0,
        (3.0, 3.0, 1.0),
        (5.0, 6.5, 7.5),
        (0.01, 0.01),
        1.0,
        50.0,
        1e-5,
        (1.0, 2.0, 3.0),
    )
    assert e1.subsystems[0].model.x0 == (0.4, 0.4, 0.0)
    c1, c2 = 9 / 81, 1.2 * 9 / 81
    ks = [s.controller.k[1] for s in e2.subsystems]
    assert ks == pytest.approx([9.8 / 9 + c1 / 0.2, 9.8 / 9 + (c1 + c2) / 0.4, 9.8 / 9 + c2 / 0.3])
    assert [s.model.x0 for s in e2.subsystems] == [(0.7, 0.0), (0.5, 0.4), (0.8, 0.3)]
    assert [n for n, _ in list_scenarios()] == ["example1", "example2"]


def test_cli_list(capsys):
    assert cli(["list"]) == 0
    out = capsys.readouterr().out
    assert "example1" in out and "example2" in out


def test_the_real_loop_tables_are_read_by_the_reader_the_real_loop_registers(monkeypatch):
    """The schema imports nothing above it: the real loop registers the reader of its tables
    (sample_period, sensor, actuator, fault), and without one such a file is refused."""
    from resilient_dsc.realloop.options import parse_realloop
    from resilient_dsc.scenarios import schema

    keys, reader = schema._TABLE_READERS["realloop"]
    assert reader is parse_realloop and keys == {"sample_period", "sensor", "actuator", "fault"}
    data = {
        "sample_period": 0.01,
        "subsystems": [{"x0": [0.1, 0.0], "psi": ["0", "0"], "sensitivity": "1"}],
    }
    data["subsystems"][0]["controller"] = {"type": "domination", "L": 5}
    sc = schema.scenario_from_dict(data)
    assert dict(sc.options)["realloop"].sample_period == 0.01
    monkeypatch.setattr(schema, "_TABLE_READERS", {})
    with pytest.raises(RuntimeError, match="sample_period: no reader"):
        schema.scenario_from_dict(data)
