"""Tests of engines.freqid: FREQID least-squares and maximum-amplitude curve fitting ([MFD], [FQ]).

Exact recovery on noise-free data with tight tolerances, a wide-band conditioning case, weighting
and criterion comparisons on under-modelled data, a fixed-seed Monte-Carlo consistency check,
weighting-editor operations, the MVFR / FREQFUNC / VARYING layouts and bad input.
"""
import numpy as np
import pytest
import control

from engines.data import DataError, FreqData
from engines.freqid.ls import (fit_ls, fit_max, criterion, inverse_weight, smooth, integrate,
                            differentiate, shape, from_mvfr, to_mvfr, from_freqfunc, to_freqfunc,
                            from_varying, to_varying)
from engines.lti import resolvent_response


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _resp(model, omega):
    """Accurate (p, m, K) response of a fitted model: TF by polynomials, SS by resolvent solves."""
    dt = model.dt
    xi = 1j * omega if not dt else np.exp(1j * omega * dt)
    if isinstance(model, control.TransferFunction) and model.ninputs == 1 and model.noutputs == 1:
        return np.asarray(model(xi)).reshape(1, 1, -1)
    ss = control.ss(model)
    return resolvent_response(ss.A, ss.B, ss.C, ss.D, xi)


def _relerr(P, H):
    return float(np.max(np.abs(P - H) / np.maximum(np.abs(H), 1e-300)))


def _random_siso_discrete(rng, na, nb, r=0.9):
    """Random stable z-domain TF with na poles (|p| <= r) and nb zeros, nb <= na."""
    npairs = na // 2
    rad = rng.uniform(0.3, r, npairs)
    ang = rng.uniform(0.2, 2.8, npairs)
    poles = np.concatenate([rad * np.exp(1j * ang), rad * np.exp(-1j * ang),
                            rng.uniform(-r, r, na - 2 * npairs)])
    zeros = rng.uniform(-1.5, 1.5, nb)
    den = np.real(np.poly(poles))
    num = rng.uniform(0.5, 2.0) * np.real(np.poly(zeros)) if nb else np.array([rng.uniform(0.5, 2)])
    return num, den


def _random_siso_continuous(rng, na, nb):
    npairs = na // 2
    wn = 10 ** rng.uniform(-0.5, 1.5, npairs)
    zeta = rng.uniform(0.05, 0.7, npairs)
    poles = np.concatenate([-zeta * wn + 1j * wn * np.sqrt(1 - zeta ** 2),
                            -zeta * wn - 1j * wn * np.sqrt(1 - zeta ** 2),
                            -10 ** rng.uniform(-0.5, 1.5, na - 2 * npairs)])
    zeros = rng.uniform(-20, 20, nb)
    den = np.real(np.poly(poles))
    num = rng.uniform(0.5, 2.0) * np.real(np.poly(zeros)) if nb else np.array([rng.uniform(0.5, 2)])
    return num, den


def _irregular(rng, lo, hi, K):
    """Irregular grid: random log-uniform points (sorted, unique)."""
    return np.unique(10 ** rng.uniform(np.log10(lo), np.log10(hi), K))


def _random_mimo(rng, n, p, m, dt):
    """Random stable p x m state-space model with n states (poles well inside the region)."""
    while True:
        if dt:
            sys = control.drss(n, p, m)
            A = sys.A * 0.9
        else:
            sys = control.rss(n, p, m)
            A = sys.A - 0.1 * np.eye(n)
        sys = control.ss(A, sys.B, sys.C, rng.normal(size=(p, m)), dt if dt else 0)
        lam = np.linalg.eigvals(sys.A)
        if dt and np.all(np.abs(lam) < 0.95) and np.all(np.abs(lam) > 0.05):
            return sys
        if not dt and np.all(lam.real < -0.05) and np.all(np.abs(lam) < 50):
            return sys


# --------------------------------------------------------------------------------------------
# exact recovery
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("grid", ["log", "irregular"])
@pytest.mark.parametrize("na,nb", [(2, 1), (4, 3), (5, 2), (3, 0)])
def test_siso_discrete_exact_recovery(grid, na, nb):
    rng = np.random.default_rng(100 + 10 * na + nb)
    Ts = 0.05
    num, den = _random_siso_discrete(rng, na, nb)
    G = control.tf(np.concatenate([np.zeros(na - nb), num]), den, Ts)
    nyq = np.pi / Ts
    w = np.logspace(-2, np.log10(nyq), 120) if grid == "log" else _irregular(rng, 1e-2, nyq, 90)
    data = FreqData(w, G(np.exp(1j * w * Ts)), Ts=Ts)
    est = fit_ls(data, na, nb)
    b, a = est.details["num"], est.details["den"]
    np.testing.assert_allclose(a, den, atol=1e-9)
    np.testing.assert_allclose(b[na - nb:] / num[0], num / num[0], atol=1e-8)
    assert _relerr(_resp(est.model, w), data.H3) < 1e-9
    assert est.model.dt == Ts and est.method == "freqid.ls"
    assert est.details["order"] == na
    # for SISO the left and the right MFD are the same numerator/denominator model
    right = fit_ls(data, na, nb, mfd="right")
    np.testing.assert_allclose(right.details["den"], a, atol=1e-10)
    np.testing.assert_allclose(right.details["num"], b, atol=1e-10)
    assert est.loss < 1e-18


@pytest.mark.parametrize("grid", ["log", "irregular"])
@pytest.mark.parametrize("na,nb", [(2, 0), (4, 2), (5, 4)])
def test_siso_continuous_exact_recovery(grid, na, nb):
    rng = np.random.default_rng(200 + 10 * na + nb)
    num, den = _random_siso_continuous(rng, na, nb)
    G = control.tf(num, den)
    w = np.logspace(-2, 3, 150) if grid == "log" else _irregular(rng, 1e-2, 1e3, 110)
    data = FreqData(w, G(1j * w))
    est = fit_ls(data, na, nb)
    assert _relerr(_resp(est.model, w), data.H3) < 1e-9
    np.testing.assert_allclose(np.sort_complex(est.details["poles"]), np.sort_complex(np.roots(den)),
                               rtol=1e-7)
    assert est.details["order"] == na
    assert est.model.dt == 0
    # parameters: [b_(na-nb) .. b_na, a_1 .. a_na] of B(s^-1), A(s^-1), unscaled (monic den)
    np.testing.assert_allclose(est.parameters, np.concatenate([num, den[1:]]) / den[0], rtol=1e-7)


