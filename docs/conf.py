"""Sphinx configuration of the resilient-dsc documentation (MyST pages, furo theme).

Build: ``make docs`` (``sphinx-build -W --keep-going -b html docs docs/_build/html``).
"""

from __future__ import annotations

import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from subprocess import PIPE

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

import sphinxcontrib.katex  # noqa: E402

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


# Equations: KaTeX typesets every formula when the site is built (sphinxcontrib-katex with
# katex_prerender: one Node.js process per build, fed over a Unix socket), and the site carries
# KaTeX's stylesheet and fonts in _static/katex/, so a page opened from file:// on a machine
# with no network shows typeset equations and asks for nothing outside the site
# (tests/test_docs_offline.py loads the pages in headless Chromium and checks both).
# Measured on this repository (2-core machine), whole sphinx-build and the method page as a
# browser loads it (HTML, CSS, JS, fonts, figures):
#   KaTeX 0.19 prerendered (chosen)  6.4 s build, method page 0.89 MB (its HTML 0.64 MB,
#                                    39 kB gzipped), no script for the math, 0.33 MB of
#                                    KaTeX CSS and fonts in the site
#   MathJax 3.2 from npm, vendored   5.9 s build, 1.45 MB (1.16 MB of it tex-chtml.js),
#                                    typeset in the reader's browser, its es5/ folder is 20 MB
#   MathJax 4.1 from npm, vendored   8.9 s build, 1.76 MB, loads a speech worker; its font
#                                    path defaults to a CDN and must be redirected
# KaTeX wins: equations are in the HTML (no flash of raw TeX, nothing to run, readable with
# scripts disabled), a formula KaTeX cannot typeset stops the build instead of showing red
# text to a reader, and the least is shipped. No PyPI package keeps MathJax 3/4 or KaTeX's
# fonts current, so KaTeX comes from the npm registry, pinned in docs/package.json and
# docs/package-lock.json; `make docs` runs `npm ci --prefix docs` (Node.js 20 here).
_KATEX = Path(__file__).resolve().parent / "node_modules" / "katex" / "dist"
_STATIC = Path(__file__).resolve().parent / "_build" / "static-katex"

if not (_KATEX / "katex.min.js").is_file():
    raise RuntimeError(
        f"KaTeX is not installed in {_KATEX.parent.parent}: run `npm ci --prefix docs` "
        "(or `make docs`, which does)"
    )


def _stage_katex() -> None:
    """Copy KaTeX's stylesheet and WOFF2 fonts (all that browsers of today load) to _static."""
    fonts = _STATIC / "katex" / "fonts"
    fonts.mkdir(parents=True, exist_ok=True)
    shutil.copy2(_KATEX / "katex.min.css", fonts.parent)
    for font in (_KATEX / "fonts").glob("*.woff2"):
        shutil.copy2(font, fonts)


_stage_katex()
extensions.append("sphinxcontrib.katex")
katex_prerender = True
katex_js_path = str(_KATEX / "katex.min.js")  # the renderer of the same release as the CSS
katex_css_path = "katex/katex.min.css"
# a formula KaTeX cannot parse fails the build (the default would render it as red text)
sphinxcontrib.katex.KATEX_DEFAULT_OPTIONS["throwOnError"] = True
# a loaded 2-core CI machine can starve Node.js for seconds: the library's 5 s limits are too short
sphinxcontrib.katex.STARTUP_TIMEOUT = 60.0
sphinxcontrib.katex.RENDER_TIMEOUT = 60.0


def _start_katex_server(cls, rundir: Path, timeout: float):
    """sphinxcontrib-katex's server start, retrying the connection until Node.js listens.

    The library connects once, as soon as the socket file exists; Node.js creates the file when
    it binds, a moment before it listens, so on a loaded machine that one connect can be
    refused, which crashed the build and left the Node.js process running.
    """
    path = rundir / "katex.sock"
    process = subprocess.Popen(cls.build_command(socket=path), stdin=PIPE, stdout=PIPE, cwd=rundir)
    deadline = time.monotonic() + timeout
    while True:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.connect(str(path))
            return process, sock
        except (FileNotFoundError, ConnectionRefusedError):
            sock.close()
            if process.poll() is not None or time.monotonic() > deadline:
                process.kill()
                raise cls.timeout_error(timeout) from None
            time.sleep(0.01)


sphinxcontrib.katex.KaTeXServer.start_server_process = classmethod(_start_katex_server)

source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "node_modules", "img/*.md", "**.ipynb_checkpoints"]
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
html_static_path: list[str] = [str(_STATIC)]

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
