"""Sphinx configuration of the resilient-dsc documentation (MyST pages, furo theme).

Build: ``make docs`` (``sphinx-build -W --keep-going -b html docs docs/_build/html``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

import resilient_dsc  # noqa: E402

project = "resilient-dsc"
author = "resilient-dsc contributors"
copyright = "2026, resilient-dsc contributors"
release = resilient_dsc.__version__
version = release

extensions = [
    "myst_nb",  # MyST Markdown pages and the tutorial notebook
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]


def _kpsewhich(name: str) -> bool:
    """Whether LaTeX finds the file ``name``."""
    found = subprocess.run(["kpsewhich", name], capture_output=True, text=True, check=False)
    return bool(found.stdout.strip())


# Equations render offline as PNG when LaTeX and dvipng are installed; otherwise MathJax
# (which needs network access in the reader's browser). The TeX source is the same.
if shutil.which("latex") and shutil.which("dvipng"):
    extensions.append("sphinx.ext.imgmath")
    imgmath_image_format = "png"
    imgmath_font_size = 12
    imgmath_dvipng_args = ["-gamma", "1.5", "-D", "120", "-bg", "Transparent"]
    # with preview.sty (Debian: preview-latex-style) inline math sits on the text baseline
    imgmath_use_preview = _kpsewhich("preview.sty")
    # texlive-latex-base and -recommended suffice: _tex/ holds a stand-in for anyfontsize
    # (texlive-latex-extra), used only when the real package is not installed
    if not _kpsewhich("anyfontsize.sty"):
        os.environ["TEXINPUTS"] = f"{Path(__file__).resolve().parent / '_tex'}:" + os.environ.get(
            "TEXINPUTS", ""
        )
else:
    extensions.append("sphinx.ext.mathjax")

source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "_tex", "img/*.md", "**.ipynb_checkpoints"]
root_doc = "index"

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

# The tutorial is executed by the test suite (tests/test_notebook.py), which stores its
# outputs in the notebook; the docs build only renders them.
nb_execution_mode = "off"

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "undoc-members": True}
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_use_ivar = True  # "Attributes" as fields: no duplicate of a documented dataclass field

html_theme = "furo"
html_title = f"resilient-dsc {release}"
html_static_path: list[str] = []

suppress_warnings = ["myst.header"]


def _require_docstring(app, what, name, obj, options, lines):
    """Fail the build (with -W) when a documented public function or class has no docstring."""
    if what in {"function", "class", "method"} and not any(line.strip() for line in lines):
        short = name.rsplit(".", 1)[-1]
        if not short.startswith("_"):
            from sphinx.util import logging

            logging.getLogger(__name__).warning(
                "no docstring: %s", name, type="autodoc", subtype="docstring"
            )


_CODE = re.compile(r"(``.+?``|`[^`]+`)")


def _escape_bars(app, what, name, obj, options, lines):
    """Docstrings write absolute values as ``|x|``; outside code, reST would read a substitution."""
    for k, line in enumerate(lines):
        if "|" in line and not line.lstrip().startswith(("|", "+-", "+=")):
            parts = _CODE.split(line)
            lines[k] = "".join(
                p if j % 2 else re.sub(r"(?<!\\)\|", r"\\|", p) for j, p in enumerate(parts)
            )


def setup(app):
    app.connect("autodoc-process-docstring", _require_docstring)
    app.connect("autodoc-process-docstring", _escape_bars)
