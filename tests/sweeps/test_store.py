"""Part files: atomic, numbered, deduplicated on read; temporary files are never data."""

from __future__ import annotations

import pyarrow.parquet as pq

from resilient_dsc.sweeps import store


def rows(ids, controller="proposed", ub=0.01):
    return [
        {
            "run_id": r,
            "controller": controller,
            "sample": 0,
            "phi_amplitude": 0.1,
            "status": "stable",
            "message": "",
            "ultimate_bound": ub,
            "settling_time": None,
            "max_abs_u": 1.0,
            "iae_x1": 0.5,
            "final_Pihat_max": None,
            "wall_s": 0.1,
        }
        for r in ids
    ]


def test_parts_are_numbered_and_continue_on_resume(tmp_path):
    schema = store.results_schema(["phi_amplitude"])
    w = store.PartWriter(tmp_path, schema)
    p1 = w.write(rows(["a", "b"]))
    p2 = w.write(rows(["c"]))
    assert w.write([]) is None
    assert [p.name for p in store.part_files(tmp_path)] == [
        "part-000001.parquet",
        "part-000002.parquet",
    ]
    assert p1.name == "part-000001.parquet" and p2.name == "part-000002.parquet"
    w2 = store.PartWriter(tmp_path, schema)
    assert w2.write(rows(["d"])).name == "part-000003.parquet"
    t = store.read_results(tmp_path, schema)
    assert t["run_id"].to_pylist() == ["a", "b", "c", "d"]
    assert t.schema.field("settling_time").type == "double"
    # the folder is a Parquet dataset readable by pyarrow as a whole
    assert pq.read_table(tmp_path / store.RESULTS).num_rows == 4


def test_temporary_and_foreign_files_are_ignored_and_stale_tmp_removed(tmp_path):
    schema = store.results_schema(["phi_amplitude"])
    w = store.PartWriter(tmp_path, schema)
    w.write(rows(["a"]))
    half = tmp_path / store.RESULTS / ".part-000002.parquet.tmp"
    half.write_bytes(b"PAR1 half a file")
    assert store.read_results(tmp_path, schema).num_rows == 1
    assert pq.read_table(tmp_path / store.RESULTS).num_rows == 1  # dataset ignores '.' files
    store.PartWriter(tmp_path, schema)  # a new session cleans up the dead driver's temp file
    assert not half.exists()


def test_duplicates_are_dropped_first_part_wins(tmp_path):
    schema = store.results_schema(["phi_amplitude"])
    w = store.PartWriter(tmp_path, schema)
    w.write(rows(["a", "b"], ub=0.01))
    w.write(rows(["b"], ub=0.99) + rows(["b"], controller="domination", ub=0.5))
    t = store.read_results(tmp_path, schema)
    keys = list(zip(t["run_id"].to_pylist(), t["controller"].to_pylist(), strict=True))
    assert keys == [("a", "proposed"), ("b", "proposed"), ("b", "domination")]
    assert t["ultimate_bound"].to_pylist() == [0.01, 0.01, 0.5]
    assert store.done_keys(t) == set(keys)
    assert store.read_results(tmp_path / "empty", schema) is None


def test_a_higher_generation_replaces_rows_atomically_then_old_rows_are_dropped(tmp_path):
    schema = store.results_schema(["phi_amplitude"])
    w = store.PartWriter(tmp_path, schema)
    w.write(rows(["a", "b"], ub=0.01))
    failed = rows(["c"], ub=None)
    failed[0]["status"] = "failed"
    w.write(failed + rows(["d"]))
    assert store.max_generation(tmp_path) == 0
    retry = store.PartWriter(tmp_path, schema, generation=1)
    retry.write(rows(["c"], ub=0.02))
    assert store.max_generation(tmp_path) == 1
    # before the old row is dropped (a driver killed here): the new row is read
    t = store.read_results(tmp_path, schema)
    assert t["run_id"].to_pylist() == ["a", "b", "d", "c"]
    assert t["ultimate_bound"].to_pylist() == [0.01, 0.01, 0.01, 0.02]
    assert t["status"].to_pylist() == ["stable"] * 4
    assert sum(pq.read_metadata(p).num_rows for p in store.part_files(tmp_path)) == 5
    assert store.drop_superseded(tmp_path, schema) == 1
    assert store.drop_superseded(tmp_path, schema) == 0
    after = store.read_results(tmp_path, schema)
    assert sorted(after["run_id"].to_pylist()) == ["a", "b", "c", "d"]
    assert sum(pq.read_metadata(p).num_rows for p in store.part_files(tmp_path)) == 4
    # the rewritten part kept its metadata and generation; the dataset still reads as a whole
    assert [store.generation_of(p) for p in store.part_files(tmp_path)] == [0, 0, 1]
    assert pq.read_table(tmp_path / store.RESULTS).num_rows == 4
    # a part that loses every row is deleted
    w2 = store.PartWriter(tmp_path, schema, generation=2)
    w2.write(rows(["d"], ub=0.03))
    store.drop_superseded(tmp_path, schema)
    assert [p.name[5:11] for p in store.part_files(tmp_path)] == ["000001", "000003", "000004"]
    t = store.read_results(tmp_path, schema)
    assert dict(zip(t["run_id"].to_pylist(), t["ultimate_bound"].to_pylist(), strict=True)) == {
        "a": 0.01,
        "b": 0.01,
        "c": 0.02,
        "d": 0.03,
    }
