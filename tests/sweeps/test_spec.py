"""Sweep spec validation: every bad field refused with FILE: FIELD: message."""

from __future__ import annotations

import numpy as np
import pytest

from resilient_dsc.errors import InputError
from resilient_dsc.sweeps.spec import load_spec, spec_from_dict

BASE = {
    "scenario": "example2",
    "controllers": ["proposed", "domination"],
    "horizon": 5.0,
    "stable_bound": 0.05,
    "grid": {
        "phi_amplitude": {"start": 0.0, "stop": 0.9, "num": 4},
        "phi_frequency": {"values": [1.0, 5.0]},
    },
}


def spec(**changes):
    data = {**BASE, **changes}
    return spec_from_dict({k: v for k, v in data.items() if v is not None}, source="s.toml")


def test_issue_example_is_accepted(tmp_path):
    text = """
scenario = "example2"                 # shipped name or path
controllers = ["proposed", "nonadaptive", "domination"]
horizon = 20.0
stable_bound = 0.05
[grid]
phi_amplitude = {start = 0.0, stop = 0.95, num = 20}
phi_frequency = {values = [0.5, 1.0, 2.0, 5.0, 10.0, 20.0]}
[random]
samples = 10
seed = 7
x0_scale = {uniform = [0.5, 1.5]}
phi_phase = {uniform = [0.0, 6.283185307179586]}
"""
    p = tmp_path / "s.toml"
    p.write_text(text)
    s = load_spec(p)
    assert s.n_grid == 120 and s.samples == 10 and s.n_runs == 1200
    np.testing.assert_allclose(s.grid_values("phi_amplitude"), np.linspace(0, 0.95, 20))
    assert s.grid_values("phi_amplitude")[-1] == 0.95
    assert s.axis_names == ("phi_amplitude", "phi_frequency", "x0_scale", "phi_phase")
    assert s.replaces_phi and s.backend == "auto"


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"grid": {"phi_wobble": {"values": [1.0]}}}, r"s\.toml: grid\.phi_wobble: unknown axis"),
        (
            {"grid": {**BASE["grid"], "phi_amplitude": {"values": [0.5, 1.0]}}},
            r"grid\.phi_amplitude\[2\]: phi amplitude must be in \[0, 1\), got 1\.0.*A3",
        ),
        (
            {"grid": {**BASE["grid"], "phi_amplitude": {"start": 0.0, "stop": 1.2, "num": 3}}},
            r"grid\.phi_amplitude\[3\]: phi amplitude must be in \[0, 1\)",
        ),
        (
            {"grid": {**BASE["grid"], "phi_amplitude": {"start": 0.5, "stop": 0.1, "num": 3}}},
            r"grid\.phi_amplitude: needs start < stop",
        ),
        (
            {"grid": {**BASE["grid"], "phi_amplitude": {"start": 0.0, "stop": 0.5, "num": 0}}},
            r"grid\.phi_amplitude\.num: must be >= 1",
        ),
        (
            {"grid": {**BASE["grid"], "phi_frequency": {"values": []}}},
            r"grid\.phi_frequency\.values: must be a non-empty list",
        ),
        (
            {"grid": {**BASE["grid"], "phi_frequency": {"values": [1.0, 1.0]}}},
            r"lists a value twice",
        ),
        (
            {"grid": {**BASE["grid"], "phi_frequency": {"values": [-1.0]}}},
            r"phi frequency must be >= 0",
        ),
        (
            {"grid": {**BASE["grid"], "phi_frequency": {"values": ["1.0"]}}},
            r"grid\.phi_frequency\.values\[1\]: expected a number",
        ),
        (
            {"grid": {**BASE["grid"], "phi_frequency": {"start": 1, "stop": 2}}},
            r"must have keys start, stop, num",
        ),
        (
            {"grid": {"phi_amplitude": {"values": [0.1]}}},
            r"grid: varying phi_i needs both phi_amplitude and phi_frequency; "
            r"missing phi_frequency",
        ),
        ({"grid": {**BASE["grid"], "gain.Q": {"values": [1.0]}}}, r"grid\.gain\.Q: unknown gain"),
        ({"grid": {**BASE["grid"], "gain.D[2]": {"values": [1.0]}}}, r"gain 'D' is a scalar"),
        ({"grid": {**BASE["grid"], "gain.rho": {"values": [0.0]}}}, r"gains must be > 0"),
        (
            {
                "controllers": ["domination"],
                "grid": {**BASE["grid"], "gain.rho": {"values": [1.0]}},
            },
            r"grid\.gain\.rho: gain 'rho' belongs to proposed",
        ),
        ({"controllers": ["proposed", "magic"]}, r"controllers: must be from"),
        ({"controllers": []}, r"controllers: must be a non-empty list"),
        ({"stable_bound": None}, r"stable_bound: missing"),
        ({"stable_bound": -1.0}, r"stable_bound: must be > 0"),
        ({"horizon": 0}, r"horizon: must be > 0"),
        ({"backend": "gpu"}, r"backend: must be one of auto, reference, compiled"),
        ({"method": "Euler"}, r"method: must be one of"),
        ({"colour": "red"}, r"s\.toml: colour: unknown field"),
        ({"scenario": None}, r"scenario: missing"),
        (
            {"random": {"samples": 3, "x0_scale": {"uniform": [1.5, 0.5]}}},
            r"random\.x0_scale\.uniform: needs low < high",
        ),
        (
            {"random": {"samples": 3, "x0_scale": {"normal": [1.0, 0.1]}}},
            r"random\.x0_scale: unknown distribution 'normal'",
        ),
        (
            {"random": {"samples": 0, "x0_scale": {"uniform": [0.5, 1.5]}}},
            r"random\.samples: must be >= 1",
        ),
        ({"random": {"seed": 1, "x0_scale": {"uniform": [0.5, 1.5]}}}, r"random\.samples: missing"),
        ({"random": {"samples": 2}}, r"random: has samples but no axis"),
        (
            {"random": {"samples": 2, "phi_amplitude": {"uniform": [0.5, 1.0]}}},
            r"random\.phi_amplitude: is also a \[grid\] axis|phi amplitude must be in \[0, 1\)",
        ),
        (
            {"random": {"samples": 2, "phi_frequency": {"uniform": [0.5, 2.0]}}},
            r"random\.phi_frequency: is also a \[grid\] axis",
        ),
    ],
)
def test_bad_specs_are_refused(changes, match):
    with pytest.raises(InputError, match=match):
        spec(**changes)


def test_amplitude_one_is_refused_in_random_too():
    with pytest.raises(InputError, match=r"random\.phi_amplitude\.uniform\[2\]: phi amplitude"):
        spec(
            grid={"phi_frequency": {"values": [1.0]}},
            random={"samples": 2, "phi_amplitude": {"uniform": [0.0, 1.0]}},
        )


def test_log_scale_and_single_value():
    s = spec(
        grid={
            "phi_amplitude": 0.3,
            "phi_frequency": {"start": 0.1, "stop": 100.0, "num": 4, "scale": "log"},
        }
    )
    assert s.grid_values("phi_amplitude") == (0.3,)
    np.testing.assert_allclose(s.grid_values("phi_frequency"), [0.1, 1.0, 10.0, 100.0])


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(InputError, match=r"nope\.toml: file: no such file"):
        load_spec(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("scenario = ")
    with pytest.raises(InputError, match=r"bad\.toml: toml: not valid TOML"):
        load_spec(bad)
