"""engines.poly: polynomials in ascending powers of q^-1 (ALGORITHMS §1.2), exact small cases."""

import numpy as np
import pytest

from engines import poly
from engines.data import DataError


def test_trim_drops_only_trailing_zeros():
    np.testing.assert_array_equal(poly.trim([0.0, 1.0, 0.0, 2.0, 0.0, 0.0]), [0.0, 1.0, 0.0, 2.0])
    np.testing.assert_array_equal(poly.trim([0.0, 0.0]), [0.0])
    np.testing.assert_array_equal(poly.trim([]), [0.0])
    p = np.array([1.0, 2.0])
    out = poly.trim(p)
    out[0] = 5.0
    assert p[0] == 1.0  # a copy, never a view of the argument


def test_padd_pads_at_the_high_power_end():
    np.testing.assert_array_equal(poly.padd([1, 2], [10, 20, 30], [100]), [111.0, 22.0, 30.0])
    np.testing.assert_array_equal(poly.padd([1.0, 0.0, 0.0]), [1.0, 0.0, 0.0])  # trailing zeros kept
    assert poly.padd([1, 2]).dtype == float


def test_pmul_is_polynomial_product():
    # (1 - 0.5 q^-1)(1 + 2 q^-1)(q^-1) = q^-1 + 1.5 q^-2 - q^-3
    np.testing.assert_array_equal(poly.pmul([1, -0.5], [1, 2], [0, 1]), [0.0, 1.0, 1.5, -1.0])
    np.testing.assert_array_equal(poly.pmul(), [1.0])
    np.testing.assert_array_equal(poly.pmul([3, 4]), [3.0, 4.0])
    with pytest.raises(DataError, match="at least one coefficient"):
        poly.pmul([1.0], [])


def test_roots_are_forward_shift_roots():
    # X(q^-1) = (1 - 0.5 q^-1)(1 + 0.25 q^-1): lambda(X) = {0.5, -0.25}
    r = poly.roots(poly.pmul([1, -0.5], [1, 0.25]))
    assert r.dtype == complex
    np.testing.assert_allclose(np.sort(r.real), [-0.25, 0.5], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(r.imag, 0.0)
    # trailing zeros are not roots at the origin; a pure delay has no finite root
    np.testing.assert_allclose(poly.roots([1.0, -0.9, 0.0, 0.0]), [0.9], atol=1e-15)
    assert poly.roots([0.0, 2.0]).size == 0
    assert poly.roots([4.0]).size == 0 and poly.roots([0.0]).size == 0
    # complex pair 0.8 e^{+-i pi/3}: 1 - 0.8 q^-1 + 0.64 q^-2
    r = poly.roots([1.0, -0.8, 0.64])
    np.testing.assert_allclose(np.abs(r), [0.8, 0.8], rtol=1e-14)
    np.testing.assert_allclose(np.sort(np.angle(r)), [-np.pi / 3, np.pi / 3], rtol=1e-13)


def test_is_stable_radius_and_causality():
    assert poly.is_stable([1.0, -0.99])
    assert not poly.is_stable([1.0, -1.0])  # on the circle: not strictly inside
    assert not poly.is_stable([1.0, -1.01])
    assert not poly.is_stable([1.0, -0.5], radius=0.5)
    assert poly.is_stable([1.0, -0.5], radius=0.5 + 1e-12)
    assert poly.is_stable([2.0])
    # a leading zero: no finite root, but not a causal denominator
    assert poly.is_stable([0.0, 1.0])
    assert not poly.is_stable([0.0, 1.0], causal=True)
    assert not poly.is_stable([1e-15, 1.0], causal=True)
    assert not poly.is_stable([], causal=True)
    assert poly.is_stable([1.0, -0.5], causal=True)


def test_pdiv_exact():
    num = poly.pmul([1, -0.5], [1, 0.3, 0.2])
    np.testing.assert_allclose(poly.pdiv_exact(num, [1, -0.5]), [1.0, 0.3, 0.2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(poly.pdiv_exact(np.r_[num, 0.0, 0.0], [1, 0.3, 0.2, 0.0]), [1.0, -0.5],
                               rtol=0, atol=1e-15)
    assert poly.pdiv_exact(num, [1, -0.4]) is None  # remainder 0.1 * (...) != 0
    assert poly.pdiv_exact([1.0, 2.0], [1.0, 2.0, 3.0]) is None  # divisor of higher degree
    # the tolerance is relative to max(1, max|num|): a remainder of 1e-6 passes tol=1e-5, fails 1e-7
    near = np.r_[num[:-1], num[-1] + 1e-6]
    assert poly.pdiv_exact(near, [1, -0.5], tol=1e-5) is not None
    assert poly.pdiv_exact(near, [1, -0.5], tol=1e-7) is None


@pytest.mark.parametrize("bad", [[[1.0, 2.0], [3.0, 4.0]], [1 + 2j], ["a"], [[1, 2], [3]], None])
def test_bad_coefficients_raise_dataerror(bad):
    for call in (poly.roots, poly.trim, poly.is_stable, lambda p: poly.padd([1.0], p),
                 lambda p: poly.pmul([1.0], p), lambda p: poly.pdiv_exact(p, [1.0])):
        with pytest.raises(DataError):
            call(bad)
    with pytest.raises(DataError):
        poly.padd()
