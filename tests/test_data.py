"""engines.data and engines.checks: validation on construction, helpers, every DataError path."""
import numpy as np
import pytest

from engines.checks import as_choice, as_float, as_int, as_real_array
from engines.data import DataError, FreqData, TimeData


def test_timedata_siso_basic(rng):
    u, y = rng.standard_normal(100), rng.standard_normal(100)
    d = TimeData(u, y, r1=u, Ts=0.01, name="x")
    assert (d.N, d.nu, d.ny, d.Ts, d.name) == (100, 1, 1, 0.01, "x")
    assert d.is_siso and d.r2 is None
    assert set(d.signals()) == {"u", "y", "r1"}
    np.testing.assert_array_equal(d.t[:3], [0, 0.01, 0.02])


def test_timedata_copies_and_is_immutable(rng):
    u = rng.standard_normal(10)
    d = TimeData(u, u)
    u[0] = 99.0  # the caller's array changes, the data set does not
    assert d.u[0] != 99.0
    with pytest.raises(ValueError):
        d.u[0] = 1.0
    with pytest.raises(AttributeError):
        d.Ts = 2.0


def test_timedata_mimo(rng):
    d = TimeData(rng.standard_normal((50, 2)), rng.standard_normal((50, 3)),
                 r2=rng.standard_normal((50, 3)))
    assert (d.nu, d.ny) == (2, 3) and not d.is_siso


def test_timedata_helpers(rng):
    t = np.arange(200.0)
    d = TimeData(3 + 0.5 * t + rng.standard_normal(200), 2 + np.sin(t), r2=np.ones(200) * 4, Ts=0.5)
    m = d.remove_means()
    for v in m.signals().values():
        assert abs(v.mean()) < 1e-12
    dt = d.detrend()
    assert abs(np.polyfit(t, dt.u, 1)[0]) < 1e-12
    s = d.select(10, 20)
    assert s.N == 10 and s.u[0] == d.u[10] and s.r2 is not None and s.Ts == 0.5
    assert d.select(-5).N == 5
    assert d == TimeData(d.u, d.y, r2=d.r2, Ts=0.5)
    assert d != d.replace(name="other")


@pytest.mark.parametrize("kwargs, fragment", [
    (dict(u=np.ones(10), y=np.ones(9)), "y has 9 samples"),
    (dict(u=np.ones(10), y=np.ones(10), r1=np.ones(8)), "r1 has 8 samples"),
    (dict(u=np.ones(10), y=np.ones(10), r2=np.ones((10, 2))), "r2 must have as many channels"),
    (dict(u=np.r_[np.ones(9), np.nan], y=np.ones(10)), "u contains NaN or inf"),
    (dict(u=np.ones(10), y=np.r_[np.ones(9), np.inf]), "y contains NaN or inf"),
    (dict(u=np.ones(10), y=np.ones(10), Ts=0), "Ts must be greater than 0"),
    (dict(u=np.ones(10), y=np.ones(10), Ts=-1), "Ts must be greater than 0"),
    (dict(u=np.ones(10), y=np.ones(10), Ts="fast"), "Ts must be a real number"),
    (dict(u=np.ones(1), y=np.ones(1)), "at least 2 samples"),
    (dict(u=np.ones((2, 2, 2)), y=np.ones(2)), "u must have 1 or 2 dimension"),
    (dict(u=["a", "b"], y=np.ones(2)), "u must be an array of real numbers"),
    (dict(u=np.ones(3) * 1j, y=np.ones(3)), "u must be real"),
    (dict(u=None, y=np.ones(3)), "u is required"),
    (dict(u=np.ones(3), y=np.ones(3), name=3), "name must be a string"),
])
def test_timedata_errors(kwargs, fragment):
    with pytest.raises(DataError, match=fragment):
        TimeData(**kwargs)


def test_timedata_select_errors():
    d = TimeData(np.ones(10), np.ones(10))
    with pytest.raises(DataError, match="leaves 1 samples"):
        d.select(3, 4)
    with pytest.raises(DataError, match="start must be an integer"):
        d.select(2.5)


def test_freqdata_sorts_and_permutes():
    w = np.array([3.0, 1.0, 2.0])
    H = 1 / (1j * w + 1)
    d = FreqData(w, H)
    np.testing.assert_array_equal(d.omega, [1, 2, 3])
    np.testing.assert_allclose(d.H, 1 / (1j * d.omega + 1))
    assert d.is_siso and not d.is_discrete and d.H3.shape == (1, 1, 3)


