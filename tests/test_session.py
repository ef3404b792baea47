"""Session: round trip of session files, actions, drag & drop, transactions, the demo session."""
import io
import json
import zipfile
from pathlib import Path

import control
import numpy as np
import pytest

from boards import Session
from boards.items import DataItem, FrequencyItem, ModelItem
from boards.session import FORMAT_VERSION
from engines.data import DataError, FreqData, TimeData
from engines.estimate import ARX, Estimate
from engines.lti import freqresp, tf_q

ASSETS = Path(__file__).resolve().parent.parent / "assets"
W = np.linspace(0.05, 600, 40)


@pytest.fixture(scope="module")
def demo():
    return Session.demo()


def _fresh_demo():
    from boards.demo import build_demo

    return build_demo()


@pytest.fixture
def full(rng):
    """A session with items of every kind and estimates with covariances."""
    s = _fresh_demo()
    d = s.find(s.slots["working_data"])
    s.identify_open_loop(ARX(2, 2, 1), name="arx open loop")
    s.identify_closid("indirect", structure=ARX(3, 3, 1))
    s.identify_closid("tailor_made", nb=2, nf=3)
    s.identify_closid("spectral")  # FrequencyResponseData model
    w = np.logspace(-1, 2, 30)
    s.add(FrequencyItem(FreqData(w, 1 / (1j * w / 10 + 1), name="weight"), is_weight=True))
    ss = control.ss([[0.5, 0.1], [0, 0.2]], [[1, 0], [0, 1]], [[1, 1], [0, 1]], [[0, 0], [0.1, 0]], 0.005)
    s.add(ModelItem(Estimate(model=ss, method="imported", covariance=np.eye(3), parameters=np.ones(3),
                             details={"tuple": (1, 2.5, "x"), "nan": float("nan"), "nested": {"a": [np.arange(3)]},
                                      "data": d.data, "complex": 1 + 2j}),
                    name="mimo"))
    s.models.select(s.models.items[0].id)
    s.models.select(s.models.items[2].id, add=True)
    s.set_slot("validation_data", s.data.items[1].id)
    return s


# --------------------------------------------------------------------------------------------
# round trip
# --------------------------------------------------------------------------------------------
def test_round_trip_equal(full, tmp_path):
    p = full.save(tmp_path / "s.idb")
    s2 = Session.load(p)
    assert s2 == full
    assert s2.slots == full.slots and s2.log == full.log
    assert s2.models.selected == full.models.selected
    for a, b in zip(full.items(), s2.items()):
        assert type(a) is type(b) and a.id == b.id and a.name == b.name and a.color == b.color
        assert a.origin == b.origin and a.created == b.created and a.description == b.description
        if a.kind in ("data", "frequency"):
            assert a.data == b.data
        if a.kind == "frequency":
            assert a.is_weight == b.is_weight
        if a.kind == "controller":
            assert type(a.controller) is type(b.controller)
            np.testing.assert_array_equal(freqresp(a.lti, W), freqresp(b.lti, W))
        if a.kind == "model":
            ea, eb = a.estimate, b.estimate
            assert (ea.method, ea.settings.keys(), ea.fit, ea.loss, ea.data_name) == \
                   (eb.method, eb.settings.keys(), eb.fit, eb.loss, eb.data_name)
            for k in ("parameters", "covariance"):
                if getattr(ea, k) is None:
                    assert getattr(eb, k) is None
                else:
                    np.testing.assert_array_equal(getattr(ea, k), getattr(eb, k))
            if isinstance(ea.model, control.FrequencyResponseData):
                np.testing.assert_array_equal(ea.model.omega, eb.model.omega)
            else:
                assert type(ea.model) is type(eb.model)
                np.testing.assert_array_equal(freqresp(ea.model, W), freqresp(eb.model, W))
    mimo = s2.models.by_name("mimo").estimate.details
    assert mimo["tuple"] == (1, 2.5, "x") and np.isnan(mimo["nan"]) and mimo["complex"] == 1 + 2j
    np.testing.assert_array_equal(mimo["nested"]["a"][0], np.arange(3))
    assert mimo["data"] == full.find(full.slots["working_data"]).data
    arx = s2.models.by_name("arx open loop").estimate
    assert arx.settings == {"structure": "ARX", "na": 2, "nb": 2, "nk": 1}
    assert arx.covariance.shape == (4, 4) and np.all(np.linalg.eigvalsh(arx.covariance) > 0)


