"""The server's work per action and per tab (issue 25 "Less work per action and per tab"): counted,
not timed. One redraw per job, in one batch of messages; nothing rebuilt that did not change; the
shared caches (subplot layouts, icon encodings) give what the uncached route gives."""
from __future__ import annotations

import json
from pathlib import Path
from unittest.mock import MagicMock

import numpy as np
import plotly.graph_objects as go
import pytest
from plotly.subplots import make_subplots as plotly_make_subplots

from boards.session import Session
from figures.plotly_compat import _subplot_layout, make_subplots
from tests.test_app import FakeGui

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def ui():
    from app.client import ClientUI

    u = ClientUI(MagicMock(client_id=21, gui=FakeGui()), Session.demo())
    yield u
    u.close()


def _count(obj, name):
    calls = []
    real = getattr(obj, name)

    def counted(*a, **kw):
        calls.append(1)
        return real(*a, **kw)
    setattr(obj, name, counted)
    return calls


def test_a_job_redraws_once_per_change_in_one_batch(ui):
    data = [it.id for it in ui.session.items() if it.kind == "data"]
    redraws = _count(ui.desk, "refresh")
    batches = ui.client.atomic.call_count
    ui.run(ui.actions.select, data[0], True).result(timeout=60)
    # drawn when the session changed; the job's closing redraw (it used to draw it all again) is skipped
    assert len(redraws) == 1
    assert ui.client.atomic.call_count == batches + 1
    ui.run(lambda: (ui.actions.select(data[1], True), ui.actions.clear_selection())).result(timeout=60)
    assert len(redraws) == 3                       # one per change
    # a job that changes no item but says something in the status line is drawn at its end
    ui.run(ui.actions._status, "a message").result(timeout=60)
    assert len(redraws) == 4
    ui.run(lambda: None).result(timeout=60)        # nothing changed: nothing drawn
    assert len(redraws) == 4


def test_a_failing_job_that_changed_the_session_redraws_the_desk(ui):
    data = [it.id for it in ui.session.items() if it.kind == "data"][0]
    redraws = _count(ui.desk, "refresh")

    def change_then_fail():
        ui.actions.select(data, True)
        raise RuntimeError("boom")
    ui.run(change_then_fail, title="test").result(timeout=60)
    assert len(redraws) == 1
    assert ui.session.boards["data"].selected == [data]


def test_a_rename_changes_the_label_and_keeps_the_icon(ui):
    slotted = set(ui.session.slots.values())   # (a slot's copy of the icon is drawn anew)
    item = next(it for it in ui.session.items() if it.kind == "data" and it.id not in slotted)
    node = ui.desk._nodes[item.id]
    adds = ui.client.scene.add_image.call_count
    ui.run(ui.actions.rename, item.id, "renamed").result(timeout=60)
    assert ui.desk._nodes[item.id] is node and node["text"] == "renamed"
    assert node["label"].text == "renamed"
    assert ui.client.scene.add_image.call_count == adds          # no new icon
    assert not node["image"].remove.called


def test_an_unmoved_icon_is_not_repositioned(ui):
    item = next(it for it in ui.session.items() if it.kind == "data")
    frame = ui.desk._nodes[item.id]["frame"]
    frame.position = "sentinel"
    ui.desk.refresh()
    assert frame.position == "sentinel"      # the desk did not assign it again


@pytest.mark.parametrize("kw", [
    dict(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08, subplot_titles=("magnitude", "phase (deg)")),
    dict(rows=3, cols=2, shared_xaxes=True, subplot_titles=list("abcdef"), vertical_spacing=0.1),
    dict(rows=2, cols=1, vertical_spacing=0.14, row_heights=[0.7, 0.3]),
])
def test_cached_subplots_give_plotlys_figure(kw):
    hits = _subplot_layout.cache_info().hits
    for _ in range(2):   # the first call fills the cache, the second uses it
        ours, theirs = make_subplots(**kw), plotly_make_subplots(**kw)
        for fig in (ours, theirs):
            fig.add_trace(go.Scatter(x=[1, 2], y=[3, 4]), row=kw["rows"], col=kw["cols"])
            fig.update_xaxes(type="log")
            fig.update_yaxes(title_text="q", row=1, col=1)
        assert ours.to_json() == theirs.to_json()
    assert _subplot_layout.cache_info().hits > hits
    assert _subplot_layout.cache_info().maxsize
    # a figure changed after it was made leaves the cached layout alone
    again = make_subplots(**kw)
    assert json.loads(again.to_json())["layout"].get("xaxis", {}).get("type") != "log"


def test_icons_are_encoded_once_per_content():
    from viser import _scene_api

    from app.viser_compat import share_image_encodings

    shared = share_image_encodings()
    assert share_image_encodings() is shared and _scene_api._encode_image_binary is shared
    rng = np.random.default_rng(3)
    a = rng.integers(0, 255, (96, 128, 3), dtype=np.uint8)
    hits = shared.hits
    first = _scene_api._encode_image_binary(a, "auto", None)
    assert first == shared.encode(a.copy(), "auto", None)             # what viser itself makes
    assert _scene_api._encode_image_binary(a.copy(), "auto", None) is first   # same content: shared
    assert shared.hits == hits + 1
    b = a.copy()
    b[0, 0, 0] ^= 1
    assert _scene_api._encode_image_binary(b, "auto", None) is not first
    assert shared.hits == hits + 1


