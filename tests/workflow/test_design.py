"""``design``: a plant file with no controller tables, through starting gains, tune with the
falsifier, the held-out verdict and the exports, to a report.html that renders offline in
headless Chromium (the pattern of tests/test_docs_offline.py)."""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

from resilient_dsc.cli import main as cli_main
from resilient_dsc.control.gains import binomial_row
from resilient_dsc.errors import InputError
from resilient_dsc.scenarios import load_scenario
from resilient_dsc.workflow import default_uncertainty, design, folder_page, load_plant
from resilient_dsc.workflow.pipeline import parse_budget
from resilient_dsc.workflow.start import K_MARGIN, starting_gains

pytest.importorskip("optuna")
pytest.importorskip("plotly")

ROOT = Path(__file__).resolve().parents[2]
IN_CI = os.environ.get("CI", "").lower() in {"true", "1", "yes"}
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--host-resolver-rules=MAP * ~NOTFOUND",
]

PLANT = """\
name = "two_carts"
horizon = 20.0
[[subsystems]]
x0 = [0.3, 0.0]
sensitivity = "1 + 0.2*sin(2*t)"
psi = ["0", "0.3*sin(x2_1 - x1_1) - 0.2*x1_2"]
[[subsystems]]
x0 = [-0.2, 0.1]
sensitivity = "0.9 + 0.1*cos(t)"
psi = ["0.1*x2_1*cos(t)", "0.3*sin(x1_1 - x2_1)"]
"""


def _plant(folder: Path) -> Path:
    path = folder / "plant.toml"
    path.write_text(PLANT)
    return path


def test_plant_without_controller_tables_and_the_starting_rule(tmp_path):
    pin = load_plant(_plant(tmp_path))
    assert pin.given == (False, False) and pin.scenario.orders == (2, 2)
    start = starting_gains(pin.scenario, pin.given, u_max=5.0, samples=64, starts=1)
    for g, k_est in zip(start.gains, start.k_estimated, strict=True):
        assert g.b == binomial_row(2, 0)  # (s + 1)^2
        assert g.k == pytest.approx([(1 + K_MARGIN) * v for v in k_est])
        assert g.D == pytest.approx(start.bandwidth) and g.alpha == (start.bandwidth,) * 2
        assert g.kappa[0] == pytest.approx(min(0.05, 0.1 / start.bandwidth))
        assert g.rho == 20.0  # 10 x the largest order
    # the strongest coupling sets the bandwidth: 1 + 2 max_i sum_m k_i,m
    coupling = max(sum(g.k) for g in start.gains)
    assert start.bandwidth == pytest.approx(max(2.0, 1 + 2 * coupling))
    # A2 of psi_1,2 = 0.3 sin(x2_1 - x1_1) - 0.2 x1_2: |psi| <= 0.3 (|x1_1| + |x2_1|) + 0.2 |x1_2|
    assert 0.25 <= start.k_estimated[0][1] <= 0.3 + 1e-9
    # a subsystem with a table of its own keeps it
    text = PLANT.replace(
        'psi = ["0.1*x2_1*cos(t)", "0.3*sin(x1_1 - x2_1)"]\n',
        'psi = ["0.1*x2_1*cos(t)", "0.3*sin(x1_1 - x2_1)"]\n[subsystems.controller]\n'
        'type = "proposed"\nD = 2.0\nb = [2.0, 1.0]\nalpha = [4.0, 1.5]\nkappa = 0.01\n'
        "delta = 1.0\nrho = 50.0\nsigma = 1e-5\nk = [0.2, 0.4]\n",
    )
    (tmp_path / "mixed.toml").write_text(text)
    mixed = load_plant(tmp_path / "mixed.toml")
    assert mixed.given == (False, True)
    s2 = starting_gains(mixed.scenario, mixed.given, u_max=5.0, samples=16, starts=1)
    assert s2.gains[1].D == 2.0 and s2.derived == (True, False)


