"""Test-only wrapper: ``resilient-dsc run ARGS...`` whose CSV writer stalls mid-file.

``python _stalling_run.py SIGNAL_FILE STALL_ROW [--plain] -- run ARGS...`` runs the real
command line with the ``csv`` module of ``sim/result.py`` replaced by one whose writer, after
``STALL_ROW`` rows, flushes what it has written, creates ``SIGNAL_FILE`` (holding the name of
the file being written) and sleeps, so the test can SIGKILL the process at a known point
*inside* the write of ``trajectory.csv``. The product code is unchanged; this script only
swaps module attributes. ``--plain`` (the control experiment) also replaces the atomic writer
by a plain ``open``, to show that the test sees a torn file when writes are not atomic.
"""

from __future__ import annotations

import contextlib
import csv
import sys
import time
import types
from pathlib import Path

import resilient_dsc._atomic as atomic_module
import resilient_dsc.sim.result as result_module
from resilient_dsc.cli import main


def _stalling_csv(signal_file: Path, stall_row: int) -> types.ModuleType:
    class Writer:
        def __init__(self, fh, *args, **kwargs):
            self._fh, self._inner, self._rows = fh, csv.writer(fh, *args, **kwargs), 0

        def writerow(self, row):
            self._inner.writerow(row)
            self._rows += 1
            if self._rows == stall_row:
                self._fh.flush()  # the partial file is on disk, under whatever name it has
                signal_file.write_text(self._fh.name)
                time.sleep(600)

        def writerows(self, rows):
            for row in rows:
                self.writerow(row)

    fake = types.ModuleType("csv")
    fake.__dict__.update(csv.__dict__)
    fake.writer = Writer
    return fake


@contextlib.contextmanager
def _plain_open(path, mode="w", *, encoding="utf-8", newline=None):
    with open(path, mode, encoding=encoding, newline=newline) as fh:
        yield fh


if __name__ == "__main__":
    signal_file, stall_row, *rest = sys.argv[1:]
    if rest[0] == "--plain":
        atomic_module.atomic_write = _plain_open
        rest = rest[1:]
    sep, *args = rest
    assert sep == "--"
    result_module.csv = _stalling_csv(Path(signal_file), int(stall_row))
    sys.exit(main(args))
