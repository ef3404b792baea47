"""The session's report (issue 29): one self-contained HTML file with every item and the desk's
figures, that opens offline in Chromium without an error and prints to readable PDF pages."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from boards import Session
from engines.data import DataError
from engines.estimate import ARX, OE

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """The demo with every tool used once, and its report written."""
    s = Session.demo()
    s.disable_autosave()
    s.design_robust()                                                          # robust procedure
    s.identify_closid("two_stage", structure=ARX(2, 2, 1))                    # CLOSID
    pi = next(d for d in s.boards["data"].items if d.name == "PI loop")
    s.identify_open_loop(OE(2, 2, 1), data_id=pi.id)                          # open loop
    s.fit_freqid(None, 4, 4)                                                  # FREQID
    o = s.fit_orttool(data_id=pi.id, poles=[0.7], n=4)                        # ORTTOOL
    s.reduce_model(o.id, 2)                                                   # reduction
    out = tmp_path_factory.mktemp("report") / "report.html"
    before = s.to_bytes()
    written = s.report(out)
    assert s.to_bytes() == before          # the report changes nothing in the session
    return s, out, written


def test_the_report_holds_every_item_and_a_figure_per_view(full):
    s, out, written = full
    html = out.read_text(encoding="utf-8")
    assert written[0] == out and html.startswith("<!DOCTYPE html>")
    for it in s.items():
        assert f">{it.name}<" in html.replace("&#x27;", "'"), it.name
    n_models = len(s.boards["model"])
    in_loop = sum("with controller '" in m.origin for m in s.boards["model"].items)
    n_figures = html.count('class="plotly-graph-div"')
    # each data set: time series + spectra; each FRF: 1; each model: Bode + pole-zero, and the 3 loop
    # views with the controller it was identified with (the CLOSID and robust models); robust: the
    # ellipse and the D-region of its design
    assert in_loop == 2
    assert n_figures == 2 * len(s.boards["data"]) + len(s.boards["frequency"]) + 2 * n_models + 3 * in_loop + 2
    for title in ("Time series", "Spectra", "Bode diagram with 95 % confidence bands", "Poles (×) and zeros (○)",
                  "Closed-loop poles", "Parameter uncertainty ellipse", "D-region and closed-loop poles",
                  "Frequency response matrix"):
        assert title in html, title
    assert "Table of contents" in html and "Appendix: the session's script" in html
    # plotly.js once, no other script source: the file opens offline
    assert html.count("<script") - html.count("Plotly.newPlot") <= 1 + n_figures
    assert not re.search(r"<script[^>]+src=", html)
    # the appendix is the session's script, and its arrays are beside the report
    assert "s.identify_closid(" in html and "s.fit_orttool(" in html
    assert [p.suffix for p in written] in ([".html"], [".html", ".npz"])


def test_the_report_says_why_a_fit_is_missing_and_refuses_a_bad_path(full):
    s, out, _ = full
    # the robust plant is unstable: its simulation diverges, and the report says so
    assert "(diverges)" in out.read_text(encoding="utf-8")
    with pytest.raises(DataError, match="path: cannot write the report"):
        s.report(Path("/proc/no/such/dir/report.html"))


@pytest.mark.slow   # a subprocess that imports everything and writes the demo's report
def test_the_command_line_writes_a_report(tmp_path):
    idb = tmp_path / "s.idb"
    Session.demo().save(idb)
    out = tmp_path / "r.html"
    res = subprocess.run([sys.executable, "-m", "app", "report", str(idb), "-o", str(out)], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "maglev experiment" in out.read_text(encoding="utf-8")
    bad = subprocess.run([sys.executable, "-m", "app", "report", str(tmp_path / "none.idb"), "-o", str(out)],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "identboard report:" in bad.stderr


@pytest.mark.browser
def test_the_report_opens_offline_and_prints_to_pdf(full, chromium):
    from tests.browser_util import output_dir

    _s, out, _ = full
    ctx = chromium.new_context(viewport={"width": 1000, "height": 900})
    try:
        page = ctx.new_page()
        errors, requests = [], []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("request", lambda r: requests.append(r.url))
        page.goto(out.as_uri(), timeout=180_000)   # 6 MB and 28 plots: slow on a loaded machine
        page.wait_for_function("document.querySelectorAll('.plotly-graph-div .main-svg').length > 0",
                               timeout=180_000)
        n_div = page.evaluate("document.querySelectorAll('.plotly-graph-div').length")
        all_drawn = page.evaluate("[...document.querySelectorAll('.plotly-graph-div')]"
                                  ".every(d => d.querySelector('svg.main-svg'))")
        assert errors == [] and [u for u in requests if not u.startswith("file:")] == []
        assert n_div > 20 and all_drawn              # every figure drawn
        page.locator("#models").scroll_into_view_if_needed()
        page.screenshot(path=str(output_dir("report") / "report_models.png"))
        # Chromium's print to PDF (DevTools' Page.printToPDF, what `chromium --headless --print-to-pdf`
        # runs) of the page as loaded: A4, the report's print style sheet
        pdf = output_dir("report") / "report.pdf"
        page.pdf(path=str(pdf), format="A4", print_background=True)
    finally:
        ctx.close()
    pages = len(re.findall(rb"/Type\s*/Page[^s]", pdf.read_bytes()))
    # a page per section start at least, and the figures share pages (two to three per page)
    assert 8 <= pages <= 40, pages
    assert pdf.stat().st_size > 200_000          # the plots are in it (an empty page is a few kB)


def test_the_side_panel_downloads_the_report():
    from app.actions import Actions

    s = Session.demo()
    s.disable_autosave()
    a = Actions(s)
    raw = a.session_report()
    assert raw.startswith(b"<!DOCTYPE html>") and b"maglev experiment" in raw

