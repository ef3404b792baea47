"""Undo/redo of session changes (boards.undo): after each kind of action, undo returns the session
byte-identical (its .idb bytes) to before, redo re-applies it, a new change clears the redo stack,
the stack is deep enough, and the exported script after an undo rebuilds the undone state."""
import inspect
import io

import numpy as np
import pytest

from boards.items import DataItem
from boards.session import Session
from boards.undo import UNDO_DEPTH
from engines.data import DataError, TimeData
from engines.estimate import ARX
from engines.lti import tf_q


@pytest.fixture(scope="module")
def demo_bytes():
    return Session.demo().to_bytes()


def _demo(demo_bytes):
    return Session.from_bytes(demo_bytes)


def _ids(s):
    maglev = s.data.by_name("maglev experiment").id
    return maglev, s.controllers.by_name("maglev C0").id, s.frequency.by_name("flexible FRF").id


def _csv():
    t = np.arange(200)
    buf = io.StringIO()
    np.savetxt(buf, np.c_[np.sin(t / 5), np.cos(t / 7)], delimiter=",", header="u,y", comments="")
    return buf.getvalue().encode()


def _with_model(s):
    d, _, _ = _ids(s)
    return s.identify_open_loop(ARX(2, 2, 1), data_id=d).id


# each action kind of the session, on the demo (plus what it needs, done before the bytes are taken)
CASES = {
    "add": (None, lambda s, _: s.add(DataItem(TimeData(np.ones(20), np.zeros(20), name="new")))),
    "add_controller": (None, lambda s, _: s.add_controller(s.controllers.items[0].lti, name="k2")),
    "copy": (None, lambda s, _: s.copy(_ids(s)[0])),
    "delete": (None, lambda s, _: s.delete(_ids(s)[0])),
    "describe": (None, lambda s, _: s.describe(_ids(s)[1], "the first controller")),
    "drop/slot": (None, lambda s, _: s.drop(s.data.items[1].id, "validation_data")),
    "drop/bin": (None, lambda s, _: s.drop(_ids(s)[0], "bin")),
    "drop/copy": (None, lambda s, _: s.drop(_ids(s)[1], "controller")),
    "drop/model-to-frequency": (_with_model, lambda s, m: s.drop(m, "frequency")),
    "fit_freqid": (None, lambda s, _: s.fit_freqid(_ids(s)[2], 2, 2)),
    "fit_orttool": (None, lambda s, _: s.fit_orttool(_ids(s)[0], poles=[0.5], n=4)),
    "frequency_response": (None, lambda s, _: s.frequency_response(_ids(s)[1])),
    "identify_closid": (None, lambda s, _: s.identify_closid("indirect", structure=ARX(2, 2, 1))),
    "identify_open_loop": (None, lambda s, _: s.identify_open_loop(ARX(1, 1, 1))),
    "import_file": (None, lambda s, _: s.import_file(_csv(), filename="x.csv", Ts=0.1)),
    "import_lti": (None, lambda s, _: s.import_lti("[0 0.5; 1 -0.9]", Ts=0.1)),
    "rename": (None, lambda s, _: s.rename(_ids(s)[0], "renamed")),
    "set_color": (None, lambda s, _: s.set_color(_ids(s)[0], "#123456")),
    "set_evaluation_range": (_with_model, lambda s, m: s.set_evaluation_range(m, (0.1, 1.0))),
    "set_name": (None, lambda s, _: s.set_name("my work")),
    "set_slot": (None, lambda s, _: s.set_slot("working_data", None)),
    "split_data": (None, lambda s, _: s.split_data(_ids(s)[0])),
    "orttool_range": (None, lambda s, _: s.orttool_range(_ids(s)[0], 100, 900)),
    "reduce_model": (_with_model, lambda s, m: s.reduce_model(m, 1)),
    "keep_candidate": (lambda s: s.scan_orders("ARX", na=range(1, 3), nb=range(1, 3), nk=1),
                       lambda s, sc: s.keep_candidate(sc, sc.best_index)),
    "robust_estimate": (None, lambda s, _: s.robust_estimate(_ids(s)[0], _ids(s)[1])),
    "replace_with": (None, lambda s, _: s.replace_with(Session(), label="reset")),
    "add_hidden_plant": (None, lambda s, _: s.add_hidden_plant(tf_q([0, 0.5], [1, -0.8], 0.01), noise=0.1)),
    "run_experiment": (None, lambda s, _: s.run_experiment("maglev", s.controllers.by_name("maglev C0").id,
                                                           {"kind": "square", "period": 200, "amplitude": 1.5},
                                                           N=400)),
}
#: journaled actions that compute a result and change no item (not undo steps; see boards.undo);
#: the read-only analyses (residual_analysis, ...) are no actions at all (tests/test_faults.py)
ANALYSES = {"orttool_basis_poles", "orttool_max_functions", "orttool_initial_conditions",
            "robust_sample_check", "scan_orders", "scan_closid_object", "weight_operation"}
#: heavy actions (tens of seconds) covered by the generic path of the same wrapper: documented, not run
HEAVY = {"design_robust", "robust_design_step", "robust_internal_model", "robust_reestimate",
         "robust_second_experiment", "orttool_iterate"}


