"""engines.lti: polynomial conventions, the loop interconnection, simulation and frequency response."""
import control
import numpy as np
import pytest
from scipy.signal import lfilter

from engines.data import DataError
from engines.lti import (check_lti, freqresp, is_stable, loop_ss, lsim, minreal, poles, q_coeffs,
                         tf_q)

BETA, GAMMA = 2.0203, 0.9217


def maglev():
    P = tf_q(GAMMA * np.array([0, 1, 1]), [1, -BETA, 1], 1.0)
    C = tf_q([0.1344, -0.091], [1, -0.11], 1.0)
    return P, C


def test_tf_q_padding_pitfall():
    # 0.5 q^-1 / (1 - 0.9 q^-1) = 0.5 / (z - 0.9): the unequal-length pitfall of ALGORITHMS §1.2
    G = tf_q([0, 0.5], [1, -0.9])
    assert abs(G(2.0) - 0.5 / (2 - 0.9)) < 1e-14
    G2 = tf_q([0.5], [1, -0.9])  # 0.5 / (1 - 0.9 q^-1) = 0.5 z / (z - 0.9)
    assert abs(G2(2.0) - 0.5 * 2 / (2 - 0.9)) < 1e-14
    b, a = q_coeffs(G)
    np.testing.assert_allclose(b, [0, 0.5])
    np.testing.assert_allclose(a, [1, -0.9])


def test_q_coeffs_roundtrip_and_normalises(rng):
    b = rng.standard_normal(4)
    a = np.r_[2.0, rng.standard_normal(3) * 0.1]
    bb, aa = q_coeffs(tf_q(b, a))
    np.testing.assert_allclose(bb, b / 2)
    np.testing.assert_allclose(aa, a / 2)


def test_loop_ss_maglev_poles():
    """ALGORITHMS §5.10 item 1: unstable plant, stabilising PD-like controller."""
    P, C = maglev()
    assert not is_stable(P)
    L = loop_ss(P, C)
    p = np.sort_complex(poles(L))
    np.testing.assert_allclose(p, np.sort_complex([0.8907 + 0.2607j, 0.8907 - 0.2607j, 0.2251]), atol=5e-4)
    # same as the roots of A R + B S
    Ac = np.polyadd(np.convolve([1, -BETA, 1], [1, -0.11]), np.convolve(GAMMA * np.array([0, 1, 1]), [0.1344, -0.091]))
    np.testing.assert_allclose(np.sort_complex(np.roots(Ac)), p, atol=1e-10)


def test_loop_ss_blocks_equal_formulas():
    P, C = maglev()
    L = loop_ss(P, C, with_noise=True)
    w = np.linspace(0.01, 3, 7)
    H = freqresp(L, w)
    z = np.exp(1j * w)
    Pz, Cz = P(z), C(z)
    S = 1 / (1 + Cz * Pz)
    np.testing.assert_allclose(H[0, 0], Pz * Cz * S, rtol=1e-9)   # r2 -> y
    np.testing.assert_allclose(H[0, 1], Pz * S, rtol=1e-9)        # r1 -> y
    np.testing.assert_allclose(H[0, 2], S, rtol=1e-9)             # v -> y
    np.testing.assert_allclose(H[1, 0], Cz * S, rtol=1e-9)        # r2 -> u
    np.testing.assert_allclose(H[1, 1], S, rtol=1e-9)             # r1 -> u
    np.testing.assert_allclose(H[1, 2], -Cz * S, rtol=1e-9)       # v -> u


def test_loop_ss_feedthrough_and_errors():
    P = control.tf([0.5, 0.1], [1, -0.5], 1.0)  # direct feedthrough
    C = control.tf([2.0], [1.0], 1.0)
    L = loop_ss(P, C)
    np.testing.assert_allclose(freqresp(L, [0.3])[0, 1, 0], P(np.exp(0.3j)) / (1 + 2 * P(np.exp(0.3j))), rtol=1e-10)
    with pytest.raises(DataError, match="same sampling time"):
        loop_ss(P, control.tf([1.0], [1.0], 0.5))
    with pytest.raises(DataError, match="not well posed"):
        loop_ss(control.tf([1.0], [1.0], 1.0), control.tf([-1.0], [1.0], 1.0))


