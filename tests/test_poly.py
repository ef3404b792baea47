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


def test_is_stable_poly_radius_and_causality():
    assert poly.is_stable_poly([1.0, -0.99])
    assert not poly.is_stable_poly([1.0, -1.0])  # on the circle: not strictly inside
    assert not poly.is_stable_poly([1.0, -(1 - 1e-12)])  # within engines.lti.STABILITY_TOL of it
    assert not poly.is_stable_poly([1.0, -1.01])
    assert not poly.is_stable_poly([1.0, -0.5], radius=0.5)
    assert poly.is_stable_poly([1.0, -0.5], radius=0.5 + 1e-12)
    assert poly.is_stable_poly([2.0])
    # a leading zero: no finite root, but not a causal denominator
    assert poly.is_stable_poly([0.0, 1.0])
    assert not poly.is_stable_poly([0.0, 1.0], causal=True)
    assert not poly.is_stable_poly([1e-15, 1.0], causal=True)
    assert not poly.is_stable_poly([], causal=True)
    assert poly.is_stable_poly([1.0, -0.5], causal=True)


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
    for call in (poly.roots, poly.trim, poly.is_stable_poly, lambda p: poly.padd([1.0], p),
                 lambda p: poly.pmul([1.0], p), lambda p: poly.pdiv_exact(p, [1.0])):
        with pytest.raises(DataError):
            call(bad)
    with pytest.raises(DataError):
        poly.padd()


def _loo_reference(real, cplx):
    """np.poly of the roots that remain when each factor is left out (one column per factor),
    then of all roots; and the same of the moduli (the scale of the rounding of any product)."""
    factors = [[r] for r in real] + [[a, np.conj(a)] for a in cplx]
    ref, scale = [], []
    for k in range(len(factors) + 1):
        rest = np.array([z for j, f in enumerate(factors) if j != k for z in f], complex)
        ref.append(np.real(np.poly(rest)) if rest.size else np.ones(1))
        scale.append(np.real(np.poly(-np.abs(rest))) if rest.size else np.ones(1))
    return ref, scale


def _matches(R, ref, scale, n):
    """Column k equals ref[k] (zero-padded) to n * 8 eps of the moduli's coefficients."""
    eps = np.finfo(float).eps
    for k, (c, s) in enumerate(zip(ref, scale)):
        col = R[:, k]
        if not (np.all(np.abs(col[:c.size] - c) <= 8 * max(n, 1) * eps * s) and np.all(col[c.size:] == 0)):
            return False
    return True


@pytest.mark.parametrize("nr, npair, radius", [(0, 0, 1.0), (1, 0, 1.0), (0, 1, 1.0), (3, 2, 1.0),
                                               (5, 0, 0.3), (0, 7, 3.0), (2, 24, 1.0), (10, 45, 1.0),
                                               (0, 50, 0.05), (100, 0, 1.0), (4, 30, 20.0)])
def test_factor_products_are_the_polynomials_of_the_remaining_roots(nr, npair, radius):
    """poly.factor_products (FREQID's partial-fraction numerators and covariance): every
    leave-one-out product and the full product against np.poly of the remaining roots, real and
    complex factors, orders up to 100, roots scaled by ``radius`` (log-spread moduli around it)."""
    rng = np.random.default_rng([nr, npair, int(100 * radius)])
    real = radius * rng.choice([-1.0, 1.0], nr) * np.exp(rng.uniform(-1.0, 1.0, nr))
    cplx = radius * np.exp(rng.uniform(-1.0, 1.0, npair) + 1j * rng.uniform(0.05, np.pi - 0.05, npair))
    lin = np.concatenate([-real, -2.0 * cplx.real])
    quad = np.concatenate([np.zeros(nr), np.abs(cplx) ** 2])
    n = nr + 2 * npair
    R = poly.factor_products(lin, quad, n)
    assert R.shape == (n + 1, nr + npair + 1)
    ref, scale = _loo_reference(real, cplx)
    assert _matches(R, ref, scale, n)
    if nr + npair >= 2:
        # the comparison can fail: two products swapped, or one factor's product wrong in one
        # coefficient by a few units of its scale, is caught
        assert not _matches(R[:, [1, 0] + list(range(2, R.shape[1]))], ref, scale, n)
        bad = R.copy()
        bad[1, -1] += 64 * max(n, 1) * np.finfo(float).eps * scale[-1][1]
        assert not _matches(bad, ref, scale, n)
