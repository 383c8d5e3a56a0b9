"""A tiny study on a real local Dask cluster: SIGKILL the driver mid-study, rerun the same
command, and nothing finished is lost or repeated (the same trials as an uninterrupted run)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from resilient_dsc.tuning import study as st
from resilient_dsc.tuning import tune

from .helpers import write_spec

pytest.importorskip("distributed")
pytest.importorskip("optuna")


def _trials(out: Path):
    import optuna

    try:
        s = optuna.load_study(study_name="tiny", storage=st.storage(out))
    except (KeyError, ValueError, OSError):  # not created yet / a record being written
        return []
    return s.get_trials(deepcopy=False)


def _complete(trials):
    from optuna.trial import TrialState

    return [tuple(sorted(t.params.items())) for t in trials if t.state == TrialState.COMPLETE]


@pytest.mark.slow
def test_sigkill_mid_study_then_the_same_command_resumes(tmp_path):
    from optuna.trial import TrialState

    # slow enough rounds (tight tolerance) that the driver is caught with a round in flight
    spec = write_spec(tmp_path, trials=16, batch=2, samples=8, rtol=1e-9)
    out = tmp_path / "out"
    cmd = [
        sys.executable, "-m", "resilient_dsc", "tune", str(spec), "--out", str(out),
        "--workers", "2", "--quiet", "--no-plots",
    ]  # fmt: skip
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    # its own session: the kill reaches the driver and the cluster it started, nothing else
    proc = subprocess.Popen(
        cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    killed_with_running = None
    try:
        deadline = time.monotonic() + 600  # the workers may first compile the kernel
        while time.monotonic() < deadline and proc.poll() is None:
            trials = _trials(out)
            done = len(_complete(trials))
            running = sum(t.state == TrialState.RUNNING for t in trials)
            if done >= 4 and running:
                os.killpg(proc.pid, signal.SIGKILL)
                killed_with_running = (done, running)
                break
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    assert killed_with_running is not None, proc.stderr.read().decode()[-2000:]
    assert proc.returncode == -signal.SIGKILL
    before = _trials(out)
    kept = _complete(before)
    assert len(kept) >= 4 and any(t.state == TrialState.RUNNING for t in before)

    # the same command again (through the API, on a real local cluster)
    res = tune(spec, out=out, workers=2, progress=False, plots=False, validate=False)
    after = _trials(out)
    resumed = _complete(after)
    assert res.trials == 16 and len(resumed) == 16
    assert resumed[: len(kept)] == kept  # nothing finished is lost or changed
    assert len(set(resumed)) == 16  # ... or repeated
    interrupted = [t for t in after if t.state == TrialState.FAIL]
    assert interrupted and all(t.user_attrs.get("interrupted") for t in interrupted)
    assert {tuple(sorted(t.params.items())) for t in interrupted} <= set(resumed)
    assert not [t for t in after if t.state in (TrialState.RUNNING, TrialState.WAITING)]

    # an uninterrupted run of the same spec (in-process) asks exactly the same trials
    ref = tmp_path / "ref"
    tune(spec, out=ref, progress=False, plots=False, validate=False)
    assert sorted(_complete(_trials(ref))) == sorted(resumed)
    assert _complete(_trials(ref))[: len(kept)] == kept
