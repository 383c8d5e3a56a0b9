"""``resilient-dsc check``: JSON shape, table words, exit codes, --suggest."""

import json

import pytest

from resilient_dsc.cli import main
from resilient_dsc.scenarios import load_scenario

from ._hand import hand_subsystem


def _run(capsys, *argv):
    code = main(["check", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_json_shape(capsys):
    code, out, _ = _run(
        capsys, "example2", "--json", "--u-max", "20", "--samples", "64", "--starts", "1"
    )
    assert code == 0
    d = json.loads(out)
    assert d["scenario"] == "example2" and len(d["subsystems"]) == 3
    s = d["subsystems"][0]
    for key in (
        "index",
        "order",
        "hurwitz",
        "observer_poles",
        "P_s_norm",
        "B_s_norm",
        "omega1",
        "omega2",
        "D_min_theorem",
        "conditions",
        "k_given",
        "k_estimated",
        "a2_holds",
        "a2_counterexample",
        "phi_min",
        "phi_max",
        "dphi_max",
        "a3_holds",
    ):
        assert key in s, key
    assert s["index"] == 1 and s["order"] == 2 and s["hurwitz"] is True
    poles = [v for pole in s["observer_poles"] for v in pole]  # [[re, im], ...]
    assert poles == pytest.approx([-1.0, 0.0, -1.0, 0.0], abs=1e-6)
    c = s["conditions"][1]
    assert set(c) >= {"name", "holds", "value", "required", "margin"}
    assert c["name"] == "D > 4*omega1" and c["holds"] is False
    g = load_scenario("example2").subsystems[0].controller
    Pn, Bn, w1, w2, dmin = hand_subsystem(g.b, g.k, g.D, 3)
    assert (s["P_s_norm"], s["omega1"], s["omega2"], s["D_min_theorem"]) == pytest.approx(
        (Pn, w1, w2, dmin), rel=1e-6
    )
    assert s["a2_counterexample"] is None and s["a3_holds"] is True
    assert d["a2_box"]["u1"] == [-20.0, 20.0]


def test_table_plain_words_without_tty(capsys):
    code, out, err = _run(capsys, "example1", "--u-max", "10", "--samples", "32", "--starts", "1")
    assert code == 0
    assert "FAIL  D > 4*omega1" in out and "OK    alpha_1 > D + 1" in out
    assert "n/e" in out and "\033[" not in out
    assert "omega_1,1 (12) = 573.956" in out
    assert "subsystem 1" in err  # progress goes to stderr


def test_suggest_then_recheck_green(capsys, tmp_path):
    out_toml = tmp_path / "sug.toml"
    code, out, _ = _run(
        capsys,
        "example2",
        "--u-max",
        "20",
        "--samples",
        "64",
        "--starts",
        "1",
        "--suggest",
        str(out_toml),
        "--margin",
        "2",
    )
    assert code == 0 and out_toml.exists()
    assert "D* = alpha* = kappa* = 2" in out
    code, out, _ = _run(
        capsys, str(out_toml), "--json", "--u-max", "20", "--samples", "64", "--starts", "1"
    )
    d = json.loads(out)
    assert d["all_hold"] is True
    for s in d["subsystems"]:
        assert all(c["holds"] in (True, None) for c in s["conditions"])


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["no/such/file.toml"], "no such file"),
        (["example2", "--u-max", "1", "--box", "x9_1=-1:1"], "unknown variable"),
        (["example2", "--u-max", "1,2"], "--u-max: give 1 or N = 3 values"),
        (["example2", "--u-max", "1", "--box", "t=2:1"], "lo <= hi"),
        (["example2", "--u-max", "1", "--box", "x1_1=-1:nan"], "lo <= hi"),
    ],
)
def test_bad_input_exit_2(capsys, argv, msg):
    code, _, err = _run(capsys, *argv)
    assert code == 2
    assert msg in err


def test_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["check", "example2", "--samples", "0"])
    assert exc.value.code == 2


@pytest.mark.slow
def test_default_box_from_simulation(capsys):
    """Without --u-max the input range comes from one simulation of the scenario."""
    from resilient_dsc import simulate

    code, out, err = _run(capsys, "example2", "--json", "--samples", "64", "--starts", "1")
    assert code == 0 and "simulating" in err
    d = json.loads(out)
    r = simulate(load_scenario("example2"), backend="reference")
    for i in (1, 2, 3):
        umax = float(abs(r[f"u{i}"]).max())
        assert d["a2_box"][f"u{i}"] == pytest.approx([-umax, umax])
    assert "reference simulation" in d["a2_box_origin"]
