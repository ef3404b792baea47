"""FREQID covariance without finite differences (issue 14, speed): the analytic MFD derivatives, the
modal form taken from the fit's own state space, and the covariance itself, each against an
independent reference (``np.poly`` / ``np.convolve`` by central differences, one weighting call
per column, ``control.ss`` of the model) computed here."""
from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from engines.freqid import ls as freqid
from engines.freqid import uncertainty as fu
from engines.data import FreqData
from engines.estimate.uncertainty import _gradient

G2M = control.tf([1.0], [1, 0.2, 1]) + control.tf([0.5], [1, 0.3, 9])   # two lightly damped modes
W2M = np.logspace(-1, 1.2, 120)
G0 = control.tf([0, 1.0, 0.5], [1, -1.5, 0.7], 1.0)                     # delay 1, two b's
WD = np.linspace(0.05, 3.0, 80)


def _noisy(G, w, sigma, seed, Ts=None):
    rng = np.random.default_rng(seed)
    z = np.exp(1j * w * Ts) if Ts else 1j * w
    H = np.asarray(G(z)).ravel()
    return FreqData(w, H * (1 + sigma * (rng.standard_normal(w.size) + 1j * rng.standard_normal(w.size))), Ts=Ts)


def _ghz(seed=2026, n=20, K=1000):
    """Lightly damped pairs over 0.1-20 GHz plus a constant, 1 % noise (bench.freqid.synthetic)."""
    rng = np.random.default_rng(seed)
    f = np.linspace(0.1e9, 20e9, K)
    wn = 2 * np.pi * np.geomspace(f[0] * 1.5, f[-1] / 1.2, n // 2) * np.exp(rng.uniform(-0.03, 0.03, n // 2))
    z = rng.uniform(0.005, 0.05, n // 2)
    p = -z * wn + 1j * wn * np.sqrt(1 - z ** 2)
    r = (rng.normal(size=n // 2) + 1j * rng.normal(size=n // 2)) * wn * z
    s = 2j * np.pi * f
    H = (r / (s[:, None] - p) + np.conj(r) / (s[:, None] - np.conj(p))).sum(1) + 0.1
    H = H + 0.01 * np.sqrt(np.mean(np.abs(H) ** 2)) * (rng.standard_normal(K) + 1j * rng.standard_normal(K)) / np.sqrt(2)
    return FreqData(2 * np.pi * f, H)


def _fit(data, *args, **kw):
    """fit_ls and its problem (the _Problem the covariance was computed from)."""
    seen = {}
    real = fu.defer

    def spy(est, pr):
        seen["pr"] = pr
        return real(est, pr)

    fu_defer, freqid._fq_unc.defer = freqid._fq_unc.defer, spy
    try:
        est = freqid.fit_ls(data, *args, **kw)
    finally:
        freqid._fq_unc.defer = fu_defer
    return est, seen["pr"]


# -- the reference: what the module computed before (np.poly, np.convolve, central differences) --
def _polys_ref(spec, theta, powers, delta_Ts):
    lam, sg, om, cr, c1, c2, D = fu._split(spec, theta)
    mu = np.concatenate([lam, sg - 1j * om]).astype(complex)
    gain = np.concatenate([cr, c1 - 1j * c2]).astype(complex)
    if delta_Ts:
        mu, gain = (mu - 1) / delta_Ts, gain / delta_Ts
    kmax = max(powers) + 1
    h = np.empty(kmax)
    h[0] = D
    if kmax > 1:
        h[1:] = np.real(mu[None, :] ** np.arange(kmax - 1)[:, None] @ gain) if mu.size else 0.0
    roots = np.concatenate([mu[:lam.size], mu[lam.size:], np.conj(mu[lam.size:])])
    a = np.real(np.poly(roots)) if roots.size else np.ones(1)
    num = np.convolve(np.r_[a, np.zeros(max(0, kmax - a.size))], h)[:kmax]
    return num[list(powers)], a


def _covariance_ref(pr, model, scaled=True):
    """Covariance by finite differences, one werr call per column, modal form via control.ss;
    ``scaled=False``: the former unscaled normal equations."""
    spec = fu.modal_parametrisation(model)
    theta, dt = spec["theta"], spec["dt"]
    xi = np.exp(1j * pr.data.omega * dt) if dt else 1j * pr.data.omega
    P, dP = fu._response(spec, theta, xi)
    E = pr.werr(P[:, None, None]).ravel()
    JE = np.column_stack([pr.werr(dP[:, k, None, None], minus=False).ravel() for k in range(theta.size)])
    Jr = np.vstack([JE.real, JE.imag])
    sc = np.linalg.norm(Jr, axis=0) if scaled else np.ones(theta.size)
    n = spec["n_real"] + 2 * spec["n_pairs"]
    zero = [k for k in range(n + 1) if k < pr.d or k >= pr.d + pr.b]
    dTs = pr.Ts if pr.domain == "delta" else None
    Nb = np.eye(theta.size)
    if zero or n > pr.a:
        Cj = -_gradient(lambda th: np.concatenate([_polys_ref(spec, th, zero or [0], dTs)[0] if zero else [],
                                                   _polys_ref(spec, th, [0], dTs)[1][pr.a + 1:]]), theta)[1]
        Cj = Cj / sc / np.abs(Cj / sc).max(axis=1, keepdims=True)
        _, s, Vt = np.linalg.svd(Cj)
        Nb = Vt[int(np.sum(s > 1e-9 * s.max())):].T
    Jn = (Jr / sc) @ Nb
    e0 = np.concatenate([E.real, E.imag])
    sigma2 = float(e0 @ e0) / (e0.size - Nb.shape[1])
    cov = sigma2 * (Nb / sc[:, None]) @ np.linalg.pinv(Jn.T @ Jn, rcond=1e-12, hermitian=True) @ (Nb / sc[:, None]).T
    T = -_gradient(lambda th: np.concatenate([_polys_ref(spec, th, range(pr.d, pr.d + pr.b), dTs)[0],
                                              _polys_ref(spec, th, [0], dTs)[1][1:pr.a + 1]]), theta)[1]
    with np.errstate(over="ignore", invalid="ignore"):   # MFD coefficients at GHz overflow
        return spec, cov, T @ cov @ T.T


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


SPECS = [  # (n_real, n_pairs, theta, delta Ts)
    (2, 1, [-0.5, -2.0, -0.3, 1.7, 0.8, -0.4, 0.6, 1.1, 0.2], None),
    (1, 2, [0.4, 0.7, 0.5, -0.2, 0.9, 1.2, 0.3, -0.6, 0.25, 0.1, 0.0], None),
    (0, 2, [0.95, 0.1, 0.9, 0.3, 1.3, -0.2, 0.4, 0.7, 0.05], 0.01),
    (3, 0, [-1e9, -3e9, -2e10, 2e9, -1e9, 5e10, 0.1], None),           # GHz scale
    (0, 3, [-2e8, 4e9, -1e8, 9e9, -5e8, 1.6e10, 1e8, 3e8, -2e8, 1e8, 6e8, -3e8, 0.1], None),
]


@pytest.mark.parametrize("nr, npair, theta, dTs", SPECS)
def test_analytic_mfd_derivatives_equal_central_differences_of_the_former_polynomials(nr, npair, theta, dTs):
    spec = {"n_real": nr, "n_pairs": npair, "dt": 0}
    theta = np.asarray(theta, float)
    n = nr + 2 * npair
    kmax = n + 1
    num, a, dnum, da = fu._poly_jacobian(spec, theta, kmax, dTs)
    num_ref, a_ref = _polys_ref(spec, theta, range(kmax), dTs)
    assert _rel(a, a_ref) < 1e-12 and _rel(num[:n + 1], num_ref[:n + 1]) < 1e-12
    dnum_ref = -_gradient(lambda th: _polys_ref(spec, th, range(kmax), dTs)[0], theta)[1]
    da_ref = -_gradient(lambda th: _polys_ref(spec, th, [0], dTs)[1], theta)[1]
    assert _rel(da, da_ref) < 1e-6, _rel(da, da_ref)
    for k in range(n + 1):   # row by row: the coefficients span many decades at GHz
        assert np.max(np.abs(dnum[k] - dnum_ref[k])) <= 1e-6 * np.max(np.abs(dnum_ref[k])) + 1e-300, k


FITS = {   # name: (data, args, kwargs)
    "continuous 4/2, partial fractions": (lambda: _noisy(G2M, W2M, 0.05, 0), (4, 2), {}),
    "continuous 4/2, polynomial": (lambda: _noisy(G2M, W2M, 0.05, 0), (4, 2), {"basis": "polynomial"}),
    "discrete 2/1 (delay, two b's)": (lambda: _noisy(G0, WD, 0.02, 1, 1.0), (2, 1), {}),
    "discrete 2/1, polynomial": (lambda: _noisy(G0, WD, 0.02, 1, 1.0), (2, 1), {"basis": "polynomial"}),
    "delta 2/1": (lambda: _noisy(G0, WD, 0.02, 1, 1.0), (2, 1), {"domain": "delta"}),
    "delta 2/1, polynomial": (lambda: _noisy(G0, WD, 0.02, 1, 1.0), (2, 1), {"domain": "delta", "basis": "polynomial"}),
    "discrete 2/2, w_out": (lambda: _noisy(G0, WD, 0.02, 2, 1.0), (2, 2),
                            {"weight": "none", "w_out": np.exp(1j * WD)[None, None, :] * (1 + WD)}),
}


@pytest.mark.parametrize("name", list(FITS))
def test_covariance_equals_the_finite_difference_reference_and_the_former_result(name):
    make, args, kw = FITS[name]
    est, pr = _fit(make(), *args, **kw)
    m = est.details["modal"]
    spec, cov, pcov = _covariance_ref(pr, est.model)
    assert np.allclose(m["theta"], spec["theta"], rtol=1e-7, atol=1e-12)
    assert _rel(m["covariance"], cov) < 1e-6, _rel(m["covariance"], cov)
    assert _rel(m["parameter_covariance"], pcov) < 1e-6
    assert est.covariance is m["parameter_covariance"]
    # these fits are well conditioned: the former unscaled normal equations give the same numbers
    _, cov0, pcov0 = _covariance_ref(pr, est.model, scaled=False)
    assert _rel(m["covariance"], cov0) < 1e-6 and _rel(m["parameter_covariance"], pcov0) < 1e-6


def test_ghz_fit_has_a_full_rank_covariance_without_overflow():
    """Order 20 at GHz: poles and residues ~1e10 next to D ~ 0.1. The unscaled normal equations
    (condition ~1e300) kept only D's variance; the MFD coefficients overflow: no covariance for
    them, and no RuntimeWarning."""
    data = _ghz()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        est, pr = _fit(data, 20, 20, weight="none", stable="enforce")
    m = est.details["modal"]
    assert m["parameter_covariance"] is None and est.covariance is None
    d = m["theta"].size
    assert m["n_free"] == d == 41
    sd = np.sqrt(np.diag(m["covariance"]))
    assert np.all(sd > 0), sd
    corr = m["covariance"] / sd[:, None] / sd[None, :]
    assert np.linalg.matrix_rank(corr, tol=1e-10) == d
    # the poles' standard deviations are small next to the poles and match the reference
    _, cov, _ = _covariance_ref(pr, est.model)
    assert _rel(np.diag(m["covariance"]), np.diag(cov)) < 1e-6
    assert np.all(sd[:20] < 0.01 * np.abs(m["theta"][:20]).max())
    _, cov0, _ = _covariance_ref(pr, est.model, scaled=False)
    assert np.linalg.matrix_rank(cov0 / np.sqrt(np.abs(np.outer(np.diag(cov0), np.diag(cov0))) + 1e-300),
                                 tol=1e-10) < d   # the former result: rank-deficient


def test_attach_takes_the_modal_form_from_the_fits_state_space(monkeypatch):
    """No model conversion when details["ss"] is minimal; the polynomial path's non-minimal
    realisation falls back to the model."""
    data = _noisy(G2M, W2M, 0.05, 0)
    est = freqid.fit_ls(data, 4, 2)
    calls = []
    real = fu.modal_parametrisation
    monkeypatch.setattr(fu, "modal_parametrisation", lambda model: calls.append(model) or real(model))
    est2, _ = _fit(data, 4, 2)
    assert not calls and np.allclose(est2.details["modal"]["covariance"], est.details["modal"]["covariance"],
                                     rtol=1e-9, atol=0)
    A, B, C, D = est2.details["ss"]
    Tz = np.random.default_rng(0).normal(size=A.shape)          # any realisation: the same theta
    s1 = fu._modal_from_abcd(np.linalg.solve(Tz, A @ Tz), np.linalg.solve(Tz, B), C @ Tz, D, 0)
    assert np.allclose(s1["theta"], est2.details["modal"]["theta"], rtol=1e-8)
    assert (s1["n_real"], s1["n_pairs"]) == (0, 2)
    # a realisation that is not minimal (the polynomial path's before minreal): the model is converted
    est2.details["order"] = A.shape[0] - 1
    del est2.details["modal"]
    fu.attach(est2, _fit(data, 4, 2)[1])
    assert len(calls) == 1 and np.allclose(est2.details["modal"]["covariance"], est.details["modal"]["covariance"],
                                           rtol=1e-6, atol=0)


def test_covariance_is_computed_on_first_use_and_equals_the_eager_one(monkeypatch):
    """fit_ls leaves the covariance to the first read of ``covariance`` or ``details`` (once,
    from the model of the fit even if the attribute was replaced since); the values are those
    of attach, and copies, repr and replace see them."""
    import copy
    import dataclasses
    import pickle
    import threading
    data = _noisy(G2M, W2M, 0.05, 0)
    calls = []
    real = fu.ls_covariance
    monkeypatch.setattr(fu, "ls_covariance", lambda *a: calls.append(1) or real(*a))
    est, pr = _fit(data, 4, 2)
    model = est.model
    assert not calls and "_pending" in est.__dict__
    est.model = None                                        # the fit's model is used, not this
    out = []
    threads = [threading.Thread(target=lambda: out.append(est.details["modal"])) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1 and all(o is out[0] for o in out)
    assert est.covariance is not None and "_pending" not in est.__dict__
    eager = freqid.fit_ls(data, 4, 2)
    fu.attach(eager, pr)                                    # the eager path, same problem
    assert np.allclose(est.covariance, eager.covariance, rtol=1e-9, atol=0) and len(calls) == 2
    fresh, _ = _fit(data, 4, 2)
    assert "covariance=array" in repr(fresh) and len(calls) == 3
    fresh2, _ = _fit(data, 4, 2)
    assert dataclasses.replace(fresh2, data_name="x").details["modal"] is fresh2.details["modal"]
    # copies and pickles complete the original first (a pending function does not pickle)
    for dup in (copy.deepcopy, copy.copy, lambda e: pickle.loads(pickle.dumps(e))):
        fresh3, _ = _fit(data, 4, 2)
        n0 = len(calls)
        twin = dup(fresh3)
        assert len(calls) == n0 + 1 and "_pending" not in twin.__dict__ and "_pending" not in fresh3.__dict__
        assert np.array_equal(twin.covariance, fresh3.covariance) and len(calls) == n0 + 1
        assert np.array_equal(twin.details["modal"]["covariance"], fresh3.details["modal"]["covariance"])
    est.model = model
    fresh4, _ = _fit(data, 4, 2)
    n0 = len(calls)
    assert fresh4.complete() is fresh4 and len(calls) == n0 + 1 and "_pending" not in fresh4.__dict__
    assert fresh4.complete() is fresh4 and len(calls) == n0 + 1


def test_modal_parametrisation_refuses_what_it_cannot_parametrise():
    with pytest.raises(fu.DataError, match="non-finite"):
        fu._modal_from_abcd(np.array([[np.nan]]), [[1.0]], [[1.0]], [[0.0]], 0)
    with pytest.raises(fu.DataError, match="not minimal"):
        fu._modal_from_abcd(np.diag([-1.0, -2.0]), [[1.0], [0.0]], [[1.0, 1.0]], [[0.0]], 0)
    with pytest.raises(fu.DataError, match="repeated"):
        fu._modal_from_abcd(np.array([[-1.0, 1.0], [0.0, -1.0]]), [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], 0)


@pytest.mark.parametrize("A, read_off", [
    (np.array([[-1.0, 2.0, 0], [-0.5, -1.0, 0], [0, 0, -3.0]]), True),    # standard blocks: no eig
    (np.array([[-3.0, 0, 0], [0, -1.0, -4.0], [0, 0.25, -1.0]]), True),
    (np.array([[-1.0, 2.0, 0], [-0.5, -1.2, 0], [0, 0, -3.0]]), False),   # unequal diagonal: eig
    (np.array([[-1.0, 2.0, 0.3], [-0.5, -1.0, 0], [0, 0, -3.0]]), False),  # not block-diagonal: eig
])
def test_modal_form_is_the_same_for_any_realisation(A, read_off):
    assert (fu._blocks(A) is not None) == read_off
    B, C, D = np.array([[1.0], [0.5], [2.0]]), np.array([[0.3, -1.0, 0.7]]), np.array([[0.1]])
    s0 = fu._modal_from_abcd(A, B, C, D, 0)
    Tz = np.random.default_rng(1).normal(size=(3, 3))
    s1 = fu._modal_from_abcd(np.linalg.solve(Tz, A @ Tz), np.linalg.solve(Tz, B), C @ Tz, D, 0)
    assert (s0["n_real"], s0["n_pairs"]) == (1, 1) and np.allclose(s0["theta"], s1["theta"], rtol=1e-9)
    w = np.array([0.1, 1.0, 7.0])
    P = (C @ np.linalg.solve(1j * w[:, None, None] * np.eye(3) - A, B))[:, 0, 0] + D[0, 0]
    assert np.allclose(fu._response(s0, s0["theta"], 1j * w)[0], P, rtol=1e-12)
