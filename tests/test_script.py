"""Session -> Python script -> the same session: the journal of actions, ``Session.to_script``,
``identboard export-script`` and ``python FILE.py --save OUT.idb``."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from boards import Session
from boards.items import DataItem, FrequencyItem
from engines.data import DataError, TimeData
from engines.estimate import ARX, FIR, OE
from engines.lti import freqresp

ROOT = Path(__file__).resolve().parent.parent


def _response(obj):
    import control

    if isinstance(obj, control.FrequencyResponseData):
        return np.asarray(obj.frdata)
    w = np.linspace(0.01, 3.0, 40) / (obj.dt if obj.dt else 1.0)
    return freqresp(obj, w)


def assert_same_session(a, b, rtol=1e-9):
    """Item by item: same boards, order, kinds, names, descriptions; data equal; models and
    controllers with equal frequency responses (to ``rtol``); same slots (by item name)."""
    from boards.io import to_control

    for kind in a.boards:
        ia, ib = a.boards[kind].items, b.boards[kind].items
        assert [(it.name, it.description) for it in ia] == [(it.name, it.description) for it in ib], kind
        for x, y in zip(ia, ib):
            assert type(x) is type(y)
            if kind == "data":
                for k in ("u", "y", "r1", "r2"):
                    u, v = getattr(x.data, k), getattr(y.data, k)
                    assert (u is None) == (v is None) and (u is None or np.array_equal(u, v)), (x.name, k)
                assert x.data.Ts == y.data.Ts
            elif kind == "frequency":
                assert np.array_equal(x.data.omega, y.data.omega) and np.array_equal(x.data.H, y.data.H)
                assert x.is_weight == y.is_weight
            else:
                if kind == "model":
                    assert x.omega_range == y.omega_range, x.name
                hx, hy = _response(to_control(x)), _response(to_control(y))
                np.testing.assert_allclose(hy, hx, rtol=rtol, atol=rtol * np.max(np.abs(hx)), err_msg=x.name)
    name = {it.id: it.name for it in a.items()}
    name_b = {it.id: it.name for it in b.items()}
    assert {k: name.get(v) for k, v in a.slots.items()} == {k: name_b.get(v) for k, v in b.slots.items()}


def _replay(script_path, tmp_path):
    out = tmp_path / "rebuilt.idb"
    r = subprocess.run([sys.executable, str(script_path), "--save", str(out)], capture_output=True, text=True,
                       cwd=str(tmp_path), timeout=600, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin",
                                                             "OPENBLAS_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-4000:]
    return Session.load(out)


@pytest.fixture(scope="module")
def worked():
    """The demo session after one action of every kind of each tool the session offers."""
    s = Session.demo()
    d = s.data.by_name("maglev experiment")
    pi = s.data.by_name("PI loop")
    c = s.controllers.by_name("maglev C0")
    pic = s.controllers.by_name("PI controller")
    f = s.frequency.by_name("flexible FRF")
    # CLOSID, each method
    s.identify_closid("two_stage", data_id=pi.id, controller_id=pic.id, structure=OE(2, 2, 1), sensitivity=FIR(30, 0))
    m_ind = s.identify_closid("indirect", data_id=d.id, controller_id=c.id, structure=ARX(3, 3, 1))
    s.identify_closid("tailor_made", data_id=pi.id, controller_id=pic.id, nb=2, nf=2)
    s.identify_closid("coprime", data_id=pi.id, controller_id=pic.id, structure=ARX(2, 2, 1))
    m_dy = s.identify_closid("dual_youla", data_id=d.id, controller_id=c.id, structure=ARX(3, 3, 1))
    s.identify_closid("spectral", data_id=pi.id, controller_id=pic.id)
    # open loop, FREQID LS + max + a weighting, ORTTOOL, robust design
    s.identify_open_loop(ARX(2, 2, 1), data_id=pi.id)
    w = s.weight_operation("inverse", f.id)             # the weight editor, operation by operation
    w = s.weight_operation("smooth", w, 50.0, 200.0)
    w = s.weight_operation("shape", w, 20.0, 60.0, drag=40.0, level_db=-6.0)
    wi = s.add(FrequencyItem(w, is_weight=True, name="my weight", origin="weight editor"))
    s.fit_freqid(f.id, 4, 3)
    s.fit_freqid(f.id, 4, 3, method="max", weight_id=wi.id)
    poles = s.orttool_basis_poles("arx", data_id=pi.id, order=3)
    s.orttool_initial_conditions(pi.id, poles, 6)
    m_ot = s.fit_orttool(data_id=pi.id, poles=poles, n=6)
    s.orttool_iterate(pi.id, poles, 6, 2, 3)
    s.hankel_singular_values(m_ot.id)
    for method in ("balanced_truncation", "singular_perturbation", "frequency_weighted", "approximate_realization"):
        s.reduce_model(m_ot.id, 2, method)
    s.orttool_range(pi.id, 100, 1500)
    s.design_robust(data_id=d.id, controller_id=c.id)
    # the Holmberg procedure step by step as the robust panel does it: 2-4, 5, 5-7, the copy
    r24 = s.robust_estimate(d.id, c.id)
    s.robust_ellipsoid(r24.item.id, 0.95)
    r7 = s.robust_design_step(r24.item.id, 0.99, 0.05, 0.7, Rfix=(1.0, -1.0), Sfix=(1.0, 1.0))
    s.robust_sample_check(r24.item.id, r7.design.controller, n=2000)
    s.add_controller(r7.design.controller, Ts=d.data.Ts, name="robust from the panel", origin="robust panel")
    # the Holmberg procedure's steps 8-9: second experiment, re-estimate, internal-model controller
    k = s.design_robust(d.id, c.id, Sfix=(1.0, 1.0), add_model=False, require_feasible=True, name="robust K")
    d2 = s.robust_second_experiment(k.id, d.id)
    r8 = s.robust_reestimate(d2.id, k.id)
    s.robust_internal_model(d2.id, k.id, r8.item.id, deg_q=1)
    # FREQID's model dialog: name, description and evaluation range
    fm = s.fit_freqid(f.id, 4, 3, name="flex fit", description="4 poles", omega_range=(10.0, 200.0))
    s.set_evaluation_range(fm.id, (20.0, 150.0))
    # order selection: split, scan (its result is kept by a later action), keep the best candidate
    s.set_slot("working_data", pi.id)
    s.split_data(fraction=0.6)
    sc = s.scan_orders("ARX", criterion="validation", na=range(1, 4), nb=range(1, 4), nk=1)
    s.keep_candidate(sc, sc.best_index, name="ARX best")
    s.set_slot("working_data", d.id)
    # imports, typed models, board edits, slots, drops, a response item
    rng = np.random.default_rng(0)
    uu = rng.standard_normal(300)
    yy = np.convolve(uu, [0.0, 0.5, 0.2])[:300] + 0.01 * rng.standard_normal(300)
    csv = "u,y\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(uu, yy))
    imp = s.import_file(csv.encode(), filename="bench run.csv", Ts=0.1)
    s.import_lti("[0 0.5; 1 -0.9]", Ts=0.005, kind="model", name="typed model")
    s.rename(m_ind.id, "my indirect model")
    s.describe(m_ind.id, "the model I keep")
    cp = s.copy(imp.id)
    s.set_slot("validation_data", cp.id)
    s.frequency_response(m_ind.id)
    s.delete(m_dy.id)                       # an action on an item that is later deleted ...
    s.identify_open_loop(OE(2, 2, 1), data_id=imp.id)
    s.drop(imp.id, "working_data")
    s.drop(s.models.items[-1].id, "bin")    # ... and a drop on the bin
    s.delete(imp.id)                        # the imported data deleted after it was used
    return s


@pytest.mark.slow   # Monte-Carlo / subprocess runs: in the full run, not in --quick
def test_the_script_rebuilds_the_session_item_by_item(worked, tmp_path):
    written = worked.to_script(tmp_path / "replay.py")
    assert written[0] == tmp_path / "replay.py"
    text = written[0].read_text()
    assert "m1 = s.identify_closid('two_stage'" in text and "structure=OE(nb=2, nf=2, nk=1" in text
    assert "s.import_file(data.bytes(" in text and "filename='bench run.csv'" in text
    assert "s.delete(" in text and "s.drop(" in text
    assert "na=range(1, 4)" in text and "s.keep_candidate(r" in text
    rebuilt = _replay(written[0], tmp_path)
    assert_same_session(worked, rebuilt)


def test_the_script_from_a_saved_session_is_the_same(worked, tmp_path):
    back = Session.from_bytes(worked.to_bytes())
    assert back.to_script() == worked.to_script()
    assert Session.from_bytes(back.to_bytes()) == back


@pytest.mark.slow   # Monte-Carlo / subprocess runs: in the full run, not in --quick
def test_embedded_script_runs_alone(tmp_path):
    s = Session.demo()
    s.identify_closid("indirect", structure=ARX(3, 3, 1), name="the model")
    p = tmp_path / "alone.py"
    p.write_text(s.to_script())
    assert not list(tmp_path.glob("*.npz"))
    assert_same_session(s, _replay(p, tmp_path))


def test_failed_and_nested_actions(tmp_path):
    s = Session.demo()
    n = len(s.journal)
    with pytest.raises(DataError):
        s.identify_closid("indirect")       # no structure: refused
    with pytest.raises(DataError):
        s.rename("nope", "x")
    assert len(s.journal) == n              # a refused action leaves no entry
    d = s.data.by_name("PI loop")
    s.drop(d.id, "working_data")            # drop calls set_slot inside: one entry, the drop
    assert [e.op for e in s.journal[n:]] == ["drop"]
    with pytest.raises(DataError):
        with s.transaction("user batch"):
            s.rename(d.id, "renamed")
            raise DataError("no")
    assert [e.op for e in s.journal[n:]] == ["drop"]  # rolled back with the session


@pytest.mark.slow   # Monte-Carlo / subprocess runs: in the full run, not in --quick
def test_cli_export_script(tmp_path, worked):
    src = tmp_path / "worked.idb"
    worked.save(src)
    out = tmp_path / "cli.py"
    r = subprocess.run([sys.executable, "-m", "app", "export-script", str(src), "-o", str(out)],
                       capture_output=True, text=True, cwd=str(ROOT), timeout=300)
    assert r.returncode == 0, r.stderr
    assert out.is_file() and out.with_suffix(".npz").is_file()
    assert_same_session(worked, _replay(out, tmp_path))
    r = subprocess.run([sys.executable, "-m", "app", "export-script", str(tmp_path / "missing.idb"), "-o",
                        str(out)], capture_output=True, text=True, cwd=str(ROOT), timeout=300)
    assert r.returncode == 2 and "does not exist" in r.stderr


def test_a_session_without_actions_is_its_items(tmp_path):
    s = Session()
    s.add(DataItem(TimeData(np.arange(10.0), np.arange(10.0) ** 2, Ts=0.5, name="d")))
    s.start_journal()
    text = s.to_script()
    assert "# the actions" not in text and "d1 = s.add(data.item(" in text
    p = tmp_path / "items.py"
    p.write_text(text)
    assert_same_session(s, _replay(p, tmp_path))
