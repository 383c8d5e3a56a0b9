"""Fuzz past the loader: scenarios that load, with extreme numbers and expressions, run.

Numbers of valid scenarios are replaced by extreme ones (1e300, 1e-300, huge gains, x(0) far
out) and expressions by valid but hostile ones (overflowing exp, division by zero, sqrt of a
negative number, log 0). Whatever loads must run on the reference backend to a
:class:`SimulationResult` (any status: a failure is a result naming subsystem, signal, time and
cause) whose summary and CSV can be written — or be refused as an ``InputError``; never another
exception, never a hang (short horizon, a right-hand-side budget and the CPU guard).
"""

from __future__ import annotations

import copy

import pytest
from fuzz._fuzz import COUNTS, FAST, SLOW, bounded, event, scenario_bases
from hypothesis import given, settings
from hypothesis import strategies as st

from resilient_dsc import simulate
from resilient_dsc.cli import main as cli
from resilient_dsc.errors import InputError
from resilient_dsc.scenarios import scenario_from_dict
from resilient_dsc.sim.gain_rule import GainRuleError
from resilient_dsc.sim.result import SimulationResult

# not the real-loop base: its sampled path compiles a Numba kernel per new shape, a cost
# beyond the per-example CPU budget (tests/realloop covers that path)
BASES = [b for b in scenario_bases() if "sample_period" not in b]
EXTREME_NUMBERS = st.one_of(
    st.sampled_from([1e300, -1e300, 1e-300, 0.0, 1e6, -1e6, 1e-12, 1.0, 2**62, -3]),
    st.floats(min_value=-1e12, max_value=1e12, allow_nan=False),
)
EXTREME_EXPRESSIONS = st.sampled_from(
    [
        "exp(exp(1000*t))",
        "1/(t - t)",
        "sqrt(-1 - t)",
        "log(0*t)",
        "1e300*x1_1*x1_1",
        "x1_1**1e6",
        "(-1)**(t + 0.5)",
        "tan(1e6*t)",
        "atan2(0*t, 0*t)",
        "sign(t)*1e-300",
        "min(x1_1, 1e308)*max(x1_1, -1e308)",
        "0",
        "1e-300",
        "-1",
    ]
)


def _known_gap(exc: BaseException) -> str | None:
    """Failures outside this fuzz's files, reported to their owners and pinned by the strict
    xfail tests below (remove the entry when they pass)."""
    return None


@st.composite
def extreme_scenarios(draw):
    tree = copy.deepcopy(draw(st.sampled_from(BASES)))
    subs = tree["subsystems"]
    for _ in range(draw(st.integers(min_value=1, max_value=4))):
        s = subs[draw(st.integers(min_value=0, max_value=len(subs) - 1))]
        what = draw(st.sampled_from(["x0", "psi", "sensitivity", "gain"]))
        if what == "x0":
            s["x0"][draw(st.integers(0, len(s["x0"]) - 1))] = draw(EXTREME_NUMBERS)
        elif what == "psi":
            s["psi"][draw(st.integers(0, len(s["psi"]) - 1))] = draw(EXTREME_EXPRESSIONS)
        elif what == "sensitivity":
            s["sensitivity"] = draw(EXTREME_EXPRESSIONS)
        else:
            ctrl = s["controller"]
            key = draw(st.sampled_from(sorted(k for k in ctrl if k != "type")))
            if isinstance(ctrl[key], list):
                ctrl[key] = [draw(EXTREME_NUMBERS) for _ in ctrl[key]]
            else:
                ctrl[key] = draw(EXTREME_NUMBERS)
    return tree