def test_freqdata_mimo_sorted_with_frequencies(rng):
    w = rng.permutation(np.linspace(0.1, 3, 20))
    H = rng.standard_normal((2, 3, 20)) + 1j * rng.standard_normal((2, 3, 20))
    d = FreqData(w, H, Ts=1.0)
    order = np.argsort(w)
    np.testing.assert_array_equal(d.H, H[..., order])
    assert d.shape == (2, 3) and d.is_discrete
    sel = d.select(1.0, 2.0)
    assert sel.omega.min() >= 1.0 and sel.omega.max() <= 2.0 and sel.H.shape[:2] == (2, 3)


def test_freqdata_nyquist_edge_accepted():
    FreqData([0.5, np.pi], [1, 2], Ts=1.0)  # exactly at Nyquist is fine


def test_freqdata_dc_accepted():
    d = FreqData([1.0, 0.0, 2.0], [2, 1, 3])   # w = 0 (the DC value) is a frequency like any other
    assert d.omega[0] == 0.0 and d.H[0] == 1
    FreqData([0.0, np.pi], [1, 2], Ts=1.0)     # DC and Nyquist in discrete time


@pytest.mark.parametrize("args, kwargs, fragment", [
    (([1, 2], [1, 2, 3]), {}, "H has 3 values but omega has 2"),
    (([-1, 1], [1, 2]), {}, "non-negative frequencies"),
    (([1, 1], [1, 2]), {}, "unique frequencies"),
    (([1, np.nan], [1, 2]), {}, "omega contains NaN"),
    (([1, 2], [1, np.inf]), {}, "H contains NaN or inf"),
    (([1, 4], [1, 2]), {"Ts": 1.0}, "above the Nyquist frequency"),
    (([1, 2], [1, 2]), {"Ts": 0.0}, "Ts must be greater than 0"),
    (([1, 2], np.ones((2, 2))), {}, r"H must have shape \(K,\) or \(p, m, K\)"),
    (([1, 2], np.ones((2, 2, 3))), {}, "last axis must have the 2 frequencies"),
    (([], []), {}, "at least one frequency"),
])
def test_freqdata_errors(args, kwargs, fragment):
    with pytest.raises(DataError, match=fragment):
        FreqData(*args, **kwargs)


def test_checks():
    assert as_int("n", 3.0) == 3
    with pytest.raises(DataError, match="n must be an integer"):
        as_int("n", 3.5)
    with pytest.raises(DataError, match="n must be an integer"):
        as_int("n", True)
    with pytest.raises(DataError, match="from 0 to 500"):
        as_int("n", 10_000)
    with pytest.raises(DataError, match="x must be finite"):
        as_float("x", np.inf)
    with pytest.raises(DataError, match="at least 1"):
        as_float("x", 0.5, minimum=1)
    assert as_choice("mfd", "LEFT", ("left", "right")) == "left"
    with pytest.raises(DataError, match="mfd must be one of"):
        as_choice("mfd", "up", ("left", "right"))
    with pytest.raises(DataError, match="at least 5 rows"):
        as_real_array("x", np.ones(3), min_len=5)
    with pytest.raises(DataError, match="must be an array of real numbers"):
        as_real_array("x", [[1, 2], [3]])


def test_scalar_checks_fast_path_same_as_general():
    """as_int / as_float return python ints / floats in range unchanged (the fast path) and give
    the general path's answer and errors at the bounds."""
    assert as_int("n", 0) == 0 and type(as_int("n", 7, 1, 7)) is int
    assert as_int("n", np.int64(4)) == 4 and type(as_int("n", np.int64(4))) is int
    for bad in (True, -1, 8):
        with pytest.raises(DataError):
            as_int("n", bad, 0, 7)
    assert as_float("x", 0.0, minimum=0.0) == 0.0
    assert as_float("x", 2.0, maximum=2.0) == 2.0
    assert type(as_float("x", 3)) is float and type(as_float("x", np.float64(1.5))) is float
    for value, kw in [(0.0, {"minimum": 0.0, "strict_min": True}), (-1e-300, {"minimum": 0.0}),
                      (2.5, {"maximum": 2.0}), (np.nan, {}), (np.inf, {}), (-np.inf, {"minimum": 0.0}),
                      (False, {})]:
        with pytest.raises(DataError):
            as_float("x", value, **kw)
