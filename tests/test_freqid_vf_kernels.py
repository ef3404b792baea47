"""The fast kernels of engines.freqid.vf against plain numpy references.

The vector-fitting loop works on the row-interleaved real form of complex designs, R from
LAPACK's geqrf without Q, triangular solves by trtrs and the Kaufman projection by the
semi-normal equations; each must give what the textbook form gives.
"""
import numpy as np
import pytest

from engines.freqid import vf as vf
from engines.freqid import vf_fit, vf_realise
from engines.optimize import qr_r


def _rand(shape, rng, cplx=True):
    x = rng.normal(size=shape)
    return x + 1j * rng.normal(size=shape) if cplx else x


def test_stacked_is_a_row_permutation_of_re_im_and_scales_in_place():
    rng = np.random.default_rng(0)
    B1, B2, v = _rand((7, 3), rng), _rand((7, 2), rng), _rand(7, rng)
    M = vf._stacked((v, B1), B2)
    ref = np.hstack([v[:, None] * B1, B2])
    assert M.flags.f_contiguous and M.shape == (14, 5)
    np.testing.assert_allclose(M[0::2], ref.real, rtol=1e-14)
    np.testing.assert_allclose(M[1::2], ref.imag, rtol=1e-14)
    z = _rand(7, rng)
    r = vf._real(z)
    np.testing.assert_array_equal(r[0::2], z.real)
    np.testing.assert_array_equal(r[1::2], z.imag)


@pytest.mark.parametrize("shape", [(40, 6), (6, 6), (4, 6)])
def test_qr_r_is_the_triangular_factor(shape):
    rng = np.random.default_rng(1)
    M = rng.normal(size=shape)
    R = qr_r(np.asfortranarray(M.copy()), overwrite=True)
    assert R.shape == (min(shape), shape[1])
    assert np.all(np.tril(R, -1) == 0)
    np.testing.assert_allclose(R.T @ R, M.T @ M, atol=1e-12 * np.abs(M.T @ M).max())


def test_solve_upper_exact_and_rank_deficient():
    rng = np.random.default_rng(2)
    M = rng.normal(size=(30, 5))
    y = rng.normal(size=30)
    R = qr_r(np.asfortranarray(np.column_stack([M, y])), overwrite=True)
    x = vf._solve_upper(R[:5, :5], R[:5, 5])
    np.testing.assert_allclose(x, np.linalg.lstsq(M, y, rcond=None)[0], rtol=1e-12)
    Md = M.copy()
    Md[:, 4] = Md[:, 3]                         # two equal columns: minimum-norm solution
    R = qr_r(np.asfortranarray(np.column_stack([Md, y])), overwrite=True)
    x = vf._solve_upper(R[:5, :5], R[:5, 5])
    np.testing.assert_allclose(Md @ x, Md @ np.linalg.lstsq(Md, y, rcond=None)[0], atol=1e-10)
    assert abs(x[3] - x[4]) < 1e-8
    np.testing.assert_allclose(vf._lsq(M, y), np.linalg.lstsq(M, y, rcond=None)[0], rtol=1e-12)


def test_project_out_by_semi_normal_equations():
    rng = np.random.default_rng(3)
    M = rng.normal(size=(50, 6))
    X = rng.normal(size=(50, 4))
    R = qr_r(np.asfortranarray(M.copy()), overwrite=True)
    Q = np.linalg.qr(M)[0]
    ratio = vf._regularity(R, vf._column_norms(R))
    assert 0 < ratio <= 1
    np.testing.assert_allclose(vf._project_out(M, R, X, ratio), X - Q @ (Q.T @ X), atol=1e-12)
    # a singular R (a repeated column) goes the least-squares way
    Ms = np.column_stack([M, M[:, :1]])
    Rs = qr_r(np.asfortranarray(Ms.copy()), overwrite=True)
    assert vf._regularity(Rs, vf._column_norms(Rs)) < 1e-10
    Qs = np.linalg.qr(M)[0]
    np.testing.assert_allclose(vf._project_out(Ms, Rs, X, 0.0), X - Qs @ (Qs.T @ X), atol=1e-12)
    # fewer rows than columns: everything is in the range of M
    Mw = rng.normal(size=(4, 6))
    Rw = qr_r(np.asfortranarray(Mw.copy()), overwrite=True)
    np.testing.assert_allclose(vf._project_out(Mw, Rw, rng.normal(size=(4, 2)), 0.0), 0, atol=1e-12)


