"""Desk geometry without a browser: names and zone texts fitted so that no two boxes overlap."""
import numpy as np
import pytest

from app import layout as L

LONG = ["indirect ARX(3,3,1) on maglev experiment", "orttool red. BT 2", "maglev experiment",
        "MIMO PI controller", "wafer stepper 3x3", "Q-controller", "averyveryverylongwordwithoutanyspace",
        "PI loop", "x", "tailor-made OE(2,2,1) on maglev experiment (second run)", "robust RST · 99 %",
        "WWWWWWWWWWWWWWWWWWWWWWWW"]


def _overlap(a, b, tol=1e-9):
    return a[0] < b[2] - tol and b[0] < a[2] - tol and a[1] < b[3] - tol and b[1] < a[3] - tol


def _inside(box, area, tol=1e-9):
    return (box[0] >= area.x0 - tol and box[2] <= area.x1 + tol and box[1] >= area.y0 - tol
            and box[3] <= area.y1 + tol)


@pytest.mark.parametrize("kind", L.BOARD_KINDS)
@pytest.mark.parametrize("n", [1, 3, 7, 12, 20, 45])
def test_icon_names_never_run_into_each_other_or_out_of_their_board(kind, n):
    names = [LONG[k % len(LONG)] for k in range(n)]
    boxes = L.board_boxes(kind, names)
    area = L.AREA[kind]
    title = L.zone_texts(area)[0]
    title_box = L.label_box(title[2], title[3], title[0], title[1], anchor="top-left")
    flat = [b for icon, _t, _h, lab in boxes for b in (icon, lab)]
    for i, b in enumerate(flat):
        assert _inside(b, area), (kind, n, i, b)
        assert not _overlap(b, title_box), (kind, n, i)
        for c in flat[i + 1:]:
            assert not _overlap(b, c), (kind, n, i, b, c)
    for _icon, text, fh, _lab in boxes:
        assert text.count("\n") < L.LABEL_LINES
        assert all(L.text_width(line, fh) <= (L.CELL_W - 0.12) * fh / L.LABEL_H + 1e-9 for line in text.split("\n"))


def test_a_name_that_does_not_fit_is_cut_with_an_ellipsis_and_short_names_are_whole():
    text, _h, _dy = L.icon_label("indirect ARX(3,3,1) on maglev experiment")
    assert "…" in text and text.count("\n") == 1 and text.startswith("indirect")
    # its last word does not fit after a middle cut: the cut is at the end (no "…riment" fragment)
    assert text.endswith("…")
    assert L.icon_label("PI loop")[0] == "PI loop"
    assert L.icon_label("maglev experiment")[0] == "maglev\nexperiment"   # wrapped, not cut
    assert L.fit_text("", 1.0, 0.3) == ""


def test_zone_titles_and_hints_stay_in_their_zone_and_apart():
    for a in L.AREAS:
        texts = L.zone_texts(a)
        boxes = [L.label_box(x, y, t, h, anchor="top-left") for t, h, x, y in texts]
        for b in boxes:
            assert _inside(b, a), (a.key, b)
        if len(boxes) == 2:
            assert not _overlap(*boxes), a.key
        assert "…" not in texts[0][0], a.key       # every title is whole


@pytest.mark.parametrize("slot", list(L.SLOT_KIND))
def test_a_slotted_item_is_drawn_inside_its_slot_under_the_title(slot):
    a = L.AREA[slot]
    (cx, cy), text, (lx, ly), fh = L.slot_geometry(slot, LONG[0])
    icon = (cx - L.ICON_W * L.SLOT_ICON / 2, cy - L.ICON_H * L.SLOT_ICON / 2,
            cx + L.ICON_W * L.SLOT_ICON / 2, cy + L.ICON_H * L.SLOT_ICON / 2)
    lab = L.label_box(lx, ly, text, fh)
    t, th, tx, ty = L.zone_texts(a)[0]
    title = L.label_box(tx, ty, t, th, anchor="top-left")
    for b in (icon, lab, title):
        assert _inside(b, a), (slot, b)
    assert not _overlap(icon, lab) and not _overlap(icon, title) and not _overlap(lab, title)


def test_the_desk_is_squarish_so_a_tool_panel_costs_little_scale():
    """With a tool panel open the canvas is about square: the desk's view is at most 1.25 times as
    wide as tall (it was 1.6)."""
    w, h = L.VIEW_X1 - L.VIEW_X0, L.VIEW_Y1 - L.VIEW_Y0
    assert 1.0 <= w / h <= 1.25
    # the label height on screen for a 940 x 900 canvas (1500 x 900 window with a tool open)
    px_per_unit = min(940 / w, 900 / h) / 1.02
    assert L.LABEL_H * px_per_unit >= 11