@pytest.mark.parametrize("mfd", ["left", "right"])
@pytest.mark.parametrize("domain", ["discrete", "continuous"])
@pytest.mark.parametrize("grid", ["log", "irregular"])
def test_mimo_2x2_exact_recovery(mfd, domain, grid):
    rng = np.random.default_rng({"discrete": 1, "continuous": 2}[domain] * 10
                                + {"left": 0, "right": 1}[mfd] + {"log": 0, "irregular": 5}[grid])
    np.random.seed(int(rng.integers(1 << 30)))  # control.drss/rss draw from numpy's global RNG
    Ts = 0.1 if domain == "discrete" else None
    sys = _random_mimo(rng, 4, 2, 2, Ts)
    hi = np.pi / Ts if Ts else 1e2
    w = np.logspace(-2, np.log10(hi), 150) if grid == "log" else _irregular(rng, 1e-2, hi, 120)
    xi = np.exp(1j * w * Ts) if Ts else 1j * w
    H = resolvent_response(sys.A, sys.B, sys.C, sys.D, xi)
    data = FreqData(w, H, Ts=Ts)
    # generic 4-state 2x2: observability (controllability) indices (2, 2) -> a = 2, b = 3, d = 0
    est = fit_ls(data, 2, 3, mfd=mfd, domain=domain)
    assert isinstance(est.model, control.StateSpace)
    assert est.details["order"] == 4
    P = _resp(est.model, w)
    assert np.max(np.abs(P - H)) / np.max(np.abs(H)) < 1e-9
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(est.model.A)),
                               np.sort_complex(np.linalg.eigvals(sys.A)), rtol=1e-6, atol=1e-9)


def test_mimo_3x2_left_mfd_and_theta_layout():
    """A random 3x2 left MFD (a = 1, b = 2, d = 1) is recovered coefficient by coefficient."""
    rng = np.random.default_rng(7)
    p, m, a, b, d = 3, 2, 1, 2, 1
    A1 = 0.3 * rng.normal(size=(p, p))
    Bk = rng.normal(size=(b, p, m))
    Ts = 1.0
    w = np.linspace(0.05, np.pi, 80)
    zi = np.exp(-1j * w * Ts)
    Ax = np.eye(p)[None] + zi[:, None, None] * A1
    Bx = zi[:, None, None] ** 1 * Bk[0] + zi[:, None, None] ** 2 * Bk[1]
    H = np.transpose(np.linalg.solve(Ax, Bx), (1, 2, 0))
    est = fit_ls(FreqData(w, H, Ts=Ts), a, b, d=d, weight="none")
    np.testing.assert_allclose(est.details["A"][0], A1, atol=1e-10)
    np.testing.assert_allclose(est.details["B"], Bk, atol=1e-10)
    # parameters are vec(theta), theta = [B_1 B_2 A_1] ([MFD] eq. 11), column-major
    theta = np.hstack([Bk[0], Bk[1], A1])
    np.testing.assert_allclose(est.parameters, theta.flatten(order="F"), atol=1e-10)


def test_wafer_stepper_parametrisation_81_parameters():
    """[MFD] §5 / ALGORITHMS §3.11: a full 3x3 left MFD with a = 4, b = 5, d = 0 has 81 parameters
    and McMillan degree 12; a random 12-state 3x3 model is recovered exactly with it."""
    rng = np.random.default_rng(12)
    np.random.seed(12)
    sys = _random_mimo(rng, 12, 3, 3, 1.0)
    w = np.linspace(0.01, np.pi, 200)
    H = resolvent_response(sys.A, sys.B, sys.C, sys.D, np.exp(1j * w))
    est = fit_ls(FreqData(w, H, Ts=1.0), 4, 5, d=0, weight="none")
    assert est.parameters.size == 81
    assert est.details["eta"] == 4 and est.details["order"] == 12
    assert np.max(np.abs(_resp(est.model, w) - H)) / np.max(np.abs(H)) < 1e-8


def test_six_decades_lightly_damped_continuous():
    """Resonances at 0.1, 10 and 1000 rad/s (zeta = 0.01) on 1e-2..1e4 rad/s, recovered to 1e-6."""
    G = control.tf([1.0, 30.0], [30.0])
    for wn in (0.1, 10.0, 1000.0):
        G = G * control.tf([wn ** 2], [1.0, 2 * 0.01 * wn, wn ** 2])
    w = np.logspace(-2, 4, 600)
    data = FreqData(w, G(1j * w))
    est = fit_ls(data, 6, 1)
    assert _relerr(_resp(est.model, w), data.H3) < 1e-6
    np.testing.assert_allclose(np.sort_complex(est.details["poles"]), np.sort_complex(G.poles()),
                               rtol=1e-6)
    # the state-space realisation is just as accurate
    A, B, C, D = est.details["ss"]
    P = resolvent_response(A, B, C, D, 1j * w)
    assert _relerr(P, data.H3) < 1e-6


def test_delta_operator_recovery():
    """Fast sampling: the delta-operator model recovers a discrete system sampled far above its band."""
    Ts = 1e-3
    Gc = control.tf([1.0], [1.0, 0.4, 1.0]) * control.tf([5.0], [1.0, 5.0])
    G = control.sample_system(Gc, Ts, method="zoh")
    w = np.logspace(-2, np.log10(np.pi / Ts), 200)
    data = FreqData(w, G(np.exp(1j * w * Ts)), Ts=Ts)
    est = fit_ls(data, 3, 2, domain="delta")
    assert est.model.dt == Ts
    assert _relerr(_resp(est.model, w), data.H3) < 1e-7
    np.testing.assert_allclose(np.sort_complex(est.details["poles"]), np.sort_complex(G.poles()),
                               rtol=1e-9)


def test_extra_delay_discrete():
    rng = np.random.default_rng(3)
    num, den = _random_siso_discrete(rng, 2, 1)
    Ts = 1.0
    G = control.tf(np.concatenate([[0.0], num]), den, Ts) * control.tf([1.0], [1.0, 0.0, 0.0], Ts)
    w = np.linspace(0.01, np.pi, 100)
    data = FreqData(w, G(np.exp(1j * w)), Ts=Ts)
    est = fit_ls(data, 2, 1, d=2)
    assert est.details["eta"] == 4
    assert _relerr(_resp(est.model, w), data.H3) < 1e-9


def test_structural_zeros():
    """Structural indices: prescribed zero entries of theta stay exactly zero ([MFD] §4.2)."""
    Ts = 1.0
    w = np.linspace(0.02, np.pi, 100)
    z = np.exp(1j * w)
    H = np.zeros((2, 2, w.size), complex)
    H[0, 0] = 0.5 / (z - 0.7)
    H[1, 1] = (z + 0.3) / (z - 0.2) / z
    # left MFD with a = 1, b = 2, d = 1; theta = [B1 B2 A1] (2 x 6); diagonal structure
    mask = np.array([[1, 0, 1, 0, 1, 0], [0, 1, 0, 1, 0, 1]], bool)
    est = fit_ls(FreqData(w, H, Ts=Ts), 1, 2, d=1, structure=mask, weight="none")
    theta = est.parameters.reshape(2, 6, order="F")
    assert np.all(theta[~mask] == 0)
    np.testing.assert_allclose(theta[mask], [0.5, 0.0, -0.7, 1.0, 0.3, -0.2], atol=1e-12)
    P = _resp(est.model, w)
    assert np.max(np.abs(P - H)) < 1e-12
    assert est.details["order"] == 3