def test_eigvals_and_siso_realisation():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(6, 6))
    np.testing.assert_allclose(np.sort_complex(vf._eigvals(A)), np.sort_complex(np.linalg.eigvals(A)), rtol=1e-12)
    assert vf._eigvals(np.zeros((0, 0))).size == 0
    poles = vf.Poles(np.array([-1.0, -2.0, -0.5]), np.array([-0.1 + 1j, -0.2 + 3j]))
    c = rng.normal(size=8)
    c[1] = 0.0                                  # a real pole without residue is no state
    A, B, C, D, ranks = vf_realise.realise(poles, c[None, :], 1, 1, 0)
    assert ranks == [1, 0, 1, 1, 1] and A.shape == (6, 6)
    xi = 1j * np.linspace(0.1, 5.0, 9)
    ref = vf.basis(xi, poles) @ c[:7] + c[7]
    got = np.array([(C @ np.linalg.solve(x * np.eye(6) - A, B))[0, 0] for x in xi]) + D[0, 0]
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    # the MIMO realisation of the same element (Gilbert, SVD per pole) has the same response
    A2, B2, C2, D2, _ = vf_realise.realise(poles, np.vstack([c, 0 * c]), 2, 1, 0)
    got2 = np.array([(C2 @ np.linalg.solve(x * np.eye(A2.shape[0]) - A2, B2))[0, 0] for x in xi]) + D2[0, 0]
    np.testing.assert_allclose(got2, ref, rtol=1e-12)


def test_residues_match_a_complex_least_squares_reference():
    rng = np.random.default_rng(5)
    K = 60
    xi = 1j * np.geomspace(0.1, 10, K)
    poles = vf.Poles(np.array([-0.7]), np.array([-0.05 + 1.0j, -0.3 + 4.0j]))
    G = _rand((K, 2), rng)
    W = rng.uniform(0.5, 2.0, size=(K, 2))
    spec = vf.Spec(xi=xi, G=G, W=W, rd=0, delay=np.ones(K, complex), region="continuous",
                   extra={"has_delay": False})
    C, P, J = vf.residues(spec, poles)
    Phi = np.hstack([vf.basis(xi, poles), np.ones((K, 1))])
    for e in range(2):
        Mr = np.vstack([(W[:, e, None] * Phi).real, (W[:, e, None] * Phi).imag])
        yr = np.concatenate([(W[:, e] * G[:, e]).real, (W[:, e] * G[:, e]).imag])
        np.testing.assert_allclose(C[e], np.linalg.lstsq(Mr, yr, rcond=None)[0], rtol=1e-10)
    assert J == pytest.approx(np.sum(np.abs(W * (G - Phi @ C.T)) ** 2), rel=1e-12)


@pytest.mark.parametrize("rd, delays, E", [(0, False, 1), (0, False, 2), (2, False, 1), (0, True, 1)])
def test_relocation_keeps_the_residue_fit_of_its_poles(rd, delays, E):
    """A relocation with keep=True stores the residue fit its QR contains at the input poles;
    residues() then uses it and gives what a fresh residue fit gives (to rounding), with the
    weighted design and R factor the variable-projection Jacobian needs; another problem's fit
    is not used, and a large problem keeps none."""
    rng = np.random.default_rng(9)
    K = 40
    xi = 1j * np.geomspace(0.1, 10, K)
    delay = np.exp(-0.3 * xi) if delays else np.ones(K, complex)
    spec = vf.Spec(xi=xi, G=_rand((K, E), rng), W=rng.uniform(0.5, 2.0, size=(K, E)), rd=rd,
                   delay=delay, region="continuous", extra={"has_delay": delays})
    poles = vf.Poles(np.array([-0.7]), np.array([-0.05 + 1.0j, -0.3 + 4.0j]))
    fresh = vf.residues(spec, vf.Poles(poles.real, poles.cplx), want_q=True)
    vf.relocate(spec, poles)
    assert poles.fit is None                       # not asked to keep
    vf.relocate(spec, poles, keep=True)
    assert poles.fit is not None and poles.fit[0] is spec
    kept = vf.residues(spec, poles, want_q=True)
    np.testing.assert_allclose(kept[0], fresh[0], rtol=1e-10, atol=1e-12 * np.abs(fresh[0]).max())
    np.testing.assert_allclose(kept[1], fresh[1], rtol=1e-10)
    assert kept[2] == pytest.approx(fresh[2], rel=1e-9)
    for (Mk, Rk, rk), (Mf, Rf, rf) in zip(kept[3], fresh[3]):
        np.testing.assert_array_equal(Mk, Mf)      # the same weighted design
        np.testing.assert_allclose(np.abs(Rk), np.abs(Rf), rtol=1e-10, atol=1e-12 * np.abs(Rf).max())
        assert rk == pytest.approx(rf, rel=1e-9)
    other = vf.reweighted(spec, np.full(K, 2.0))   # another problem: a fresh fit
    assert vf.residues(other, poles)[2] == pytest.approx(4 * fresh[2], rel=1e-9)
    big = vf.Poles(poles.real, poles.cplx)
    old = vf._KEEP_SIZE
    try:
        vf._KEEP_SIZE = 10
        vf.relocate(spec, big, keep=True)
    finally:
        vf._KEEP_SIZE = old
    assert big.fit is None