@pytest.mark.parametrize("step", [0, 1, 2, 3])
def test_the_first_run_guide_fits_its_zone_under_the_title_and_is_whole(step):
    """Each step's panel (and the last one, which points to the lab) inside its zone, below the
    zone's title, its text whole (no "…") and no wider or taller than the panel."""
    from app import guide as G

    body, zone = G.STEPS[step] if step < len(G.STEPS) else (G.DONE_TEXT, "evaluate")
    x0, y0, x1, top = G.panel_box(zone)
    a = L.AREA[zone]
    t, th, tx, ty = L.zone_texts(a)[0]
    title = L.label_box(tx, ty, t, th, anchor="top-left")
    assert _inside((x0, y0, x1, top), a) and not _overlap((x0, y0, x1, top), title)
    text, font = G.panel_text("first run · step 3 of 3   ✓ ✓ ○", body, x1 - x0, top - y0)
    assert "…" not in text and font >= 0.2, (zone, font, text)
    assert max(L.text_width(ln, font) for ln in text.split("\n")) <= x1 - x0 - 2 * G.PAD
    assert (text.count("\n") + 1) * G.LINE * font + 2 * G.PAD <= top - y0 + 1e-9
    assert text.split("\n")[1].startswith(" ".join(body.split()[:2]))   # the step's own text, whole
    if step == 3:
        assert "experiment" in text and "lab" in text


def test_a_cut_name_keeps_the_ending_that_tells_a_fit_from_its_reductions():
    """Issue 30 item 5: a fit and its reductions read apart on the desk (the cut is in the middle)."""
    names = ["orttool n=6 on PI loop"] + [f"orttool n=6 on PI loop red. {m} {k}" for m, k in
                                           (("BT", 4), ("BT", 3), ("SP", 4), ("SP", 2))]
    texts = [L.icon_label(n)[0] for n in names]
    assert len(set(texts)) == len(texts), texts
    for n, t in zip(names[1:], texts[1:]):
        assert t.startswith("orttool") and "…" in t and t.endswith(n[-4:]), (n, t)
        assert all(L.text_width(ln, L.LABEL_H) <= L.CELL_W - 0.12 for ln in t.split("\n"))
    # a long last word keeps its end; a name that fits is not touched
    t = L.fit_name("averyveryverylongwordwithoutanyspace", 1.8, 0.27)
    assert t.endswith("space") and "…" in t and t.startswith("avery")
    assert L.fit_name("PI loop 2", 1.8, 0.27) == "PI loop 2"
    # no fragment of a word after the cut: "ARX(1,1,1) on…riment" told nothing (issue 30 item 5)
    for n in ("ARX(1,1,1) on maglev experiment", "two-stage OE(2,3,1) on maglev experiment"):
        t = L.icon_label(n)[0].replace("\n", " ")
        tail = t.split("…", 1)[1] if "…" in t else ""
        assert tail == "" or n.endswith(" " + tail.strip()), (n, t)
    assert L.slot_geometry("current_controller", "Q-controller on maglev experiment 12")[1].endswith("12")


@pytest.mark.parametrize("window,canvas", [("1500x900", (1126, 900)), ("1280x720", (906, 720)),
                                           ("1280x720 with a tool panel", L.SMALL_CANVAS)])
@pytest.mark.parametrize("n", [24, 28])
def test_a_full_model_board_keeps_its_names_at_least_10_px(window, canvas, n):
    """Issue 30 item 5: 24-28 models shrank the names to 6-7 px; now the board has pages and the
    icons keep a scale whose names are >= 10 px on screen. The canvases are those measured by
    tests/test_browser_layout.py (the desk beside the side panel, and beside a tool panel)."""
    g = L.board_grid("model", n)
    names = [f"orttool n=6 on PI loop red. BT {k}" for k in range(n)]
    _pos, scale = L.grid_positions("model", n)
    px = L.LABEL_H * scale * L.px_per_unit(canvas)
    assert px >= 10.0, (window, n, px)
    assert g.pages * g.per_page >= n and g.pages > 1
    # every page's boxes inside the board, under the title and clear of the page controls
    area = L.AREA["model"]
    prev, nxt, _c = L.pager_geometry("model")
    title = L.zone_texts(area)[0]
    title_box = L.label_box(title[2], title[3], title[0], title[1], anchor="top-left")
    assert not _overlap(title_box, prev) and _inside(prev, area) and _inside(nxt, area)
    for page in range(g.pages):
        boxes = L.board_boxes("model", names[page * g.per_page:(page + 1) * g.per_page])
        for icon, _t, _h, lab in boxes:
            for b in (icon, lab):
                assert _inside(b, area) and not _overlap(b, prev) and not _overlap(b, nxt)


def test_the_pager_fits_beside_every_board_title():
    for kind in L.BOARD_KINDS:
        area = L.AREA[kind]
        t, th, tx, ty = L.zone_texts(area)[0]
        assert "…" not in t and "\n" not in t, (kind, t)
        prev, nxt, _c = L.pager_geometry(kind)
        assert not _overlap(L.label_box(tx, ty, t, th, anchor="top-left"), prev), kind
