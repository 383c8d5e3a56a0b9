"""Scenario keys of the real loop: parsing, defaults, errors naming the field, CLI flags."""

from __future__ import annotations

import math

import pytest

from resilient_dsc.cli import main as cli
from resilient_dsc.realloop import realloop_spec
from resilient_dsc.scenarios.schema import ScenarioError

from .helpers import scenario_with


def test_keys_are_parsed_with_global_defaults_and_per_subsystem_overrides():
    sc = scenario_with(
        sample_period=0.002,
        sensor={"quantum": 0.001, "noise": {"std": 0.01, "seed": 5}},
        actuator={"u_max": 50.0},
        sub2={
            "sensor": {"noise": {"std": 0.02, "seed": 1, "kind": "colored", "tau": 0.1}},
            "actuator": {"u_max": math.inf},
            "fault": {"type": "dropout", "time": 1, "period": 2, "duration": 0.5},
        },
    )
    spec = realloop_spec(sc)
    assert spec.sample_period == 0.002
    assert [a.u_max for a in spec.actuators] == [50.0, math.inf, 50.0]
    assert [s.quantum for s in spec.sensors] == [0.001] * 3
    assert [s.noise.seed for s in spec.sensors] == [5, 1, 7]
    assert spec.sensors[1].noise.kind == "colored" and spec.sensors[1].noise.tau == 0.1
    assert spec.faults[0] is None and spec.faults[1].kind == "dropout"


def test_plain_scenario_has_no_realloop_options():
    assert not realloop_spec(scenario_with()).active
    assert scenario_with().options == ()


@pytest.mark.parametrize(
    "top, field",
    [
        ({"sample_period": 0}, "sample_period"),
        ({"sample_period": "fast"}, "sample_period"),
        ({"actuator": {"u_max": -1}}, "actuator.u_max"),
        ({"actuator": {"umax": 1}}, "actuator.umax"),
        ({"sensor": {"quantum": 0}}, "sensor.quantum"),
        ({"sensor": {"noise": {"std": 0.1, "kind": "colored"}}}, "sensor.noise.tau"),
        ({"sensor": {"noise": {"std": 0.1, "seed": -2}}}, "sensor.noise.seed"),
        ({"sensor": {"noise": {"seed": 1}}}, "sensor.noise.std"),
        ({"sub2": {"fault": {"type": "spike"}}}, "subsystems[2].fault.type"),
        ({"sub2": {"fault": {"type": "step", "time": 1.0}}}, "subsystems[2].fault.value"),
        (
            {"sub3": {"fault": {"type": "step", "time": -1.0, "value": 0.5}}},
            "subsystems[3].fault.time",
        ),
        (
            {"sub1": {"fault": {"type": "dropout", "time": 0, "period": 1, "duration": 2}}},
            "subsystems[1].fault.duration",
        ),
        (
            {"sub1": {"fault": {"type": "ramp", "time": 0, "rate": 0.1, "value": 2}}},
            "subsystems[1].fault.value",
        ),
    ],
)
def test_bad_values_name_the_field(top, field):
    with pytest.raises(ScenarioError) as exc:
        scenario_with(**top)
    assert exc.value.field == field, str(exc.value)


def test_cli_run_with_real_loop_flags(tmp_path, capsys):
    out = tmp_path / "run"
    rc = cli(
        [
            "run",
            "example2",
            "--horizon",
            "0.5",
            "--sample-period",
            "0.005",
            "--u-max",
            "5",
            "--noise-std",
            "0.001",
            "--quantum",
            "0.001",
            "--out",
            str(out),
            "--no-plots",
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "real loop: Ts = 5 ms (ZOH), u_max1 = 5" in text
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert {"u1", "ucmd1", "ymeas3"} <= set(header)


def test_cli_noise_without_sample_period_is_an_input_error(capsys):
    rc = cli(
        [
            "run",
            "example2",
            "--horizon",
            "0.5",
            "--noise-std",
            "0.01",
            "--no-plots",
            "--out",
            "/tmp/never",
        ]
    )
    assert rc == 2
    err = capsys.readouterr().err
    assert "sample_period: noise and quantisation act at the samples" in err
