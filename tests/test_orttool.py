"""Tests of engines.orttool: orthonormal bases, LS estimate, initial conditions, uncertainty,
maximum number of functions, iteration of the basis poles (ALGORITHMS §4, [OT])."""
import control
import numpy as np
import pytest
from scipy import linalg, signal

from engines.orttool import gobf as O
from engines.data import DataError, TimeData
from engines.estimate import ARX, Estimate
from engines.lti import lsim

MIXED = [0.8, -0.4, 0.5 + 0.4j, 0.5 - 0.4j]  # a mixed 4-pole generalized basis


def gram(g):
    return g.T @ g


def tf_from_poles(num, poles):
    return control.ss(control.tf(num, np.real(np.poly(poles)), 1.0))


# --- the basis --------------------------------------------------------------------------------
@pytest.mark.parametrize("poles, n", [([0.7], 8), ([0.6 + 0.5j, 0.6 - 0.5j], 8), (MIXED, 12),
                                      ([0.95, 0.95, -0.2], 9)])
def test_gram_matrix_is_identity(poles, n):
    g = O.basis_impulse_responses(poles, n, 4000)
    assert np.abs(gram(g) - np.eye(n)).max() < 1e-8
    # the returned state-space object generates the same functions
    V = O.basis(poles, n)
    imp = np.zeros(200)
    imp[0] = 1.0
    assert np.allclose(lsim(V, imp)[1:], g[:199], atol=1e-12)
    assert V.nstates == n and V.noutputs == n and V.dt == 1.0


def test_inner_function_is_balanced_all_pass():
    Gb = O.inner(MIXED)
    M = np.block([[np.asarray(Gb.A), np.asarray(Gb.B)], [np.asarray(Gb.C), np.asarray(Gb.D)]])
    assert np.allclose(M.T @ M, np.eye(5), atol=1e-13)  # orthogonal system matrix
    z = np.exp(1j * np.linspace(0, np.pi, 50))
    assert np.allclose(np.abs(Gb(z)), 1.0, atol=1e-12)
    # the Blaschke product of [OT] eq. 6 with the + sign
    ref = np.prod([(1 - np.conj(a) * z) / (z - a) for a in MIXED], axis=0)
    assert np.allclose(Gb(z), ref, atol=1e-12)
    assert np.allclose(np.poly(np.asarray(Gb.A)), np.real(np.poly(MIXED)), atol=1e-12)


def test_fir_case_is_pulses():
    g = O.basis_impulse_responses([0.0, 0.0], 6, 12)
    assert np.array_equal(g, np.eye(12)[:, :6])
    V = O.basis([0.0], 4)
    assert np.allclose(V.A, np.eye(4, k=-1)) and np.allclose(np.ravel(V.B), [1, 0, 0, 0])


def test_laguerre_closed_form():
    a, n, T = 0.6, 6, 300
    g = O.basis_impulse_responses([a], n, T)
    imp = np.zeros(T + 1)
    imp[0] = 1.0
    for k in range(1, n + 1):
        # sqrt(1-a^2) (1 - a z)^(k-1) / (z - a)^k, in powers of q^-1: q^-1 (q^-1 - a)^(k-1) / (1 - a q^-1)^k
        num = np.concatenate([[0.0], np.polynomial.polynomial.polypow([-a, 1.0], k - 1)])
        den = np.polynomial.polynomial.polypow([1.0, -a], k)
        ref = np.sqrt(1 - a * a) * signal.lfilter(num, den, imp)[1:]
        assert np.allclose(g[:, k - 1], ref, atol=1e-12)