# --------------------------------------------------------------------------------------------
# under-modelled data: weighting, Gauss-Newton, maximum amplitude, stability
# --------------------------------------------------------------------------------------------
def _undermodelled():
    """4th-order plant: main resonance at 1 rad/s, a weaker one at 8 rad/s; fitted with order 2."""
    G = control.tf([1.0], [1.0, 0.1, 1.0]) + 0.2 * control.tf([64.0], [1.0, 1.6, 64.0])
    w = np.logspace(-1, 1.5, 300)
    return FreqData(w, G(1j * w), name="undermodelled"), G


def test_weighting_emphasises_band():
    data, _ = _undermodelled()
    w = data.omega
    band = (w >= 0.5) & (w <= 2.0)
    base = inverse_weight(data)
    emph = base * np.where(band, 100.0, 1.0)
    e0 = fit_ls(data, 2, 2)
    e1 = fit_ls(data, 2, 2, weight=emph)
    rel = lambda e: np.abs(_resp(e.model, w)[0, 0] - data.H) / np.abs(data.H)
    err0, err1 = np.sqrt(np.mean(rel(e0)[band] ** 2)), np.sqrt(np.mean(rel(e1)[band] ** 2))
    assert err1 < 0.2 * err0
    # and it costs outside the band
    assert np.sqrt(np.mean(rel(e1)[~band] ** 2)) > np.sqrt(np.mean(rel(e0)[~band] ** 2))


def test_gauss_newton_improves_on_sk():
    data, _ = _undermodelled()
    est = fit_ls(data, 2, 1)
    sk = fit_ls(data, 2, 1, refine=0)
    assert est.loss < 0.999 * sk.loss
    assert est.loss <= min(est.details["history"])
    # the reported loss is the true criterion of the returned model
    assert est.loss == pytest.approx(criterion(data, est.model), rel=1e-8)
    # and the SK history is the true criterion of each iterate (monitoring, pitfall 20)
    assert est.details["J_sk"] == pytest.approx(min(est.details["history"]))
    assert est.details["J_sk"] == pytest.approx(sk.loss, rel=1e-10)


@pytest.mark.parametrize("mfd", ["left", "right"])
def test_gauss_newton_mimo(mfd):
    """The analytic Jacobian of the MFD error (Kronecker form with P in Phi) drives J down."""
    rng = np.random.default_rng(31)
    np.random.seed(31)
    sys = _random_mimo(rng, 6, 2, 2, None)
    w = np.logspace(-2, 2, 150)
    H = resolvent_response(sys.A, sys.B, sys.C, sys.D, 1j * w)
    data = FreqData(w, H)
    sk = fit_ls(data, 1, 2, mfd=mfd, refine=0)
    gn = fit_ls(data, 1, 2, mfd=mfd, refine=30)
    assert gn.loss < 0.95 * sk.loss
    assert gn.loss == pytest.approx(criterion(data, gn.model), rel=1e-8)
    g = gn.details["gn_history"]
    assert len(g) >= 2 and all(np.diff(g) < 0)


def test_fit_max_beats_ls_on_max_error():
    data, _ = _undermodelled()
    ls = fit_ls(data, 2, 1)
    mx = fit_max(data, 2, 1)
    ls_max = criterion(data, ls.model, kind="max")
    mx_max = criterion(data, mx.model, kind="max")
    assert mx.loss == pytest.approx(mx_max, rel=1e-8)
    assert mx_max < 0.9 * ls_max
    # the LS fit still wins on its own criterion
    assert criterion(data, ls.model) < criterion(data, mx.model)


def test_fit_max_discrete_and_exact():
    rng = np.random.default_rng(11)
    num, den = _random_siso_discrete(rng, 3, 2)
    G = control.tf(np.concatenate([[0.0], num]), den, 1.0)
    w = np.linspace(0.01, np.pi, 150)
    data = FreqData(w, G(np.exp(1j * w)), Ts=1.0)
    est = fit_max(data, 3, 2)
    assert est.loss < 1e-7
    np.testing.assert_allclose(np.sort_complex(est.details["poles"]), np.sort_complex(np.roots(den)),
                               atol=1e-6)


def test_stability_constraint_and_reflection():
    # a delayed first-order response fitted by a second-order model with relative weighting: the
    # unconstrained Chebyshev fit puts a pole outside the unit circle
    w = np.linspace(0.05, np.pi, 200)
    z = np.exp(1j * w)
    data = FreqData(w, z ** -5 * 0.5 / (1 - 0.5 / z), Ts=1.0)
    free = fit_max(data, 2, 2)
    cons = fit_max(data, 2, 2, stable=True)
    assert not free.details["stability"]["stable"]
    assert np.max(np.abs(free.details["poles"])) > 1.0
    assert cons.details["stability"] == {"requested": "constrain", "stable": True}
    assert np.all(np.abs(cons.model.poles()) < 1.0)
    assert cons.loss <= 1.05 * free.loss
    # least squares: reflection of unstable poles (continuous time, under-modelled)
    G = control.tf([1.0], [1.0, 0.2, 1.0]) * control.tf([25.0], [1.0, 1.0, 25.0])
    wc = np.logspace(-1, 1.5, 300)
    dc = FreqData(wc, G(1j * wc))
    ls = fit_ls(dc, 2, 0)
    refl0 = fit_ls(dc, 2, 0, stable="reflect", refine=0)   # mirror only (and re-fit B)
    refl = fit_ls(dc, 2, 0, stable="reflect")              # then stability-guarded Gauss-Newton
    assert not ls.details["stability"]["stable"]
    sk = fit_ls(dc, 2, 0, refine=0)
    np.testing.assert_allclose(np.sort(np.abs(refl0.details["poles"].real)),
                               np.sort(np.abs(sk.details["poles"].real)), rtol=1e-9)
    for r in (refl0, refl):
        assert r.details["stability"]["stable"] and r.details["stability"]["reflected_poles"] == 1
        assert np.all(np.real(r.model.poles()) < 0)
        assert r.loss == pytest.approx(criterion(dc, r.model), rel=1e-8)
    assert refl.loss < refl0.loss


@pytest.mark.parametrize("mfd", ["left", "right"])
def test_reflect_mimo_unstable_data(mfd):
    """An exactly fitted unstable 2x2 model gets its unstable poles mirrored (state-space path)."""
    rng = np.random.default_rng(8)
    lam = np.array([0.5, -1.0, -2.0, -4.0])           # one unstable pole
    T = rng.normal(size=(4, 4))
    A = T @ np.diag(lam) @ np.linalg.inv(T)
    B, C, D = rng.normal(size=(4, 2)), rng.normal(size=(2, 4)), rng.normal(size=(2, 2))
    w = np.logspace(-2, 2, 150)
    H = resolvent_response(A, B, C, D, 1j * w)
    data = FreqData(w, H)
    exact = fit_ls(data, 2, 3, mfd=mfd)
    assert not exact.details["stability"]["stable"]
    np.testing.assert_allclose(np.sort(exact.details["poles"].real), np.sort(lam), rtol=1e-7)
    refl = fit_ls(data, 2, 3, mfd=mfd, stable="reflect")
    assert refl.details["stability"] == {"requested": "reflect", "reflected_poles": 1, "stable": True}
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(refl.model.A).real),
                               np.sort(-np.abs(lam)), rtol=1e-6)
    assert refl.loss == pytest.approx(criterion(data, refl.model), rel=1e-6)


