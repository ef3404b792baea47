"""The default Blackman-Tukey lag window makes the spectral estimates consistent (issue 27, item 5).

With a fixed lag (SITB's ``min(30, N // 10)``) the bias of the windowed estimate does not vanish:
the error levels off as N grows. :func:`engines.correlation.default_lag` grows like ``N^(1/5)``
(Ljung 1999 §6.4), so the error keeps falling, about 2.5x per ten times more data.

Monte-Carlo with fixed seeds on a SISO loop (the unstable maglev plant of ``test_closid``) and a
2 x 2 loop (an unstable plant pole, diagonal PI controller), each noise-free and with coloured
noise: the median (over seeds) of the median relative error over the frequency grid must fall by
at least ``STEP`` from N = 2,000 to 20,000 and from 20,000 to 200,000. The shorter records are the
first samples of the 200,000-sample one (one simulation per seed), and the response to the
reference and to the noise are simulated apart (linearity) so that one run gives both cases.
"""
from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.signal import lfilter

from engines import closid as cl
from engines import estimate as est
from engines.correlation import default_lag
from engines.data import DataError, TimeData
from engines.lti import freqresp, loop_ss, lsim, tf_q

NS = (2_000, 20_000, 200_000)
SEEDS = range(3)
#: the required error reduction per ten times more data (about 2.5 expected with M ∝ N^(1/5);
#: the old fixed lag gives 0.8-0.9 (SISO) and 1.3 (MIMO) from 20,000 to 200,000)
STEP = 1.8

MAGLEV = tf_q([0, 0.9217, 0.9217], [1, -2.0203, 1])      # poles 1.15 and 0.87: unstable
MAGLEV_C = tf_q([0.1344, -0.091], [1, -0.11])
P2 = control.ss(np.array([[1.1, 0.2], [0.0, 0.6]]), np.array([[1.0, 0.2], [0.2, 1.0]]),
                np.array([[1.0, 0.1], [0.1, 1.0]]), np.zeros((2, 2)), 1.0)
K2 = control.ss(np.eye(2), np.eye(2), 0.25 * np.eye(2), 0.7 * np.eye(2), 1.0)   # diagonal PI


def _errors(plant, ctrl, noise_std, lag=None):
    """Median relative errors ``[case][seed, N]`` for case 0 noise-free, 1 with coloured noise."""
    m, p = plant.ninputs, plant.noutputs
    loop = loop_ss(plant, ctrl, with_noise=True)
    out = np.empty((2, len(SEEDS), len(NS)))
    for i, seed in enumerate(SEEDS):
        rng = np.random.default_rng(500 + seed)
        N = NS[-1]
        r1 = rng.standard_normal((N, m))
        v = lfilter([1.0], [1.0, -0.9], noise_std * rng.standard_normal((N, p)), axis=0)
        zeros = np.zeros((N, p))
        yu_r = lsim(loop, np.hstack([zeros, r1, zeros]))        # response to r1 alone
        yu_v = lsim(loop, np.hstack([zeros, 0 * r1, v]))         # response to the noise alone
        for c, yu in enumerate((yu_r, yu_r + yu_v)):
            for j, n in enumerate(NS):
                y, u = yu[:n, :p], yu[:n, p:]
                d = TimeData(u[:, 0], y[:, 0], r1=r1[:n, 0]) if m == 1 else TimeData(u, y, r1=r1[:n])
                e = cl.spectral(d, lag=None if lag is None else lag(n))
                H = np.moveaxis(np.asarray(e.model.frdata), 2, 0)          # (K, p, m)
                T = np.moveaxis(freqresp(plant, e.model.omega), 2, 0)
                rel = np.abs(H - T).max(axis=(1, 2)) / np.abs(T).max(axis=(1, 2))
                out[c, i, j] = np.median(rel)
    return out


def _table(err):
    med = np.median(err, axis=1)                                  # (case, N)
    return med, med[:, :-1] / med[:, 1:]


@pytest.mark.slow
@pytest.mark.parametrize("loop", ["siso", "mimo"])
def test_default_lag_spectral_error_falls_with_N(loop):
    plant, ctrl, noise = (MAGLEV, MAGLEV_C, 0.6) if loop == "siso" else (P2, K2, 0.05)
    med, ratio = _table(_errors(plant, ctrl, noise))
    print(loop, np.round(med, 4).tolist(), np.round(ratio, 2).tolist())
    assert np.all(ratio >= STEP), (med, ratio)
    assert med[0, -1] < 0.01 and med[1, -1] < 0.02, med    # small in absolute terms at N = 200k


def test_default_lag_rule():
    """``min(N // 10, round(10 N^(1/5)))``: SITB's ``N // 10`` for short records, then ∝ N^(1/5)."""
    Ns = np.array([10, 100, 300, 2_000, 20_000, 200_000, 2_000_000])
    M = np.array([default_lag(int(N)) for N in Ns])
    assert M.tolist() == [1, 10, 30, 46, 72, 115, 182]
    assert np.all(np.diff(M) > 0)
    big = M[3:]                                             # beyond the N // 10 regime: ∝ N^(1/5)
    np.testing.assert_allclose(big[1:] / big[:-1], 10 ** 0.2, rtol=0.03)
    assert default_lag(9) == 0
    with pytest.raises(DataError, match="N must be an integer"):
        default_lag(-1)


def test_every_spectral_estimate_uses_the_default_and_keeps_an_explicit_lag():
    rng = np.random.default_rng(1)
    N = 20_000
    u = rng.standard_normal(N)
    y = lfilter([0, 0.5], [1, -0.5], u)
    assert est.spectral(u, y).settings["lag"] == default_lag(N) == 72
    assert est.spectral(u, y, lag=30).settings["lag"] == 30
    d1 = TimeData(u, y, r1=u)
    assert cl.spectral(d1).settings["lag"] == 72
    assert cl.spectral(d1, lag=17).settings["lag"] == 17
    r2 = rng.standard_normal((N, 2))            # two independent references: Phi_ux of rank 2
    d2 = TimeData(r2, lfilter([0, 0.5], [1, -0.5], r2, axis=0), r1=r2)
    assert cl.spectral(d2).settings["lag"] == 72
    assert cl.spectral(d2, lag=25).settings["lag"] == 25