def test_round_trip_is_byte_stable(full, tmp_path):
    b1 = full.to_bytes()
    assert full.to_bytes() == b1
    assert Session.from_bytes(b1).to_bytes() == b1


def test_session_file_layout_and_no_pickle(full):
    zf = zipfile.ZipFile(io.BytesIO(full.to_bytes()))
    assert sorted(zf.namelist()) == ["arrays.npz", "session.json"]
    doc = json.loads(zf.read("session.json"))
    assert doc["format"] == "identboard-session" and doc["version"] == FORMAT_VERSION
    assert {"items", "boards", "slots", "log"} <= set(doc)
    arrays = np.load(io.BytesIO(zf.read("arrays.npz")), allow_pickle=False)
    assert all(arrays[k].dtype != object for k in arrays.files)


def test_unstorable_details_dropped_and_listed():
    s = Session()
    s.add(ModelItem(Estimate(model=tf_q([0, 1], [1, -0.5]), method="m", details={"fn": print, "ok": 3}), name="m"))
    s2 = Session.from_bytes(s.to_bytes())
    det = s2.models.items[0].estimate.details
    assert det["ok"] == 3 and "fn" not in det and det["_not_stored"] == ["fn"]
    assert "not stored in session files: fn" in s2.models.items[0].info()
    assert s2 == s  # equal up to what cannot be stored, and says so


def _rewrite(data, edit_doc=None, drop=None):
    zin = zipfile.ZipFile(io.BytesIO(data))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as zout:
        for name in zin.namelist():
            if name == drop:
                continue
            payload = zin.read(name)
            if name == "session.json" and edit_doc is not None:
                doc = json.loads(payload)
                edit_doc(doc)
                payload = json.dumps(doc).encode()
            zout.writestr(name, payload)
    return out.getvalue()


def test_other_versions_and_damaged_files(demo, tmp_path):
    good = demo.to_bytes()
    with pytest.raises(DataError, match="older than the oldest"):
        Session.from_bytes(_rewrite(good, lambda d: d.update(version=0)))
    with pytest.raises(DataError, match="newer identboard"):
        Session.from_bytes(_rewrite(good, lambda d: d.update(version=FORMAT_VERSION + 1)))
    with pytest.raises(DataError, match="not an identboard session file"):
        Session.from_bytes(_rewrite(good, lambda d: d.update(format="other")))
    with pytest.raises(DataError, match="valid format version"):
        Session.from_bytes(_rewrite(good, lambda d: d.update(version="1")))
    with pytest.raises(DataError, match="arrays.npz is missing"):
        Session.from_bytes(_rewrite(good, drop="arrays.npz"))
    with pytest.raises(DataError, match="not a zip"):
        Session.from_bytes(b"hello world")
    with pytest.raises(DataError, match="damaged"):
        Session.from_bytes(_rewrite(good, lambda d: d["boards"]["data"]["order"].append("xyz")))
    with pytest.raises(DataError, match="damaged"):
        Session.from_bytes(_rewrite(good, lambda d: d["items"][0]["payload"].update(u={"bad": 1}) or
                                    d["items"][0]["payload"].update(u="zzz")))
    with pytest.raises(DataError, match="does not exist"):
        Session.load(tmp_path / "nope.idb")
    big = tmp_path / "big.idb"
    with open(big, "wb") as fh:
        fh.truncate(300 * 1024 * 1024)  # sparse
    with pytest.raises(DataError, match="refused"):
        Session.load(big)