def test_fit_max_mimo_elementwise():
    rng = np.random.default_rng(5)
    w = np.linspace(0.02, np.pi, 100)
    z = np.exp(1j * w)
    H = np.zeros((2, 2, w.size), complex)
    dens = [(z - 0.5), (z - 0.8), (z + 0.3), (z - 0.1)]
    for k, dk in enumerate(dens):
        H[k // 2, k % 2] = rng.uniform(0.5, 2) / dk
    est = fit_max(FreqData(w, H, Ts=1.0), 1, 0)
    assert isinstance(est.model, control.StateSpace)
    assert np.asarray(est.details["history"], float).ndim == 1 and len(est.details["element_histories"]) == 4
    assert est.details["order"] == 4
    assert np.max(np.abs(_resp(est.model, w) - H) / np.abs(H)) < 1e-6


def test_monte_carlo_consistency_noisy():
    """Unweighted LS with white complex noise is consistent: the MC mean is within 4 standard
    errors of the true coefficients (fixed seed, 30 runs)."""
    rng = np.random.default_rng(2024)
    Ts = 1.0
    den = np.array([1.0, -1.4, 0.85])
    num = np.array([0.0, 0.5, 0.3])
    G = control.tf(num, den, Ts)
    w = np.linspace(0.02, np.pi, 200)
    H0 = G(np.exp(1j * w))
    runs = []
    for _ in range(30):  # bounded Monte-Carlo
        noise = 0.02 * (rng.normal(size=w.size) + 1j * rng.normal(size=w.size))
        e = fit_ls(FreqData(w, H0 + noise, Ts=Ts), 2, 1, weight="none")
        runs.append(np.concatenate([e.details["den"][1:], e.details["num"][1:]]))
    runs = np.array(runs)
    truth = np.concatenate([den[1:], num[1:]])
    se = runs.std(axis=0, ddof=1) / np.sqrt(len(runs))
    assert np.all(np.abs(runs.mean(axis=0) - truth) < 4 * se + 1e-12)
    assert np.all(runs.std(axis=0) < 0.05)


def test_progress_and_settings():
    data, _ = _undermodelled()
    seen = []
    est = fit_ls(data, 2, 1, progress=lambda f, msg: seen.append((f, msg)))
    assert seen and all(0.0 <= f <= 1.0 for f, _ in seen) and seen[-1][0] == 1.0
    assert all(isinstance(msg, str) for _, msg in seen)
    assert est.settings["na"] == 2 and est.settings["weight"] == "inverse"
    assert est.data_name == "undermodelled"
    seen.clear()
    fit_max(data, 2, 1, iterations=3, refine=2, progress=lambda f, msg: seen.append(f))
    assert seen and all(0.0 <= f <= 1.0 for f in seen)


def test_input_output_weighting():
    """[MFD] eq. 3 / 18-20: I/O weighting leaves exact recovery intact, J is the I/O-weighted
    criterion, and an output weighting favouring output 0 lowers its error (under-modelled)."""
    rng = np.random.default_rng(21)
    np.random.seed(21)
    sys = _random_mimo(rng, 4, 2, 2, 1.0)
    w = np.linspace(0.02, np.pi, 120)
    H = resolvent_response(sys.A, sys.B, sys.C, sys.D, np.exp(1j * w))
    data = FreqData(w, H, Ts=1.0)
    Wo = rng.normal(size=(2, 2, w.size)) + 1j * rng.normal(size=(2, 2, w.size))
    Wi = np.array([[2.0, 0.5], [0.0, 1.0]])
    for mfd in ("left", "right"):
        est = fit_ls(data, 2, 3, mfd=mfd, weight="none", w_out=Wo, w_in=Wi)
        assert np.max(np.abs(_resp(est.model, w) - H)) / np.max(np.abs(H)) < 1e-9
    # under-modelled: order-2 fits of the 4-state system
    for mfd in ("left", "right"):
        plain = fit_ls(data, 1, 2, mfd=mfd, weight="none")
        Wout = np.diag([30.0, 1.0])
        wtd = fit_ls(data, 1, 2, mfd=mfd, weight="none", w_out=Wout)
        E = lambda e: _resp(e.model, w) - H
        J = float(np.sum(np.abs(np.einsum("ij,jlk->ilk", Wout, E(wtd))) ** 2))
        assert wtd.loss == pytest.approx(J, rel=1e-8)
        assert np.linalg.norm(E(wtd)[0]) < 0.5 * np.linalg.norm(E(plain)[0])
    with pytest.raises(DataError, match="w_out"):
        fit_ls(data, 1, 2, w_out=np.eye(3))


# --------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fit", [fit_ls, fit_max])
def test_float64_overflow_is_a_refusal(fit):
    """Finite data whose regressors overflow float64 are a DataError, never scipy's ValueError
    (the fuzz case |H| = 1e300 with 7 continuous poles) nor an IndexError or OverflowError."""
    w = np.linspace(0.1, 3.0, 40)
    kw = dict(iterations=5, refine=3) if fit is fit_max else {}
    huge = FreqData(w, np.full(40, 1e300), Ts=0.1)
    if fit is fit_max:
        with pytest.raises(DataError, match="overflow"):
            fit(huge, 7, 0, domain="continuous", **kw)
    else:   # the SK steps overflow: a refusal; the partial-fraction basis copes
        with pytest.raises(DataError, match="SK iteration failed"):
            fit(huge, 7, 0, domain="continuous", basis="polynomial")
        assert np.isfinite(fit(huge, 7, 0, domain="continuous").model.A).all()
    with pytest.raises(DataError, match="decades"):
        fit(FreqData(np.array([1e-300, 1e-200, 1.0]), np.ones(3)), 3, 0)
    with pytest.raises(DataError, match="decades"):
        fit(FreqData(np.array([1.0, 1e300]), np.ones(2)), 2, 1)
    # a wide but sane band (18 decades) still fits
    wl = np.logspace(-9, 9, 60)
    est = fit(FreqData(wl, 1 / (1j * wl + 1)), 1, 0, **kw)
    assert abs(np.asarray(est.model(1e-3j)).ravel()[0] - 1 / (1e-3j + 1)) < 1e-6


def test_short_data_residual_window():
    """Two frequencies: the residual-peak smoother's window is cut to the data (was an
    IndexError from np.convolve's 'same' output outgrowing the data)."""
    fit_ls(FreqData(np.array([1.0, 2.0]), np.array([1.0, 0.5 + 0.1j])), 2, 1)


def test_bad_input():
    w = np.logspace(-1, 1, 3)
    d = FreqData(w, 1 / (1j * w + 1))
    with pytest.raises(DataError, match="too few frequencies"):
        fit_ls(d, 4, 3)
    with pytest.raises(DataError, match="too few frequencies"):
        fit_max(d, 4, 3)
    wz = np.logspace(-1, 1, 20)
    Hz = 1 / (1j * wz + 1)
    Hz[5] = 0
    dz = FreqData(wz, Hz)
    with pytest.raises(DataError, match="exact zeros"):
        fit_ls(dz, 1, 0)
    with pytest.raises(DataError, match="exact zeros"):
        fit_max(dz, 1, 0)
    fit_ls(dz, 1, 0, weight="none")  # fine without inverse weighting
    good = FreqData(wz, 1 / (1j * wz + 1))
    with pytest.raises(DataError, match="shape"):
        fit_ls(good, 1, 0, weight=np.ones(19))
    with pytest.raises(DataError, match="shape"):
        fit_ls(good, 1, 0, weight=np.ones((2, 1, 20)))
    with pytest.raises(DataError, match="shape"):
        fit_max(good, 1, 0, weight=np.ones(21))
    with pytest.raises(DataError, match="non-negative"):
        fit_ls(good, 1, 0, weight=-np.ones(20))
    with pytest.raises(DataError, match="nb"):
        fit_ls(good, 1, 2)
    with pytest.raises(DataError, match="mfd"):
        fit_ls(good, 1, 0, mfd="middle")
    with pytest.raises(DataError, match="Ts"):
        fit_ls(good, 1, 0, domain="discrete")
    with pytest.raises(DataError, match="FreqData"):
        fit_ls(np.ones(5), 1, 0)
    with pytest.raises(DataError, match="na"):
        fit_ls(good, -1, 0)
    with pytest.raises(DataError, match="iterations"):
        fit_ls(good, 1, 0, iterations=0)
    with pytest.raises(DataError, match="stable"):
        fit_ls(good, 1, 0, stable="yes")
    with pytest.raises(DataError, match="progress"):
        fit_ls(good, 1, 0, progress=3)
    with pytest.raises(DataError, match="d "):
        fit_ls(good, 1, 0, d=1)
    with pytest.raises(DataError, match="structure"):
        fit_ls(good, 1, 0, structure=np.ones((2, 2), bool))
    with pytest.raises(DataError, match="weight"):
        fit_ls(good, 1, 0, weight="relative")
    with pytest.raises(DataError, match="stable"):
        fit_max(good, 1, 0, stable="reflect")
    with pytest.raises(DataError, match="zero everywhere"):
        fit_ls(good, 1, 0, weight=np.zeros(20))


# --------------------------------------------------------------------------------------------
# weighting editor
# --------------------------------------------------------------------------------------------
def test_inverse_weight_and_clip():
    w = np.array([1.0, 2.0, 3.0])
    d = FreqData(w, np.array([2.0, 1e-9, -4j]))
    S = inverse_weight(d)
    np.testing.assert_allclose(S, [0.5, 1 / (1e-6 * 4), 0.25])
    H = np.ones((2, 2, 3), complex)
    H[0, 1] = [1.0, 3.0, 0.5]
    S2 = inverse_weight(FreqData(w, H))
    assert S2.shape == (2, 2, 3)
    np.testing.assert_allclose(S2[0, 1], [1.0, 1 / 3, 2.0])


def test_integrate_differentiate_exact():
    w = np.logspace(0, 3, 31)
    S = np.full(31, 2.0)
    Si = integrate(S, 10.0, 100.0, omega=w)
    inside = (w >= 10) & (w <= 100)
    np.testing.assert_allclose(Si[w < 10], 2.0)
    np.testing.assert_allclose(Si[inside], 2.0 * 10.0 / w[inside])
    np.testing.assert_allclose(Si[w > 100], 2.0 * 0.1)
    Sd = differentiate(Si, 10.0, 100.0, omega=w)
    np.testing.assert_allclose(Sd, S)  # differentiate undoes integrate on the same interval
    # slope: -20 dB / decade inside
    k10, k100 = np.argmin(np.abs(w - 10)), np.argmin(np.abs(w - 100))
    assert 20 * np.log10(Si[k10] / Si[k100]) == pytest.approx(20.0)


def test_shape_profiles_and_elements():
    w = np.logspace(0, 2, 21)   # 10 rad/s is index 10
    S = np.ones((2, 2, 21))
    lin = shape(S, 1.0, 100.0, 10.0, 6.0, omega=w, element=(0, 1))
    db = 20 * np.log10(lin[0, 1])
    assert db[10] == pytest.approx(6.0)
    assert db[0] == pytest.approx(0.0) and db[-1] == pytest.approx(0.0)
    np.testing.assert_allclose(db[:11], np.linspace(0, 6, 11), atol=1e-12)  # linear in log w
    np.testing.assert_allclose(np.delete(lin, 1, axis=1)[0], 1.0)            # other elements untouched
    np.testing.assert_allclose(lin[1], 1.0)
    cos = 20 * np.log10(shape(S[0, 0], 1.0, 100.0, 10.0, 6.0, omega=w, profile="cosine"))
    assert cos[10] == pytest.approx(6.0) and cos[5] == pytest.approx(3.0)
    assert cos[1] < db[1]                                                      # flatter at the marker
    flat = 20 * np.log10(shape(S[0, 0], 2.0, 50.0, 10.0, -10.0, omega=w, profile="flat"))
    inside = (w >= 2) & (w <= 50)
    np.testing.assert_allclose(flat[inside], -10.0)
    np.testing.assert_allclose(flat[~inside], 0.0, atol=1e-12)
    with pytest.raises(DataError, match="w_drag"):
        shape(S[0, 0], 2.0, 50.0, 80.0, 1.0, omega=w)


def test_smooth_and_freqdata_roundtrip():
    w = np.logspace(0, 2, 41)
    S = np.ones(41)
    S[20] = 100.0
    fd = FreqData(w, S.astype(complex))
    out = smooth(fd, 5.0, 20.0, k=2)
    assert isinstance(out, FreqData)
    s = np.abs(out.H)
    assert s[20] == pytest.approx(100.0 ** (1 / 5))   # log-average over 5 points
    assert s[18] == pytest.approx(100.0 ** (1 / 5))
    outside = (w < 5.0) | (w > 20.0)
    np.testing.assert_allclose(s[outside], 1.0)
    with pytest.raises(DataError, match="w_a < w_b"):
        smooth(S, 20.0, 5.0, omega=w)
    with pytest.raises(DataError, match="omega"):
        integrate(S, 1.0, 2.0)
    # an edited weighting is a valid fit weight
    data = FreqData(w, 1 / (1j * w + 1))
    fit_ls(data, 1, 0, weight=integrate(inverse_weight(data), 10.0, 50.0, omega=w))


# --------------------------------------------------------------------------------------------
# import / export layouts
# --------------------------------------------------------------------------------------------
def test_mvfr_layouts():
    rng = np.random.default_rng(0)
    w = np.array([1.0, 2.0, 3.0, 5.0])
    H = rng.normal(size=(2, 3, 4)) + 1j * rng.normal(size=(2, 3, 4))
    d = FreqData(w, H)
    Mv, wv = to_mvfr(d)
    assert Mv.shape == (8, 3)
    np.testing.assert_array_equal(Mv[2:4], H[:, :, 1])  # block of the second frequency
    Mh, _ = to_mvfr(d, "horizontal")
    assert Mh.shape == (2, 12)
    np.testing.assert_array_equal(Mh[:, 3:6], H[:, :, 1])
    assert from_mvfr(Mv, wv) == d
    assert from_mvfr(Mh, wv, layout="horizontal") == d
    assert from_mvfr(Mh, wv) == d  # auto: 2 rows are no multiple of 4
    sq = FreqData(w, rng.normal(size=(1, 4, 4)) + 0j)  # (4 x 4) MVFR: both readings possible
    with pytest.raises(DataError, match="both"):
        from_mvfr(to_mvfr(sq)[0], w)
    assert from_mvfr(to_mvfr(sq)[0], w, layout="vertical") == sq
    with pytest.raises(DataError, match="K\\*p rows"):
        from_mvfr(np.ones((5, 3)), w)


def test_freqfunc_layout():
    w = np.array([0.5, 1.0, 2.0])
    H = np.zeros((2, 1, 3), complex)
    H[0, 0] = [1j, -1, -2j]
    H[1, 0] = [0.5, 0.5j, -0.5j]
    d = FreqData(w, H, name="ff")
    F = to_freqfunc(d)
    assert F.shape == (4, 10)
    np.testing.assert_array_equal(F[0], [101, 1, 51, 21, 71, 1101, 1001, 1051, 1021, 1071])
    np.testing.assert_allclose(F[1:, 3], [90.0, 180.0, 270.0])  # unwrapped phase in degrees
    back = from_freqfunc(F, name="ff")
    np.testing.assert_allclose(back.H, H, atol=1e-14)
    np.testing.assert_array_equal(back.omega, w)
    # hand-written SISO matrix, columns in another order and no s.d. columns
    F2 = np.array([[21, 101, 1], [-90.0, 1.0, 3.0], [45.0, 4.0, 1.0]])
    d2 = from_freqfunc(F2)
    np.testing.assert_allclose(d2.H, [-3j, np.exp(1j * np.pi / 4)], atol=1e-14)
    with pytest.raises(DataError, match="spectrum"):
        from_freqfunc(np.array([[100, 0, 20], [1.0, 1.0, 0.0]]))
    with pytest.raises(DataError, match="phase"):
        from_freqfunc(np.array([[101, 1], [1.0, 1.0]]))


def test_varying_layout():
    w = np.array([1.0, 3.0])
    H = np.arange(12).reshape(3, 2, 2) + 1j
    d = FreqData(w, H)
    V = to_varying(d)
    assert V.shape == (7, 3)
    assert V[-1, 0] == 2 and np.isinf(V[-1, -1].real)
    np.testing.assert_array_equal(V[:2, -1], w)
    np.testing.assert_array_equal(V[3:6, :2], H[:, :, 1])
    assert from_varying(V) == d
    with pytest.raises(DataError, match="inf"):
        from_varying(np.ones((3, 2)))
    with pytest.raises(DataError, match="multiple"):
        from_varying(np.array([[1, 1.0], [2, 2.0], [3, 1.0], [2, np.inf]]))


def test_inverse_weight_escapes_anti_resonance_trap():
    """Two modes with an anti-resonance between them and 3 % noise: with the inverse-of-data
    weight, SK from the Levy start alone stalls far from the minimum (J ~ 138, one mode and an
    unstable pole); the second start from the unweighted fit's denominator finds both modes."""
    rng = np.random.default_rng(3)
    w = np.logspace(np.log10(2 * np.pi * 0.5), np.log10(2 * np.pi * 100), 300)
    s = 1j * w
    w1, z1, w2, z2 = 2 * np.pi * 5, 0.02, 2 * np.pi * 23, 0.015
    G = w1 ** 2 / (s ** 2 + 2 * z1 * w1 * s + w1 ** 2) - 0.5 * w2 ** 2 / (s ** 2 + 2 * z2 * w2 * s + w2 ** 2)
    H = G * (1 + 0.03 * (rng.standard_normal(300) + 1j * rng.standard_normal(300)) / np.sqrt(2))
    est = fit_ls(FreqData(w, H), 4, 2, weight="inverse", domain="continuous")
    p = np.sort(np.abs(np.asarray(est.model.poles())))
    np.testing.assert_allclose(p, [w1, w1, w2, w2], rtol=0.02)
    assert np.all(np.asarray(est.model.poles()).real < 0)
    assert est.loss < 1.0


# --------------------------------------------------------------------------------------------
# FREQID at scale (issue 14): partial-fraction basis, high orders, stability, DC, MIMO
# --------------------------------------------------------------------------------------------
def _modal_response(n, f, rng, zeta=(0.005, 0.05), d=0.1):
    """Response of n/2 lightly damped pairs log-spread inside the band of f (Hz), plus d."""
    npair = n // 2
    lo = f[f > 0].min()
    fn = np.geomspace(lo * 1.5, f.max() / 1.2, npair) * np.exp(rng.uniform(-0.03, 0.03, npair))
    wn = 2 * np.pi * fn
    z = rng.uniform(*zeta, npair)
    p = -z * wn + 1j * wn * np.sqrt(1 - z ** 2)
    r = (rng.normal(size=npair) + 1j * rng.normal(size=npair)) * wn * z
    s = 2j * np.pi * f
    H = (r / (s[:, None] - p) + np.conj(r) / (s[:, None] - np.conj(p))).sum(1) + d
    return H, np.concatenate([p, np.conj(p)])


def _rms(x):
    return float(np.sqrt(np.mean(np.abs(x) ** 2)))


def test_order60_ghz_noisy_stable_model_equals_fit():
    rng = np.random.default_rng(60)
    f = np.linspace(0.1e9, 20e9, 1000)
    H0, _ = _modal_response(60, f, rng)
    sig = 1e-3 * _rms(H0)
    H = H0 + sig * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) / np.sqrt(2)
    data = FreqData(2 * np.pi * f, H)
    est = fit_ls(data, 60, 60, weight="none", stable="enforce")
    P = _resp(est.model, data.omega)[0, 0]
    assert _rms(P - H) <= 2 * sig                    # at the noise level (not fitting it away)
    assert _rms(P - H0) <= 2 * sig
    assert est.details["stability"]["stable"] and np.all(control.poles(est.model).real < 0)
    # the model object is finite (no s^60 coefficients at GHz) and is the fit
    A, B, C, D = (np.asarray(x) for x in (est.model.A, est.model.B, est.model.C, est.model.D))
    assert all(np.all(np.isfinite(x)) for x in (A, B, C, D)) and A.shape == (60, 60)
    assert est.loss == pytest.approx(criterion(data, est.model, weight="none"), rel=1e-9)
    assert est.details["rms_error"] == pytest.approx(_rms(P - H), rel=1e-9)
    # the MFD polynomials are kept in the scaled variable, with the scale factor
    mfd = est.details["mfd_scaled"]
    assert mfd["xi_scale"] == pytest.approx(np.exp(np.mean(np.log(data.omega))))
    assert np.all(np.isfinite(mfd["A"])) and np.all(np.isfinite(mfd["B"]))
    assert est.details["A"] is None and est.details["parameters_scaled"]   # (xi0)^60 overflows