def test_handles_share_their_props_type_hints():
    """viser evaluated typing.get_type_hints for every handle it made (27 % of a connect's CPU);
    after share_prop_hints, once per props class, with the same hints."""
    import functools
    from typing import get_type_hints

    import viser
    from viser import _assignable_props_api as api

    from app.viser_compat import share_prop_hints

    shared = share_prop_hints()
    assert share_prop_hints() is shared
    assert not isinstance(api.AssignablePropsBase.__dict__["_prop_hints"], functools.cached_property)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        a = server.scene.add_box("/a", color=(1, 0, 0), dimensions=(1, 1, 1))
        b = server.scene.add_box("/b", color=(0, 1, 0), dimensions=(1, 1, 1), position=(1, 2, 3))
        assert a._prop_hints is b._prop_hints                          # one evaluation for the class
        assert a._prop_hints == get_type_hints(type(a._impl.props))    # what viser computed itself
        b.position = (4.0, 5.0, 6.0)                                   # the hints still cast what is set
        assert b.position.dtype == np.float64 and tuple(b.position) == (4.0, 5.0, 6.0)
        button = server.gui.add_button("press")
        button.label = "pressed"
        assert button.label == "pressed" and type(button._impl.props) in shared
    finally:
        server.stop()


def test_the_demo_file_is_decoded_once_and_each_session_has_its_own_arrays(tmp_path):
    """Every new tab starts from the demo: decoded once per version of the file, equal to a plain
    load, no array shared between two sessions."""
    from boards import Session
    from boards.session import _decoded_session_file

    demo = Session.demo()
    hits = _decoded_session_file.cache_info().hits
    again = Session.demo()
    assert _decoded_session_file.cache_info().hits == hits + 1
    assert again == demo == Session.load(demo_path := (ROOT / "assets" / "demo.idb"))
    for a, b in zip(demo.boards["data"].items, again.boards["data"].items):
        assert not np.shares_memory(np.asarray(a.data.u), np.asarray(b.data.u))
    # another version of a file is decoded anew (its time and size are in the key)
    f = tmp_path / "s.idb"
    f.write_bytes(demo_path.read_bytes())
    st = f.stat()
    first = _decoded_session_file(str(f), st.st_mtime_ns, st.st_size)
    Session().save(f)
    st2 = f.stat()
    assert _decoded_session_file(str(f), st2.st_mtime_ns, st2.st_size) != first


def test_plotly_parses_each_property_path_once():
    """plotly's key-path parse, memoised by share_key_paths: the same tuples, figures identical."""
    from plotly import basedatatypes as bd

    from figures.plotly_compat import share_key_paths

    parse = share_key_paths()
    assert share_key_paths() is parse and bd._str_to_dict_path_full is parse
    for path in ("xaxis.title.text", "xaxis_type", "annotations[2].font.size", "legend_font_size"):
        assert parse(path) == parse.__wrapped__(path)
    hits = parse.cache_info().hits

    def fig():
        f = go.Figure(go.Scatter(x=[1, 2], y=[3, 4]))
        f.update_layout(xaxis_type="log", xaxis_title_text="f", legend=dict(font=dict(size=9)))
        return f.to_json()

    first = fig()
    assert fig() == first and parse.cache_info().hits > hits


def test_figure_json_is_plotlys_and_leaves_the_figure_alone():
    """figures.plotly_compat.figure_json: the string plotly's to_json makes, for the app's own
    figures (subplots, numpy arrays, annotations) and one with frames; the figure is unchanged."""
    import viser

    from app.viser_compat import set_plotly_figure
    from figures.plotly_compat import figure_json

    rng = np.random.default_rng(0)
    fig = make_subplots(rows=2, cols=1, subplot_titles=("a", "b"))
    fig.add_trace(go.Scatter(x=np.logspace(-2, 1, 50), y=rng.standard_normal(50), name="m"), row=1, col=1)
    fig.add_trace(go.Scatter(x=np.arange(5), y=np.arange(5, dtype=np.int64) * 3), row=2, col=1)
    fig.update_xaxes(type="log", row=1, col=1)
    framed = go.Figure(go.Scatter(x=[0, 1], y=[1, 0]), frames=[go.Frame(data=[go.Scatter(x=[1, 2], y=[2, 1])])])
    for f in (fig, framed, go.Figure()):
        before = f.to_dict()
        assert figure_json(f) == f.to_json()
        assert json.dumps(f.to_dict(), default=str) == json.dumps(before, default=str)   # untouched
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        for config in (None, {"displaylogo": False}):
            mine, theirs = (server.gui.add_plotly(go.Figure(), config=config) for _ in range(2))
            set_plotly_figure(mine, fig)
            theirs.figure = fig
            assert mine.figure is fig and mine._plotly_json_str == theirs._plotly_json_str
    finally:
        server.stop()
