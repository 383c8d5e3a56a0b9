"""Sweeps on a real Dask LocalCluster (loopback): complete, resume, survive dead workers."""

from __future__ import annotations

import os
import signal
import threading
import time

import pyarrow.parquet as pq
import pytest

from resilient_dsc.cli import main as cli_main
from resilient_dsc.sweeps import store, sweep
from resilient_dsc.sweeps.execute import local_cluster
from resilient_dsc.sweeps.run import METRICS, run_task

from .helpers import wide, write_spec

pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def client():
    with local_cluster(2) as c:
        yield c


@pytest.fixture
def own_client():
    """A cluster of its own, for a test that kills its workers (the shared one stays whole)."""
    with local_cluster(2) as c:
        yield c


def keys(table):
    return list(zip(table["run_id"].to_pylist(), table["controller"].to_pylist(), strict=True))


def rows_on_disk(out):
    return sum(pq.read_metadata(p).num_rows for p in store.part_files(out))


def test_tiny_sweep_completes_resumes_and_is_bit_identical(tmp_path, client, capsys):
    spec = write_spec(tmp_path)
    out = tmp_path / "a"
    table = sweep(spec, out=out, client=client)
    err = capsys.readouterr().err
    assert "24/24 simulations (0 already done) failed 0" in err
    assert table.num_rows == 24 and len(set(keys(table))) == 24
    assert set(table["controller"].to_pylist()) == {"proposed", "nonadaptive", "domination"}
    assert set(table["status"].to_pylist()) <= {"stable", "unstable"}
    # x_i,1(0) is up to 1.5*0.8: nothing settles below 1.0 in 2 s except small x0 ... the
    # statuses agree with the bound column, whatever they are
    for s, ub in zip(table["status"].to_pylist(), table["ultimate_bound"].to_pylist(), strict=True):
        assert (s == "stable") == (ub < 1.0)
    pihat = dict(
        zip(table["controller"].to_pylist(), table["final_Pihat_max"].to_pylist(), strict=False)
    )
    assert pihat["domination"] is None and pihat["nonadaptive"] == 0.0  # Pihat = 0 kept
    assert pihat["proposed"] > 0
    for name in (
        "map_proposed.png",
        "map_nonadaptive.png",
        "map_domination.png",
        "boundary.png",
        "boundary.csv",
        "sweep.json",
    ):
        assert (out / name).stat().st_size > 0, name
    meta = store.read_meta(out)
    assert meta["backend"] == "reference" and meta["domination_L"] == 3.0
    n_parts = len(store.part_files(out))

    # rerun: nothing recomputed, the bar says so
    again = sweep(spec, out=out, client=client, plots=False)
    assert "all 24 simulations already done" in capsys.readouterr().err
    assert len(store.part_files(out)) == n_parts and again.equals(table)

    # lose one part: only its rows are redone, the bar counts the rest as already done
    lost = store.part_files(out)[1]
    n_lost = pq.read_metadata(lost).num_rows
    lost.unlink()
    redone = sweep(spec, out=out, client=client, plots=False)
    assert f"24/24 simulations ({24 - n_lost} already done)" in capsys.readouterr().err
    assert sorted(keys(redone)) == sorted(keys(table)) and rows_on_disk(out) == 24

    # same spec and seed, other batching, other folder: bit-identical metric columns
    other = sweep(
        write_spec(tmp_path, "batch_size = 1", name="b.toml"),
        out=tmp_path / "b",
        client=client,
        plots=False,
        progress=False,
    )
    assert keys(other) == keys(table)
    for col in (
        "run_id",
        "controller",
        "sample",
        "phi_amplitude",
        "phi_phase_2",
        "status",
        *METRICS,
    ):
        assert other[col].to_pylist() == table[col].to_pylist(), col