def test_order100_noise_free_and_views():
    rng = np.random.default_rng(100)
    f = np.geomspace(1.0, 1000.0, 2000)
    H, p_true = _modal_response(100, f, rng)
    data = FreqData(2 * np.pi * f, H)
    est = fit_ls(data, 100, 100, weight="none")
    P = _resp(est.model, data.omega)[0, 0]
    assert _rms(P - H) < 1e-8 * _rms(H)
    poles = control.poles(est.model)
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(p_true), rtol=1e-6)
    assert np.all(np.isfinite(control.zeros(est.model)))
    mag, phase, _ = control.frequency_response(est.model, data.omega[::50])
    assert np.all(np.isfinite(mag)) and np.all(np.isfinite(phase))


def test_scaled_mfd_polynomials_reproduce_the_fit():
    rng = np.random.default_rng(10)
    f = np.geomspace(10.0, 1e4, 400)
    H, _ = _modal_response(10, f, rng)
    data = FreqData(2 * np.pi * f, H)
    for basis in ("partial_fraction", "polynomial"):
        est = fit_ls(data, 10, 10, weight="none", basis=basis)
        mfd = est.details["mfd_scaled"]
        xi = 1j * data.omega / mfd["xi_scale"]
        L = max(mfd["B"].shape[0], mfd["A"].shape[0])
        z = xi ** -np.arange(L)[:, None]
        Pm = (mfd["B"][:, 0, 0] @ z[:mfd["B"].shape[0]]) / (mfd["A"][:, 0, 0] @ z[:mfd["A"].shape[0]])
        assert mfd["A"][0, 0, 0] == 1.0
        assert _relerr(Pm, _resp(est.model, data.omega)[0, 0]) < 1e-8, basis


