"""``resilient-dsc sweep``: bad specs exit 2 before any cluster exists."""

from __future__ import annotations

import pytest

from resilient_dsc.cli import main
from resilient_dsc.sweeps import api

from .helpers import write_spec


@pytest.fixture
def no_cluster(monkeypatch):
    """Make any attempt to start or reach a cluster fail the test loudly."""
    calls = []

    def refuse(*args, **kwargs):
        calls.append(args)
        raise AssertionError("a cluster was started for a bad spec")

    monkeypatch.setattr(api, "open_client", refuse)
    return calls


@pytest.mark.parametrize(
    ("extra", "text", "message"),
    [
        ("", "[grid]\nphi_wobble = {values = [1.0]}\n", "grid.phi_wobble: unknown axis"),
        (
            "",
            "[grid]\nphi_amplitude = {values = [0.5, 1.0]}\nphi_frequency = 1.0\n",
            "grid.phi_amplitude[2]: phi amplitude must be in [0, 1), got 1.0",
        ),
        (
            "",
            "[grid]\nphi_amplitude = {start = 0.0, stop = -1.0, num = 5}\nphi_frequency = 1.0\n",
            "grid.phi_amplitude: needs start < stop",
        ),
    ],
)
def test_bad_spec_exits_2_without_a_cluster(tmp_path, capsys, no_cluster, extra, text, message):
    spec = tmp_path / "bad.toml"
    spec.write_text('scenario = "example2"\nstable_bound = 0.05\n' + extra + text)
    out = tmp_path / "out"
    rc = main(["sweep", str(spec), "--out", str(out), "--scheduler", "tcp://127.0.0.1:1"])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"error: {spec}: {message}" in err
    assert no_cluster == [] and not out.exists()
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    assert no_cluster == [] and not out.exists()


def test_unknown_scenario_and_bad_scheduler_exit_2(tmp_path, capsys, no_cluster):
    spec = write_spec(tmp_path, text="scenario = 'example9'\nstable_bound = 0.1\n{extra}")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    assert "not a shipped scenario" in capsys.readouterr().err
    good = write_spec(tmp_path, name="good.toml")
    assert main(["sweep", str(good), "--out", str(tmp_path / "o"), "--scheduler", "8786"]) == 2
    assert "--scheduler: expected an address like tcp://host:port" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # argparse usage error
        main(["sweep", str(good), "--out", str(tmp_path / "o"), "--workers", "0"])
    assert exc.value.code == 2
    assert no_cluster == []


def test_resuming_into_a_folder_of_another_sweep_is_refused(tmp_path, capsys, no_cluster):
    from resilient_dsc.sweeps import store

    out = tmp_path / "o"
    store.write_meta(out, {"fingerprint": "0123456789abcdef", "backend": "reference"})
    spec = write_spec(tmp_path)
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    assert "come from a different sweep" in capsys.readouterr().err
    assert no_cluster == []
