"""ORTTOOL's steps as session actions (boards.tools_orttool): each equals the engine's result, logs
one line naming its arguments, and leaves the session unchanged when it fails."""
import numpy as np
import pytest

from boards import Session
from engines import orttool
from engines.data import DataError
from engines.reduce import hankel_singular_values, reduce


@pytest.fixture
def s():
    return Session.demo()


def test_each_step_is_the_engines_result(s):
    pi = s.data.by_name("PI loop")
    p = s.orttool_basis_poles("arx", data_id=pi.id, order=3)
    np.testing.assert_allclose(p, orttool.arx_poles(pi.data, 3))
    assert s.orttool_max_functions(pi.id, p) == orttool.max_functions(pi.data, p)
    t = s.orttool_initial_conditions(pi.id, p, 6)
    np.testing.assert_array_equal(t["selected"], orttool.initial_condition_test(pi.data, p, 6)["selected"])
    m = s.fit_orttool(pi.id, p, 6)
    np.testing.assert_allclose(s.hankel_singular_values(m.id), hankel_singular_values(m.model))
    names = []
    for method in ("balanced_truncation", "singular_perturbation", "frequency_weighted", "approximate_realization"):
        r = s.reduce_model(m.id, 2, method)
        want = reduce(m.model, 2, method=method)
        np.testing.assert_allclose(r.model.A, want.A, atol=1e-12)
        names.append(r.name)
    assert len(set(names)) == 4 and names[0].endswith("red. BT 2") and names[2].endswith("red. FW 2")
    it = s.orttool_iterate(pi.id, p, 6, 2, 3)
    last = orttool.iterate(pi.data, p, 6, 2, 3)[-1]
    np.testing.assert_allclose(it.model.A, last.model.A, atol=1e-12)
    assert it in s.models.items
    np.testing.assert_allclose(s.orttool_basis_poles("kautz", 0.7 + 0.3j), [0.7 + 0.3j, 0.7 - 0.3j])
    np.testing.assert_allclose(s.orttool_basis_poles("laguerre", 0.8), [0.8])
    assert set(np.round(s.orttool_basis_poles("model", model_id=it.id), 8)) == set(np.round(it.model.poles(), 8))


def test_each_step_logs_its_arguments(s):
    pi = s.data.by_name("PI loop")
    n = len(s.log)
    slots = dict(s.slots)
    new = s.orttool_range(pi.id, 100, 1500, remove_means=True)
    # the range is ORTTOOL's own data (its panel chooses it): the working data slot stays (issue 13)
    assert s.slots == slots and new.data.N == 1400
    assert abs(new.data.u.mean()) < 1e-12
    s.orttool_max_functions(pi.id, [0.5])
    lines = s.log[n:]
    assert any("orttool_range 'PI loop' start=100 stop=1500 remove_means=True" in ln for ln in lines)
    assert any("orttool_max_functions 'PI loop' poles=[0.5]" in ln for ln in lines)


@pytest.mark.parametrize("call", [
    lambda s, m: s.reduce_model(m, 2, "hankel_norm"),
    lambda s, m: s.reduce_model(m, 500),
    lambda s, m: s.orttool_basis_poles("kautz", 0.5),
    lambda s, m: s.orttool_basis_poles("laguerre", [0.1, 0.2]),
    lambda s, m: s.orttool_basis_poles("fourier", 0.5),
    lambda s, m: s.orttool_basis_poles("model"),
    lambda s, m: s.orttool_iterate(None, [0.5], 4, -1, 2),
    lambda s, m: s.hankel_singular_values(s.data.items[0].id),
    lambda s, m: s.orttool_range(None, 900, 100),
])
def test_a_failed_step_leaves_the_session_unchanged(s, call):
    m = s.fit_orttool(s.data.by_name("PI loop").id, [0.8, 0.5], 4)
    before, n_journal = s.to_bytes(), len(s.journal)
    with pytest.raises(DataError):
        call(s, m.id)
    assert s.to_bytes() == before and len(s.journal) == n_journal
