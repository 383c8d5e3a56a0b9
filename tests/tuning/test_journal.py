"""The study journal (tune/journal.py): Optuna's file format, one fsync per closing record."""

from __future__ import annotations

import os

import pytest

from resilient_dsc.tuning import study as st

optuna = pytest.importorskip("optuna")


def test_journal_is_optunas_format_synced_once_per_trial(tmp_path, monkeypatch):
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    st.quiet_optuna()
    store = st.storage(tmp_path)
    study = optuna.create_study(
        storage=store, study_name="j", sampler=optuna.samplers.RandomSampler(0)
    )
    after_create = len(synced)
    assert after_create >= 1  # a new study is on disk at once
    dists = {
        "a": optuna.distributions.FloatDistribution(0.0, 1.0),
        "b": optuna.distributions.FloatDistribution(1.0, 2.0),
    }
    for _ in range(3):
        t = study.ask(dists)
        t.set_user_attr("summary", {"runs": 2})
        t.set_constraint("stable", -1.0)
        study.tell(t, t.params["a"] + t.params["b"])
    # create, 2 params, 1 user attr, 1 constraint, state: 6 records, one fsync per trial
    assert len(synced) - after_create == 3
    lines = (tmp_path / st.JOURNAL).read_text().splitlines()
    assert len(lines) >= 1 + 3 * 6
    # Optuna's own backend reads the file back: the same trials, values and attributes
    plain = optuna.load_study(
        study_name="j", storage=JournalStorage(JournalFileBackend(str(tmp_path / st.JOURNAL)))
    )
    ours = study.get_trials(deepcopy=False)
    theirs = plain.get_trials(deepcopy=False)
    assert [(t.params, t.values, t.user_attrs, t.state) for t in theirs] == [
        (t.params, t.values, t.user_attrs, t.state) for t in ours
    ]
    assert not (tmp_path / (st.JOURNAL + ".lock")).exists()  # the lock is released
