"""Multivariable closed-loop methods on an unstable plant with noise (issue 27 items 2 and 3).

The loop is issue 27's: a 2x2 plant with poles 1.1 and 0.7 +- 0.3i, innovation-form noise, under a
stable 2-state controller (tests/test_subspace_unstable.py builds it by a plain recursion).
"""
import control
import numpy as np
import pytest

from engines import closid
from engines.data import DataError
from engines.estimate import N4SID
from engines.lti import freqresp, is_stable_discrete

from .test_subspace_unstable import _A, _AC, _B, _C, _CC, _DC, _mimo_loop

W = np.linspace(0.05, 3.0, 30)
G0 = freqresp(control.ss(_A, _B, _C, np.zeros((2, 2)), 1.0), W)
KC = control.ss(_AC, np.eye(2), _CC, _DC, 1.0)    # u = r - KC y
# the coprime object (N, D) = (P S, S): KC is stable, so the auxiliary model is zero and x = r
_S0 = np.linalg.inv(np.eye(2) + np.einsum("ijk,jlk->kil", freqresp(KC, W), G0))
OBJ0 = np.moveaxis(np.concatenate([np.einsum("ijk,kjl->kil", G0, _S0), _S0], axis=1), 0, 2)


def _rel_err(G):
    return float(np.linalg.norm(freqresp(G, W) - G0) / np.linalg.norm(G0))


def test_the_loop_is_stable_and_the_plant_is_not():
    Acl = np.block([[_A - _B @ _DC @ _C, _B @ _CC], [-_C, _AC]])
    assert is_stable_discrete(np.linalg.eigvals(Acl))
    assert not is_stable_discrete(np.linalg.eigvals(_A))


@pytest.mark.slow
def test_two_stage_n4sid_unstable_plant_consistent():
    """Stage 2 with the references as instruments: error falls ~3x per 10x N (6 seeds).

    Before (PBSID stage 2, innovation form of the plant's order): 0.090 at N = 2,000 and 0.041
    at 20,000 (3 seeds), 0.034 at 200,000: it levelled off; ARX was ~1.2 at every N."""
    err = {}
    for N in (2000, 20000):
        e = []
        for seed in range(6):
            est = closid.two_stage(_mimo_loop(N, seed, sigma=0.5), N4SID(3))
            assert est.details["object_estimate"].details["subspace"] == "pi-moesp (with instruments)"
            e.append(_rel_err(est.model))
        err[N] = float(np.mean(e))
    assert err[20000] < 0.05, err
    assert 2.5 < err[2000] / err[20000] < 4.5, err


def test_two_stage_stage2_options():
    d = _mimo_loop(2000, 0, sigma=0.5)
    est = closid.two_stage(d, N4SID(3))
    assert "instruments" in est.details["stage2"]
    assert est.details["object_estimate"].details["kalman"].startswith("not estimated (instruments")
    # an explicit method is the user's: kept, without instruments
    est = closid.two_stage(d, N4SID(3, method="pbsid"))
    assert est.details["object_estimate"].details["subspace"] == "pbsid"
    assert est.details["stage2"] == "as the structure gives it"


def test_n4sid_instruments_checked():
    d = _mimo_loop(600, 0, sigma=0.5)
    u, y, r = (np.asarray(a).reshape(600, -1) for a in (d.u, d.y, d.r1))
    with pytest.raises(DataError, match="instruments must be an array of N = 600 rows"):
        N4SID(3).fit(u, y, instruments=r[:-1])
    with pytest.raises(DataError, match="instruments: a channel is identically zero"):
        N4SID(3).fit(u, y, instruments=np.c_[r[:, 0], 0 * r[:, 1]])
    with pytest.raises(DataError, match="instruments need method 'auto' or 'pi-moesp'"):
        N4SID(3, method="pbsid").fit(u, y, instruments=r)


@pytest.mark.slow
def test_coprime_n4sid_factors_default_pi_moesp_consistent():
    """Issue 27 item 3: the factors' N4SID "auto" took PO-MOESP (the (y, u) noise has rank p, so
    the long ARX is singular) and was biased. Demo loop, noise 0.5, 3 seeds, N = 1k -> 10k:
    PO-MOESP 0.128 -> 0.090, PI-MOESP (now the default) 0.149 -> 0.027 (the test: 1k -> 8k)."""
    from engines.scenarios import mimo_controller, mimo_experiment, mimo_plant
    G = freqresp(mimo_plant(), W)
    err = {}
    for N in (1000, 8000):
        e = []
        for seed in range(3):
            d, _ = mimo_experiment(seed=seed, N=N, noise_std=0.5)
            est = closid.coprime(d, mimo_controller(), N4SID(6))
            assert est.settings["factor_subspace"] == "pi-moesp"
            e.append(np.linalg.norm(freqresp(est.model, W) - G) / np.linalg.norm(G))
        err[N] = float(np.mean(e))
    assert err[8000] < 0.05 and err[1000] / err[8000] > 2.5, err


@pytest.mark.slow
def test_coprime_n4sid_unstable_plant_consistent():
    """Coprime factors by N4SID on this loop: the factors' error falls ~sqrt(10) per 10x N (the
    issue's band 2.5-4.5), the plant's falls too (no floor).

    The plant error is heavy-tailed over seeds, the factors' is not: the plant's is nearly one
    scalar, the error of its unstable pole 1.1 (at distance 0.11 from the grid's e^{0.05i};
    correlation 0.91 with |p_hat - 1.1| over 30 seeds at N = 2,000; pole std 0.016, no bias),
    which enters through 1 / (e^{iw} - p_hat). Figures (``python -m bench.coprime_consistency
    --seeds 60 --seeds-long 40 --test-seeds 12 2``): plant RMS 0.111 at N = 2,000 (median 0.075,
    max 0.25) and 0.035 at 20,000, ratio 3.15 (median ratio 2.35, outside the band); factors RMS
    0.0290 (max 0.045) and 0.0086, ratio 3.36. Bootstrap of 12 + 2 seeds (this test, ~13 s):
    factor ratio in 2.5-4.5 in 98.9% of the sets (5-95 %: 2.79-4.07), plant ratio > 1.5 in
    99.6%, all three assertions 98.5%; the plant's RMS ratio is in the band in only 52% of the
    sets (~93% for 25 + 25 seeds, ~97% for 40 + 40), its median ratio in 39%. These seeds:
    factor ratio 2.64 (seed 0 at 20k is the pool's worst), plant ratio 2.82, plant RMS 0.036 at
    20k. The 4th/5th singular values of the factor fit are weak (0.34, 0.11 of the first; the
    6th 0.06), but neither the horizon (8, 20, 30 for the default 12-15) nor a longer PI-MOESP
    past changes the tail: the factors are consistent, the map N D^-1 near the unstable pole is
    not linear at this N. A floor shows as a ratio near 1 (two-stage's old PBSID: 1.2)."""
    err, fac = {}, {}
    for N, seeds in ((2000, 12), (20000, 2)):
        e, f = [], []
        for s in range(seeds):
            est = closid.coprime(_mimo_loop(N, s, sigma=0.5), KC, N4SID(5))
            e.append(_rel_err(est.model))
            ND = np.concatenate([freqresp(M, W) for M in est.details["object"]], axis=0)
            f.append(np.linalg.norm(ND - OBJ0) / np.linalg.norm(OBJ0))
        err[N], fac[N] = (float(np.sqrt(np.mean(np.square(v)))) for v in (e, f))
    assert 2.5 < fac[2000] / fac[20000] < 4.5, fac
    assert err[20000] < 0.07, err
    assert err[2000] / err[20000] > 1.5, err