# --------------------------------------------------------------------------------------------
# actions
# --------------------------------------------------------------------------------------------
def test_actions_put_results_on_boards_and_log(demo):
    s = Session.from_bytes(demo.to_bytes())
    calls = []
    s.listeners.append(lambda sess: calls.append(sess.version))
    v0, n_log = s.version, len(s.log)
    m = s.identify_closid("indirect", structure={"structure": "ARX", "na": 3, "nb": 3, "nk": 1})
    assert s.version == v0 + 1 and calls == [v0 + 1]  # one notification per action
    assert m in s.models.items and m.kind == "model"
    assert m.origin == "estimated by closid.indirect from data 'maglev experiment' with controller 'maglev C0'"
    assert len(s.log) > n_log and "identify_closid indirect" in s.log[-1]
    # the indirect method recovers the maglev plant's unstable pole pair (1.153, 0.867 per [HVB] (15))
    p = np.abs(control.poles(m.model))
    assert np.sum(p > 1) == 1 and abs(p.max() - 1.153) < 0.05
    for method, kw in [("two_stage", {"structure": ARX(2, 2, 1)}), ("tailor_made", {"nb": 2, "nf": 3}),
                       ("coprime", {"structure": ARX(3, 3, 1)}), ("dual_youla", {"structure": ARX(3, 3, 1)}),
                       ("spectral", {})]:
        it = s.identify_closid(method)if not kw else s.identify_closid(method, **kw)
        assert it.estimate.method.startswith("closid") and it in s.models.items
    assert len({it.name for it in s.models.items}) == len(s.models.items)


def test_fit_freqid_and_orttool(demo):
    s = Session.from_bytes(demo.to_bytes())
    f = s.frequency.by_name("flexible FRF")
    m = s.fit_freqid(f.id, 4, 2, method="ls", domain="continuous")
    assert m.estimate.method.startswith("freqid") and "flexible FRF" in m.origin
    pi = s.data.by_name("PI loop")

    mo = s.fit_orttool(pi.id, poles=[0.6, 0.6], n=6)
    assert mo.kind == "model" and "orttool" in mo.estimate.method


def test_design_robust(demo):
    s = Session.from_bytes(demo.to_bytes())
    c = s.design_robust(starts=2, maxfev=200)
    assert c.kind == "controller" and c.is_rst and c.Ts == 0.005
    assert "robust margin" in c.description
    plant = s.models.by_name("robust plant")
    # the filtered LS estimate of (beta, gamma) is close to the simulation truth (2.0203, 0.9217)
    np.testing.assert_allclose(plant.estimate.parameters, [2.0203, 0.9217], rtol=0.05)
    assert plant.estimate.covariance.shape == (2, 2)


def _state(s):
    return s.to_bytes(), s.version, list(s.log), dict(s.slots)