def wahlberg_kautz(p, n, T):
    """Wahlberg (1994) two-parameter Kautz functions for the pole pair p, conj(p)."""
    c = -abs(p) ** 2
    b = 2 * p.real / (1 - c)
    den = np.array([1.0, b * (c - 1), -c])
    allpass = np.array([-c, b * (c - 1), 1.0])
    imp = np.zeros(T + 1)
    imp[0] = 1.0
    out = []
    w = imp
    for _ in range(n // 2):
        out.append(np.sqrt(1 - c * c) * signal.lfilter([0.0, 1.0, -b], den, w)[1:])
        out.append(np.sqrt((1 - c * c) * (1 - b * b)) * signal.lfilter([0.0, 0.0, 1.0], den, w)[1:])
        w = signal.lfilter(allpass, den, w)
    return np.column_stack(out)


def test_kautz_is_rotated_wahlberg_kautz():
    p, n, T = 0.55 + 0.6j, 8, 3000
    gk = wahlberg_kautz(p, n, T)
    assert np.abs(gram(gk) - np.eye(n)).max() < 1e-8  # the reference itself is orthonormal
    V = O.kautz(p, n)
    imp = np.zeros(T + 1)
    imp[0] = 1.0
    g = lsim(V, imp)[1:]
    # same span block by block, related by one 2x2 orthogonal rotation (pitfall 28)
    Q = linalg.lstsq(gk[:, :2], g[:, :2])[0]
    assert np.allclose(Q.T @ Q, np.eye(2), atol=1e-10)
    for k in range(0, n, 2):
        assert np.allclose(gk[:, k:k + 2] @ Q, g[:, k:k + 2], atol=1e-10)


def test_n_must_not_split_a_pair_and_repeats_periodically():
    with pytest.raises(DataError, match="split"):
        O.basis(MIXED, 3)
    assert O.basis(MIXED, 5).nstates == 5  # splits after the real pole of the 2nd repetition
    assert np.allclose(np.poly(np.asarray(O.basis(MIXED, 8).A)), np.real(np.poly(np.repeat(MIXED, 2))),
                       atol=1e-12)


# --- estimation -------------------------------------------------------------------------------
def test_exact_recovery_with_true_poles():
    poles = [0.8, 0.6 + 0.5j, 0.6 - 0.5j]
    G = tf_from_poles([0.3, 0.5, -0.2, 0.1], poles)  # proper: alpha_0 = 0.3
    u = np.random.default_rng(1).standard_normal(600)
    data = TimeData(u, lsim(G, u)[:, 0], name="exact")
    est = O.fit(data, poles, 9, initial_conditions="none")
    alpha = est.parameters
    assert isinstance(est, Estimate) and est.model.nstates == 9 and est.data_name == "exact"
    assert alpha[0] == pytest.approx(0.3, abs=1e-12)
    assert np.all(np.abs(alpha[1:4]) > 1e-3)
    assert np.abs(alpha[4:]).max() < 1e-11  # alpha_k = 0 for k > p
    z = np.exp(1j * np.linspace(0.01, np.pi, 100))
    assert np.allclose(est.model(z), G(z), atol=1e-10)
    assert est.fit == pytest.approx(100.0, abs=1e-8)
    # the alphas are the coefficients of G in the basis: <g_true, f_k> in l2
    g = O.basis_impulse_responses(poles, 9, 2000)
    h = lsim(G, np.r_[1.0, np.zeros(2000)])[1:, 0]
    assert np.allclose(g.T @ h, alpha[1:], atol=1e-10)


def test_wrong_poles_error_decreases_with_n():
    G = tf_from_poles([0, 0.2, 0.1], [0.85 * np.exp(0.4j), 0.85 * np.exp(-0.4j)])
    u = np.random.default_rng(2).standard_normal(3000)
    data = TimeData(u, lsim(G, u)[:, 0])
    errs = []
    for n in (2, 4, 8, 16, 24):
        est = O.fit(data, [0.5], n, initial_conditions="none")
        errs.append(float(control.linfnorm(est.model - G)[0]))
    assert all(b < a for a, b in zip(errs, errs[1:]))
    assert errs[-1] < 1e-3 * errs[0]


def test_alpha0_option():
    G = tf_from_poles([0, 0.4], [0.7])
    u = np.random.default_rng(3).standard_normal(300)
    data = TimeData(u, lsim(G, u)[:, 0])
    est = O.fit(data, [0.7], 2, alpha0=False, initial_conditions="none")
    assert est.parameters[0] == 0 and est.covariance[0, 0] == 0
    assert est.parameters.size == 3 and est.settings["alpha0"] is False
    assert np.allclose(est.model(np.exp(0.3j)), G(np.exp(0.3j)), atol=1e-12)


# --- initial conditions -----------------------------------------------------------------------
def test_initial_conditions_short_record():
    poles = [0.9, 0.7]
    G = tf_from_poles([0, 0.5, -0.2], poles)
    rng = np.random.default_rng(4)
    N = 60
    u = rng.standard_normal(N)
    x0 = np.array([3.0, -2.0])
    free = lsim(G, np.zeros(N), x0=x0)[:, 0]
    y = lsim(G, u)[:, 0] + free
    data = TimeData(u, y)
    z = np.exp(1j * np.linspace(0.01, np.pi, 50))
    none = O.fit(data, poles, 4, initial_conditions="none")
    assert np.max(np.abs(none.model(z) - G(z))) > 0.1  # biased without initial conditions
    assert none.fit < 90
    for ic in ("all", [0, 1, 2, 3]):
        est = O.fit(data, poles, 4, initial_conditions=ic)
        assert np.allclose(est.model(z), G(z), atol=1e-8)
        assert np.allclose(est.details["free_response"], free, atol=1e-8)
        assert est.fit == pytest.approx(100, abs=1e-6)
    auto = O.fit(data, poles, 4, initial_conditions="auto")
    icd = auto.details["initial_conditions"]
    # the test reports which initial conditions matter, with its numbers for the app's plots
    c = icd["projection"]
    assert c.shape == (4,) and np.all((c >= 0) & (c <= 1))
    assert np.allclose(icd["projection_complement"] ** 2 + c ** 2, 1.0)
    assert icd["selected"] == [j for j in range(4) if 0.05 < c[j] < 0.95]
    assert icd["used"] == icd["selected"] and len(icd["used"]) >= 2
    assert icd["singular_values"].shape == (4,) and np.all(np.diff(icd["singular_values"]) <= 0)
    assert np.allclose(auto.model(z), G(z), atol=1e-8)
    # independent computation of the projection measure c_j = ||P r_j|| / ||r_j||
    g = O.basis_impulse_responses(poles, 4, N)  # g(t) = A^(t-1) B, t = 1..N
    Rx = g  # R_x(t, :) = (A^t B)', t = 0..N-1: the impulse responses advanced by one sample
    X = lsim(O.basis(poles, 4), u)
    Ru = np.column_stack([u, X])
    P = Ru @ linalg.lstsq(Ru, Rx)[0]
    assert np.allclose(c, np.linalg.norm(P, axis=0) / np.linalg.norm(Rx, axis=0), atol=1e-10)
    # the selection can be overridden, and a bad selection is rejected
    one = O.fit(data, poles, 4, initial_conditions=[0])
    assert one.details["initial_conditions"]["used"] == [0]
    with pytest.raises(DataError, match="indices"):
        O.fit(data, poles, 4, initial_conditions=[4])


def test_initial_condition_test_function_and_exclusion():
    # FIR basis: R_x column j is a pulse at t = j - 1; with a long record its projection onto
    # R_u is tiny, so "auto" excludes it (it cannot influence the estimate)
    u = np.random.default_rng(5).standard_normal(4000)
    data = TimeData(u, signal.lfilter([0, 1, 0.5], [1], u))
    t = O.initial_condition_test(data, [0.0], 3)
    assert np.all(t["projection"] < 0.05) and t["selected"] == []
    est = O.fit(data, [0.0], 3, initial_conditions="auto")
    assert est.details["initial_conditions"]["used"] == []
    assert np.allclose(est.parameters, [0, 1, 0.5, 0], atol=1e-12)


# --- uncertainty ------------------------------------------------------------------------------
def test_covariance_monte_carlo_coloured_noise():
    G = tf_from_poles([0, 0.5], [0.8])
    rng = np.random.default_rng(6)
    N, runs, w = 400, 200, 0.6
    th = {"sandwich": [], "white": []}
    var = {"sandwich": [], "white": []}
    H, sd = [], []
    for _ in range(runs):
        u = rng.standard_normal(N)
        v = signal.lfilter([1.0], [1.0, -0.8], 0.3 * rng.standard_normal(N))
        data = TimeData(u, lsim(G, u)[:, 0] + v)
        for k in th:
            est = O.fit(data, [0.8], 3, initial_conditions="none", covariance=k)
            th[k].append(est.parameters)
            var[k].append(np.diag(est.covariance))
        est_s = O.fit(data, [0.8], 3, initial_conditions="none")
        fu = O.frequency_uncertainty(est_s, [w])
        H.append(abs(fu["H"][0]))
        sd.append(fu["std_abs"][0])
    emp = np.var(np.array(th["sandwich"]), axis=0)
    ratio = np.mean(var["sandwich"], axis=0) / emp
    assert np.all((ratio > 0.75) & (ratio < 1.33)), ratio
    # the white-noise formula is not consistent under coloured noise: the test can fail
    ratio_w = np.mean(var["white"], axis=0) / emp
    assert np.min(ratio_w) < 0.5
    # frequency-response standard deviation by linear propagation matches the spread of |H|
    assert np.mean(sd) / np.std(H) == pytest.approx(1.0, abs=0.25)
    # unbiased: the mean estimate is the true expansion
    assert np.allclose(np.mean(th["sandwich"], axis=0)[:2], [0, 0.5 / np.sqrt(1 - 0.64)], atol=0.02)


def test_prewhitening_filter_is_third_order_and_whitens():
    rng = np.random.default_rng(7)
    N = 5000
    u = rng.standard_normal(N)
    v = signal.lfilter([1.0], [1.0, -0.9], 0.1 * rng.standard_normal(N))
    est = O.fit(TimeData(u, signal.lfilter([0, 1], [1, -0.5], u) + v), [0.5], 2, initial_conditions="none")
    L = est.details["prewhitening_filter"]
    assert L.shape == (4,)
    assert np.allclose(L[:2], [1.0, -0.9], atol=0.05) and np.all(np.abs(np.roots(L)) < 1)
    assert est.details["lambda_prewhitened"] == pytest.approx(0.01, rel=0.1)


# --- maximum number of functions --------------------------------------------------------------
def test_max_functions_rule():
    assert O.max_functions(100, [0.0]) == 49  # FIR: only the parameter count limits
    assert O.max_functions(100, [0.0], initial_conditions=True) == 24
    for poles, N in (([0.9], 100), ([0.95, 0.5], 300), (MIXED, 80)):
        n = O.max_functions(N, poles)
        g = O.basis_impulse_responses(poles, n + 2 if n % 2 == 0 or len(poles) == 1 else n + 1, 20000)
        E = np.sum(g[:N] ** 2, axis=0)
        assert n >= 1 and np.all(E[:n] >= 0.99)
        assert np.any(E[n:] < 0.99)  # the next function (or pair) has not died out
    data = TimeData(np.ones(100), np.ones(100))
    assert O.max_functions(data, [0.9]) == O.max_functions(100, [0.9])


# --- iteration --------------------------------------------------------------------------------
def resonance(r, th):
    g = control.tf([0, 1, 0], np.real(np.poly([r * np.exp(1j * th), r * np.exp(-1j * th)])), 1.0)
    return g / abs(g(np.exp(1j * th)))


@pytest.mark.parametrize("method", ["balanced_truncation", "singular_perturbation",
                                    "approximate_realization"])
def test_iteration_moves_poles_to_true_poles(method):
    G = control.ss(resonance(0.9, 0.3) + resonance(0.85, 1.2))
    true = np.linalg.eigvals(G.A)
    rng = np.random.default_rng(8)
    u = rng.standard_normal(2000)
    data = TimeData(u, lsim(G, u)[:, 0] + 0.05 * rng.standard_normal(2000))

    def dist(p):
        return max(np.min(np.abs(np.asarray(p) - t)) for t in true)

    steps = O.iterate(data, [0.3, 0.3], 12, 4, 4, method=method)
    assert len(steps) == 5
    d = [dist(s.details["basis_poles"]) for s in steps]
    assert d[0] > 0.5 and d[-1] < 0.02
    assert d[-1] < d[1] < d[0]
    assert all(s.details["reduced"].nstates == 4 for s in steps)
    assert steps[-1].fit > steps[0].fit
    assert np.all(np.abs(steps[-1].details["next_poles"]) <= O.MAX_POLE_RADIUS)


# --- basis sources: ARX, models, estimates ----------------------------------------------------
def test_arx_guess_and_model_sources():
    poles = [0.8 * np.exp(0.5j), 0.8 * np.exp(-0.5j)]
    G = tf_from_poles([0, 0.3, 0.2], poles)
    u = np.random.default_rng(9).standard_normal(500)
    data = TimeData(u, lsim(G, u)[:, 0], Ts=0.1)
    p = O.arx_poles(data, 2)
    assert np.allclose(np.poly(p), np.real(np.poly(poles)), atol=1e-8)
    # an ARX Estimate and a model from the board are accepted as bases
    for src in (p, ARX(2, 2).fit(data), control.tf([1], np.real(np.poly(poles)), 0.1)):
        est = O.fit(data, src, 4, initial_conditions="none")
        assert np.abs(est.parameters[3:]).max() < 1e-8
    # a continuous-time model's poles are mapped by z = exp(s Ts)
    pc = O.basis_poles(control.tf([1], [1, 2.0]), Ts=0.1)
    assert np.allclose(pc, np.exp(-0.2))
    with pytest.raises(DataError, match="Ts"):
        O.basis_poles(control.tf([1], [1, 2.0]))
    with pytest.raises(DataError, match="sampling time"):
        O.fit(data, control.tf([1], [1, -0.5], 1.0), 2)


def test_stabilize_poles():
    p = O.stabilize_poles([2.0, 0.5 + 1.0j, 0.5 - 1.0j, 0.9999, -0.3])
    assert np.all(np.abs(p) <= O.MAX_POLE_RADIUS + 1e-15)
    assert np.isclose(p[0], 0.5)
    assert np.isclose(p[1], 1 / np.conj(0.5 + 1.0j)) and p[2] == np.conj(p[1])
    assert np.isclose(p[3], O.MAX_POLE_RADIUS) and p[4] == -0.3


# --- bad input --------------------------------------------------------------------------------
def test_bad_input_raises_data_error():
    u = np.random.default_rng(10).standard_normal(50)
    d = TimeData(u, u)
    bad = [
        lambda: O.fit((u, u), [0.5], 2),
        lambda: O.fit(TimeData(np.c_[u, u], u), [0.5], 2),
        lambda: O.fit(d, [1.2], 2),
        lambda: O.fit(d, [0.5 + 0.2j], 2),
        lambda: O.fit(d, [0.5], 0),
        lambda: O.fit(d, [0.5], 60),
        lambda: O.fit(d, [0.5], 2, initial_conditions="some"),
        lambda: O.fit(d, [0.5], 2, covariance="robust"),
        lambda: O.fit(d, [float("nan")], 2),
        lambda: O.fit(d, "poles", 2),
        lambda: O.fit(d, [], 2),
        lambda: O.fit(d, [0.5], 2, progress=3),
        lambda: O.fit(TimeData(np.zeros(50), u), [0.5], 2),
        lambda: O.basis([0.5], 2, Ts=0),
        lambda: O.laguerre(1.0, 3),
        lambda: O.kautz(0.5, 2),
        lambda: O.max_functions(1, [0.5]),
        lambda: O.iterate(d, [0.5], 4, 1000, 2),
        lambda: O.iterate(d, [0.5], 4, 1, 5),
        lambda: O.iterate(d, [0.5], 4, 1, 2, method="magic"),
        lambda: O.frequency_uncertainty("x", [1.0]),
    ]
    for f in bad:
        with pytest.raises(DataError):
            f()


def test_progress_callback():
    u = np.random.default_rng(11).standard_normal(100)
    calls = []
    O.iterate(TimeData(u, u), [0.5], 4, 1, 2, progress=lambda f, m: calls.append((f, m)))
    assert calls and calls[-1][0] == pytest.approx(1.0)
    assert all(0 <= f <= 1 for f, _ in calls) and all(isinstance(m, str) for _, m in calls)


def test_orthonormal_for_random_pole_sets():
    rng = np.random.default_rng(12)
    for _ in range(15):
        k = int(rng.integers(1, 4))
        r = rng.uniform(0, 0.9, k)
        th = rng.uniform(0.1, 3.0, k)
        real = list(rng.uniform(-0.9, 0.9, int(rng.integers(0, 3))))
        poles = real + [x for a in r * np.exp(1j * th) for x in (a, np.conj(a))]
        n = 3 * len(poles)
        g = O.basis_impulse_responses(poles, n, 3000)
        assert np.abs(gram(g) - np.eye(n)).max() < 1e-8


def test_garbage_input_only_raises_data_error():
    u = np.random.default_rng(13).standard_normal(40)
    d = TimeData(u, u)
    junk = [None, "x", [], [[0.1, 0.2]], {"a": 1}, float("inf"), -1, 10**9, 2.5, [1 + 1j], object()]
    for j in junk:
        for call in (lambda: O.fit(d, j, 2), lambda: O.fit(d, [0.5], j),
                     lambda: O.basis(j, 2), lambda: O.max_functions(d, j),
                     lambda: O.fit(d, [0.5], 2, initial_conditions=j),
                     lambda: O.iterate(d, [0.5], 4, j, 2)):
            try:
                call()
            except DataError:
                pass
