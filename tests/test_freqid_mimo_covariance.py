"""MIMO ``fit_ls`` covariance (issue 27 item 6): Gauss approximation in the fitted state space."""
import control
import numpy as np
import pytest

from engines.data import FreqData
from engines.estimate.subspace import identifiable_basis
from engines.estimate.uncertainty import bode_bands
from engines.freqid import fit_ls
from engines.freqid.uncertainty import _similarity_complement
from engines.lti import freqresp

G0 = control.ss([[0.8, 0.2], [-0.2, 0.8]], [[1.0, 0.0], [0.5, 1.0]], [[1.0, 0.5], [0.0, 1.0]], np.zeros((2, 2)), 1.0)
W = np.linspace(0.02, 3.1, 200)
H0 = freqresp(G0, W)


def test_similarity_complement_is_n4sids():
    Q1 = _similarity_complement(G0.A, G0.B, G0.C, False)
    Q2 = identifiable_basis(G0.A, G0.B, G0.C, np.zeros((2, 2)), False, False)
    assert Q1.shape == (12, 8)
    assert np.allclose(Q1 @ Q1.T, Q2 @ Q2.T, atol=1e-12)


def test_mimo_fit_ls_has_a_covariance_and_bands():
    rng = np.random.default_rng(0)
    H = H0 + 0.05 * (rng.standard_normal(H0.shape) + 1j * rng.standard_normal(H0.shape)) / np.sqrt(2)
    est = fit_ls(FreqData(W, H, Ts=1.0), 1, 1, weight="none", d=1)
    sc = est.details["ss_covariance"]
    assert sc["n_free"] == 8 and not sc["feedthrough"]          # n (m + p) of a 2-state 2x2 system
    assert abs(sc["sigma2"] / (0.05 ** 2 / 2) - 1) < 0.2        # per real residual
    b = bode_bands(est, [0.5, 1.0])
    assert b.magnitude.shape == (2, 2, 2) and np.all(b.magnitude_high > b.magnitude)


@pytest.mark.slow
def test_mimo_fit_ls_band_coverage():
    """Monte Carlo: 200 noisy 2x2 responses, 95 % bands at 4 frequencies x 4 elements (issue 27
    item 6: 90-99 % over 200 runs). Measured: 0.947 (3,200 points)."""
    wt = np.array([0.1, 0.5, 1.0, 2.0])
    Ht = np.abs(freqresp(G0, wt))
    hits = []
    for run in range(200):
        rng = np.random.default_rng(run)
        H = H0 + 0.05 * (rng.standard_normal(H0.shape) + 1j * rng.standard_normal(H0.shape)) / np.sqrt(2)
        b = bode_bands(fit_ls(FreqData(W, H, Ts=1.0), 1, 1, weight="none", d=1), wt)
        hits.append((Ht >= b.magnitude_low) & (Ht <= b.magnitude_high))
    cover = float(np.mean(hits))
    assert 0.90 <= cover <= 0.99, cover


def _n4sid_coverage(N, kalman, runs=200):
    """Fraction of 95 % magnitude bands (4 frequencies x 4 elements x ``runs``) of ``N4SID(1)``
    that cover the truth, on a 1-state 2x2 system with innovation-form noise (small and fast:
    200 runs within the slow-test budget; the horizon the default takes here, given, skips the
    AIC scan)."""
    from engines.estimate import N4SID
    from engines.lti import lsim
    A, B, C, K = np.array([[0.7]]), np.array([[1.0, 0.5]]), np.array([[1.0], [0.6]]), np.array([[0.3, 0.2]])
    G, Hn = control.ss(A, B, C, np.zeros((2, 2)), 1.0), control.ss(A, K, C, np.eye(2), 1.0)
    wt = np.array([0.1, 0.5, 1.0, 2.0])
    Ht = np.abs(freqresp(G, wt))
    hits = []
    for run in range(runs):
        rng = np.random.default_rng(run)
        u, e = rng.standard_normal((N, 2)), 0.3 * rng.standard_normal((N, 2))
        b = bode_bands(N4SID(1, horizon=10, kalman=kalman).fit(u, lsim(G, u) + lsim(Hn, e)), wt)
        hits.append((Ht >= b.magnitude_low) & (Ht <= b.magnitude_high))
    return float(np.mean(hits))


@pytest.mark.slow
def test_mimo_n4sid_band_coverage():
    """Issue 27 item 6: MIMO N4SID bands (innovation form, Gauss approximation) covered 0.65-0.92
    before; 200 runs at N = 500. Measured 0.931 (0.915 at N = 400: the long ARX's order is
    capped by N there)."""
    cover = _n4sid_coverage(500, kalman=True)
    assert 0.90 <= cover <= 0.99, cover


@pytest.mark.slow
def test_mimo_n4sid_output_error_band_coverage():
    """Issue 27 item 6: N4SID without a noise model on coloured noise. The Gauss formula assumed
    white output errors: 0.84 coverage at 95 % (0.65 in one element, 40 runs, N = 2000, 3 states);
    the sandwich covariance 0.958 there. Here 200 runs at N = 400: measured 0.942."""
    cover = _n4sid_coverage(400, kalman=False)
    assert 0.90 <= cover <= 0.99, cover
