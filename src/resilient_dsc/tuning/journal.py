"""The study's journal file: Optuna's ``JournalFileBackend``, synced to disk per trial.

Optuna's backend ``fsync``s the file after every record, and a trial writes about a dozen
(its creation, one per parameter, the user attributes, the constraints, its final state):
on a shared machine whose disk is busy those waits took longer than the search's Python
work (16 s of a loaded 127 s ``tune``, 1.3 s of it CPU). Here every record is still
written and flushed to the operating system at once, under Optuna's own file lock, so a
*killed driver* loses nothing (the resume contract of :mod:`.study`); only records that end
something — a trial's state (the tell, a requeue), study attributes, a new or deleted
study — are followed by an ``fsync``, which carries the records before them to the disk as
well. An operating-system crash may therefore lose the parameters and attributes of trials
still running, exactly the trials a resume re-asks anyway.
"""

from __future__ import annotations

import json
import os
from functools import cache


@cache
def backend_class():
    """The backend class (built on first use: Optuna is imported lazily)."""
    from optuna.storages.journal import JournalFileBackend, JournalFileSymlinkLock
    from optuna.storages.journal._storage import JournalOperation as Op

    deferred = {
        int(Op.CREATE_TRIAL),
        int(Op.SET_TRIAL_PARAM),
        int(Op.SET_TRIAL_INTERMEDIATE_VALUE),
        int(Op.SET_TRIAL_USER_ATTR),
        int(Op.SET_TRIAL_SYSTEM_ATTR),
    }

    class TrialSyncedFile(JournalFileBackend):
        """Appends like ``JournalFileBackend``; ``fsync`` only after a closing record."""

        def __init__(self, file_path: str) -> None:
            self._guard = JournalFileSymlinkLock(file_path)
            super().__init__(file_path, lock_obj=self._guard)
            self._path = file_path
            self.syncs = 0  #: fsyncs so far (tests, measurements)

        def append_logs(self, logs: list[dict]) -> None:
            text = "\n".join(json.dumps(log, separators=(",", ":")) for log in logs) + "\n"
            self._guard.acquire()
            try:
                with open(self._path, "ab") as f:
                    f.write(text.encode("utf-8"))
                    f.flush()
                    if any(log.get("op_code") not in deferred for log in logs):
                        os.fsync(f.fileno())
                        self.syncs += 1
            finally:
                self._guard.release()

    return TrialSyncedFile


def journal_backend(path: str):
    """A backend for ``optuna.storages.JournalStorage`` on the journal file ``path``."""
    return backend_class()(path)
