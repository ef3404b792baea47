"""Issue 30 item 5: names that can be told apart on the desk (unique names, MIMO badges, pages)."""
from unittest.mock import MagicMock

import numpy as np

from app import layout as L
from boards import icons
from boards.items import ControllerItem, DataItem
from boards.session import Session
from engines.data import TimeData


def _csv(n=30):
    rows = "\n".join(f"{np.sin(k):.4f},{np.cos(k):.4f}" for k in range(n))
    return ("u,y\n" + rows + "\n").encode()


def test_controllers_and_data_get_unique_names_as_models_do():
    s = Session()
    a = s.import_file(_csv(), filename="timedata.csv", Ts=0.1)
    b = s.import_file(_csv(), filename="timedata.csv", Ts=0.1)
    assert (a.name, b.name) == ("timedata", "timedata 2")
    c1 = s.import_lti([[1.0, 0.5], [1.0, -0.2]], kind="controller", name="Q-controller")
    c2 = s.import_lti([[1.0, 0.4], [1.0, -0.3]], kind="controller", name="Q-controller")
    c3 = s.add(ControllerItem(c1.lti, name="Q-controller"))
    assert [c1.name, c2.name, c3.name] == ["Q-controller", "Q-controller 2", "Q-controller 3"]
    # only on the same board: a data set may share a controller's name
    d = s.add(DataItem(TimeData(np.ones(5), np.zeros(5)), name="Q-controller"))
    assert d.name == "Q-controller"
    # the names survive a save and load as they are
    t = Session.from_bytes(s.to_bytes())
    assert [it.name for it in t.controllers] == ["Q-controller", "Q-controller 2", "Q-controller 3"]


def test_a_mimo_icon_carries_its_dimensions_and_a_siso_icon_none():
    w = np.logspace(-1, 1, 50)
    H = np.ones((2, 3, 50)) / (1 + 1j * w)
    mimo = icons.draw_model_icon(w, H, "#1f77b4")
    siso = icons.draw_model_icon(w, H[0, 0], "#1f77b4")
    corner = (slice(2, 24), slice(96, 126))     # where the badge sits
    blue = np.array([0x1f, 0x77, 0xb4])
    is_blue = np.all(np.abs(mimo[corner].astype(int) - blue) < 8, axis=-1)
    assert is_blue.mean() > 0.4                                    # the badge's box ...
    assert np.any(np.all(mimo[corner] > 240, axis=-1))            # ... with white text
    assert np.all(np.abs(siso[corner].astype(int) - blue) >= 8, axis=-1).mean() > 0.9
    assert icons.dims_badge(2, 3) == "2x3"
    d = DataItem(TimeData(np.ones((40, 2)), np.zeros((40, 2))))
    d1 = DataItem(TimeData(np.ones(40), np.zeros(40)))
    assert not np.array_equal(d.icon_rgb()[corner], d1.icon_rgb()[corner])


def _desk(session):
    from app.desk import Desk

    client = MagicMock()
    client.camera.aspect = 1.3
    return Desk(client, session, on_select=lambda *a: None, on_drop=lambda *a: None)


def test_a_full_board_has_pages_that_follow_the_newest_item():
    s = Session()
    base = s.import_lti([[0.0, 1.0], [1.0, -0.5]], kind="model", name="orttool n=6 on PI loop")
    desk = _desk(s)
    for k in range(27):
        s.add(type(base)(base.estimate, name=f"orttool n=6 on PI loop red. BT {k}"))
    desk.refresh()
    g = L.board_grid("model", 28)
    assert g.pages == 3 and g.scale >= L.MIN_SCALE
    last = s.models.items[-1]
    assert desk.pages["model"] == 2 and desk.icon_position(last.id) is not None   # the newest is shown
    assert desk.icon_position(base.id) is None                                     # page 1 is not
    assert "model" in desk._pager_nodes
    desk.show_item(base.id)
    assert desk.pages["model"] == 0 and desk.icon_position(base.id) is not None
    shown = [it for it in s.models.items if desk.icon_position(it.id) is not None]
    assert len(shown) == g.per_page
    desk.set_page("model", 99)           # clipped to the last page
    assert desk.pages["model"] == 2
    assert "data" not in desk._pager_nodes   # an empty board has no page controls