@pytest.mark.parametrize("action", [
    lambda s: s.identify_open_loop(ARX(400, 400, 1)),                          # orders too high for N
    lambda s: s.identify_open_loop({"structure": "ARX", "na": -1, "nb": 2}),     # bad order
    lambda s: s.identify_closid("two_stage", structure=ARX(2, 2, 1), require_stable=True),  # unstable
    lambda s: s.identify_closid("indirect"),                                    # no structure
    lambda s: s.identify_closid("magic", structure=ARX(2, 2, 1)),               # unknown method
    lambda s: s.identify_closid("tailor_made", nb=0, nf=2),                     # bad order
    lambda s: s.fit_freqid(s.frequency.items[0].id, -1, 2),                     # bad order
    lambda s: s.fit_freqid(s.data.items[0].id, 2, 2),                           # wrong kind
    lambda s: s.fit_orttool(s.data.items[0].id, poles=[1.5], n=3),              # unstable basis pole
    lambda s: s.design_robust(zeta_min=0.99, omega_min=3.0, require_feasible=True, starts=1, maxfev=20),
    lambda s: s.drop(s.models.items[0].id, "working_data"),                     # model into working data
    lambda s: s.drop(s.data.items[0].id, "freqid"),
    lambda s: s.drop(s.data.items[0].id, "controller"),
    lambda s: s.drop(s.data.items[0].id, "nowhere"),
    lambda s: s.set_slot("current_controller", s.data.items[0].id),
    lambda s: s.import_lti([[1, 0, 0], [0, 1, 0.5]]),                           # improper
    lambda s: s.import_file(b"u,y\n1,x\n", "bad.csv", Ts=1),
    lambda s: s.rename(s.data.items[0].id, ""),
])
def test_failed_action_leaves_session_unchanged(demo, action):
    s = Session.from_bytes(demo.to_bytes())
    s.identify_open_loop(ARX(2, 2, 1))  # so that there is a model to drop
    before = _state(s)
    called = []
    s.listeners.append(lambda sess: called.append(1))
    with pytest.raises(DataError):
        action(s)
    assert _state(s) == before and called == []


def test_transaction_rolls_back_partial_changes(demo):
    s = Session.from_bytes(demo.to_bytes())
    before = _state(s)
    first = s.data.items[0]
    # a bug (not a DataError) is rolled back and reaches the caller as it was raised
    with pytest.raises(RuntimeError, match="^engine crashed$"):
        with s.transaction("boom"):
            s.add(DataItem(TimeData(np.ones(4), np.ones(4), name="new")))
            s.rename(first.id, "changed")
            s.set_slot("validation_data", first.id)
            s.data.select(first.id)
            first.color = "#000000"
            s.delete(s.controllers.items[0].id)
            raise RuntimeError("engine crashed")
    assert _state(s) == before and first.name == "maglev experiment"


# --------------------------------------------------------------------------------------------
# drag & drop, slots, imports, exports
# --------------------------------------------------------------------------------------------
def test_drop_zones(demo):
    s = Session.from_bytes(demo.to_bytes())
    pi, frf = s.data.by_name("PI loop"), s.frequency.by_name("flexible FRF")
    pic, c0 = s.controllers.by_name("PI controller"), s.controllers.by_name("maglev C0")
    assert "validation data" in s.drop(pi.id, "validation_data") and s.slots["validation_data"] == pi.id
    # a drop on a tool is that tool's input (its panel chooses it): no slot changes (issue 13)
    slots = dict(s.slots)
    assert "CLOSID" in s.drop(pi.id, "closid") and s.slots == slots
    s.drop(pic.id, "current_controller")
    assert s.slots["current_controller"] == pic.id
    slots = dict(s.slots)
    assert "robust design" in s.drop(c0.id, "robust") and s.slots == slots
    assert "FREQID" in s.drop(frf.id, "freqid") and s.slots == slots
    n = len(s.data)
    msg = s.drop(pi.id, "data")
    assert len(s.data) == n + 1 and s.data.items[2].name == "PI loop (copy)" and "copied" in msg
    m = s.drop(pic.id, "model")
    mod = s.models.items[-1]
    assert "models" in m and mod.name == "PI controller (model)"
    np.testing.assert_allclose(freqresp(mod.model, W[:5]), freqresp(pic.lti, W[:5]))
    s.drop(mod.id, "frequency")
    fr = s.frequency.items[-1]
    assert fr.origin.startswith("frequency response of model") and fr.data.Ts == 0.01
    s.drop(mod.id, "evaluate")
    assert mod.id in s.models.selected
    s.drop(frf.id, "evaluate")            # frequency data: overlaid on the Bode view (selected)
    assert frf.id in s.frequency.selected
    s.drop(pi.id, "bin")
    assert pi.id not in s.data and s.slots["validation_data"] is None and pi.id not in s.slots.values()
    slots = dict(s.slots)
    assert "evaluation views" in s.drop(s.data.items[0].id, "evaluate") and s.slots == slots
    with pytest.raises(DataError, match="no item"):
        s.drop("missing", "bin")


