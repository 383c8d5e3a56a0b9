"""Incremental, atomic Parquet results: ``DIR/results.parquet/part-NNNNNN.parquet``.

The driver writes each finished task's rows as one new part file: first to a hidden
``.part-NNNNNN.parquet.tmp`` (ignored by readers and by ``pyarrow.dataset``), flushed to
disk, then renamed with :func:`os.replace` — so a reader only ever sees complete parts.
Resume reads the parts and skips every (run_id, controller) already present; on read,
duplicates (impossible by construction) are dropped defensively, first part wins.

Retrying failed rows (``sweep --retry-failed``) writes the new rows as parts of a higher
*generation* (``generation`` in the part's Parquet metadata, absent = 0): on read the row of
the highest generation wins, so each retried row switches from its old ``failed`` row to its
new one at the atomic rename of its part. :func:`drop_superseded` then rewrites each older
part that still holds a replaced row without it (again temporary name, then rename); a
driver killed in between leaves both rows on disk and the newer one is read.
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


def results_schema(axis_columns, metrics=METRICS) -> pa.Schema:
    """Column types of the results table (one row per run and controller); ``metrics``: the
    metric columns (:attr:`~resilient_dsc.sweeps.run.RunSettings.columns`)."""
    fields = [
        pa.field("run_id", pa.string(), nullable=False),
        pa.field("controller", pa.string(), nullable=False),
        pa.field("sample", pa.int64()),
        *[pa.field(c, pa.float64()) for c in axis_columns],
        pa.field("status", pa.string(), nullable=False),
        pa.field("message", pa.string()),
        *[pa.field(m, pa.float64()) for m in metrics],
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


GENERATION = "generation"  #: Parquet metadata key of a part's generation (absent: 0)


class PartWriter:
    """Writes rows as numbered part files, atomically; numbering continues on resume.

    ``generation`` > 0 marks the parts of a ``--retry-failed`` session: their rows replace
    the rows of the same (run_id, controller) in lower generations.
    """

    def __init__(
        self,
        out: Path,
        schema: pa.Schema,
        metadata: dict[str, str] | None = None,
        generation: int = 0,
    ):
        self.dir = Path(out) / RESULTS
        self.dir.mkdir(parents=True, exist_ok=True)
        for stale in self.dir.glob(".part-*.tmp"):  # left by a killed driver: never data
            stale.unlink(missing_ok=True)
        existing = [int(m.group(1)) for p in self.dir.iterdir() if (m := _PART.match(p.name))]
        self.next = max(existing, default=0) + 1
        meta = dict(metadata or {})
        if generation:
            meta[GENERATION] = str(int(generation))
        self.schema = schema.with_metadata(meta)

    def write(self, rows: list[dict[str, Any]]) -> Path | None:
        """Write ``rows`` as the next part file; returns its path (None for no rows)."""
        if not rows:
            return None
        table = pa.Table.from_pylist(rows, schema=self.schema)
        name = f"part-{self.next:06d}.parquet"
        write_atomic(table, self.dir / name)
        self.next += 1
        return self.dir / name


def write_atomic(table: pa.Table, path: Path) -> None:
    """Write ``table`` to ``path``: hidden temporary file, flush, fsync, ``os.replace``."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as fh:
        pq.write_table(table, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def generation_of(path: Path) -> int:
    """The generation of a part file (0 unless written by a ``--retry-failed`` session)."""
    meta = pq.read_schema(path).metadata or {}
    try:
        return int(meta.get(GENERATION.encode(), b"0"))
    except ValueError:
        return 0


def max_generation(out: Path) -> int:
    return max((generation_of(p) for p in part_files(out)), default=0)


def read_results(out: Path, schema: pa.Schema | None = None) -> pa.Table | None:
    """Every complete part of ``out``, deduplicated on (run_id, controller); None if none.

    Of rows with the same key the one of the highest generation wins, then the first part.
    """
    files = part_files(out)
    if not files:
        return None
    tables = [pq.read_table(f, schema=schema) for f in files]
    gens = [generation_of(f) for f in files]
    table = pa.concat_tables(tables)
    if any(gens):
        return newest(
            table, [g for g, t in zip(gens, tables, strict=True) for _ in range(t.num_rows)]
        )
    return dedupe(table)


def newest(table: pa.Table, generations: list[int]) -> pa.Table:
    """Per (run_id, controller) the row of the highest generation (first of equals), in order."""
    best: dict[tuple[str, str], int] = {}
    keys = zip(table["run_id"].to_pylist(), table["controller"].to_pylist(), strict=True)
    for i, key in enumerate(keys):
        j = best.get(key)
        if j is None or generations[i] > generations[j]:
            best[key] = i
    return table.take(pa.array(sorted(best.values()), pa.int64()))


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


def drop_superseded(out: Path, schema: pa.Schema | None = None) -> int:
    """Rewrite older parts without the rows a higher generation replaced; rows dropped.

    Each part is rewritten atomically (or deleted when nothing is left in it); the rows read
    by :func:`read_results` are the same before, during and after.
    """
    files = part_files(out)
    gens = {f: generation_of(f) for f in files}
    if not any(gens.values()):
        return 0
    newest_gen: dict[tuple[str, str], int] = {}
    tables = {}
    for f in files:
        t = pq.read_table(f, schema=schema)
        tables[f] = t
        for key in zip(t["run_id"].to_pylist(), t["controller"].to_pylist(), strict=True):
            newest_gen[key] = max(newest_gen.get(key, 0), gens[f])
    dropped = 0
    for f in files:
        t = tables[f]
        keys = zip(t["run_id"].to_pylist(), t["controller"].to_pylist(), strict=True)
        keep = [i for i, key in enumerate(keys) if newest_gen[key] <= gens[f]]
        if len(keep) == t.num_rows:
            continue
        dropped += t.num_rows - len(keep)
        if keep:
            meta = pq.read_schema(f).metadata
            write_atomic(t.take(pa.array(keep, pa.int64())).replace_schema_metadata(meta), f)
        else:
            f.unlink()
    return dropped
