"""Incremental, atomic Parquet results: ``DIR/results.parquet/part-NNNNNN.parquet`` (issue 5).

The driver writes each finished task's rows as one new part file: first to a hidden
``.part-NNNNNN.parquet.tmp`` (ignored by readers and by ``pyarrow.dataset``), flushed to
disk, then renamed with :func:`os.replace` — so a reader only ever sees complete parts.
Resume reads the parts and skips every (run_id, controller) already present; on read,
duplicates (impossible by construction) are dropped defensively, first part wins.
``DIR/sweep.json`` records the spec's fingerprint, the backend, the domination L and the
time each session ran.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from .run import METRICS

RESULTS = "results.parquet"
META = "sweep.json"
_PART = re.compile(r"^part-(\d+)\.parquet$")


def results_schema(axis_columns) -> pa.Schema:
    """Column types of the results table (one row per run and controller)."""
    fields = [
        pa.field("run_id", pa.string(), nullable=False),
        pa.field("controller", pa.string(), nullable=False),
        pa.field("sample", pa.int64()),
        *[pa.field(c, pa.float64()) for c in axis_columns],
        pa.field("status", pa.string(), nullable=False),
        pa.field("message", pa.string()),
        *[pa.field(m, pa.float64()) for m in METRICS],
        pa.field("wall_s", pa.float64()),
    ]
    return pa.schema(fields)


def part_files(out: Path) -> list[Path]:
    """Complete part files in order of their number."""
    d = Path(out) / RESULTS
    if not d.is_dir():
        return []
    parts = [(int(m.group(1)), p) for p in d.iterdir() if (m := _PART.match(p.name))]
    return [p for _, p in sorted(parts)]


class PartWriter:
    """Writes rows as numbered part files, atomically; numbering continues on resume."""

    def __init__(self, out: Path, schema: pa.Schema, metadata: dict[str, str] | None = None):
        self.dir = Path(out) / RESULTS
        self.dir.mkdir(parents=True, exist_ok=True)
        for stale in self.dir.glob(".part-*.tmp"):  # left by a killed driver: never data
            stale.unlink(missing_ok=True)
        existing = [int(m.group(1)) for p in self.dir.iterdir() if (m := _PART.match(p.name))]
        self.next = max(existing, default=0) + 1
        self.schema = schema.with_metadata(metadata or {})

    def write(self, rows: list[dict[str, Any]]) -> Path | None:
        """Write ``rows`` as the next part file; returns its path (None for no rows)."""
        if not rows:
            return None
        table = pa.Table.from_pylist(rows, schema=self.schema)
        name = f"part-{self.next:06d}.parquet"
        tmp = self.dir / f".{name}.tmp"
        with open(tmp, "wb") as fh:
            pq.write_table(table, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.dir / name)
        self.next += 1
        return self.dir / name


def read_results(out: Path, schema: pa.Schema | None = None) -> pa.Table | None:
    """Every complete part of ``out``, deduplicated on (run_id, controller); None if none."""
    files = part_files(out)
    if not files:
        return None
    tables = [pq.read_table(f, schema=schema) for f in files]
    table = pa.concat_tables(tables)
    return dedupe(table)


def dedupe(table: pa.Table) -> pa.Table:
    """Keep the first row of each (run_id, controller)."""
    if table.num_rows == 0:
        return table
    idx = pa.array(range(table.num_rows), pa.int64())
    keyed = pa.table({"run_id": table["run_id"], "controller": table["controller"], "_i": idx})
    first = keyed.group_by(["run_id", "controller"], use_threads=False).aggregate([("_i", "min")])
    keep = pc.sort_indices(first["_i_min"])
    return table.take(pc.take(first["_i_min"], keep))


def done_keys(table: pa.Table | None) -> set[tuple[str, str]]:
    """(run_id, controller) pairs present in ``table``."""
    if table is None:
        return set()
    return set(zip(table["run_id"].to_pylist(), table["controller"].to_pylist(), strict=True))


def read_meta(out: Path) -> dict | None:
    path = Path(out) / META
    if not path.exists():
        return None
    return json.loads(path.read_text())


def write_meta(out: Path, meta: dict) -> None:
    """Write ``sweep.json`` atomically."""
    path = Path(out) / META
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{META}.tmp")
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    os.replace(tmp, path)