def test_import_file_guesses_kind_and_export_round_trip(demo, tmp_path):
    s = Session.from_bytes(demo.to_bytes())
    for it in list(s.items()):
        for fmt in ("mat", "npz", "csv"):
            fname, data = s.export_item(it.id, fmt)
            assert fname.endswith("." + fmt)
            new = s.import_file(data, fname)
            assert new.kind == it.kind, (it.name, fmt)
            assert new.origin == f"imported from file {fname}"
            if it.kind in ("data", "frequency"):
                np.testing.assert_array_equal(new.data.H if it.kind == "frequency" else new.data.y,
                                              it.data.H if it.kind == "frequency" else it.data.y)
            else:
                np.testing.assert_allclose(freqresp(new.lti, W[:8]), freqresp(it.lti, W[:8]), rtol=1e-10)
    assert s.controllers.items[0].is_rst  # RST kept through .mat (R, S, T variables)
    assert any(c.is_rst and c.origin.endswith(".mat") for c in s.controllers.items)


def test_import_errors_name_the_problem():
    s = Session()
    with pytest.raises(DataError, match="'x'"):
        s.import_file(b"u,y\n1,2\n3,x\n", "bad.csv", Ts=1)
    with pytest.raises(DataError, match="unknown file type|file type is unknown"):
        s.import_file(b"1,2", "noext")
    with pytest.raises(DataError, match="empty"):
        s.import_file(b"", "e.csv")
    assert s.version == 0 and s.log == []


def test_import_lti_and_slot_checks():
    s = Session()
    c = s.import_lti("[0.1344 -0.091; 1 -0.11]", Ts=0.005)
    assert c.kind == "controller" and s.slots["current_controller"] == c.id
    np.testing.assert_allclose(freqresp(c.lti, W), freqresp(tf_q([0.1344, -0.091], [1, -0.11], 0.005), W))
    m = s.import_lti(np.block([[np.array([[0.9]]), np.ones((1, 1))], [np.ones((1, 1)), np.zeros((1, 1))]]),
                     form="abcd", nstates=1, Ts=0.1, kind="model", name="first order")
    assert m.name == "first order" and m.model.nstates == 1
    with pytest.raises(DataError, match="slot must be"):
        s.set_slot("best_data", None)
    with pytest.raises(DataError, match="must be a data item"):
        s.set_slot("working_data", c.id)
    with pytest.raises(DataError, match="no item"):
        s.find("zzz")
    with pytest.raises(DataError, match="slot is empty"):
        s.identify_open_loop(ARX(1, 1, 1))
    with pytest.raises(DataError, match="kind must be"):
        s.import_lti([[0, 1], [1, 0.5]], kind="data")