@pytest.mark.parametrize("order", [2, 20, 40])
def test_lsim_matches_recursion(order, rng):
    sys = control.drss(order, 2, 2, strictly_proper=False)
    sys = control.ss(sys.A * 0.95, sys.B, sys.C, sys.D, 1.0)
    U = rng.standard_normal((300, 2))
    ref = control.forced_response(sys, U=U.T).outputs.T
    np.testing.assert_allclose(lsim(sys, U), ref, atol=1e-9)


def test_lsim_defective_matrix_fallback(rng):
    A = np.diag(np.full(14, 0.5)) + np.diag(np.ones(13), 1)  # Jordan block: modal basis ill-conditioned
    sys = control.ss(A, np.ones((14, 1)), np.ones((1, 14)), 0, 1.0)
    u = rng.standard_normal(200)
    np.testing.assert_allclose(lsim(sys, u)[:, 0], control.forced_response(sys, U=u).outputs, rtol=1e-8, atol=1e-8)


def test_lsim_siso_equals_lfilter(rng):
    u = rng.standard_normal(500)
    np.testing.assert_allclose(lsim(tf_q([0, 0.5, 0.2], [1, -1.5, 0.7]), u)[:, 0],
                               lfilter([0, 0.5, 0.2], [1, -1.5, 0.7], u), atol=1e-10)


def test_freqresp_continuous_and_discrete():
    G = control.tf([1.0], [1.0, 0.2, 4.0])
    w = np.logspace(-1, 1, 50)
    np.testing.assert_allclose(freqresp(G, w)[0, 0], 1 / ((1j * w) ** 2 + 0.2j * w + 4), rtol=1e-10)
    Gd = tf_q([0, 1], [1, -0.5], 0.1)
    w = np.linspace(0.1, np.pi / 0.1, 30)
    z = np.exp(1j * w * 0.1)
    np.testing.assert_allclose(freqresp(Gd, w)[0, 0], 1 / (z - 0.5), rtol=1e-10)


def test_check_lti_errors():
    P, C = maglev()
    check_lti("controller", C, Ts=1.0, discrete=True, siso=True)
    with pytest.raises(DataError, match="controller has sampling time 1.0 but the data have Ts = 0.5"):
        check_lti("controller", C, Ts=0.5)
    with pytest.raises(DataError, match="must be a python-control"):
        check_lti("controller", [1, 2])
    with pytest.raises(DataError, match="continuous-time but the data"):
        check_lti("controller", control.tf([1], [1, 1]), Ts=1.0)
    with pytest.raises(DataError, match="must be SISO"):
        check_lti("plant", control.drss(2, 2, 2), siso=True)


def test_minreal_cancels_common_factor():
    G = tf_q(np.convolve([0, 1], [1, -0.5]), np.convolve([1, -0.8], [1, -0.5]))
    R, before, after = minreal(G)
    assert (before, after) == (2, 1)
    np.testing.assert_allclose(poles(R), [0.8], atol=1e-8)


@pytest.mark.parametrize("n", [1, 2, 9, 40, 150])
def test_schur_without_the_wrapper_is_scipys(n, rng):
    """resolvent_response's direct zgees call (workspace queried once per order) gives
    scipy.linalg.schur's numbers, bit for bit, real and complex matrices (n = 150: blocked
    LAPACK code); non-finite input is refused as scipy refuses it."""
    from scipy import linalg

    from engines.lti import _schur_complex

    for A in (rng.normal(size=(n, n)), rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n))):
        T, Z = _schur_complex(A)
        T0, Z0 = linalg.schur(A.astype(complex), output="complex")
        np.testing.assert_array_equal(T, T0)
        np.testing.assert_array_equal(Z, Z0)
    A[0, 0] = np.nan
    with pytest.raises(ValueError, match="infs or NaNs"):
        _schur_complex(A)
