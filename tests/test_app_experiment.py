"""The experiment panel (the lab, issue 28) without a browser: the stand-in viser client of
tests/test_app.py; predict (as settings change), least costly and run go through the session."""
from __future__ import annotations

import numpy as np
import pytest

from boards.session import Session
from engines.lti import tf_q


@pytest.fixture
def ui():
    from unittest.mock import MagicMock

    from app.client import ClientUI
    from tests.test_app import FakeGui

    client = MagicMock()
    client.client_id = 21
    client.gui = FakeGui()
    s = Session.demo()
    s.add_hidden_plant(tf_q([0, 0.73819, 0.26417], [1, -1.31477, 0.58213], 0.01), noise=0.05, name="exercise 1")
    u = ClientUI(client, s)
    yield u
    u.close()


def _label(p, prefix):
    return next(o for o in p.plant.options if o.startswith(prefix))


def test_predict_follows_the_settings_and_hides_the_hidden_plant(ui):
    p = ui.open_tool("experiment")
    assert any(o.startswith("hidden: exercise 1") for o in p.plant.options)
    p.plant.value = _label(p, "hidden: exercise 1")
    p.controller.value = next(o for o in p.controller.options if o.startswith("PI controller"))
    p.predict().result(60)
    first = p.last_prediction
    assert first.hidden and first.band is None and "band of |G|" in p.prediction.content
    assert p.plots["band"].visible and len(p.plots["band"].figure.data) == 1   # the relative band only
    assert not p.plots["ellipse"].visible and first.ellipsoid is None           # no ellipse: it would show θ
    p.N.value = 4000
    p.predict().result(60)
    # four times the samples: the band half as wide
    ratio = np.median(first.relative_band / p.last_prediction.relative_band)
    assert ratio == pytest.approx(2.0, rel=0.02)
    p.controller.value = "(none: open loop)"
    p.kind.value = "multisine"
    p.period.value = 256
    p.predict().result(60)
    assert p.last_prediction.method == "open"


def test_least_costly_and_run_put_the_data_on_the_board(ui):
    p = ui.open_tool("experiment")
    p.plant.value = _label(p, "scenario: maglev")
    p.controller.value = next(o for o in p.controller.options if o.startswith("maglev C0"))
    p.kind.value = "square"
    p.period.value = 200
    p.r_lim.value = 1.5
    p.predict().result(60)
    pred = p.last_prediction
    assert pred.method == "holmberg" and pred.band is not None
    # the predicted 99 % ellipse of (β, γ) around the scenario's own parameters (HVB Fig. 3a, before the data)

    ell = p.plots["ellipse"].figure
    assert p.plots["ellipse"].visible and pred.names[:2] == ("beta", "gamma")
    assert ell.layout.xaxis.title.text == "beta" and "99%" in ell.layout.title.text
    theta = np.asarray(pred.ellipsoid.center)
    assert np.ptp(np.asarray(ell.data[0].x)) == pytest.approx(2 * np.sqrt(pred.ellipsoid.P[0, 0]), rel=0.01)
    assert np.isclose(ell.data[1].x[0], theta[0]) and pred.ellipsoid.contains(theta)
    p.least_costly().result(300)
    lc = p.last_least_costly
    assert lc.feasible and p.N.value == lc.N and p.plots["curve"].visible
    n = len(ui.session.data.items)
    p.run().result(120)
    item = p.last_run
    assert len(ui.session.data.items) == n + 1 and item.data.N == lc.N
    assert "scenario maglev" in item.origin and "seed 0" in item.origin and "predicted" in item.origin
    assert item.name in p.result.content


def test_a_drop_on_the_lab_zone_sets_the_plant_or_the_controller(ui):
    """The desk's "experiment" zone: a model dropped there is the plant, a controller the loop's
    controller; a model the lab cannot run (continuous, FRF) is refused and changes nothing."""
    from boards.items import ModelItem
    from engines.data import DataError
    from engines.estimate import Estimate

    s = ui.session
    s.add(ModelItem(Estimate(model=tf_q([0, 0.5], [1, -0.8], 0.01), method="by hand"), name="lab plant"))
    plant = next(m for m in s.models.items if m.name == "lab plant")
    pic = next(c for c in s.controllers.items if c.name == "PI controller")
    slots = dict(s.slots)
    for item in (plant, pic):
        ui.run(ui.actions.drop, item.id, "experiment",
               on_done=lambda _m, i=item.id: ui._after_drop(i, "experiment")).result(30)
        ui.jobs.submit(lambda: None).result(30)
    p = ui.panels["experiment"]
    assert p.plant.value == "model: lab plant" and p.controller.value.startswith("PI controller")
    assert "dropped" in p.input_note.content and s.slots == slots
    assert p.settings()["plant"] == plant.id
    import control

    s.add(ModelItem(Estimate(model=control.tf([1], [1, 1]), method="by hand"), name="continuous plant"))
    cont = next(m for m in s.models.items if m.name == "continuous plant")
    with pytest.raises(DataError, match="discrete single-input"):
        ui.actions.drop(cont.id, "experiment")
    with pytest.raises(DataError, match="the lab takes model or controller"):
        ui.actions.drop(s.data.items[0].id, "experiment")