# --------------------------------------------------------------------------------------------
# the demo session
# --------------------------------------------------------------------------------------------
def test_demo_contents(demo):
    names = {it.name: it for it in demo.items()}
    assert {"maglev experiment", "PI loop", "flexible FRF", "maglev C0", "PI controller"} <= set(names)
    mag = names["maglev experiment"].data
    assert (mag.N, mag.Ts) == (1000, 0.005) and mag.r1 is not None
    pi = names["PI loop"].data
    assert pi.N == 2000 and pi.r1 is not None and pi.r2 is not None
    frf = names["flexible FRF"].data
    assert frf.K == 300 and frf.Ts is None and np.all(np.diff(np.log(frf.omega)) > 0)
    # two lightly damped resonances: two sharp peaks in |H|
    mag_db = 20 * np.log10(np.abs(frf.H))
    peaks = np.flatnonzero((mag_db[1:-1] > mag_db[:-2]) & (mag_db[1:-1] > mag_db[2:]) & (mag_db[1:-1] > mag_db.min() + 25))
    assert len({int(frf.omega[i + 1] // 20) for i in peaks}) >= 2
    assert demo.slots["working_data"] == names["maglev experiment"].id
    assert demo.slots["current_controller"] == names["maglev C0"].id
    # maglev C0 is eta_i of [HVB] §6.1; with the plant (15) it gives the published closed-loop
    # poles 0.89 ± 0.26i, 0.23 (ALGORITHMS §5.10, test 1)
    c0 = names["maglev C0"]
    A, B = np.array([1, -2.0203, 1]), np.array([0, 0.9217, 0.9217])
    R, S = np.asarray(c0.controller.R), np.asarray(c0.controller.S)
    Ac = np.polyadd(np.convolve(A, R)[::-1], np.convolve(B, S)[::-1])[::-1]
    lam = np.sort_complex(np.roots(Ac))
    np.testing.assert_allclose(lam, np.sort_complex(np.array([0.2300, 0.8900 - 0.2600j, 0.8900 + 0.2600j])), atol=5e-3)
    from engines.lti import is_stable, loop_ss

    assert is_stable(loop_ss(tf_q([0, 0.1, 0.05], [1, -1.3, 0.45], 0.01), names["PI controller"].lti))


def test_demo_file_is_deterministic_and_current():
    built = _fresh_demo().to_bytes()
    assert _fresh_demo().to_bytes() == built
    shipped = (ASSETS / "demo.idb").read_bytes()
    if shipped == built:
        return
    a, b = Session.from_bytes(shipped), Session.from_bytes(built)
    da, aa = a.to_state()
    db, ab = b.to_state()
    assert da == db, "assets/demo.idb is stale: run python assets/make_demo.py"
    differ = {k for k in aa if not np.array_equal(aa[k], ab[k])}
    maglev = a.data.by_name("maglev experiment")
    mk = {v for v in da["items"][0]["payload"].values() if isinstance(v, str) and v in aa}
    assert da["items"][0]["id"] == maglev.id and differ <= mk, "assets/demo.idb is stale: run python assets/make_demo.py"
    pytest.skip("engines.scenarios.maglev_experiment changed since assets/demo.idb was built: "
                "re-run python assets/make_demo.py")


# --------------------------------------------------------------------------------------------
# the value encoding behind session files: arbitrary nested values round-trip exactly
# --------------------------------------------------------------------------------------------
from hypothesis import given, settings, strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

from boards.store import Packer, Unpacker  # noqa: E402

_scalars = st.one_of(st.none(), st.booleans(), st.integers(-2 ** 60, 2 ** 60), st.floats(allow_nan=True),
                     st.text(max_size=8), st.complex_numbers(allow_nan=False, allow_infinity=False))
_arrays = hnp.arrays(st.sampled_from([np.float64, np.int64, np.complex128, np.bool_]),
                     hnp.array_shapes(min_dims=0, max_dims=3, max_side=4))
_values = st.recursive(st.one_of(_scalars, _arrays),
                       lambda kids: st.one_of(st.lists(kids, max_size=4),
                                              st.tuples(kids, kids),
                                              st.dictionaries(st.text(max_size=6), kids, max_size=4)),
                       max_leaves=12)


def _same(a, b):
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape and \
            np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")
    if isinstance(a, float) and np.isnan(a):
        return isinstance(b, float) and np.isnan(b)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


@settings(max_examples=150, deadline=None)
@given(_values)
def test_value_encoding_round_trips(v):
    pk = Packer()
    enc = pk.value(v)
    doc = json.loads(json.dumps(enc, allow_nan=False))  # what session.json holds
    buf = io.BytesIO()
    from boards.store import read_npz, write_npz

    write_npz(buf, pk.arrays)
    back = Unpacker(read_npz(buf.getvalue())).value(doc)
    assert _same(v, back)