def test_cli_connects_to_a_running_scheduler(tmp_path, client, capsys):
    spec = write_spec(tmp_path)
    address = client.scheduler.address
    assert address.startswith("tcp://127.0.0.1:")
    rc = cli_main(
        ["sweep", str(spec), "--out", str(tmp_path / "o"), "--scheduler", address, "--no-plots"]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "24 rows in" in out and "runs/s" in out
    assert rows_on_disk(tmp_path / "o") == 24


def test_worker_killed_mid_task_is_survived(tmp_path, own_client):
    client = own_client
    spec = write_spec(tmp_path, text=wide(6))  # 12 runs, 36 one-simulation tasks
    out = tmp_path / "o"
    result = {}
    th = threading.Thread(
        target=lambda: result.setdefault(
            "t", sweep(spec, out=out, client=client, plots=False, progress=False)
        )
    )
    th.start()
    deadline = time.time() + 60
    while len(store.part_files(out)) < 3 and time.time() < deadline:
        time.sleep(0.02)
    pids = client.run(os.getpid)
    os.kill(next(iter(pids.values())), signal.SIGKILL)  # a worker mid-task
    th.join(120)
    assert not th.is_alive()
    table = result["t"]
    assert table.num_rows == 36 and len(set(keys(table))) == 36
    assert "failed" not in table["status"].to_pylist()
    assert rows_on_disk(out) == 36
    client.wait_for_workers(2, timeout=120)  # the nanny restarts the killed worker


def test_a_run_that_kills_its_worker_twice_is_recorded_failed(tmp_path, own_client):
    client = own_client
    spec = write_spec(tmp_path, "batch_size = 4")
    from resilient_dsc.sweeps import load_spec, make_plan

    bad = make_plan(load_spec(spec)).runs[3].run_id

    def crashing_task(ref, settings, units):
        if any(p.run_id == bad and c == "nonadaptive" for p, c in units):
            os._exit(1)  # the worker process dies, as a segfault would kill it
        return run_task(ref, settings, units)

    result = {}

    def target():
        result["t"] = sweep(
            spec,
            out=tmp_path / "o",
            client=client,
            plots=False,
            progress=False,
            task_fn=crashing_task,
        )

    th = threading.Thread(target=target)
    th.start()
    th.join(180)
    assert not th.is_alive(), "the sweep hung after worker deaths"
    table = result["t"]
    status = {
        k: (s, m)
        for k, s, m in zip(
            keys(table), table["status"].to_pylist(), table["message"].to_pylist(), strict=True
        )
    }
    assert len(status) == 24
    failed = {k for k, (s, _) in status.items() if s == "failed"}
    assert failed == {(bad, "nonadaptive")}
    assert "KilledWorker" in status[(bad, "nonadaptive")][1]


def live_members(pgid: int) -> list[int]:
    """Processes of group ``pgid`` that are not zombies (from /proc)."""
    alive = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                stat = fh.read()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[2]) == pgid and fields[0] != "Z":
            alive.append(int(entry))
    return alive


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc to watch the process group")
def test_driver_sigkill_then_rerun_gives_every_row_once(tmp_path, client, capsys):
    import subprocess
    import sys

    spec = write_spec(tmp_path, text=wide(6))  # 12 runs, 36 one-simulation tasks
    out = tmp_path / "o"
    log = open(tmp_path / "driver.err", "w")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "resilient_dsc",
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--workers",
            "2",
            "--no-plots",
        ],
        stdout=subprocess.DEVNULL,
        stderr=log,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 90
        while len(store.part_files(out)) < 3 and time.time() < deadline:
            assert proc.poll() is None, (tmp_path / "driver.err").read_text()
            time.sleep(0.02)
        assert len(store.part_files(out)) >= 3, "the driver wrote no parts in 90 s"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its LocalCluster workers
        proc.wait()
        log.close()
    deadline = time.time() + 30
    while live_members(proc.pid) and time.time() < deadline:
        time.sleep(0.1)
    assert not live_members(proc.pid), "worker processes survived the driver"
    before = rows_on_disk(out)
    assert 0 < before < 36

    table = sweep(spec, out=out, client=client, plots=False)
    err = capsys.readouterr().err
    assert f"36/36 simulations ({before} already done)" in err
    assert table.num_rows == 36 and len(set(keys(table))) == 36
    assert rows_on_disk(out) == 36  # nothing written twice
    assert len(store.read_meta(out)["sessions"]) == 2


def test_a_cluster_without_workers_stops_the_sweep_resumably(tmp_path, monkeypatch):
    from distributed import Client, LocalCluster

    from resilient_dsc.errors import SimulationError
    from resilient_dsc.sweeps import execute

    monkeypatch.setattr(execute, "WATCH_S", 0.2)
    monkeypatch.setattr(execute, "NO_WORKER_S", 0.5)
    with LocalCluster(n_workers=0, processes=False, dashboard_address=":0") as cluster:
        with Client(cluster) as empty:
            with pytest.raises(SimulationError, match="no worker for 0 s.*rerun the same"):
                sweep(
                    write_spec(tmp_path),
                    out=tmp_path / "o",
                    client=empty,
                    plots=False,
                    progress=False,
                )
    assert store.read_meta(tmp_path / "o")["sessions"][0].get("finished") is None
