"""Falsify specs: every bad field is one line ``FILE: FIELD: message`` and CLI exit 2."""

from __future__ import annotations

import pytest

from resilient_dsc.cli import main as cli_main
from resilient_dsc.errors import InputError
from resilient_dsc.falsification import falsify_spec_from_dict, load_falsify_spec
from resilient_dsc.falsification.measure import FLOOR, WORST, violated, violation
from resilient_dsc.falsification.spec import Violation

from .helpers import DOMINATION, domination_spec


def _text(**kw) -> str:
    return DOMINATION.format(**{"trials": 8, "seed": 1, "sampler": "tpe", "extra": "", **kw})


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        (("trials = 8", "trials = 8\nbogus = 1"), "bogus", "unknown field"),
        (("trials = 8", "trials = 0"), "trials", "must be >= 1"),
        (('sampler = "tpe"', 'sampler = "nsga2"'), "sampler", "must be one of"),
        (('controller = "domination"', 'controller = "pid"'), "controller", "must be one of"),
        (("horizon = 20.0", "horizon = 4.0"), "horizon", "5 s"),
        (("x0_scale = {uniform", "x0_size = {uniform"), "uncertainty.x0_size", "unknown axis"),
        (("[0.0, 0.9]", "[0.0, 1.2]"), "uncertainty.phi_amplitude.uniform[2]", "[0, 1)"),
        (
            ("{loguniform = [0.2", "{loguniform = [-0.2"),
            "uncertainty.phi_frequency.loguniform",
            "low > 0",
        ),
        (("phi_frequency = {", "# phi_frequency = {"), "uncertainty.phi_frequency", "needs both"),
        (("stable_bound = 0.1", "stable_bound = -0.1"), "violation.stable_bound", "> 0"),
        (("stable_bound = 0.1", "bound = 0.1"), "violation.bound", "unknown key"),
        (("[violation]\nstable_bound = 0.1", ""), "violation", "missing"),
        (("sampler = ", "[gains]\nrho = 2.0\nsampler = "), "gains.rho", "belongs to proposed"),
        (("sampler = ", "[gains]\ngamma = 2.0\nsampler = "), "gains.gamma", "unknown gain"),
        (("sampler = ", '[gains]\nL = "x"\nsampler = '), "gains.L", "expected a number"),
    ],
)
def test_bad_spec_is_one_line_exit_2(tmp_path, capsys, change, field, words):
    old, new = change
    text = _text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(InputError) as exc:
        load_falsify_spec(path)
    assert str(exc.value).startswith(f"{path}: {field}: ") and words in str(exc.value)
    out = tmp_path / "out"
    code = cli_main(["falsify", str(path), "--out", str(out), "--in-process", "--quiet"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: {field}: ")
    assert words in lines[0]
    assert not out.exists()  # refused before anything is created


def test_gain_rule_refused_on_a_scenario_gain(tmp_path, capsys):
    """A [gains] entry the subsystem does not have is refused before any run (exit 2)."""
    path = domination_spec(tmp_path, extra="")
    text = path.read_text().replace('controller = "domination"\n', "")
    path.write_text(text.replace("[uncertainty]", "[gains]\nL = 3.0\n[uncertainty]"))
    code = cli_main(["falsify", str(path), "--out", str(tmp_path / "o"), "--in-process"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "gains.L: subsystem 1 has no gain 'L'" in err[0]


def test_tune_spec_table_pastes_as_is():
    """samples/seed of a tune spec's [uncertainty] are accepted and ignored; defaults hold."""
    spec = falsify_spec_from_dict(
        {
            "scenario": "example2",
            "uncertainty": {"samples": 32, "seed": 4, "x0_scale": {"uniform": [0.5, 1.5]}},
            "violation": {"stable_bound": 0.05, "max_abs_u": 100.0},
        }
    )
    assert [a.name for a in spec.axes] == ["x0_scale"]
    assert spec.sampler == "tpe" and spec.controller is None and spec.trials == 200
    assert spec.violation == Violation(0.05, 100.0)


def test_violation_measure():
    v = Violation(0.1, 10.0)
    row = {"status": "stable", "ultimate_bound": 0.001, "max_abs_u": 1.0}
    assert violation(row, v) == pytest.approx(-1.0)  # |u| one decade inside, bound two
    assert not violated(row, v)
    row = {"status": "unstable", "ultimate_bound": 1.0, "max_abs_u": 1.0}
    assert violation(row, v) == pytest.approx(1.0) and violated(row, v)
    row = {"status": "stable", "ultimate_bound": 0.01, "max_abs_u": 100.0}
    assert violation(row, v) == pytest.approx(1.0) and violated(row, v)
    assert violation({"status": "diverged"}, v) == WORST
    assert violation({"status": "failed"}, v) == WORST
    assert violation({"status": "stable", "ultimate_bound": 0.0, "max_abs_u": 0.0}, v) == FLOOR


def test_cmaes_restart_rule():
    """A CMA-ES run restarts when collapsed or when 4 generations add < 0.01 decade."""
    from resilient_dsc.falsification.search import stalled

    assert not stalled([0.0, 1.0, 2.0, 3.0], 4)  # one generation: too early
    assert stalled([0.0, 1.0, 2.0, 3.0] + [0.5] * 4, 4)  # the last generation collapsed
    rising = [float(g + j / 10) for g in range(6) for j in range(4)]
    assert not stalled(rising, 4)
    flat = [1.0, 2.0, 3.0, 4.0] + [float(j) for _ in range(5) for j in range(4)]
    assert stalled(flat, 4)  # five more generations, never above the first one's 4.0


def test_shipped_specs_load():
    """Every spec under tuning/ reads (falsify_*.toml: falsify specs; the rest: tune specs)."""
    from pathlib import Path

    from resilient_dsc.tuning import load_tune_spec

    root = Path(__file__).resolve().parents[2] / "tuning"
    names = sorted(p.name for p in root.glob("*.toml"))
    assert "falsify_example2_domination.toml" in names and "three_chains.toml" in names
    for p in root.glob("*.toml"):
        spec = (load_falsify_spec if p.name.startswith("falsify_") else load_tune_spec)(p)
        assert spec.scenario
    chains = load_tune_spec(root / "three_chains.toml")
    assert chains.falsify is not None and Path(chains.scenario).exists()
