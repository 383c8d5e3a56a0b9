"""A tune folder opens in Optuna's own dashboard (docs/tuning.md, "Watching a study live").

The journal that ``tune`` writes (``DIR/study.journal``, Optuna's ``JournalStorage`` format) is
loaded by optuna-dashboard's storage loader, as its command line loads it, and its JSON API is
asked for the study and its trials in-process (the WSGI application, no server, no socket).
"""

from __future__ import annotations

import io
import json
from wsgiref.util import setup_testing_defaults

import pytest

from resilient_dsc.tuning import study as st
from resilient_dsc.tuning import tune

from .helpers import write_spec

pytest.importorskip("optuna")
pytest.importorskip("optuna_dashboard")


def _get(app, path: str) -> dict:
    """One GET request to a WSGI application; its JSON body."""
    environ: dict = {"PATH_INFO": path, "REQUEST_METHOD": "GET", "wsgi.input": io.BytesIO()}
    setup_testing_defaults(environ)
    status: list[str] = []
    body = b"".join(app(environ, lambda s, headers, exc_info=None: status.append(s)))
    assert status and status[0].startswith("200"), (path, status, body[:300])
    return json.loads(body)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A finished tiny study (4 trials), as ``resilient-dsc tune`` leaves it."""
    base = tmp_path_factory.mktemp("dash")
    tune(write_spec(base), out=base / "out", progress=False, plots=False, validate=False)
    return base / "out"


def test_the_dashboards_storage_loader_opens_the_journal(folder):
    import optuna
    from optuna_dashboard._storage_url import get_storage  # what its command line calls

    journal = folder / st.JOURNAL
    for storage_class in ("JournalFileStorage", None):  # --storage-class given, or guessed
        storage = get_storage(str(journal), storage_class=storage_class)
        summaries = optuna.get_all_study_summaries(storage)
        assert [s.study_name for s in summaries] == ["tiny"]
        assert summaries[0].n_trials == 4


def test_the_dashboard_app_lists_the_study_and_its_trials(folder):
    from optuna_dashboard import wsgi

    app = wsgi(str(folder / st.JOURNAL))
    studies = _get(app, "/api/studies")["study_summaries"]
    assert [s["study_name"] for s in studies] == ["tiny"]
    detail = _get(app, f"/api/studies/{studies[0]['study_id']}")
    assert len(detail["trials"]) == 4
    assert all(t["state"] == "Complete" for t in detail["trials"])
    names = {p["name"] for t in detail["trials"] for p in t["params"]}
    assert names == {"D", "rho"}  # the [free] gains of the spec
