"""The tutorial notebook runs end to end (examples/tutorial.ipynb), so it cannot rot.

Set ``RESILIENT_DSC_SAVE_NOTEBOOK=1`` to write the executed notebook (with its outputs and
figures) back to examples/tutorial.ipynb; the docs render those stored outputs.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOK = Path(__file__).resolve().parent.parent / "examples" / "tutorial.ipynb"


def _execute() -> nbformat.NotebookNode:
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # kernel "python3" runs as sys.executable (jupyter_client replaces a "python" argv[0]
    # with the interpreter running the tests: the project's venv)
    client = nbclient.NotebookClient(
        nb,
        timeout=300,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOK.parent)}},
    )
    client.execute()
    return nb


def test_tutorial_notebook_executes():
    nb = _execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "integration reached the horizon" in text
    assert "domination L: 3" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 3, "the three figures of the tutorial"
    if os.environ.get("RESILIENT_DSC_SAVE_NOTEBOOK") == "1":
        for cell in nb.cells:
            cell.get("metadata", {}).pop("execution", None)
        nbformat.write(nb, NOTEBOOK)