def test_measured_network_at_vector_fitting_order():
    skrf = pytest.importorskip("skrf")
    import os
    import warnings
    from skrf.vectorFitting import VectorFitting

    path = os.path.join(os.path.dirname(skrf.__file__), "data", "ro,3.s1p")
    net = skrf.Network(path)
    vf = VectorFitting(net)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vf.auto_fit()
    n = int(np.sum(vf.poles.imag == 0) + 2 * np.sum(vf.poles.imag > 0))
    H = net.s[:, 0, 0]
    rms_vf = _rms(vf.get_model_response(0, 0, net.f) - H)
    est = fit_ls(FreqData(2 * np.pi * net.f, H), n, n, weight="none", stable="reflect")
    assert est.details["stability"]["stable"] and np.all(vf.poles.real < 0)
    assert _rms(_resp(est.model, 2 * np.pi * net.f)[0, 0] - H) <= rms_vf


def _overmodelled_noisy(seed=3):
    """Six stable poles, 3 % noise, fitted with 14: the unconstrained optimum has unstable poles."""
    rng = np.random.default_rng(seed)
    f = np.geomspace(1.0, 100.0, 300)
    H0, _ = _modal_response(6, f, rng)
    H = H0 + 0.03 * _rms(H0) * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    return FreqData(2 * np.pi * f, H)


