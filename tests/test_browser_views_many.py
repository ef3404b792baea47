"""Real browser: the evaluation views with five models drawn by plotly.js in Chromium at the panel's
plot width (issue 30 item 4). What plotly really lays out must be what figures.common planned:
no margin pushed by the legend or an axis (the plot area keeps the height the layout computes,
at least 120 px per subplot row), the legend below the x axis' title, the title inside the figure.
Screenshots of the views go to test-output/views_many/."""
import json
from pathlib import Path

import plotly
import pytest

from tests.browser_util import chromium_path, new_context, output_dir
from tests.test_views_many import maglev  # noqa: F401  (the fixture: five maglev models)

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")]
pytest.importorskip("playwright.sync_api")

PLOTLY_JS = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


def test_five_model_views_are_laid_out_as_planned(chromium, maglev):
    from figures.common import PANEL_PLOT_W
    from tests.test_views_many import MIN_ROW_PX, _evaluation_views

    s, ms = maglev
    # the crowded ones: legends of 5-10 entries, 2-DOF rows, two subplot rows with tick labels
    keep = ("bode", "pz", "resid", "compare", "cl_transfers_rst", "steps_rst")
    figs = {k: f for k, f in _evaluation_views(s, ms, 5).items() if k in keep}
    out = output_dir("views_many")
    with new_context(chromium, (PANEL_PLOT_W + 40, 900)) as ctx:
        page = ctx.new_page()
        page.set_content("<html><body style='margin:0'></body></html>")
        page.add_script_tag(path=str(PLOTLY_JS))
        for key, fig in figs.items():
            H = float(fig.layout.height)
            got = page.evaluate("""([spec, W, H]) => {
                document.body.innerHTML = '<div id="g"></div>';
                const g = document.getElementById('g');
                const lay = Object.assign(spec.layout, {width: W, height: H});
                return Plotly.newPlot(g, spec.data, lay, {staticPlot: true}).then(() => {
                    const s = g._fullLayout._size, gb = g.getBoundingClientRect();
                    const box = (sel) => { const e = g.querySelector(sel); if (!e) return null;
                        const r = e.getBoundingClientRect(); return [r.top - gb.top, r.bottom - gb.top]; };
                    return {t: s.t, b: s.b, h: s.h, legend: box('.legend'), title: box('.gtitle'),
                            xtitle: box('.xtitle') || box('.x2title')};
                });
            }""", [json.loads(fig.to_json()), PANEL_PLOT_W, H])
            page.locator("#g").screenshot(path=str(out / f"five_{key}.png"))
            m = fig.layout.margin
            assert abs(got["b"] - m.b) < 1 and abs(got["t"] - m.t) < 1, (key, got, m)   # nothing pushed
            doms = {tuple(fig.layout[k].domain) for k in fig.layout if k.startswith("yaxis") and fig.layout[k].domain}
            assert min(got["h"] * (d1 - d0) for d0, d1 in doms or {(0, 1)}) >= MIN_ROW_PX, (key, got)
            assert got["title"][0] >= 0 and got["title"][1] <= m.t, (key, got["title"])       # not cut
            if got["legend"] is not None:
                lo, hi = got["legend"]
                assert lo >= H - m.b and hi <= H + 1, (key, got)        # in the bottom margin
                if got["xtitle"] is not None:
                    assert got["xtitle"][1] <= lo, (key, got)           # below the x axis' title