def test_every_action_kind_is_covered():
    journaled = {n for n, f in inspect.getmembers(Session) if getattr(f, "__journaled__", False)}
    covered = {k.split("/")[0] for k in CASES} | ANALYSES | HEAVY
    assert journaled - covered == set(), "a new session action needs an undo case here"


@pytest.mark.parametrize("kind", list(CASES))
def test_undo_returns_the_bytes_and_redo_reapplies(demo_bytes, kind):
    prepare, act = CASES[kind]
    s = _demo(demo_bytes)
    arg = prepare(s) if prepare else None
    s.select(s.items()[0].id)  # a selection (not a step) is part of the bytes an undo restores
    before = s.to_bytes()
    act(s, arg)
    after = s.to_bytes()
    assert after != before and s.can_undo
    s.undo()
    assert s.to_bytes() == before
    assert s.can_redo
    s.redo()
    assert s.to_bytes() == after
    s.undo()
    assert s.to_bytes() == before


def test_analyses_are_not_steps(demo_bytes):
    s = _demo(demo_bytes)
    m = _with_model(s)
    s.set_color(m, "#123456")
    s.undo()                                 # a redo available ...
    n, n_journal = len(s._undo), len(s.journal)
    s.residual_analysis(m)                   # an analysis: not even an action
    s.hankel_singular_values(m)
    assert len(s.journal) == n_journal
    s.scan_orders("ARX", data_id=_ids(s)[0], na=range(1, 3), nb=range(1, 3), nk=1)  # journaled, no contents
    s.orttool_max_functions(_ids(s)[0], [0.5])
    assert len(s.journal) == n_journal + 2
    assert len(s._undo) == n and s.can_redo and s.redo_label == "set_color"  # ... and still there
    s.undo()
    assert s.models.items == []


def test_sixty_steps_back_and_forth(demo_bytes):
    assert UNDO_DEPTH >= 50
    s = _demo(demo_bytes)
    d = _ids(s)[0]
    states = [s.to_bytes()]
    for k in range(60):
        s.rename(d, f"name {k}") if k % 2 else s.set_color(d, f"#{k:02d}{k:02d}{k:02d}")
        states.append(s.to_bytes())
    for k in range(60, 0, -1):
        s.undo()
        assert s.to_bytes() == states[k - 1], k
    with pytest.raises(DataError, match="nothing to undo"):
        s.undo()
    for k in range(1, 61):
        s.redo()
        assert s.to_bytes() == states[k], k
    with pytest.raises(DataError, match="nothing to redo"):
        s.redo()


def test_new_change_after_undo_clears_redo(demo_bytes):
    s = _demo(demo_bytes)
    d = _ids(s)[0]
    s.rename(d, "a")
    s.undo()
    assert s.can_redo and s.redo_label == "rename"
    s.rename(d, "b")
    assert not s.can_redo
    with pytest.raises(DataError):
        s.redo()


def test_failed_action_is_no_step(demo_bytes):
    s = _demo(demo_bytes)
    with pytest.raises(DataError):
        s.rename("nope", "x")
    assert not s.can_undo


def test_script_after_undo_rebuilds_the_undone_state(demo_bytes, tmp_path):
    s = _demo(demo_bytes)
    d, c, _ = _ids(s)
    s.rename(d, "kept name")
    s.identify_closid("indirect", structure=ARX(2, 2, 1))
    s.drop(c, "bin")
    s.undo()                 # the controller comes back
    s.undo()                 # the model goes
    s.redo()                 # the model comes back
    ns = {}
    exec(compile(s.to_script(), "session_script.py", "exec"), ns)  # the script defines ``s``
    rebuilt = ns["s"]
    assert [it.name for it in rebuilt.items()] == [it.name for it in s.items()]
    assert [it.id for it in rebuilt.controllers.items] != [] and len(rebuilt.models.items) == 1
    assert not any(e.op == "drop" for e in s.journal)


def test_undo_keeps_autosave_in_step(demo_bytes, tmp_path):
    s = _demo(demo_bytes)
    s.enable_autosave(tmp_path)
    d = _ids(s)[0]
    s.rename(d, "x")
    s.undo()
    assert s.flush_autosave(30)
    assert Session.load(tmp_path / "session.idb").to_bytes() == s.to_bytes()


def test_session_name_is_stored_and_checked(demo_bytes):
    s = _demo(demo_bytes)
    assert s.name == "" and s.to_bytes() == demo_bytes  # unnamed: the file is as before
    s.set_name("  maglev study ")
    assert Session.from_bytes(s.to_bytes()).name == "maglev study"
    with pytest.raises(DataError, match="session name"):
        s.set_name("two\nlines")
    with pytest.raises(DataError, match="session name"):
        s.set_name(3)


def test_reset_to_demo_and_load_are_undoable_in_the_app(demo_bytes):
    from app.actions import Actions

    s = _demo(demo_bytes)
    a = Actions(s, session_factory=Session)          # "reset" to an empty session: visibly different
    a.rename(_ids(s)[0], "my work")
    mine = s.to_bytes()
    a.reset_demo()
    assert a.session is s and s.items() == []
    a.undo()
    assert s.to_bytes() == mine
    a.load_session("demo.idb", demo_bytes)
    assert s.to_bytes() == demo_bytes
    a.undo()
    assert s.to_bytes() == mine
    a.redo()
    assert s.to_bytes() == demo_bytes
