"""``sweep --retry-failed``: exactly the failed rows rerun, replaced atomically, rest untouched."""

from __future__ import annotations

import json

import pyarrow.parquet as pq
import pytest

from resilient_dsc.cli import main as cli_main
from resilient_dsc.errors import InputError
from resilient_dsc.sweeps import store, sweep
from resilient_dsc.sweeps.execute import local_cluster

pytest.importorskip("distributed")
pytest.importorskip("numba")

SPEC = """\
scenario = "example2"
controllers = ["proposed", "nonadaptive", "domination"]
horizon = 2.0
output_step = 0.05
stable_bound = 1.0
backend = "compiled"
rtol = 1e-7
method = "DOP853"
atol = 1e-9
batch_size = 4
{budget}
[grid]
phi_amplitude = {{values = [0.0, 0.6]}}
phi_frequency = {{values = [1.0, 8.0]}}
"""
# 4 runs x 3 controllers; max_nfev = 600: domination (~260 calls) finishes, the proposed and
# nonadaptive runs (800-1700 calls) fail


@pytest.fixture(scope="module")
def client():
    with local_cluster(1) as c:
        yield c


def by_key(table):
    return {(r["run_id"], r["controller"]): r for r in table.to_pylist()}


def test_retry_failed_reruns_exactly_the_failed_rows(tmp_path, client, capsys):
    tight = tmp_path / "tight.toml"
    tight.write_text(SPEC.format(budget="max_nfev = 600"))
    roomy = tmp_path / "roomy.toml"
    roomy.write_text(SPEC.format(budget="max_nfev = 100000"))
    out = tmp_path / "o"
    first = by_key(sweep(tight, out=out, client=client, plots=False))
    failed = {k for k, r in first.items() if r["status"] == "failed"}
    kept = {k: r for k, r in first.items() if k not in failed}
    assert {c for _, c in failed} == {"proposed", "nonadaptive"} and len(failed) == 8
    assert all("max_nfev = 600" in first[k]["message"] for k in failed)
    assert {c for _, c in kept} == {"domination"}
    capsys.readouterr()

    # a plain rerun does not retry; a changed budget without --retry-failed is refused
    again = sweep(tight, out=out, client=client, plots=False)
    assert "all 12 simulations already done" in capsys.readouterr().err
    assert by_key(again) == first
    with pytest.raises(InputError, match=r"max_nfev 600 -> 100000\): add --retry-failed"):
        sweep(roomy, out=out, client=client, plots=False)

    retried = by_key(sweep(roomy, out=out, client=client, plots=False, retry_failed=True))
    err = capsys.readouterr().err
    assert "12/12 simulations (4 already done) failed 0" in err
    assert retried.keys() == first.keys()
    for k in failed:
        assert retried[k]["status"] in ("stable", "unstable") and retried[k]["message"] == ""
    for k, row in kept.items():
        assert retried[k] == row  # every column, wall_s included: not rerun
    # the replaced rows are gone from disk too: each key once
    assert sum(pq.read_metadata(p).num_rows for p in store.part_files(out)) == 12
    meta = json.loads((out / store.META).read_text())
    session = meta["sessions"][-1]
    assert session["retry_failed"] is True and session["todo_rows"] == 8
    assert session["run_settings_changed"] == {"max_nfev": [600, 100000]}
    assert session["replaced_rows"] == 8
    assert meta["run_settings"]["max_nfev"] == 100000

    # the retried rows are what a fresh sweep with the larger budget gives
    fresh = by_key(sweep(roomy, out=tmp_path / "fresh", client=client, plots=False))
    for k in failed:
        for m in ("status", "ultimate_bound", "iae_x1", "max_abs_u", "final_Pihat_max"):
            assert retried[k][m] == fresh[k][m], m

    # nothing failed any more: --retry-failed does nothing; the new spec resumes plainly
    rc = cli_main(["sweep", str(roomy), "--out", str(out), "--retry-failed", "--no-plots"])
    assert rc == 0 and "no failed simulations to retry" in capsys.readouterr().err
    assert by_key(sweep(roomy, out=out, client=client, plots=False)) == retried
    # the old spec is now the changed one
    with pytest.raises(InputError, match="add --retry-failed"):
        sweep(tight, out=out, client=client, plots=False)


def test_retry_keeps_missing_rows_missing_and_never_changes_what_a_row_means(
    tmp_path, client, capsys
):
    tight = tmp_path / "tight.toml"
    tight.write_text(SPEC.format(budget="max_nfev = 600"))
    out = tmp_path / "o"
    sweep(tight, out=out, client=client, plots=False, progress=False)
    parts = store.part_files(out)
    lost = pq.read_metadata(parts[0]).num_rows
    parts[0].unlink()  # as if the driver died before writing it
    table = sweep(tight, out=out, client=client, plots=False, retry_failed=True)
    err = capsys.readouterr().err
    assert f"{lost} simulations of this spec are not in" in err
    assert table.num_rows == 12 - lost
    # another stable bound changes the meaning of every row: refused even with --retry-failed
    other = tmp_path / "other.toml"
    other.write_text(
        SPEC.format(budget="max_nfev = 600").replace("stable_bound = 1.0", "stable_bound = 0.5")
    )
    with pytest.raises(InputError, match="use another --out folder"):
        sweep(other, out=out, client=client, plots=False, retry_failed=True)