def test_linear_convergence_tests_of_the_relocation():
    """_contracting: pole steps shrinking geometrically (three in a row); _limit: the J that
    J converging at one linear rate tends to, either way (the first steps of a start, orders of
    magnitude apart, are no rate)."""
    assert vf_fit._contracting([1.0, 0.5, 0.25])
    assert not vf_fit._contracting([1.0, 0.5])                       # too few steps
    assert not vf_fit._contracting([1.0, 0.9, 0.85])                 # a drift that does not shrink
    assert not vf_fit._contracting([0.3, 0.1, np.inf])               # a failed step
    J = [2.0 + 0.01 * 0.3 ** k for k in range(8)]
    assert vf_fit._limit(J) == pytest.approx(2.0, abs=1e-15)          # falling to 2
    up = [2.0 - 0.01 * 0.5 ** k for k in range(6)]
    assert vf_fit._limit(up) == pytest.approx(2.0, abs=1e-15)         # rising to 2
    assert vf_fit._limit(J[:3]) is None                               # too few
    assert vf_fit._limit([64.0, 1e-4, 4.7e-6, 4.6e-6]) is None        # no single rate
    assert vf_fit._limit([2.0, 1.9, 1.95, 1.9]) is None               # fluctuating J


def test_relocation_stops_in_linear_convergence_and_lm_finishes():
    """wr1p5,line.s2p S21 (order 9): a real pole outside the band creeps towards its fixed point
    (steps shrinking by 0.46, J by 0.2 per relocation); the relocation hands over to LM after 7
    steps instead of 14, and the fit is at most vector fitting's RMS."""
    skrf = pytest.importorskip("skrf")
    import os
    import warnings
    from skrf.vectorFitting import VectorFitting
    from engines.data import FreqData
    from engines.freqid import fit_ls

    net = skrf.Network(os.path.join(os.path.dirname(skrf.__file__), "data", "wr1p5,line.s2p"))
    sub = skrf.Network(frequency=net.frequency, s=net.s[:, 1:2, 0:1])
    H = sub.s[:, 0, 0]
    v = VectorFitting(sub)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v.vector_fit(n_poles_real=1, n_poles_cmplx=4, init_pole_spacing="lin")
    rms_vf = np.sqrt(np.mean(np.abs(v.get_model_response(0, 0, sub.f) - H) ** 2))
    est = fit_ls(FreqData(2 * np.pi * sub.f, H), 9, 9, weight="none", stable="enforce")
    assert len(est.details["history"]) <= 8
    assert est.details["rms_error"] <= rms_vf
    # with the rule switched off the relocation runs on (the test can fail)
    old = vf_fit._GEOM
    try:
        vf_fit._GEOM = 0.0
        est_off = fit_ls(FreqData(2 * np.pi * sub.f, H), 9, 9, weight="none", stable="enforce")
    finally:
        vf_fit._GEOM = old
    assert len(est_off.details["history"]) >= 12


def test_polish_takes_the_last_digits_of_an_exact_fit():
    """A constant response (tee.s3p S11 is 1/3 at every frequency): the residue solve leaves a
    few units in the last place; one refinement step takes them."""
    K = 201
    xi = 1j * np.linspace(0.8, 1.2, K)
    G = np.full((K, 1), 0.333333333333 + 0j)
    spec = vf.Spec(xi=xi, G=G, W=np.ones((K, 1)), rd=0, delay=np.ones(K, complex),
                   region="continuous", extra={"has_delay": False, "J0": float(np.sum(np.abs(G) ** 2))})
    poles = vf.Poles(np.array([-0.98]), np.array([-0.009 + 0.904j, -0.01 + 1.007j, -0.011 + 1.11j]))
    C, P, J = vf.residues(spec, poles)
    res = vf_fit.VFResult(poles, C, P, J, [], [], "test")
    out = vf_fit._polish(spec, res)
    assert out.J <= res.J
    assert np.sqrt(out.J / K) <= 2e-17 or out.J == res.J == 0
    # a noisy fit is left alone (its residues are at the least-squares optimum)
    noisy = vf_fit.VFResult(poles, C, P + 1e-3, 1e-6 * K, [], [], "test")
    assert vf_fit._polish(spec, noisy) is noisy


