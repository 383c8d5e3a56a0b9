"""The documentation site works with no network: typeset equations, no request leaves the site.

The site is built once (Sphinx, warnings as errors) into a temporary folder, then the method
page and the tuning page are opened from ``file://`` in headless Chromium (Debian's
``/usr/bin/chromium``, driven by Playwright) with the network switched off. Every request the
page makes is logged: each must be a ``file://`` URL inside the built site (or ``data:``).
Equations must be KaTeX's typeset HTML (one ``.katex-display`` per ``$$`` block of the page's
source, no ``.katex-error``), KaTeX's own fonts must have loaded, and no raw TeX
(``\\begin{``) may be visible in the page text.

Without Chromium (or Playwright, or the docs' npm packages) the tests skip with the reason,
except in CI (``CI=true``), where a missing piece is a failure.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
IN_CI = os.environ.get("CI", "").lower() in {"true", "1", "yes"}
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# the flags that run Debian's Chromium headless as root with nothing running in the background
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--host-resolver-rules=MAP * ~NOTFOUND",  # and no host name resolves
]
PAGES = [("method.md", "method.html"), ("tuning.md", "tuning.html")]


def _missing(reason: str) -> None:
    """Skip on a developer machine without the tool; fail in CI, which must have it."""
    if IN_CI:
        pytest.fail(f"CI must run the offline docs test: {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The whole site, built as ``make docs`` builds it (warnings are errors)."""
    if not (DOCS / "node_modules" / "katex" / "dist" / "katex.min.js").is_file():
        _missing("KaTeX is not installed for the docs: run `npm ci --prefix docs`")
    if shutil.which("node") is None:
        _missing("Node.js (node) is not on PATH: KaTeX typesets the equations at build time")
    pytest.importorskip("sphinx")
    out = tmp_path_factory.mktemp("site") / "html"
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]
        + [str(DOCS), str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium, every context offline."""
    if not Path(CHROMIUM).is_file():
        _missing(f"no Chromium at {CHROMIUM} (Debian: apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("Playwright for Python is not installed (pip install playwright)")
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            yield b
        finally:
            b.close()


def _open(browser, url: str):
    """Load ``url`` offline; return the page (still open) and every URL it requested."""
    context = browser.new_context(offline=True, viewport={"width": 1200, "height": 900})
    page = context.new_page()
    requested: list[str] = []
    errors: list[str] = []
    page.on("request", lambda r: requested.append(r.url))
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url, wait_until="load")
    page.evaluate("document.fonts.ready.then(() => true)")
    return page, requested, errors


def _outside(requested: list[str], site: Path) -> list[str]:
    """The requested URLs that are neither ``data:`` nor a file inside ``site``."""
    bad = []
    for url in requested:
        parts = urlsplit(url)
        if parts.scheme == "data":
            continue
        if parts.scheme == "file" and Path(unquote(parts.path)).resolve().is_relative_to(site):
            continue
        bad.append(url)
    return bad


def _display_blocks(source: Path) -> int:
    """The number of ``$$ ... $$`` display equations of a MyST page (dollarmath)."""
    return source.read_text(encoding="utf-8").count("$$") // 2


@pytest.mark.parametrize(("source", "html"), PAGES, ids=[p for p, _ in PAGES])
def test_page_typesets_its_equations_with_no_network(site, browser, source, html):
    page, requested, errors = _open(browser, (site / html).as_uri())
    try:
        text = page.inner_text("body")
        displays = page.locator(".katex-display").count()
        inline = page.locator(".katex").count() - displays
        errored = page.locator(".katex-error").count()
        fonts = page.evaluate(
            "[...document.fonts].filter(f => f.status === 'loaded').map(f => f.family)"
        )
        first = page.locator(".katex-display").first.bounding_box() if displays else None
    finally:
        page.context.close()
    assert requested and requested[0].endswith(html)
    assert not _outside(requested, site.resolve()), f"left the site: {_outside(requested, site)}"
    assert not errors, errors
    assert "\\begin{" not in text and "$$" not in text, "raw TeX visible on the page"
    assert errored == 0
    expected = _display_blocks(DOCS / source)
    assert displays == expected, f"{displays} typeset display equations, {expected} in {source}"
    if expected:  # the method page: its formulas drawn in KaTeX's own fonts
        assert inline > 50
        assert {"KaTeX_Main", "KaTeX_Math"} <= {f.strip("\"'") for f in fonts}, fonts
        assert first is not None and first["height"] > 30  # three aligned rows of (1)


_HIDDEN = re.compile(r"<(annotation|pre|code|script)\b.*?</\1>", re.S)  # TeX source, code
_RAW_TEX = re.compile(r"\\begin\{|\\\(|\\\[|\$\$")
_RESOURCE = re.compile(r"<(?:script|img|link|source|iframe)\b[^>]*?\b(?:src|href)=\"([^\"]*)\"")


def test_every_page_is_typeset_and_self_contained(site):
    """No page of the site shows raw TeX or names a script, style or image outside the site."""
    pages = sorted(p for p in site.glob("*.html"))
    assert {"method.html", "tuning.html", "tutorial.html"} <= {p.name for p in pages}
    raw, remote, typeset = {}, {}, {}
    for page in pages:
        html = page.read_text(encoding="utf-8")
        shown = _HIDDEN.sub("", html)
        if _RAW_TEX.search(shown):
            raw[page.name] = _RAW_TEX.search(shown).group(0)
        urls = [u for u in _RESOURCE.findall(html) if re.match(r"[a-z][a-z0-9+.-]*:", u)]
        if [u for u in urls if not u.startswith("data:")]:
            remote[page.name] = urls
        typeset[page.name] = shown.count('class="katex"')
    assert not raw, f"raw TeX on pages: {raw}"
    assert not remote, f"resources from outside the site: {remote}"
    assert typeset["method.html"] > 150 and typeset["tutorial.html"] > 0, typeset


def test_a_request_to_the_network_is_caught(browser, tmp_path):
    """The request log sees what a page asks of the network, though the context is offline."""
    page_file = tmp_path / "cdn.html"
    page_file.write_text(
        "<!doctype html><title>t</title>"
        '<script src="https://cdn.example.invalid/mathjax/tex-chtml.js"></script>'
        '<img src="data:image/gif;base64,R0lGODlhAQABAAAAACw=">'
    )
    page, requested, _ = _open(browser, page_file.as_uri())
    page.context.close()
    assert _outside(requested, tmp_path.resolve()) == [
        "https://cdn.example.invalid/mathjax/tex-chtml.js"
    ]