@pytest.mark.parametrize("option", ["reflect", "enforce"])
def test_stable_options_keep_the_fit(option):
    """Data from a stable system whose free fit is unstable: the stable fits lose at most 10 % of J."""
    data = _overmodelled_noisy()
    free = fit_ls(data, 14, 14, weight="none")
    assert not free.details["stability"]["stable"]
    st = fit_ls(data, 14, 14, weight="none", stable=option)
    assert st.details["stability"]["stable"] and st.details["stability"]["requested"] == option
    assert np.all(control.poles(st.model).real < 0)
    assert st.loss <= 1.1 * free.loss
    assert st.loss == pytest.approx(criterion(data, st.model, weight="none"), rel=1e-9)


def test_reflect_refits_after_the_flip():
    data = _overmodelled_noisy()
    mirror = fit_ls(data, 14, 14, weight="none", stable="reflect", refine=0)   # flip + residues
    refl = fit_ls(data, 14, 14, weight="none", stable="reflect")
    assert mirror.details["stability"]["reflected_poles"] > 0
    assert mirror.details["stability"]["stable"] and refl.details["stability"]["stable"]
    assert refl.loss < mirror.loss


def test_frequency_zero_continuous_and_nyquist_discrete():
    G = control.tf([2.0, 1.0], [1.0, 0.3, 4.0])
    w = np.concatenate([[0.0], np.logspace(-1, 1, 60)])
    data = FreqData(w, G(1j * w))
    est = fit_ls(data, 2, 1)
    assert _relerr(_resp(est.model, w), data.H3) < 1e-9
    assert complex(est.model(0)) == pytest.approx(0.25, rel=1e-9)
    with pytest.raises(DataError, match="w = 0"):
        fit_ls(data, 2, 1, basis="polynomial")
    with pytest.raises(DataError, match="w = 0"):
        fit_max(data, 2, 1, basis="polynomial")
    mx = fit_max(data, 2, 1)                         # partial-fraction basis: w = 0 is fine
    assert mx.settings["basis"] == "partial_fraction" and mx.loss < 1e-9
    assert complex(mx.model(0)) == pytest.approx(0.25, rel=1e-9)
    num, den = [0.3, 0.2], [1.0, -1.2, 0.5]
    Gd = control.tf(num, den, 1.0)
    wd = np.linspace(0.0, np.pi, 80)                 # DC and Nyquist included
    dd = FreqData(wd, Gd(np.exp(1j * wd)), Ts=1.0)
    for basis in ("auto", "polynomial"):
        e = fit_ls(dd, 2, 1, basis=basis)
        np.testing.assert_allclose(e.details["den"], den, atol=1e-10)


@pytest.mark.parametrize("mfd", ["left", "right"])
def test_mimo_3x3_eight_modes_exact(mfd):
    from engines.scenarios import wafer_stepper_frf, wafer_stepper_modes

    data = wafer_stepper_frf(noise=0.0)
    truth = wafer_stepper_modes()
    est = fit_ls(data, 16, 1, d=2, mfd=mfd)
    assert est.details["basis"] == "partial_fraction"
    assert _relerr(_resp(est.model, data.omega), data.H3) < 1e-8
    assert est.details["mcmillan_degree"] == 16 == est.model.nstates
    np.testing.assert_allclose(np.sort_complex(est.details["poles"]), np.sort_complex(truth.poles()),
                               rtol=1e-8)


def test_partial_fraction_bad_options():
    w = np.logspace(-1, 1, 30)
    data = FreqData(w, 1.0 / (1j * w + 1))
    with pytest.raises(DataError, match="basis"):
        fit_ls(data, 1, 0, basis="chebyshev")
    with pytest.raises(DataError, match="structure"):
        fit_ls(data, 1, 0, basis="partial_fraction", structure=np.ones((1, 2), bool))
    with pytest.raises(DataError, match="enforce"):
        fit_ls(data, 1, 0, basis="polynomial", stable="enforce")