def _modes(n, K, seed):
    """Order-n response on a log grid 1-1000 Hz: n/2 lightly damped pairs, 1 % complex noise."""
    rng = np.random.default_rng(seed)
    f = np.geomspace(1.0, 1000.0, K)
    wn = 2 * np.pi * np.geomspace(1.5, 1000.0 / 1.2, n // 2) * np.exp(rng.uniform(-0.03, 0.03, n // 2))
    z = rng.uniform(0.005, 0.05, n // 2)
    p = -z * wn + 1j * wn * np.sqrt(1 - z ** 2)
    r = (rng.normal(size=n // 2) + 1j * rng.normal(size=n // 2)) * wn * z
    s = 2j * np.pi * f[:, None]
    H = (r / (s - p) + np.conj(r) / (s - np.conj(p))).sum(1) + 0.1
    noise = rng.standard_normal(K) + 1j * rng.standard_normal(K)
    return 2 * np.pi * f, H + 0.01 * np.sqrt(np.mean(np.abs(H) ** 2)) * noise / np.sqrt(2)


def test_greedy_swap_brings_parked_poles_back_into_the_band():
    """Order 100 with 1 % noise on a mechanical band: the relocation ends with a pair split into
    two real poles pushed out of the band (one far below, one far above) and a resonance left
    unfitted; the swap moves them to the largest residual, LM tunes them, and J drops by a tenth."""
    from engines.data import FreqData
    from engines.freqid import fit_ls

    w, H = _modes(100, 1000, [2026, 100, 1000, 8])
    data = FreqData(w, H)
    est = fit_ls(data, 100, 100, weight="none", stable="enforce")
    old = vf_fit._SWAPS
    try:
        vf_fit._SWAPS = 0
        plain = fit_ls(data, 100, 100, weight="none", stable="enforce")
    finally:
        vf_fit._SWAPS = old
    assert plain.details["pole_swaps"] == 0 and est.details["pole_swaps"] >= 1
    assert est.loss < 0.9 * plain.loss
    assert est.details["stability"]["stable"]
    lam = np.asarray(est.details["poles"])
    assert np.sum(np.abs(lam.imag) < 1e-9) < np.sum(np.abs(np.asarray(plain.details["poles"]).imag) < 1e-9)


def test_a_start_far_behind_the_primary_one_is_dropped():
    """_run with ``lead`` (the primary start's J by step): from the second step on, a start more
    than _ABANDON times behind fails at once and is not continued; without it, it runs on."""
    w, H = _modes(6, 200, [7, 6])
    from engines.data import FreqData
    from engines.freqid.partial_fraction import _pf_spec
    from engines.freqid.problem import _Problem
    pr = _Problem(FreqData(w, H), 6, 6, 0, "none", "left", None, None)
    spec, n, _ = _pf_spec(pr)
    p0 = vf.flip(spec, vf.starts(spec, n)[2][1])[0]          # real poles: a poor start
    hist, state = [], {}
    vf_fit._run(spec, p0, 10, vf_fit._VF_TOL, True, hist, None, state, lead=[np.inf] + [1e-300] * 20)
    assert len(hist) == 2 and state["next"] is None
    hist2, state2 = [], {}
    vf_fit._run(spec, p0, 10, vf_fit._VF_TOL, True, hist2, None, state2)
    assert len(hist2) > 2


def test_quiet_data_tolerance_needs_linear_convergence():
    """Order 100 at 1,000 GHz points with 1 % noise: the noise-floor estimate (second
    differences over sparsely sampled resonances) is far above J, but the poles wander; the
    smaller quiet-data tolerance would keep the relocation going (87 steps), the patience rule
    ends it (29)."""
    from engines.data import FreqData
    from engines.freqid import fit_ls
    from engines.lti import freqresp

    rng = np.random.default_rng([2026, 100, 1000, 3])
    f = np.linspace(0.1e9, 20e9, 1000)
    fn = np.geomspace(f[0] * 1.5, f[-1] / 1.2, 50) * np.exp(rng.uniform(-0.03, 0.03, 50))
    wn = 2 * np.pi * fn
    z = rng.uniform(0.005, 0.05, 50)
    p = -z * wn + 1j * wn * np.sqrt(1 - z ** 2)
    r = (rng.normal(size=50) + 1j * rng.normal(size=50)) * wn * z
    s = 2j * np.pi * f
    H0 = (r / (s[:, None] - p) + np.conj(r) / (s[:, None] - np.conj(p))).sum(1) + 0.1
    e = (rng.standard_normal(1000) + 1j * rng.standard_normal(1000)) / np.sqrt(2)
    H = H0 + 0.01 * np.sqrt(np.mean(np.abs(H0) ** 2)) * e
    est = fit_ls(FreqData(2 * np.pi * f, H), 100, 100, weight="none", stable="enforce")
    assert len(est.details["history"]) < 40
    rms = np.sqrt(np.mean(np.abs(H - freqresp(est.model, 2 * np.pi * f)[0, 0]) ** 2))
    assert rms < 1.1 * 0.01 * np.sqrt(np.mean(np.abs(H0) ** 2))   # at the noise level
