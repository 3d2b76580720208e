"""The HTML validation report in a real browser: no console errors, every image loads.

Needs Chromium (Debian's ``chromium`` package; ``$TAYLORID_CHROMIUM`` may name
another binary) and the ``playwright`` package (dev extra), which drives it.
Where no browser can be had the test skips and says so; ``.ci/run`` installs
Chromium and sets ``TAYLORID_REQUIRE_BROWSER=1``, which turns that skip into a
failure, so CI always runs it.
"""

import os
import shutil

import numpy as np
import pytest

from taylorid import TaylorModel
from taylorid.reporting._html import write_report
from taylorid.studies.systems import Duffing


def _chromium() -> str:
    path = os.environ.get("TAYLORID_CHROMIUM") or shutil.which("chromium")
    path = path or shutil.which("chromium-browser")
    if path is None:
        msg = "no Chromium found: apt-get install chromium (or set TAYLORID_CHROMIUM=/path)"
        if os.environ.get("TAYLORID_REQUIRE_BROWSER"):
            pytest.fail(msg + " (TAYLORID_REQUIRE_BROWSER is set)")
        pytest.skip(msg)
    return path


def _render(browser_path: str, page_path, shot) -> tuple[list, list, list, str]:
    """Open the page in Chromium: console errors, images, h2 headings, title; a screenshot."""
    from playwright.sync_api import sync_playwright

    problems: list[str] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=browser_path, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1100, "height": 900})
        page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: problems.append(str(e)))
        page.goto(page_path.as_uri())
        page.wait_for_load_state("load")
        images = page.evaluate(
            "Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.naturalHeight])"
        )
        headings = page.evaluate(
            "Array.from(document.querySelectorAll('h2')).map(h => h.textContent)"
        )
        title = page.title()
        page.screenshot(path=str(shot), full_page=True)
        browser.close()
    return problems, images, headings, title


def test_report_renders_in_chromium_without_errors(tmp_path):
    browser_path = _chromium()

    t = np.linspace(0, 20, 4001)
    u = 0.8 * np.sin(0.7 * t)
    sim = Duffing().simulate(t, u, x0=[0.5, 0.0])
    model = TaylorModel(degrees=(1, 3)).fit(sim.x, sim.u, t=t)
    val = Duffing().simulate(t, 0.6 * np.sin(1.3 * t), x0=[0.0, 0.2])
    report = model.validate(val.x, val.u, t)
    page_path = tmp_path / "report.html"
    write_report(page_path, model, t, val.x, val.u, report, title="Duffing <b>&</b> report")
    shot = tmp_path / "report.png"
    problems, images, headings, title = _render(browser_path, page_path, shot)
    assert problems == []
    assert len(images) == 3 and all(ok and w > 300 and h > 100 for ok, w, h in images), images
    assert title == "Duffing <b>&</b> report"  # escaped: shown as text, not markup
    for heading in (
        "Validation",
        "Residual whiteness",
        "Coefficients with 95 % confidence intervals",
    ):
        assert any(heading in h for h in headings), headings
    assert shot.stat().st_size > 50_000
    if os.environ.get("TAYLORID_SCREENSHOT"):
        shutil.copy(shot, os.environ["TAYLORID_SCREENSHOT"])


def test_input_output_report_renders_in_chromium(tmp_path, duffing_map):
    browser_path = _chromium()

    import taylorid as ti

    rng = np.random.default_rng(21)
    u = 0.3 * rng.normal(size=2500)
    y = duffing_map(u) + 0.002 * rng.normal(size=2500)
    model = ti.TaylorIOModel(n_states=2, degrees=(1, 3), max_iter=20).fit(u[:1800], y[:1800])
    page_path = tmp_path / "io_report.html"
    rep = ti.report(
        model, (u[1800:], y[1800:]), page_path, init_window=10, title="Duffing map <i>io</i>"
    )
    assert rep.rows[0]["k_step_nrmse"][1] < rep.rows[0]["free_run_nrmse"] * 1.5
    shot = tmp_path / "io_report.png"
    problems, images, headings, title = _render(browser_path, page_path, shot)
    assert problems == []
    assert len(images) == 6 and all(ok and w > 300 and h > 100 for ok, w, h in images), images
    assert title == "Duffing map <i>io</i>"
    assert headings[:2] == ["Summary", "Verdict"]  # the verdict before any figure
    for heading in (
        "Validation (free run and k-step, after the init window)",
        "Comparison",
        "Measured and simulated outputs: the whole record, a zoomed window, and the error",
        "Spectrum of the outputs and of the simulation error (Welch)",
        "k-step prediction error against the horizon",
        "Residual tests (95 % bands of a white residual)",
        "Residual whiteness",
        "Linearisation at rest",
        "Frequency response: the linearisation at rest against the data's estimate",
        "Poles and zeros of the linearisation at rest",
        "Candidates the fit weighed",
        "Equations",
        "Parameters with standard errors",
        "Diagnostics",
    ):
        assert heading in headings, headings
    if os.environ.get("TAYLORID_SCREENSHOT_IO"):
        shutil.copy(shot, os.environ["TAYLORID_SCREENSHOT_IO"])