def _noisy_modal(n, K, noise, seed):
    rng = np.random.default_rng(seed)
    f = np.geomspace(1.0, 1000.0, K)
    H, p = _modal_response(n, f, rng)
    H = H + noise * _rms(H) * (rng.standard_normal(K) + 1j * rng.standard_normal(K)) / np.sqrt(2)
    return FreqData(2 * np.pi * f, H), p


def _max_err_of_model(data, est):
    return float(np.abs(_resp(est.model, data.omega) - data.H3).max())


@pytest.mark.slow
def test_fit_max_order40_partial_fraction_is_a_stable_minimax_fit():
    # the polynomial basis at this order (47 s of HiGHS LPs, max error 0.069 against 0.011) is in
    # bench/fit_max_basis.py; the bases are compared at order 24 below
    data, _ = _noisy_modal(40, 160, 0.01, 41)
    pf = fit_max(data, 40, 40, weight="none")
    assert pf.settings["basis"] == "partial_fraction"
    ls = fit_ls(data, 40, 40, weight="none")
    e_pf = _max_err_of_model(data, pf)
    assert e_pf < 0.97 * criterion(data, ls.model, weight="none", kind="max")   # minimax, not LS
    assert pf.details["stability"]["stable"] and np.all(control.poles(pf.model).real < 0)
    A = np.asarray(control.ss(pf.model).A)
    assert np.all(np.isfinite(A))
    assert pf.loss == pytest.approx(e_pf, rel=1e-9)            # est.model is the fit
    h = pf.details["history"]
    assert pf.loss <= h[0] * (1 + 1e-9) and min(h) == pytest.approx(pf.loss, rel=1e-6)


@pytest.mark.slow
def test_fit_max_partial_fraction_at_least_as_good_as_polynomial_at_order24():
    data, _ = _noisy_modal(24, 100, 0.01, 41)
    pf = fit_max(data, 24, 24, weight="none")
    poly = fit_max(data, 24, 24, weight="none", basis="polynomial")
    assert poly.settings["basis"] == "polynomial"
    assert _max_err_of_model(data, pf) <= _max_err_of_model(data, poly) * (1 + 1e-9)


def test_fit_max_order100_noise_free():
    data, p_true = _noisy_modal(100, 1000, 0.0, 100)
    est = fit_max(data, 100, 100, weight="none")
    P = _resp(est.model, data.omega)
    assert np.abs(P - data.H3).max() < 1e-8 * np.abs(data.H3).max()
    assert est.loss == pytest.approx(np.abs(P - data.H3).max(), rel=1e-6)
    assert est.details["stability"]["stable"]
    np.testing.assert_allclose(np.sort_complex(control.poles(est.model)), np.sort_complex(p_true),
                               rtol=1e-6)


def test_fit_max_partial_fraction_stable_and_discrete_nyquist():
    data = _overmodelled_noisy()
    st = fit_max(data, 14, 14, weight="none", stable=True, basis="partial_fraction")
    assert st.details["stability"]["stable"] and np.all(control.poles(st.model).real < 0)
    assert st.loss == pytest.approx(criterion(data, st.model, weight="none", kind="max"), rel=1e-9)
    num, den = [0.3, 0.2], [1.0, -1.2, 0.5]
    Gd = control.tf(num, den, 1.0)
    wd = np.linspace(0.0, np.pi, 80)                 # DC and Nyquist included
    dd = FreqData(wd, Gd(np.exp(1j * wd)), Ts=1.0)
    e = fit_max(dd, 2, 1, basis="partial_fraction")
    assert e.loss < 1e-9
    np.testing.assert_allclose(np.sort_complex(e.details["poles"]), np.sort_complex(np.roots(den)),
                               atol=1e-9)


@pytest.mark.parametrize("mfd", ["left", "right"])
def test_mimo_3x3_noisy_mcmillan_degree_is_the_truth(mfd):
    """The demo's wafer stepper with its 1 % noise: residue ranks truncated to what the data
    support, then re-fitted with those ranks; McMillan degree 16 (8 rank-one pairs) and a fit that
    is as good on the data as the true system's."""
    from engines.scenarios import wafer_stepper_frf, wafer_stepper_modes

    data = wafer_stepper_frf(seed=0)
    truth = wafer_stepper_modes()
    est = fit_ls(data, 16, 1, d=2, mfd=mfd)
    info = est.details["rank_truncation"]
    assert est.details["mcmillan_degree"] == 16 == est.model.nstates
    assert est.details["residue_ranks"] == [1] * 8
    assert info["dropped_terms"] == 8 * 2 and info["J_before"] < est.loss == pytest.approx(info["J_after"])
    assert est.loss <= criterion(data, truth)                 # no worse than the truth on the data
    assert est.loss == pytest.approx(criterion(data, est.model), rel=1e-9)
    # unweighted: the model is close to the noise-free response (1 % noise)
    est_n = fit_ls(data, 16, 1, d=2, mfd=mfd, weight="none")
    assert est_n.details["mcmillan_degree"] == 16
    H0 = wafer_stepper_frf(seed=0, noise=0.0).H3
    assert np.linalg.norm(_resp(est_n.model, data.omega) - H0) <= 0.01 * np.linalg.norm(H0)


def test_rounding_level_network_model_keeps_the_digits():
    """A measured short (tee.s3p S11: VF reaches 5e-16 RMS): the model object keeps the fit's
    digits (modal form where the TF's rounding would show: 2e-14 before, 46x VF)."""
    skrf = pytest.importorskip("skrf")
    import os
    import warnings
    from skrf.vectorFitting import VectorFitting

    net = skrf.Network(os.path.join(os.path.dirname(skrf.__file__), "data", "tee.s3p"))
    sub = skrf.Network(frequency=net.frequency, s=net.s[:, 0:1, 0:1])
    vf = VectorFitting(sub)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vf.vector_fit(n_poles_real=5, n_poles_cmplx=2, init_pole_spacing="lin")
    H = sub.s[:, 0, 0]
    rms_vf = _rms(vf.get_model_response(0, 0, sub.f) - H)
    est = fit_ls(FreqData(2 * np.pi * sub.f, H), 9, 9, weight="none", stable="enforce")
    rms = _rms(_resp(est.model, 2 * np.pi * sub.f)[0, 0] - H)
    assert rms <= rms_vf and rms < 1e-15 * max(1.0, _rms(H)) * 2
    assert est.details["model_form"] == "ss"
    # a noisy fit keeps the transfer function (its rounding is far below the fit's error)
    w = np.logspace(-1, 1, 50)
    G = control.tf([1.0], [1.0, 0.4, 1.0])
    rng = np.random.default_rng(1)
    Hn = G(1j * w) * (1 + 0.01 * rng.standard_normal(w.size))
    assert isinstance(fit_ls(FreqData(w, Hn), 2, 0).model, control.TransferFunction)
