"""FREQID's weight editor as session actions (boards.tools_freqid)."""
import numpy as np
import pytest

from boards import Session
from boards.items import FrequencyItem
from engines.freqid import weights as fw
from engines.data import DataError, FreqData


def _vals(x):
    return np.ravel(x.H if isinstance(x, FreqData) else x)


def test_each_operation_is_the_engines_and_chains():
    s = Session.demo()
    f = s.frequency.by_name("flexible FRF")
    w0 = s.weight_operation("inverse", f.id)
    np.testing.assert_array_equal(_vals(w0), _vals(fw.inverse_weight(f.data)))
    w = w0
    for op, extra in (("smooth", {}), ("integrate", {}), ("differentiate", {}),
                      ("shape", {"drag": 100.0, "level_db": -6.0})):
        new = s.weight_operation(op, w, 50.0, 200.0, **extra)
        args = (50.0, 200.0) + ((100.0, -6.0) if op == "shape" else ())
        np.testing.assert_array_equal(_vals(new), _vals(getattr(fw, op)(w, *args)))
        assert isinstance(new, FreqData) and np.array_equal(new.omega, f.data.omega)
        w = new
    assert sum("weight_operation" in ln for ln in s.log) == 5
    item = s.add(FrequencyItem(w, is_weight=True, name="edited weight", origin="weight editor"))
    m = s.fit_freqid(f.id, 4, 3, weight_id=item.id)
    assert m in s.models.items


@pytest.mark.parametrize("call", [
    lambda s, f: s.weight_operation("blur", f.id, 1.0, 2.0),
    lambda s, f: s.weight_operation("smooth", f.id),
    lambda s, f: s.weight_operation("shape", f.id, 50.0, 200.0),
    lambda s, f: s.weight_operation("inverse", s.data.items[0].id),
    lambda s, f: s.weight_operation("inverse", np.ones(3)),
])
def test_bad_operations_leave_the_session_unchanged(call):
    s = Session.demo()
    f = s.frequency.by_name("flexible FRF")
    before, n = s.to_bytes(), len(s.journal)
    with pytest.raises(DataError):
        call(s, f)
    assert s.to_bytes() == before and len(s.journal) == n
