"""The documentation: its code examples run, its pages stay inside the repository.

Every ```` ```pycon ```` block of ``docs/*.md`` and ``README.md`` is a doctest (one namespace
per page, run in page order), so an example that stops working fails the suite. The Sphinx
build itself (``make docs``, warnings as errors) is the slow test at the end.
"""

from __future__ import annotations

import doctest
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import resilient_dsc

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
README = ROOT / "README.md"
PAGES = sorted(p for p in DOCS.glob("*.md"))
_FENCE = re.compile(r"^```pycon[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)


def _pycon_blocks(path: Path) -> list[tuple[int, str]]:
    text = path.read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start()) + 2, m.group(1)) for m in _FENCE.finditer(text)]


def _with_examples() -> list[Path]:
    return [p for p in [README, *PAGES] if _pycon_blocks(p)]


@pytest.mark.parametrize("page", _with_examples(), ids=lambda p: p.name)
def test_code_examples_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # examples that write files write them here
    parser = doctest.DocTestParser()
    runner = doctest.DocTestRunner(
        optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False
    )
    globs: dict = {"__name__": "__docs__"}
    for line, block in _pycon_blocks(page):
        test = parser.get_doctest(block, globs, f"{page.name}:{line}", str(page), line)
        runner.run(test, out=sys.stdout.write, clear_globs=False)
        globs.update(test.globs)  # DocTest works on a copy; later blocks see earlier names
    result = runner.summarize(verbose=False)
    assert result.attempted > 0
    assert result.failed == 0, f"{result.failed} example(s) of {page.name} failed (see stdout)"


def test_api_page_lists_every_export():
    api = (DOCS / "api.md").read_text(encoding="utf-8")
    missing = [
        name
        for name in resilient_dsc.__all__
        if name != "__version__" and not re.search(rf"resilient_dsc\.{name}\b", api)
    ]
    assert not missing, f"exported but not in docs/api.md: {missing}"
    assert "__version__" in api


def _own_files() -> list[Path]:
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    keep = (".md", ".py", ".toml", ".ipynb", ".txt", ".cfg", ".json")
    return [ROOT / f for f in out if f.endswith(keep) and (ROOT / f).is_file()]


def test_nothing_points_outside_the_repository():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs the git checkout")
    needle = "/".join(("..", "shared"))  # spelled so that this file does not match itself
    bad = [
        str(p.relative_to(ROOT))
        for p in _own_files()
        if needle in p.read_text(encoding="utf-8", errors="replace")
    ]
    assert not bad, f"files referring outside the repository: {bad}"


def test_docs_pages_cite_the_method_page_not_spec():
    offenders = [p.name for p in [README, *PAGES] if re.search(r"\bSPEC\b", p.read_text())]
    assert not offenders, f"say 'the method page' (docs/method.md), not SPEC: {offenders}"


def test_method_page_keeps_the_cited_section_numbers():
    heads = re.findall(r"^## §(\d) ", (DOCS / "method.md").read_text(), re.M)
    assert heads == [str(n) for n in range(1, 8)]


def test_readme_is_short_and_starts_with_the_two_commands():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) < 250
    head = "\n".join(lines[:60])
    assert "make run" in head and "make test" in head


def test_readme_links_resolve():
    text = README.read_text(encoding="utf-8")
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    local = [t for t in targets if not re.match(r"[a-z]+:", t)]
    assert local, "the README links into the docs pages"
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, f"README links to missing files: {missing}"


def test_toctree_pages_exist():
    index = (DOCS / "index.md").read_text(encoding="utf-8")
    names = re.findall(r"^([a-z][\w-]*)$", index, re.M)
    assert "method" in names and "api" in names
    missing = [n for n in names if not list(DOCS.glob(f"{n}.*"))]
    assert not missing, f"in the toctree but not in docs/: {missing}"


@pytest.mark.slow
def test_sphinx_build_has_no_warnings(tmp_path):
    pytest.importorskip("sphinx")
    pytest.importorskip("myst_nb")
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]
        + [str(DOCS), str(tmp_path / "html")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert (tmp_path / "html" / "method.html").exists()
