"""Tuning specs: every bad field is one line ``FILE: FIELD: message`` and CLI exit 2."""

from __future__ import annotations

import tomllib

import pytest

from resilient_dsc.cli import main as cli_main
from resilient_dsc.errors import InputError
from resilient_dsc.tuning import load_tune_spec, tune_spec_from_dict

from .helpers import spec_text, write_spec


def _cli_error(tmp_path, capsys, text: str) -> str:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code = cli_main(["tune", str(path), "--out", str(tmp_path / "out"), "--in-process"])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith(f"error: {path}: ")
    assert not (tmp_path / "out").exists()  # refused before any study is created
    return lines[0]


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        (("trials = 4", "trials = 4\nbogus = 1"), "bogus", "unknown field"),
        (("D = {low = 1.0,", "D = {low = -1.0,"), "free.D.low", "must be > 0"),
        (("D = {low = 1.0,", 'D = {low = "a",'), "free.D.low", "expected a number"),
        (("rho = {", "gamma = {"), "free.gamma", "unknown gain"),
        (("D = {low = 1.0, high = 10.0", "D = {low = 10.0, high = 1.0"), "free.D", "low < high"),
        (("log = true}\nrho", "log = true, step = 1}\nrho"), "free.D.step", "unknown key"),
        (("x0_scale = {uniform", "x0_size = {uniform"), "uncertainty.x0_size", "unknown axis"),
        (("{loguniform = [0.5", "{lognormal = [0.5"), "uncertainty.phi_frequency", "unknown"),
        (("[0.0, 0.6]", "[0.0, 1.2]"), "uncertainty.phi_amplitude.uniform[2]", "[0, 1)"),
        (('risk = "worst"', 'risk = "cvar:1.5"'), "objective.risk", "0 < ALPHA < 1"),
        (("max_abs_u = 1.0,", "peak_u = 1.0,"), "objective.minimize.peak_u", "unknown metric"),
        (("seed = 1000", "seed = 1"), "validation.seed", "must differ"),
        (("stable_bound = 0.05", "stable_bound = 0"), "constraints.stable_bound", "> 0"),
        (("samples = 2", "samples = 0"), "uncertainty.samples", ">= 1"),
    ],
)
def test_bad_fields_exit_2_with_one_line(tmp_path, capsys, change, field, words):
    text = spec_text()
    assert change[0] in text
    line = _cli_error(tmp_path, capsys, text.replace(change[0], change[1], 1))
    assert f": {field}: " in line, line
    assert words in line, line


def test_empty_free_set(tmp_path, capsys):
    text = spec_text()
    start = text.index("[free]\n") + len("[free]\n")
    end = text.index("[uncertainty]")
    line = _cli_error(tmp_path, capsys, text[:start] + "per_subsystem = true\n" + text[end:])
    assert ": free: no gain to tune" in line


def test_gain_checked_against_the_scenario(tmp_path, capsys):
    # example2 has n_i = 2: alpha[3] does not exist; D < 1 is refused by the gains
    text = spec_text().replace("rho = {", '"alpha[3]" = {')
    assert "subsystem 1 has only 2 entries of alpha" in _cli_error(tmp_path, capsys, text)
    text = spec_text().replace("D = {low = 1.0,", "D = {low = 0.5,")
    line = _cli_error(tmp_path, capsys, text)
    assert ": free.D.low: " in line and "1" in line


def test_gain_of_another_controller(tmp_path, capsys):
    text = spec_text().replace(
        'scenario = "example2"', 'scenario = "example2"\ncontroller = "domination"'
    )
    line = _cli_error(tmp_path, capsys, text)
    assert ": free.D: " in line and "domination" in line


def test_not_toml_and_missing_file(tmp_path, capsys):
    assert "toml: not valid TOML" in _cli_error(tmp_path, capsys, "scenario = \n")
    code = cli_main(["tune", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")])
    assert code == 2
    assert "file: no such file" in capsys.readouterr().err


def test_valid_spec_fields(tmp_path):
    spec = load_tune_spec(write_spec(tmp_path, extra='sampler = "nsga2"'))
    assert spec.sampler == "nsga2" and spec.trials == 4 and spec.batch == 2
    assert [f.name for f in spec.free] == ["D", "rho"]
    assert [a.name for a in spec.axes] == [
        "phi_amplitude",
        "phi_frequency",
        "phi_phase",
        "x0_scale",
    ]
    assert spec.training_seed == 1 and spec.validation_seed == 1000
    assert spec.risk == "worst" and not spec.pareto


def test_pareto_and_cvar():
    base = {
        "scenario": "example2",
        "trials": 3,
        "free": {"rho": {"low": 1.0, "high": 2.0}},
        "uncertainty": {"samples": 2, "x0_scale": {"uniform": [0.5, 1.5]}},
        "objective": {"minimize": ["max_abs_u", "iae_x1"], "risk": "cvar:0.9"},
        "constraints": {"stable_bound": 0.05},
    }
    spec = tune_spec_from_dict(base)
    assert spec.pareto and spec.objective_names == ("max_abs_u", "iae_x1")
    assert spec.risk == "cvar" and spec.cvar_alpha == 0.9
    with pytest.raises(InputError, match="sampler: cmaes is single-objective"):
        tune_spec_from_dict({**base, "sampler": "cmaes"})


def test_fingerprint_ignores_trials_and_validation():
    base = {
        "scenario": "example2",
        "trials": 3,
        "free": {"rho": {"low": 1.0, "high": 2.0}},
        "uncertainty": {"samples": 2, "x0_scale": {"uniform": [0.5, 1.5]}},
        "objective": {"minimize": "max_abs_u"},
        "constraints": {"stable_bound": 0.05},
    }
    a = tune_spec_from_dict(base)
    b = tune_spec_from_dict({**base, "trials": 30, "validation": {"samples": 7}})
    c = tune_spec_from_dict({**base, "seed": 2})
    assert a.fingerprint() == b.fingerprint() != c.fingerprint()


def test_every_compiled_method_is_accepted_and_others_refused(tmp_path, capsys):
    """A tune spec names any method the compiled batch runs (LSODA, ROS34PW2 too)."""
    from resilient_dsc.sim import COMPILED_METHODS

    tree = tomllib.loads(spec_text())
    for method in COMPILED_METHODS:
        assert tune_spec_from_dict({**tree, "method": method}).solver.method == method
    line = _cli_error(tmp_path, capsys, 'method = "Radau"\n' + spec_text())
    assert ": method: must be one of " in line and "LSODA" in line
