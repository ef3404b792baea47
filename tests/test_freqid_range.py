"""FREQID's evaluation range ([FQ] §3.1 model dialog): set on the model item, saved and reloaded
(session format 2, format-1 files still read), used by the icon and by the Bode views."""
from __future__ import annotations

import json

import numpy as np
import pytest

from boards import Session, icons
from boards.items import ModelItem
from boards.session import FORMAT_VERSION
from engines.data import DataError
from engines.estimate import Estimate
from engines.lti import freqresp, tf_q
from tests.test_app import FakeGui, demo_bytes, mock_ui  # noqa: F401  (fixtures)


def _session_with_fit():
    s = Session.demo()
    f = next(i for i in s.frequency if i.name == "flexible FRF")
    m = s.fit_freqid(f.id, 4, 2, name="fit", description="two modes", omega_range=(20.0, 300.0))
    return s, f, m


def test_range_set_by_fit_freqid_and_used_by_the_icon():
    s, f, m = _session_with_fit()
    assert m.omega_range == (20.0, 300.0) and m.description == "two modes"
    assert "evaluated from 20 to 300 rad/s" in m.info()
    grid = m.evaluation_grid()
    assert grid[0] == pytest.approx(20.0) and grid[-1] == pytest.approx(300.0) and grid.size == 200
    expected = icons.draw_curve(grid, freqresp(m.model, grid)[0, 0], m.color)
    np.testing.assert_array_equal(m.icon_rgb(), expected)
    # without the range the icon is drawn on the default grid: a different picture
    plain = ModelItem(m.estimate, color=m.color)
    assert not np.array_equal(plain.icon_rgb(), m.icon_rgb())
    assert "fit_freqid" in s.log[-1] and "omega_range=[20.0, 300.0]" in s.log[-1]
    # changed later through the session, refused when wrong (session unchanged)
    s.set_evaluation_range(m.id, (1.0, 10.0))
    assert m.omega_range == (1.0, 10.0)
    for bad in ((10.0, 1.0), (0.0, 5.0), (1.0, np.inf), "x", (1.0,)):
        with pytest.raises(DataError, match="omega_range"):
            s.set_evaluation_range(m.id, bad)
    assert m.omega_range == (1.0, 10.0)
    s.set_evaluation_range(m.id, None)
    assert m.omega_range is None and m.evaluation_grid() is None


def test_discrete_range_limited_to_nyquist():
    G = tf_q([0, 0.5], [1, -0.9], 0.1)
    with pytest.raises(DataError, match="Nyquist"):
        ModelItem(Estimate(model=G, method="x"), omega_range=(0.1, 40.0))
    assert ModelItem(Estimate(model=G, method="x"), omega_range=(0.1, np.pi / 0.1)).omega_range[1] == np.pi / 0.1


def test_range_saved_and_reloaded_and_old_files_read():
    s, f, m = _session_with_fit()
    data = s.to_bytes()
    back = Session.from_bytes(data)
    m2 = next(i for i in back.models if i.name == "fit")
    assert m2.omega_range == (20.0, 300.0) and m2 == m
    doc, arrays = s.to_state()
    assert doc["version"] == FORMAT_VERSION == 2
    # a format-1 file (before the range and the data scenario existed) still reads
    old = json.loads(json.dumps(doc))
    old["version"] = 1
    for st in old["items"]:
        st["payload"].pop("omega_range", None)
        st["payload"].pop("scenario", None)
    s1 = Session.from_state(old, arrays)
    m1 = next(i for i in s1.models if i.name == "fit")
    assert m1.omega_range is None and m1.estimate.parameters.size == m.estimate.parameters.size
    assert next(i for i in s1.data if i.name == "maglev experiment").scenario is None
    newer = dict(doc, version=3)
    with pytest.raises(DataError, match="newer identboard"):
        Session.from_state(newer, arrays)


def test_bode_views_use_the_range():
    import figures as views

    s, f, m = _session_with_fit()
    other = s.fit_freqid(f.id, 2, 1, name="coarse")
    fig = views.bode([(m.name, m.color, m.model), (other.name, other.color, other.model)],
                     omegas={m.name: m.evaluation_grid()})
    xs = {tr.name: np.asarray(tr.x) for tr in fig.data if tr.showlegend}
    assert xs["fit"].min() == pytest.approx(20.0) and xs["fit"].max() == pytest.approx(300.0)
    assert xs["coarse"].min() < 20.0     # a model without a range keeps the common grid


def test_evaluation_panel_bode_uses_the_range(mock_ui):
    s = mock_ui.session
    f = next(i for i in s.frequency if i.name == "flexible FRF")
    m = s.fit_freqid(f.id, 4, 2, name="ranged", omega_range=(30.0, 200.0))
    mock_ui.actions.select(m.id, add=False)
    for k, cb in mock_ui.sidebar.checks.items():
        cb.value = k == "bode"
    p = mock_ui.open_tool("evaluate")
    p.draw(True)
    tr = [t for t in p.plots["bode"].figure.data if t.name == "ranged"]
    assert tr and np.asarray(tr[0].x).min() == pytest.approx(30.0) and np.asarray(tr[0].x).max() == pytest.approx(200.0)
    s.set_evaluation_range(m.id, (5.0, 50.0))     # a changed range redraws
    p.draw(False)
    tr = [t for t in p.plots["bode"].figure.data if t.name == "ranged"]
    assert np.asarray(tr[0].x).max() == pytest.approx(50.0)
