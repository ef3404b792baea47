"""Session-level tests of the selection / validation actions (boards/selection.py)."""
import numpy as np
import pytest
from scipy.signal import lfilter

from boards.items import DataItem
from boards.session import Session
from engines.data import DataError, TimeData


def _by_name(s, kind, name):
    return next(i for i in s.boards[kind].items if i.name == name)


def _arx_session(N=1200, seed=0):
    s = Session()
    rng = np.random.default_rng(seed)
    u, e = rng.standard_normal(N), 0.2 * rng.standard_normal(N)
    y = lfilter([0, 1.0, 0.5], [1, -1.5, 0.7], u) + lfilter([1], [1, -1.5, 0.7], e)
    s.add(DataItem(TimeData(u, y, name="exp"), name="exp"))
    return s


def test_split_scan_keep_and_validate():
    s = _arx_session()
    est_it, val_it = s.split_data(fraction=0.6)
    assert est_it.data.N == 720 and val_it.data.N == 480
    assert s.slots["working_data"] == est_it.id and s.slots["validation_data"] == val_it.id
    assert np.array_equal(np.r_[est_it.data.y, val_it.data.y], _by_name(s, "data", "exp").data.y)
    sc = s.scan_orders("ARX", criterion="validation", na=range(1, 4), nb=range(1, 4), nk=1)
    assert sc.meta["data_id"] == est_it.id and sc.meta["validation_id"] == val_it.id
    assert sc.table[sc.best_index]["na"] == 2 and sc.table[sc.best_index]["nb"] >= 2
    assert sc.table[sc.best_index]["criterion"] == min(r["criterion"] for r in sc.table)
    assert "scan_orders ARX na=1..3 nb=1..3 nk=1 criterion=validation" in s.log[-1]
    n_models = len(s.boards["model"].items)
    item = s.keep_candidate(sc, sc.best_index, name="ARX best")
    assert len(s.boards["model"].items) == n_models + 1 and item.estimate.settings["na"] == 2
    rt = s.residual_analysis(item.id)
    assert rt.passed and rt.N == 480  # on the validation data
    cmp = s.compare_models([item.id])
    assert cmp.fit_simulated["ARX best"] > 80
    unc = s.model_uncertainty(item.id, omega=[0.1, 1.0])
    assert unc["bode"].magnitude_low.shape == (2,) and unc["step"] is not None and unc["poles"] is not None


def test_scan_errors_roll_back_and_name_the_problem():
    s = _arx_session(300)
    before = s.to_state()
    with pytest.raises(DataError, match="empty range"):
        s.scan_orders("ARX", na=range(1, 1), nb=2)
    with pytest.raises(DataError, match="needs validation data"):
        s.scan_orders("ARX", criterion="validation", na=1, nb=1)
    with pytest.raises(DataError, match="fraction"):
        s.split_data(fraction=0.001)
    with pytest.raises(DataError, match="no open-loop object"):
        s.scan_closid_object("tailor_made", "ARX", na=1, nb=1)
    assert s.to_state() == before


def test_closid_object_scan_and_keep():
    s = Session.demo()
    data = _by_name(s, "data", "PI loop")
    C = _by_name(s, "controller", "PI controller")
    sc = s.scan_closid_object("indirect", "ARX", data_id=data.id, controller_id=C.id, na=range(1, 5),
                              nb=range(1, 5), nk=1)
    assert sc.meta["kind"] == "closid" and sc.best is not None
    # the object of the indirect method with a PI controller on a 2nd-order plant has 3 poles
    assert sc.table[sc.best_index]["na"] >= 3
    item = s.keep_candidate(sc, sc.best_index)
    assert item.estimate.method == "closid.indirect"
    assert item.estimate.settings["structure"]["na"] == sc.table[sc.best_index]["na"]


def test_executor_scan_in_session_same_table():
    from concurrent.futures import ThreadPoolExecutor
    s = _arx_session(500)
    a = s.scan_orders("OE", nb=range(1, 3), nf=range(1, 3), nk=1)
    with ThreadPoolExecutor(2) as ex:
        b = s.scan_orders("OE", nb=range(1, 3), nf=range(1, 3), nk=1, executor=ex)
    assert a.table == b.table


def test_n4sid_model_saves_and_loads():
    from engines.estimate import N4SID
    s = _arx_session(600)
    it = s.identify_open_loop(N4SID(2), name="ss")
    s2 = Session.from_bytes(s.to_bytes())
    m2 = _by_name(s2, "model", "ss")
    assert np.allclose(np.asarray(m2.model.A), np.asarray(it.model.A))


def test_freqid_model_gets_bands_on_the_evaluation_view():
    """A FREQID least-squares fit has a covariance now: the evaluation view's Bode figure gets its
    band (headless: the same session action and view builder the panel calls), fit_max none."""
    import control
    import figures as views
    from boards.items import FrequencyItem
    from engines.data import FreqData

    w = np.logspace(-1, 1.2, 80)
    G = control.tf([1.0], [1, 0.2, 1]) + control.tf([0.5], [1, 0.3, 9])
    H = G(1j * w) * (1 + 0.03 * np.random.default_rng(0).standard_normal(w.size))
    s = Session()
    fr = s.add(FrequencyItem(FreqData(w, H, name="frf"), name="frf"))
    item = s.fit_freqid(fr.id, na=4, nb=2, method="ls", name="fq")
    unc = s.model_uncertainty(item.id, omega=w)
    b = unc["bode"]
    assert b is not None and unc["poles"] is not None and np.all(b.magnitude_high > b.magnitude_low)
    fig = views.bode([("fq", "#1f77b4", item.model)], omega=w,
                     bounds={"fq": (b.magnitude_low, b.magnitude_high)})
    assert any(t.name == "fq bounds" for t in fig.data)
    mx = s.fit_freqid(fr.id, na=4, nb=2, method="max", name="fq max")
    with pytest.raises(DataError, match="no parameter covariance"):
        s.model_uncertainty(mx.id, omega=w)
