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
    assert p.last_prediction.method == "holmberg" and p.last_prediction.band is not None
    p.least_costly().result(300)
    lc = p.last_least_costly
    assert lc.feasible and p.N.value == lc.N and p.plots["curve"].visible
    n = len(ui.session.data.items)
    p.run().result(120)
    item = p.last_run
    assert len(ui.session.data.items) == n + 1 and item.data.N == lc.N
    assert "scenario maglev" in item.origin and "seed 0" in item.origin and "predicted" in item.origin
    assert item.name in p.result.content