def check_run(tree, folder) -> None:
    try:
        with bounded():
            scenario = scenario_from_dict(tree, source="x.toml")
            result = simulate(
                scenario, horizon=0.05, output_step=0.01, rtol=1e-6, atol=1e-8, max_nfev=2_000
            )
            assert isinstance(result, SimulationResult)
            result.summary()
            result.to_csv(folder / "trajectory.csv")
            result.write_summary(folder / "summary.json")
    except InputError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("x.toml: "), str(exc)
        COUNTS[("simulate(extreme scenario)", "InputError")] += 1
        event("InputError")
        return
    except GainRuleError as exc:  # no stabilising L: a one-line SimulationError (exit 3)
        assert "\n" not in str(exc) and "give L explicitly" in str(exc), str(exc)
        COUNTS[("simulate(extreme scenario)", "no domination L")] += 1
        event("no domination L")
        return
    except (ArithmeticError, ValueError) as exc:
        gap = _known_gap(exc)
        if gap is None:
            raise
        COUNTS[("simulate(extreme scenario)", f"known gap: {gap}")] += 1
        event(f"known gap: {gap}")
        return
    outcome = "finished" if result.status == "ok" else f"run {result.status}"
    if result.status != "ok":
        assert result.message and "\n" not in result.message, result.message
    COUNTS[("simulate(extreme scenario)", outcome)] += 1
    event(outcome)


@settings(FAST, max_examples=60)
@given(extreme_scenarios())
def test_extreme_scenarios_run_or_are_refused(tmp_path_factory, tree):
    check_run(tree, tmp_path_factory.mktemp("r"))


@pytest.mark.slow
@settings(SLOW, max_examples=1000)
@given(extreme_scenarios())
def test_extreme_scenarios_slow(tmp_path_factory, tree):
    check_run(tree, tmp_path_factory.mktemp("r"))


# ----------------------------------------------------------------------------- known gaps
CHAIN = """
horizon = 0.5
[[subsystems]]
x0 = [{x0}, 0.0]
sensitivity = "{phi}"
psi = ["0", "0"]
[subsystems.controller]
{controller}
"""
DOMINATION = 'type = "domination"'
PROPOSED = """type = "proposed"
D = 2.0
b = [2.0, 1.0]
alpha = [{alpha}, 1.5]
kappa = 0.01
delta = 1.0
rho = 50.0
sigma = 1e-5
k = [0.0, 0.5]"""


def _run(tmp_path, text: str, *flags: str) -> int:
    path = tmp_path / "chain.toml"
    path.write_text(text)
    return cli(["run", str(path), "--out", str(tmp_path / "out"), "--no-plots", *flags])


def test_gain_rule_failure_is_one_line(tmp_path, capsys):
    """No L on the rule's grid stabilises x(0) = 1e300: ``run`` says so in one line, exit 3."""
    assert _run(tmp_path, CHAIN.format(x0="1e300", phi="1", controller=DOMINATION)) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "give L explicitly" in err[0], err


def test_phi_overflow_mid_run_is_a_failed_run(tmp_path, capsys):
    """phi overflowing mid-run ends the run as 'nonfinite' (exit 3), continuous or sampled."""
    text = CHAIN.format(x0="0.5", phi="exp(exp(1000*t))", controller=DOMINATION + "\nL = 2.0")
    assert _run(tmp_path, text) == 3
    assert _run(tmp_path, text, "--sample-period", "0.01") == 3


def test_nonfinite_initial_state_names_the_field(tmp_path, capsys):
    """A controller state that overflows at t = 0 (alpha_1 = 1e300, x(0) = 1e10): one line,
    exit 2, naming the subsystem's controller and the state."""
    text = CHAIN.format(x0="1e10", phi="1", controller=PROPOSED.format(alpha="1e300"))
    assert _run(tmp_path, text) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert ": subsystems[1].controller: nubar1_2(0) = " in err, err
    assert "the initial state is not finite" in err, err


def test_a_fault_time_beyond_the_float_range_is_one_line(tmp_path, capsys):
    """An integer literal too large for a float in a fault field: one line, exit 2."""
    text = CHAIN.format(x0="0.5", phi="1", controller=DOMINATION + "\nL = 2.0")
    text += (
        '[subsystems.fault]\ntype = "dropout"\ntime = 1'
        + "0" * 400
        + "\nperiod = 2\nduration = 0.5\n"
    )
    assert _run(tmp_path, text) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "subsystems[1].fault.time" in err, err
    assert "is too large" in err, err
