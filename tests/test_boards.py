"""Items, boards and icons (headless)."""
import io

import control
import numpy as np
import pytest
from PIL import Image
from scipy import signal

from boards import Board
from boards.icons import ICON_H, ICON_W, hex_to_rgb
from boards.items import ControllerItem, DataItem, FrequencyItem, ModelItem
from engines.data import DataError, FreqData, TimeData
from engines.estimate import ARX, Estimate
from engines.lti import tf_q


@pytest.fixture
def data_item(rng):
    u = rng.standard_normal(400)
    y = signal.lfilter([0, 0.5, 0.2], [1, -1.2, 0.5], u) + 0.01 * rng.standard_normal(400)
    return DataItem(TimeData(u, y, Ts=0.1, name="exp"))


@pytest.fixture
def model_item(data_item):
    return ModelItem(ARX(2, 2, 1).fit(data_item.data), name="arx")


def _curve_pixels(img, color):
    """Boolean mask of pixels drawn in (about) the item's colour."""
    rgb = np.array(hex_to_rgb(color))
    return np.all(np.abs(img.astype(int) - rgb) < 40, axis=2)


# --------------------------------------------------------------------------------------------
# items
# --------------------------------------------------------------------------------------------
def test_item_fields_and_unique_ids(data_item):
    ids = {DataItem(data_item.data).id for _ in range(200)}
    assert len(ids) == 200
    assert len(data_item.id) == 12 and data_item.kind == "data"
    assert data_item.name == "exp"
    assert data_item.color.startswith("#") and len(data_item.color) == 7
    assert "T" in data_item.created  # ISO 8601
    with pytest.raises(DataError, match="hex colour"):
        data_item.color = "red"
    with pytest.raises(DataError, match="TimeData"):
        DataItem(np.ones(3))
    with pytest.raises(DataError, match="FreqData"):
        FrequencyItem(data_item.data)
    with pytest.raises(DataError, match="Estimate"):
        ModelItem(tf_q([1], [1, -0.5]))
    with pytest.raises(DataError, match="discrete"):
        ControllerItem(control.tf([1], [1, 1]))


def test_model_info_has_order_stability_poles_fit_method_settings(model_item):
    txt = model_item.info()
    est = model_item.estimate
    for word in ("order: 2", "stable", "poles:", "fit:", "method: ARX", "na = 2", "nb = 2", "data: exp"):
        assert word in txt, word
    # the poles shown are the model's: 1.2 z^-1 ... -> 0.6 ± 0.3742i
    p = np.roots(est.details["A"])
    assert f"{p.real.max():.4g}" in txt
    assert f"{est.fit:.4g}" in txt
    unstable = ModelItem(Estimate(model=tf_q([0, 1], [1, -1.5], 1.0), method="imported"))
    assert "**unstable**" in unstable.info()


def test_other_infos(data_item):
    assert "samples: 400" in data_item.info() and "Ts = 0.1" in data_item.info()
    w = np.logspace(-1, 1, 20)
    f = FrequencyItem(FreqData(w, 1 / (1j * w + 1), name="f"), is_weight=True)
    assert "weighting" in f.info() and "20 frequencies" in f.info()
    c = ControllerItem(tf_q([0.8, -0.6], [1, -1], 0.01), name="PI")
    assert "marginally stable" in c.info() and "poles: 1" in c.info()
    from engines.robust import RST

    r = ControllerItem(RST([1, -0.11], [0.1344, -0.091], [0.0499]), Ts=0.005, name="C0")
    assert r.is_rst and r.Ts == 0.005
    assert "T = [0.0499]" in r.info()
    np.testing.assert_allclose(r.lti(np.exp(0.3j)), (0.1344 - 0.091 * np.exp(-0.3j)) / (1 - 0.11 * np.exp(-0.3j)))


def test_copy_keeps_payload_new_id(model_item):
    c = model_item.copy()
    assert c.id != model_item.id and c.name == "arx (copy)"
    assert c.estimate is model_item.estimate  # immutable payload shared
    assert model_item.id in c.origin


# --------------------------------------------------------------------------------------------
# icons
# --------------------------------------------------------------------------------------------
def test_icon_shape_colour_png(data_item, model_item):
    for it in (data_item, model_item):
        img = it.icon_rgb()
        assert img.shape == (ICON_H, ICON_W, 3) == (96, 128, 3) and img.dtype == np.uint8
        assert _curve_pixels(img, it.color).sum() > 100  # a curve in the item's colour
        assert img[1:-1, 1:-1].mean() > 200  # light background
        png = it.icon_png()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        np.testing.assert_array_equal(np.asarray(Image.open(io.BytesIO(png))), img)


