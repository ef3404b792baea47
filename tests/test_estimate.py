"""Tests of engines.estimate: exact recovery, Monte-Carlo consistency, every DataError path, spectral."""
import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

from engines.data import DataError, TimeData
from engines.estimate.structures import (ARMAX, ARX, BJ, FIR, OE, Estimate, nrmse_fit, spectral,
                              structure_from_dict)
from engines.lti import freqresp, q_coeffs, tf_q


# --------------------------------------------------------------------------------------------
# independent reference implementations (plain lfilter / dense numpy, no engine code)
# --------------------------------------------------------------------------------------------
def _polys(theta, n):
    na, nb, nc, nd, nf, nk = n
    o = np.cumsum([0, na, nb, nc, nd, nf])
    A = np.r_[1, theta[o[0]:o[1]]]
    B = np.r_[np.zeros(nk), theta[o[1]:o[2]]]
    C = np.r_[1, theta[o[2]:o[3]]]
    D = np.r_[1, theta[o[3]:o[4]]]
    F = np.r_[1, theta[o[4]:o[5]]]
    return A, B, C, D, F


def _eps(theta, u, y, n):
    """Prediction error D/C (A y - B/F u), zero initial conditions (complex theta allowed)."""
    A, B, C, D, F = _polys(theta, n)
    return lfilter(D, C, lfilter(A, 1, y) - lfilter(B, F, u))


def _jac_complex_step(theta, u, y, n, h=1e-30):
    """Jacobian of the prediction error by complex-step differentiation (exact to rounding)."""
    J = np.empty((u.size, theta.size))
    for k in range(theta.size):
        th = theta.astype(complex)
        th[k] += 1j * h
        J[:, k] = _eps(th, u, y, n).imag / h
    return J


def _stationary_data(theta0, n, u, e, iters=60):
    """Data y generated exactly by the model with innovations e chosen so that theta0 is an exact
    stationary point of the prediction-error criterion (J(theta0)^T e = 0).

    With e != 0 the minimiser of sum eps^2 on finite data is not theta0; projecting e on the
    orthogonal complement of the Jacobian columns (recomputed as y changes) makes it so, so that
    "exact recovery" is well defined for ARMAX and BJ.
    """
    A, B, C, D, F = _polys(theta0, n)
    for _ in range(iters):
        y = lfilter(B, np.convolve(A, F), u) + lfilter(C, np.convolve(A, D), e)
        J = _jac_complex_step(theta0, u, y, n)
        g = J.T @ e
        if np.abs(g).max() < 1e-14 * np.linalg.norm(e) * np.linalg.norm(J, axis=0).max():
            break
        e = e - J @ np.linalg.solve(J.T @ J, g)
    y = lfilter(B, np.convolve(A, F), u) + lfilter(C, np.convolve(A, D), e)
    assert np.allclose(_eps(theta0, u, y, n), e, atol=1e-12)
    return y, e


def _dense_arx(u, y, na, nb, nk):
    """ARX by numpy.linalg.lstsq on the dense regressor (reference)."""
    N = y.size
    start = max(na, nk + nb - 1)
    cols = [-y[start - k:N - k] for k in range(1, na + 1)] + [u[start - k:N - k] for k in range(nk, nk + nb)]
    Phi = np.column_stack(cols)
    th, *_ = np.linalg.lstsq(Phi, y[start:], rcond=None)
    r = y[start:] - Phi @ th
    lam = r @ r / (N - start - th.size)
    return th, lam * np.linalg.inv(Phi.T @ Phi)


# --------------------------------------------------------------------------------------------
# exact recovery on noise-free data
# --------------------------------------------------------------------------------------------
def test_arx_exact_recovery(rng):
    u = rng.standard_normal(400)
    A, B = [1, -1.5, 0.7, -0.1], [0, 0, 1.0, -0.5, 0.25]  # na = 3, nb = 3, nk = 2
    y = lfilter(B, A, u)
    est = ARX(3, 3, 2).fit(u, y, Ts=0.1)
    np.testing.assert_allclose(est.parameters, [-1.5, 0.7, -0.1, 1.0, -0.5, 0.25], atol=1e-10)
    np.testing.assert_allclose(est.details["A"], A, atol=1e-10)
    np.testing.assert_allclose(est.details["B"], B, atol=1e-10)
    assert est.fit > 99.999999 and est.loss < 1e-20
    assert est.model.dt == 0.1
    b, a = q_coeffs(est.model)
    np.testing.assert_allclose(a, np.r_[A, 0], atol=1e-10)  # padded to equal length
    np.testing.assert_allclose(b, B, atol=1e-10)
    for key in ("C", "D", "F"):
        np.testing.assert_array_equal(est.details[key], [1.0])
    assert isinstance(est, Estimate) and est.method == "ARX"