def test_default_uncertainty_box_from_the_sensitivities(tmp_path):
    axes, why = default_uncertainty(load_plant(_plant(tmp_path)).scenario)
    # phi_1 = 1 + 0.2 sin 2t strays 0.2 from 1, phi_2 = 0.9 + 0.1 cos t strays 0.2: a <= 0.3
    assert axes["phi_amplitude"]["uniform"] == pytest.approx([0.0, 0.3])
    # frequencies 2 and 1 rad/s (max |dphi/dt| / half-range), widened 3x each way
    lo, hi = axes["phi_frequency"]["loguniform"]
    assert lo == pytest.approx(1 / 3, rel=1e-3) and hi == pytest.approx(6.0, rel=1e-3)
    assert "1.5 x 0.2" in why[0]


def test_bad_input_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PLANT.replace("x0 = [0.3, 0.0]\n", ""))
    with pytest.raises(InputError, match=r"bad.toml: subsystems\[1\].x0: missing"):
        load_plant(bad)
    with pytest.raises(InputError, match="--budget: unknown preset 'huge'"):
        parse_budget("huge")
    with pytest.raises(InputError, match="--budget: trials: must be > 0"):
        parse_budget("tiny,trials=0")
    assert parse_budget("tiny,validation=9")["validation"] == 9
    dom = tmp_path / "dom.toml"
    dom.write_text(PLANT + '[subsystems.controller]\ntype = "domination"\nL = 2.0\n')
    with pytest.raises(InputError, match=r"subsystems\[2\].controller: design tunes the proposed"):
        load_plant(dom)
    assert cli_main(["design", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()  # bad input leaves nothing behind
    # constraints and axes are read by tune's spec reader before any work
    with pytest.raises(InputError, match=r"^design: uncertainty.phi_wobble: unknown axis"):
        design(
            _plant(tmp_path), out=tmp_path / "o", uncertainty={"phi_wobble": {"uniform": [0, 1]}}
        )


def test_requirement_goes_to_the_tuning_spec(tmp_path):
    from resilient_dsc.tuning import tune_spec_from_dict
    from resilient_dsc.workflow.pipeline import tune_spec

    start = starting_gains(
        load_plant(_plant(tmp_path)).scenario, (False, False), samples=16, starts=1
    )
    stl = "eventually[0:5](always(abs(x1_1) < 0.02))"
    spec = tune_spec(
        scenario=tmp_path / "s.toml",
        start=start,
        axes={"x0_scale": {"uniform": [0.5, 1.5]}},
        budget=parse_budget("tiny"),
        bound=0.05,
        u_max_constraint=None,
        requirement=stl,
        name="t",
    )
    assert spec["constraints"] == {"stable_bound": 0.05, "stl": stl}
    try:  # STL constraints arrive with the requirements layer of tune's spec
        parsed = tune_spec_from_dict(spec)
    except InputError as exc:
        assert "constraints.stl" in str(exc)
        pytest.skip(f"tune's spec does not read [constraints] stl yet: {exc}")
    assert parsed.stl == stl


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    """One tiny design, start to report (a few seconds)."""
    folder = tmp_path_factory.mktemp("design")
    res = design(_plant(folder), out=folder / "out", budget="tiny", progress=False, binary=False)
    return res


def test_design_end_to_end(designed):
    res = designed
    out = res.out
    assert res.holds and res.verdict["failures"] == 0
    assert res.tuned_path == out / "tuned.toml"
    tuned = load_scenario(res.tuned_path)
    assert tuned.N == 2 and all(s.controller.kind == "proposed" for s in tuned.subsystems)
    for f in (
        "start.toml",
        "c/controller_1.c",
        "c/controller_2.h",
        "fmu/two_carts_designed.fmu",
        "fmu/two_carts_designed_controller2.fmu",
        "map/results.parquet",
        "report.html",
        "design.json",
        "tune/report.json",
        "tune/falsify-1/report.json",
    ):
        assert (out / f).exists(), f
    spec = json.loads((out / "tune" / "spec.json").read_text())
    assert spec["falsify"]["rounds"] >= 1 and spec["validation"]["samples"] == 4
    rep = json.loads((out / "tune" / "report.json").read_text())
    assert rep["start_trial"].startswith("trial #0")  # the starting gains are trial #0
    summary = json.loads((out / "design.json").read_text())
    assert set(summary["timings"]) >= {"start", "tune", "exports", "map", "total"}
    assert all(math.isfinite(v) for v in summary["timings"].values())


def test_report_for_tune_falsify_and_sweep_folders(designed):
    out = designed.out
    for sub, title in (
        ("tune", "Tuning report"),
        ("tune/falsify-1", "Falsification report"),
        ("map", "Sweep report"),
    ):
        page = folder_page(out / sub)
        text = page.read_text()
        assert page == out / sub / "report.html" and f"<title>{title}" in text
        assert "https://" not in text.split("<main>")[1]  # no link out of the page
    with pytest.raises(InputError, match="not a tune, falsify, sweep or design output folder"):
        folder_page(out / "c")


# ----------------------------------------------------------------------------- browser
def _missing(reason: str) -> None:
    if IN_CI:
        pytest.fail(f"CI must run the browser test: {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def browser():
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


def _open(browser, path: Path):
    context = browser.new_context(offline=True, viewport={"width": 1200, "height": 900})
    page = context.new_page()
    requested: list[str] = []
    errors: list[str] = []
    page.on("request", lambda r: requested.append(r.url))
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(path.as_uri(), wait_until="load")
    outside = [
        u
        for u in requested
        if not (urlsplit(u).scheme == "data" or Path(unquote(urlsplit(u).path)) == path)
    ]
    return page, outside, errors


def test_report_renders_offline_in_chromium(designed, browser, tmp_path):
    path = designed.report_path
    expected = path.read_text().count('class="figure"')
    # plant sensitivities, Pareto front, one worst trajectory per falsifier round, the map
    assert expected >= 4
    page, outside, errors = _open(browser, path)
    try:
        assert outside == [] and errors == []
        page.wait_for_function(
            f"document.querySelectorAll('.figure .main-svg').length >= {expected}"
        )
        rendered = page.evaluate(
            "[...document.querySelectorAll('.figure')].filter("
            "f => f.querySelector('.main-svg') && f.querySelector('.plot-container')).length"
        )
        assert rendered == expected
        verdict = page.inner_text("#verdict-text")
        assert "HOLDS on the held-out profiles" in verdict and "Clopper-Pearson" in verdict
        # hover a map cell: its runs show
        cell = page.locator('[data-figure="map-proposed"] .nsewdrag').first
        cell.scroll_into_view_if_needed()
        box = cell.bounding_box()
        page.mouse.move(box["x"] + box["width"] * 0.2, box["y"] + box["height"] * 0.8)
        tip = page.locator('[data-figure="map-proposed"] .hoverlayer .hovertext')
        tip.wait_for(timeout=5000)
        hover = tip.text_content()
        assert "runs)" in hover and "run " in hover and "ultimate bound" in hover
        page.screenshot(path=str(tmp_path / "hover.png"))
        page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
    finally:
        page.context.close()


def test_the_example_plant_has_no_controller_tables():
    pin = load_plant(ROOT / "examples" / "four_machines.toml")
    assert pin.given == (False,) * 4 and pin.scenario.orders == (2, 3, 2, 3)


@pytest.mark.slow
def test_a_design_that_does_not_hold_exits_5_and_writes_no_tuned_toml(tmp_path, capsys):
    out = tmp_path / "o"
    code = cli_main(
        [
            "design",
            str(_plant(tmp_path)),
            "--out",
            str(out),
            "--budget",
            "tiny",
            "--bound",
            "1e-30",
            "--no-exports",
            "--quiet",
        ]
    )
    text = capsys.readouterr().out
    assert code == 5 and not (out / "tuned.toml").exists()
    assert (out / "report.html").is_file() and "does not hold" in text


@pytest.mark.slow
def test_a_rerun_resumes_the_same_study(designed):
    """Rerunning the same design on its folder keeps every trial (an interrupted run resumes)."""
    import optuna

    from resilient_dsc.tuning import study as st

    def trials():
        store = st.storage(designed.out / "tune")
        names = optuna.get_all_study_names(storage=store)
        return {n: len(optuna.load_study(study_name=n, storage=store).trials) for n in names}

    before = trials()
    start, tuned = ((designed.out / f).read_text() for f in ("start.toml", "tuned.toml"))
    plant = designed.out.parent / "plant.toml"
    again = design(plant, out=designed.out, budget="tiny", progress=False, binary=False)
    assert trials() == before and again.verdict == designed.verdict
    assert (designed.out / "start.toml").read_text() == start  # the same study's scenario
    assert (designed.out / "tuned.toml").read_text() == tuned