def test_icon_bode_shape_follows_the_model():
    """Low-pass: curve high on the left, low on the right; high-pass the opposite."""
    def curve_rows(sys):
        it = ControllerItem(sys, color="#d62728")
        mask = _curve_pixels(it.icon_rgb(), it.color)
        cols = np.flatnonzero(mask.any(axis=0))
        left = np.flatnonzero(mask[:, cols[2]]).mean()
        right = np.flatnonzero(mask[:, cols[-3]]).mean()
        return left, right

    lo_l, lo_r = curve_rows(tf_q([0.1], [1, -0.9], 1.0))
    assert lo_l < lo_r - 30  # image rows grow downwards: low-pass starts high
    hi_l, hi_r = curve_rows(tf_q([1, -1], [1, -0.5], 1.0))
    assert hi_l > hi_r + 30


def test_icon_time_data_follows_signal():
    y = np.r_[np.zeros(500), np.ones(500)]  # a step: low half then high half
    it = DataItem(TimeData(np.ones(1000), y, name="step"), color="#1f77b4")
    mask = _curve_pixels(it.icon_rgb(), it.color)
    rows = [np.flatnonzero(mask[:, c]).mean() for c in (20, 100)]
    assert rows[0] > rows[1] + 40


def test_icon_cached_until_change(model_item):
    a = model_item.icon_rgb()
    assert model_item.icon_rgb() is a  # cached
    model_item.color = "#2ca02c"
    b = model_item.icon_rgb()
    assert b is not a and _curve_pixels(b, "#2ca02c").sum() > 100 and _curve_pixels(b, "#ff7f0e").sum() < 5
    model_item.name = "renamed"  # the name is not drawn: same icon
    assert model_item.icon_rgb() is b


def test_icon_frd_and_degenerate():
    w = np.logspace(0, 2, 50)
    frd = control.frd(1 / (1j * w + 10), w)
    it = ModelItem(Estimate(model=frd, method="spectral"), color="#9467bd")
    assert _curve_pixels(it.icon_rgb(), it.color).sum() > 50
    flat = ControllerItem(control.tf([2.0], [1.0], 1.0))  # static gain: a flat line, no crash
    assert flat.icon_rgb().shape == (96, 128, 3)
    const = DataItem(TimeData(np.zeros(10), np.zeros(10)))
    assert const.icon_rgb().shape == (96, 128, 3)


# --------------------------------------------------------------------------------------------
# boards
# --------------------------------------------------------------------------------------------
def test_board_operations(data_item, rng):
    events = []
    b = Board("data", on_change=lambda board, msg: events.append(msg))
    it2 = DataItem(TimeData(rng.standard_normal(10), rng.standard_normal(10), name="two"))
    b.add(data_item)
    b.add(it2)
    assert [i.id for i in b.items] == [data_item.id, it2.id]
    b.select(data_item.id)
    assert b.selected == [data_item.id]
    b.select(it2.id, add=True)
    assert b.selected == [data_item.id, it2.id]
    b.select(data_item.id, add=True)  # toggles out
    assert b.selected == [it2.id]
    b.select(data_item.id)
    assert b.selected == [data_item.id]
    c = b.copy(data_item.id)
    assert b.items[1] is c and c.name == "exp (copy)" and c.id != data_item.id
    b.rename(c.id, "third")
    assert b.get(c.id).name == "third"
    assert "**third**" in b.info(c.id)
    b.delete(data_item.id)
    assert data_item.id not in b and b.selected == []
    b.clear_selection()
    assert any(m and m.startswith("rename") for m in events) and any(m and m.startswith("delete") for m in events)


def test_board_errors(data_item, model_item):
    b = Board("data")
    b.add(data_item)
    with pytest.raises(DataError, match="cannot go on the data board"):
        b.add(model_item)
    with pytest.raises(DataError, match="already"):
        b.add(data_item)
    for fn in (b.get, b.delete, b.select, b.copy, b.info):
        with pytest.raises(DataError, match="no item"):
            fn("nope")
    with pytest.raises(DataError, match="non-empty"):
        b.rename(data_item.id, "  ")
    with pytest.raises(DataError, match="kind"):
        Board("plants")
