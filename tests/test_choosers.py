"""Issue 30 item 6: tool choosers that follow the work (compatible defaults, kept across reloads)."""
from unittest.mock import MagicMock

import control
import numpy as np
import pytest

from boards.items import ModelItem
from boards.session import Session
from engines.data import DataError
from engines.estimate import Estimate
from tests.test_app import FakeGui


@pytest.fixture(scope="module")
def demo_bytes():
    return Session.demo().to_bytes()


def _ui(session):
    from app.client import ClientUI

    client = MagicMock()
    client.client_id = 11
    client.gui = FakeGui()
    return ClientUI(client, session)


def _named(board, name):
    return next(it for it in board if it.name == name)


def _label(it):
    return f"{it.name} · {it.id[:4]}"


def test_the_evaluation_panel_for_a_mimo_model_defaults_to_the_mimo_controller_and_data(demo_bytes):
    s = Session.from_bytes(demo_bytes)
    loop = _named(s.data, "MIMO loop")
    A = np.diag([0.5, 0.7])
    mimo = s.add(ModelItem(Estimate(model=control.ss(A, np.eye(2), np.eye(2), np.zeros((2, 2)), loop.data.Ts),
                                    method="imported"), name="MIMO model"))
    ui = _ui(s)
    try:
        a = ui.actions
        a.select(mimo.id, add=False)
        p = ui.open_tool("evaluate")
        p.draw(False)
        assert p.ctrl_dd.value == _label(_named(s.controllers, "MIMO PI controller"))
        assert p.data_dd.value == _label(loop)
    finally:
        ui.close()


def test_the_robust_panel_keeps_the_last_picked_step_8_9_inputs_across_a_reload(demo_bytes):
    s = Session.from_bytes(demo_bytes)
    ui = _ui(s)
    try:
        p = ui.open_tool("robust")
        pi, loop = _named(s.controllers, "PI controller"), _named(s.data, "PI loop")
        p.loop_ctrl.value = _label(pi)
        p.user_chose(p.loop_ctrl)           # what the dropdown's on_update does for a user's pick
        p.exp2.value = _label(loop)
        p.user_chose(p.exp2)
        assert s.tool_choices[p.choice_key(p.loop_ctrl)] == pi.id
    finally:
        ui.close()
    again = Session.from_bytes(s.to_bytes())         # a reload: the session from its file
    assert again.tool_choice("robust.8 · controller in the loop (robust)") == pi.id
    ui2 = _ui(again)
    try:
        p2 = ui2.open_tool("robust")
        assert p2.loop_ctrl.value == _label(pi) and p2.exp2.value == _label(loop)
        # a chooser the user never touched keeps its usual default
        assert p2.controller.value == _label(_named(again.controllers, "maglev C0"))
    finally:
        ui2.close()
    # a kept choice of a deleted item is dropped, not an error
    again.delete(pi.id)
    third = Session.from_bytes(again.to_bytes())
    assert third.tool_choice("robust.8 · controller in the loop (robust)") is None
    with pytest.raises(DataError, match="key"):
        third.set_tool_choice("", None)


def test_step_9_s_fix_refusal_names_the_inputs_it_used(demo_bytes):
    s = Session.from_bytes(demo_bytes)
    d, c = _named(s.data, "maglev experiment"), _named(s.controllers, "maglev C0")
    r = s.robust_estimate(d.id, c.id)
    with pytest.raises(DataError) as e:
        s.robust_internal_model(d.id, c.id, r.item.id, Sfix=(1.0, -1.0))
    msg = str(e.value)
    assert "S_fix" in msg and f"'{d.name}'" in msg and f"'{c.name}'" in msg and f"'{r.item.name}'" in msg