def test_arx_matches_dense_lstsq_and_its_covariance(rng):
    u = rng.standard_normal(3000)
    y = lfilter([0, 1.0, 0.5], [1, -1.5, 0.7], u) + lfilter([1], [1, -1.5, 0.7], 0.3 * rng.standard_normal(3000))
    est = ARX(2, 3, 1).fit(u, y)
    th, cov = _dense_arx(u, y, 2, 3, 1)
    np.testing.assert_allclose(est.parameters, th, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(est.covariance, cov, rtol=1e-8)
    assert est.details["solver"] == "cholesky"


@settings(max_examples=60, deadline=None)
@given(na=st.integers(0, 4), nbs=st.lists(st.integers(0, 4), min_size=1, max_size=3),
       nks=st.lists(st.integers(0, 3), min_size=3, max_size=3), N=st.integers(30, 300), seed=st.integers(0, 999))
def test_arx_normal_equations_equal_dense_regressor(na, nbs, nks, N, seed):
    # the lagged-sum recursion against the dense regressor, over orders, delays, inputs and N
    if na + sum(nbs) == 0:
        nbs = [1]
    nks = nks[:len(nbs)]
    r = np.random.default_rng(seed)
    U = r.standard_normal((N, len(nbs)))
    y = r.standard_normal(N) + lfilter([1.0], [1, -0.5], U[:, 0])
    est = ARX(na, nbs, nks).fit(U, y)
    start = max([na] + [k + n - 1 for n, k in zip(nbs, nks) if n])
    cols = [-y[start - k:N - k] for k in range(1, na + 1)]
    cols += [U[start - k:N - k, i] for i, (n, k0) in enumerate(zip(nbs, nks)) for k in range(k0, k0 + n)]
    Phi = np.column_stack(cols)
    th = np.linalg.lstsq(Phi, y[start:], rcond=None)[0]
    np.testing.assert_allclose(est.parameters, th, rtol=1e-9, atol=1e-11)
    r_ = y[start:] - Phi @ th
    assert est.loss == pytest.approx(r_ @ r_ / (N - start), rel=1e-9)


@pytest.mark.parametrize("start", [None, 7])
def test_lagged_sums_equal_dense_products(start, rng, monkeypatch):
    # the private lagged-sum Gram (window and zero pre-history forms) against dense lag matrices;
    # a small chunk size exercises the chunk boundaries
    import engines.estimate.lagged as est_mod
    monkeypatch.setattr(est_mod, "_CHUNK", 64)
    N = 500
    a, b = rng.standard_normal(N), rng.standard_normal(N)
    blocks = [(a, 0, 3), (b, 2, 4), (a, 1, 1)]

    def lagmat(s, L, n):
        out = np.zeros((N, n))
        for j in range(n):
            out[L + j:, j] = s[:N - L - j]
        return out

    Phi = np.hstack([lagmat(*blk) for blk in blocks])
    Phi = Phi if start is None else Phi[start:]
    np.testing.assert_allclose(est_mod._gram(blocks, start, N), Phi.T @ Phi, rtol=1e-12, atol=1e-10)
    right = [(b, 0, 2), (a, 3, 3)]
    Psi = np.hstack([lagmat(*blk) for blk in right])
    Psi = Psi if start is None else Psi[start:]
    np.testing.assert_allclose(est_mod._gram(blocks, start, N, right=right), Phi.T @ Psi, rtol=1e-12, atol=1e-10)


def test_arx_ill_conditioned_uses_chunked_qr(rng):
    # strongly low-pass input: normal equations condition > 1e8, the chunked QR takes over
    N = 40000
    u = lfilter([1], [1, -0.999], lfilter([1], [1, -0.999], rng.standard_normal(N)))
    y = lfilter([0, 1.0, -0.9, 0.2, 0.1], [1, -0.5], u) + 1e-3 * rng.standard_normal(N)
    est = ARX(1, 4, 1).fit(u, y)
    assert est.details["solver"] == "tsqr"
    th, cov = _dense_arx(u, y, 1, 4, 1)
    np.testing.assert_allclose(est.parameters, th, rtol=1e-7, atol=1e-9)
    # (the dense reference inverts Phi^T Phi, itself accurate only to ~cond * eps)
    np.testing.assert_allclose(est.covariance, cov, rtol=1e-4, atol=1e-5 * np.abs(cov).max())


def test_arx_unstable_system_exact_and_fit_none(rng):
    u = rng.standard_normal(150)
    y = lfilter([0, 1.0], [1, -1.03], u)
    est = ARX(1, 1, 1).fit(u, y)
    np.testing.assert_allclose(est.parameters, [-1.03, 1.0], rtol=1e-9)
    assert est.fit is None


def test_fir_exact_recovery(rng):
    g = np.array([0.0, 0.0, 1.0, 0.8, -0.3, 0.1, 0.05])
    u = rng.standard_normal(300)
    y = lfilter(g, [1.0], u)
    est = FIR(5, 2).fit(u, y)
    np.testing.assert_allclose(est.parameters, g[2:], atol=1e-11)
    assert est.method == "FIR" and est.settings == {"structure": "FIR", "nb": 5, "nk": 2}
    est0 = FIR(7, 0).fit(u, y)
    np.testing.assert_allclose(est0.parameters, g, atol=1e-11)


def test_miso_arx_exact_recovery(rng):
    N = 600
    U = rng.standard_normal((N, 3))
    A = [1, -0.9, 0.2]
    Bs = [[0, 1.0, 0.5], [0, 0, 0, -0.7], [2.0]]  # nb = (2, 1, 1), nk = (1, 3, 0)
    y = sum(lfilter(B, A, U[:, i]) for i, B in enumerate(Bs))
    est = ARX(2, [2, 1, 1], [1, 3, 0]).fit(U, y)
    np.testing.assert_allclose(est.parameters, [-0.9, 0.2, 1.0, 0.5, -0.7, 2.0], atol=1e-10)
    assert est.model.ninputs == 3 and est.model.noutputs == 1
    G = freqresp(est.model, [0.3])[0, :, 0]
    G0 = [freqresp(tf_q(B, A), [0.3])[0, 0, 0] for B in Bs]
    np.testing.assert_allclose(G, G0, atol=1e-9)
    assert est.details["B"].shape == (3, 4)
    assert est.fit > 99.99999
    assert structure_from_dict(est.settings) == ARX(2, (2, 1, 1), (1, 3, 0))
    # TimeData with several inputs and the FIR counterpart
    est2 = ARX(2, [2, 1, 1], [1, 3, 0]).fit(TimeData(U, y, Ts=0.5, name="miso"))
    assert est2.data_name == "miso" and est2.model.dt == 0.5
    np.testing.assert_allclose(est2.parameters, est.parameters, atol=1e-12)
    yf = U[:, 0] - 0.5 * np.r_[0, U[:-1, 1]]
    np.testing.assert_allclose(FIR([1, 1], [0, 1]).fit(U[:, :2], yf).parameters, [1.0, -0.5], atol=1e-11)


def _mimo_system():
    from engines.estimate.arx import left_mfd_ss

    A1 = np.array([[-0.5, 0.2], [0.1, -0.3]])
    A2 = np.array([[0.06, 0.0], [-0.05, 0.02]])
    B1 = np.array([[1.0, 0.0], [0.5, -1.0]])
    B2 = np.array([[0.3, 0.2], [0.0, 0.4]])
    Apm = np.stack([np.eye(2), A1, A2], axis=2)
    Bpm = np.stack([np.zeros((2, 2)), B1, B2], axis=2)
    return Apm, Bpm, left_mfd_ss(Apm, Bpm, 1.0), left_mfd_ss(Apm, np.eye(2)[:, :, None], 1.0)


def _recursion(Apm, Bpm, U, E):
    """y(t) = -sum_k A_k y(t-k) + sum_k B_k u(t-k) + e(t), plain loop (reference)."""
    N, p = U.shape[0], Apm.shape[0]
    Y = np.zeros((N, p))
    for t in range(N):
        acc = E[t].copy()
        for k in range(1, Apm.shape[2]):
            if t - k >= 0:
                acc += -Apm[:, :, k] @ Y[t - k] + Bpm[:, :, k] @ U[t - k]
        Y[t] = acc
    return Y


def test_mimo_arx_exact_recovery(rng):
    Apm, Bpm, _, _ = _mimo_system()
    U = rng.standard_normal((600, 2))
    Y = _recursion(Apm, Bpm, U, np.zeros((600, 2)))
    est = ARX(2, [2, 2], [1, 1]).fit(U, Y, Ts=0.5)
    np.testing.assert_allclose(est.details["A"], Apm, atol=1e-10)
    np.testing.assert_allclose(est.details["B"], Bpm, atol=1e-10)
    assert est.fit > 99.99999 and est.model.dt == 0.5
    assert est.model.ninputs == 2 and est.model.noutputs == 2
    # the state-space model and the noise model A^-1 reproduce the recursion
    from engines.lti import lsim

    np.testing.assert_allclose(lsim(est.model, U), Y, atol=1e-9)
    E = rng.standard_normal((600, 2))
    np.testing.assert_allclose(lsim(est.details["noise_model"], E),
                               _recursion(Apm, 0 * Bpm, U, E), atol=1e-9)
    # parameters per output row: A_i1(1..na), A_i2(1..na), B_i1, B_i2
    np.testing.assert_allclose(est.parameters[:8], np.r_[Apm[0, 0, 1:], Apm[0, 1, 1:], Bpm[0, 0, 1:], Bpm[0, 1, 1:]],
                               atol=1e-10)


def test_mimo_arx_monte_carlo_covariance_across_outputs():
    # correlated innovations across outputs: the reported covariance Lambda (x) (Phi'Phi)^-1
    # must match the spread of every parameter and the cross-output correlation
    Apm, Bpm, _, _ = _mimo_system()
    Apm, Bpm = Apm[:, :, :2], Bpm[:, :, :2]
    r = np.random.default_rng(4)
    L = np.linalg.cholesky(np.array([[1.0, 0.6], [0.6, 1.0]]) * 0.04)
    th0 = np.r_[Apm[0, :, 1], Bpm[0, :, 1], Apm[1, :, 1], Bpm[1, :, 1]]
    errs, stds = [], []
    for _ in range(200):
        U, E = r.standard_normal((1000, 2)), r.standard_normal((1000, 2)) @ L.T
        est = ARX(1, [1, 1], [1, 1]).fit(U, _recursion(Apm, Bpm, U, E))
        errs.append(est.parameters - th0)
        stds.append(est.std)
    errs, stds = np.array(errs), np.array(stds)
    assert np.all(np.abs(errs.mean(axis=0)) < 4 * stds.mean(axis=0) / np.sqrt(200))
    assert np.all(np.abs(errs.std(axis=0, ddof=1) / stds.mean(axis=0) - 1) < 0.15)
    emp = np.corrcoef(errs[:, 0], errs[:, 4])[0, 1]  # a11 of output 1 vs a21 of output 2
    rep = est.covariance[0, 4] / np.sqrt(est.covariance[0, 0] * est.covariance[4, 4])
    assert rep == pytest.approx(0.6, abs=0.1) and emp == pytest.approx(rep, abs=0.15)


def test_oe_exact_recovery(rng):
    u = rng.standard_normal(800)
    B, F = [0, 0, 0.5, 0.3], [1, -1.4, 0.8]
    y = lfilter(B, F, u)
    est = OE(2, 2, 2).fit(u, y)
    np.testing.assert_allclose(est.parameters, [0.5, 0.3, -1.4, 0.8], atol=1e-9)
    np.testing.assert_allclose(est.details["F"], F, atol=1e-9)
    assert est.fit > 99.9999


def test_armax_exact_recovery_at_stationary_point(rng):
    n = (2, 2, 2, 0, 0, 1)
    theta0 = np.array([-1.2, 0.5, 0.5, 0.2, 0.6, 0.2])
    u = rng.standard_normal(1000)
    y, e = _stationary_data(theta0, n, u, 0.3 * rng.standard_normal(1000))
    est = ARMAX(2, 2, 2, 1).fit(u, y)
    np.testing.assert_allclose(est.parameters, theta0, atol=1e-8)
    np.testing.assert_allclose(est.details["lambda"], e @ e / (1000 - 6), rtol=1e-8)
    np.testing.assert_allclose(est.details["C"], [1, 0.6, 0.2], atol=1e-8)
    H = est.details["noise_model"]
    np.testing.assert_allclose(freqresp(H, [0.7])[0, 0, 0],
                               freqresp(tf_q([1, 0.6, 0.2], [1, -1.2, 0.5]), [0.7])[0, 0, 0], rtol=1e-7)


def test_bj_exact_recovery_at_stationary_point(rng):
    n = (0, 2, 1, 1, 2, 1)
    theta0 = np.array([0.5, 0.2, 0.4, -0.9, -1.2, 0.5])  # b1 b2 c1 d1 f1 f2
    u = rng.standard_normal(1000)
    y, _ = _stationary_data(theta0, n, u, 0.3 * rng.standard_normal(1000))
    est = BJ(2, 1, 1, 2, 1).fit(u, y)
    np.testing.assert_allclose(est.parameters, theta0, atol=1e-8)
    for key, val in (("B", [0, 0.5, 0.2]), ("C", [1, 0.4]), ("D", [1, -0.9]), ("F", [1, -1.2, 0.5])):
        np.testing.assert_allclose(est.details[key], val, atol=1e-8)


def test_oe_exact_recovery_at_stationary_point_with_noise(rng):
    n = (0, 2, 0, 0, 2, 1)
    theta0 = np.array([1.0, 0.5, -1.5, 0.7])
    u = rng.standard_normal(1000)
    y, _ = _stationary_data(theta0, n, u, 0.5 * rng.standard_normal(1000))
    est = OE(2, 2).fit(u, y)
    np.testing.assert_allclose(est.parameters, theta0, atol=1e-8)


def test_pem_noise_free_armax_and_bj_reach_the_plant(rng):
    # with e = 0 the noise model is not identifiable, but the plant must be exact
    u = rng.standard_normal(600)
    y = lfilter([0, 0.5, 0.2], [1, -1.2, 0.5], u)
    est = ARMAX(2, 2, 1).fit(u, y)
    np.testing.assert_allclose(est.parameters[:4], [-1.2, 0.5, 0.5, 0.2], atol=1e-9)
    est = BJ(2, 1, 1, 2).fit(u, y)
    np.testing.assert_allclose(est.details["B"], [0, 0.5, 0.2], atol=1e-9)
    np.testing.assert_allclose(est.details["F"], [1, -1.2, 0.5], atol=1e-9)


# --------------------------------------------------------------------------------------------
# Monte-Carlo consistency (fixed seeds)
# --------------------------------------------------------------------------------------------
def _monte_carlo(make, structure, theta0, runs, N=1000, seed=2024, tol=0.15):
    rng = np.random.default_rng(seed)
    errs, stds = [], []
    for _ in range(runs):
        u, e = rng.standard_normal(N), rng.standard_normal(N)
        est = structure.fit(u, make(u, e))
        errs.append(est.parameters - theta0)
        stds.append(est.std)
        for key in ("C", "D", "F"):
            assert np.all(np.abs(np.roots(est.details[key])) < 1) if est.details[key].size > 1 else True
    errs, stds = np.array(errs), np.array(stds)
    mean_std = stds.mean(axis=0)
    # bias: mean error within 4 standard errors of the mean (reported std / sqrt(runs))
    assert np.all(np.abs(errs.mean(axis=0)) < 4 * mean_std / np.sqrt(runs)), errs.mean(axis=0) / mean_std
    # calibration: empirical spread within +-tol of the mean reported std (sampling error of the
    # spread ~ 1 / sqrt(2 runs): 5 % for 200 runs)
    ratio = errs.std(axis=0, ddof=1) / mean_std
    assert np.all(np.abs(ratio - 1) < tol), ratio


def test_arx_monte_carlo_consistency():
    A = [1, -1.5, 0.7]
    _monte_carlo(lambda u, e: lfilter([0, 1.0, 0.5], A, u) + lfilter([1], A, 0.5 * e),
                 ARX(2, 2, 1), np.array([-1.5, 0.7, 1.0, 0.5]), runs=200)


def test_oe_monte_carlo_consistency():
    _monte_carlo(lambda u, e: lfilter([0, 1.0, 0.5], [1, -1.5, 0.7], u) + 0.5 * e,
                 OE(2, 2, 1), np.array([1.0, 0.5, -1.5, 0.7]), runs=200)


def test_armax_monte_carlo_consistency():
    A = [1, -1.5, 0.7]
    _monte_carlo(lambda u, e: lfilter([0, 1.0, 0.5], A, u) + lfilter([1, -0.5], A, 0.5 * e),
                 ARMAX(2, 2, 1, 1), np.array([-1.5, 0.7, 1.0, 0.5, -0.5]), runs=200, seed=7, tol=0.2)
    # tol 20 %: at N = 1000 the spread of the MA coefficient c1 is ~10 % above its asymptotic
    # std (finite-sample effect, 300 runs: 1.12; 1.06 at N = 4000), the other parameters match


def test_bj_monte_carlo_consistency():
    _monte_carlo(lambda u, e: lfilter([0, 1.0, 0.5], [1, -1.5, 0.7], u) + lfilter([1, 0.5], [1, -0.8], 0.5 * e),
                 BJ(2, 1, 1, 2, 1), np.array([1.0, 0.5, 0.5, -0.8, -1.5, 0.7]), runs=100, seed=11)


def test_arx_on_oe_data_is_biased_but_oe_is_not():
    # sanity check that the Monte-Carlo test can fail: ARX on OE data is inconsistent
    rng = np.random.default_rng(5)
    u, e = rng.standard_normal(20000), rng.standard_normal(20000)
    y = lfilter([0, 1.0, 0.5], [1, -1.5, 0.7], u) + 0.5 * e
    arx = ARX(2, 2, 1).fit(u, y)
    assert np.max(np.abs(arx.parameters - [-1.5, 0.7, 1.0, 0.5]) / arx.std) > 10
    oe = OE(2, 2, 1).fit(u, y)
    assert np.max(np.abs(oe.parameters - [1.0, 0.5, -1.5, 0.7]) / oe.std) < 4.5


# --------------------------------------------------------------------------------------------
# spectral
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("B, A, kw", [
    ([0, 0.5], [1, -0.5], {"lag": 100}),
    ([0, 1.0, 0.5], [1, -1.2, 0.6], {"lag": 300}),
    ([0, 1.0, 0.5], [1, -1.2, 0.6], {"method": "welch", "nperseg": 256}),
])
def test_spectral_recovers_frequency_response_within_its_variance(B, A, kw):
    rng = np.random.default_rng(3)
    N = 200_000
    u = rng.standard_normal(N)
    y0 = lfilter(B, A, u)
    ratios = []
    for _ in range(3):
        est = spectral(u, y0 + 0.5 * rng.standard_normal(N), Ts=0.01, **kw)
        om = est.details["omega"]
        G = freqresp(tf_q(B, A, 0.01), om)[0, 0]
        r = np.abs(est.model.frdata[0, 0] - G) ** 2 / est.details["std"] ** 2
        assert np.sqrt(r.max()) < 5.0
        ratios.append(r.mean())
    # E|G_hat - G|^2 = var: the normalised squared error averages to 1
    assert 0.75 < np.mean(ratios) < 1.3, ratios
    assert isinstance(est.model, control.FrequencyResponseData)
    assert est.model.dt == 0.01
    assert np.isclose(om.max(), np.pi / 0.01) and om.min() > 0


def test_spectral_noise_free_coherence_is_one(rng):
    u = rng.standard_normal(100_000)
    y = lfilter([0, 0.5], [1, -0.5], u)
    for kw in ({"lag": 100}, {"method": "welch"}):
        est = spectral(u, y, **kw)
        assert est.details["coherence"].min() > 0.99
        # two-sided spectrum per sample of unit white noise is 1 (at Nyquist too)
        np.testing.assert_allclose(est.details["Phi_x"].mean(), 1.0, rtol=0.02)
        assert abs(est.details["Phi_x"][-1] - 1.0) < 0.25
    est = spectral(u, y)  # default lag min(N // 10, round(10 N^(1/5))) (engines.correlation), 128 frequencies
    assert est.settings["lag"] == 100 and est.details["omega"].size == 128
    est = spectral(u, y, lag=100, omega=[0.1, 1.0, np.pi])
    G = freqresp(tf_q([0, 0.5], [1, -0.5]), [0.1, 1.0, np.pi])[0, 0]
    np.testing.assert_allclose(est.model.frdata[0, 0], G, rtol=0.01)


# --------------------------------------------------------------------------------------------
# DataError paths and bookkeeping
# --------------------------------------------------------------------------------------------
_U = np.random.default_rng(0).standard_normal(200)
_Y = lfilter([0, 1.0], [1, -0.5], _U) + 0.1 * np.random.default_rng(1).standard_normal(200)
_ALL = [ARX(1, 1), FIR(12), OE(1, 1), ARMAX(1, 1, 1), BJ(1, 1, 1, 1)]


@pytest.mark.parametrize("structure", _ALL, ids=lambda s: type(s).__name__)
@pytest.mark.parametrize("x, z, Ts, match", [
    (_U[:150], _Y, 1.0, "samples"),                       # wrong lengths
    (np.r_[_U[:-1], np.nan], _Y, 1.0, "NaN or inf"),
    (_U, np.r_[_Y[:-1], np.inf], 1.0, "NaN or inf"),
    (_U, _Y, 0.0, "Ts"),
    (_U, _Y, -1.0, "Ts"),
    (_U, _Y, float("nan"), "Ts"),
    (np.zeros(200), _Y, 1.0, "singular"),                 # zero input
    (_U[:3], _Y[:3], 1.0, "samples"),                     # orders too large for N
    (_U.astype(complex), _Y, 1.0, "real"),
    (_U, None, 1.0, "required"),
])
def test_data_errors(structure, x, z, Ts, match):
    with pytest.raises(DataError, match=match):
        structure.fit(x, z, Ts)


@pytest.mark.parametrize("make", [
    lambda: ARX(-1, 1), lambda: ARX(1, -1), lambda: ARX(1, 1, -1), lambda: ARX(1.5, 1), lambda: ARX("2", 1),
    lambda: ARX(0, 0), lambda: ARX(1, [1, 2.5]), lambda: ARX(1, [1, 2], [1, 1, 1]), lambda: ARX(1, []),
    lambda: FIR(0), lambda: FIR(-2), lambda: FIR(2.5), lambda: FIR(3, -1),
    lambda: OE(0, 1), lambda: OE(1, -1), lambda: OE(1, 1.2), lambda: OE(1, 1, maxiter=0),
    lambda: ARMAX(1, 1, -1), lambda: ARMAX(1, 1, 1, 0.5), lambda: ARMAX(0, 0, 1), lambda: ARMAX(True, 1, 1),
    lambda: BJ(1, 1, 1, -1), lambda: BJ(1, -1, 1, 1), lambda: BJ(1, 1, 1.5, 1), lambda: BJ(1, 1, 1, 1, None),
    lambda: ARX(10_000, 1), lambda: ARX(1, [1, [2]]),
])
def test_order_errors(make):
    with pytest.raises(DataError):
        make()


def test_more_data_errors(rng):
    with pytest.raises(DataError, match="samples"):
        ARX(10, 10).fit(_U[:25], _Y[:25])
    with pytest.raises(DataError, match="samples"):
        OE(5, 5).fit(_U[:12], _Y[:12])
    with pytest.raises(DataError, match="singular"):
        ARX(1, 2).fit(np.ones(200), _Y)  # constant input: two identical regressors
    with pytest.raises(DataError, match="SISO"):
        OE(1, 1).fit(np.column_stack([_U, _U]), _Y)
    with pytest.raises(DataError, match="single output"):
        OE(1, 1).fit(_U, np.column_stack([_Y, _Y]))
    with pytest.raises(DataError, match="singular"):
        ARX(1, 1).fit(_U, np.column_stack([_Y, _Y]))  # two identical outputs
    with pytest.raises(DataError, match="no channels"):
        ARX(1, 1).fit(_U, np.zeros((200, 0)))
    with pytest.raises(DataError, match="per input"):
        ARX(1, [1, 1]).fit(np.column_stack([_U, _U, _U]), _Y)
    with pytest.raises(DataError, match="not both"):
        ARX(1, 1).fit(TimeData(_U, _Y), _Y)
    with pytest.raises(DataError, match="progress"):
        ARX(1, 1).fit(_U, _Y, progress=3)
    with pytest.raises(DataError, match="dimension"):
        ARX(1, 1).fit(_U.reshape(10, 5, 4), _Y)
    big = np.r_[1e200, -1e200, _U[2:]]  # finite, but every product overflows
    for structure in _ALL:
        with pytest.raises(DataError, match="overflow"):
            structure.fit(big, _Y)
    with pytest.raises(DataError, match="overflow"), np.errstate(over="ignore", invalid="ignore"):
        spectral(big, _Y)
    with pytest.raises(DataError, match="structure"):
        structure_from_dict({"structure": "NARX"})
    with pytest.raises(DataError):
        structure_from_dict({"structure": "OE", "nb": 1})
    with pytest.raises(DataError):
        structure_from_dict("OE")


def test_spectral_errors():
    for kw, match in (({"method": "fft"}, "method"), ({"lag": 0}, "lag"), ({"lag": 1.5}, "lag"),
                      ({"omega": [0.0, 1.0]}, "omega"), ({"omega": [4.0]}, "omega"),
                      ({"n_freq": 0}, "n_freq"), ({"Ts": 0}, "Ts"), ({"method": "welch", "nperseg": 4}, "nperseg")):
        with pytest.raises(DataError, match=match):
            spectral(_U, _Y, **kw)
    with pytest.raises(DataError, match="20 samples"):
        spectral(_U[:10], _Y[:10])
    with pytest.raises(DataError, match="input spectrum"):
        spectral(np.zeros(200), _Y)
    with pytest.raises(DataError, match="samples"):
        spectral(_U[:100], _Y)


@pytest.mark.parametrize("structure", _ALL, ids=lambda s: type(s).__name__)
def test_settings_roundtrip_progress_and_timedata(structure):
    calls = []
    est = structure.fit(TimeData(_U, _Y, Ts=0.2, name="d1"), progress=lambda f, m: calls.append((f, m)))
    assert structure_from_dict(est.settings) == structure
    assert est.data_name == "d1" and est.model.dt == 0.2
    assert calls and all(0.0 <= f <= 1.0 and isinstance(m, str) for f, m in calls) and calls[-1][0] == 1.0
    assert est.parameters.size == structure.n_params == est.covariance.shape[0]
    assert np.all(np.isfinite(est.std)) and est.fit is not None and est.fit > 90
    for key in ("A", "B", "C", "D", "F", "noise_model", "lambda"):
        assert key in est.details
    assert est.details["lambda"] == pytest.approx(0.01, rel=0.3)


def test_pem_bounded_iterations_and_reflected_start(rng):
    u = rng.standard_normal(500)
    y = lfilter([0, 1.0], [1, -0.9], u) + 0.5 * rng.standard_normal(500)
    est = OE(1, 1, maxiter=1).fit(u, y)
    assert est.details["iterations"] == 1
    # an unstable system: OE cannot represent it with a stable predictor, F stays stable
    y = lfilter([0, 1.0], [1, -1.02], u)[:200]
    est = OE(1, 1).fit(u[:200], y)
    assert np.all(np.abs(np.roots(est.details["F"])) < 1)


def test_nrmse_fit():
    z = np.array([1.0, 2.0, 3.0])
    assert nrmse_fit(z, z) == 100.0
    assert nrmse_fit(z, np.full(3, 2.0)) == pytest.approx(0.0)
    assert nrmse_fit(np.ones(3), np.ones(3)) == 100.0
