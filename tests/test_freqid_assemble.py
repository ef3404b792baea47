"""Tests of the assembly of partial-fraction FREQID fits (engines.freqid.partial_fraction._assemble_pf, issue 14).

The assembly decides between a TransferFunction and the modal state space without building
python-control objects: its emulations of ``engines.lti.as_ss`` and ``control.ss`` must make the
same matrices as the real conversions, its decision must equal the full check done with the
python-control objects, the numerators must reproduce the partial fractions, and the poles taken
from the fit must be the eigenvalues of the model's A.
"""
import os
import warnings

import numpy as np
import pytest
import control

from engines.freqid import ls as fq
from engines.freqid import partial_fraction as pf
from engines.freqid import problem as fpr
from engines.freqid import vf as vf
from engines.data import FreqData
from engines.lti import as_ss, resolvent_response, tf_q


def _random_response(rng, n, nb, omega, Ts=None):
    """Response of a random stable real TF with n poles and nb zeros at omega."""
    npair = n // 2
    mag = rng.uniform(0.2, 0.9, npair) if Ts else rng.uniform(0.3, 3.0, npair)
    ang = rng.uniform(0.3, 2.5, npair) if Ts else rng.uniform(0.05, 0.6, npair)
    if Ts:
        pc = mag * np.exp(1j * ang)
        pr = rng.uniform(-0.8, 0.8, n % 2)
    else:
        pc = mag * (-np.sin(ang) + 1j * np.cos(ang))
        pr = -rng.uniform(0.2, 3.0, n % 2)
    den = np.real(np.poly(np.concatenate([pc, np.conj(pc), pr])))
    num = rng.normal(size=nb + 1)
    x = np.exp(1j * omega * Ts) if Ts else 1j * omega
    return np.polyval(num, x) / np.polyval(den, x)


def _cases():
    """Low-order data sets: (FreqData, na, nb, kw of _Problem)."""
    rng = np.random.default_rng(14)
    out = []
    w = np.logspace(-1, 1, 40)
    for k in range(10):
        n = 2 + k % 5
        nb = n - (k % 3)
        H = _random_response(rng, n, nb, w)
        if k % 2:
            H = H * (1 + 1e-4 * rng.normal(size=w.size))
        out.append((FreqData(w * (1e5 if k % 4 == 3 else 1.0), H), n, nb, {}))
    wl = np.logspace(-1, 1, 600)      # many points: the realisations' subset test runs
    for k, (n, sc) in enumerate([(4, 1.0), (8, 1e5), (3, 1.0), (6, 1e3)]):
        out.append((FreqData(wl * sc, _random_response(rng, n, n - k % 2, wl)), n, n - k % 2, {}))
    wd = np.linspace(0.05, 3.0, 40)
    for k in range(6):
        n = 2 + k % 4
        H = _random_response(rng, n, n - k % 2, wd, Ts=1.0)
        out.append((FreqData(wd, H, Ts=1.0), n, n - k % 2, {"d": k % 3}))
    try:
        import skrf
    except ImportError:
        return out
    folder = os.path.join(os.path.dirname(skrf.__file__), "data")
    for fn, (i, j), n in [("ind.s2p", (1, 0), 4), ("open.s2p", (0, 0), 3), ("ro,1.s1p", (0, 0), 6),
                          ("wr1p5,short.s1p", (0, 0), 2), ("line.s2p", (1, 0), 5)]:
        net = skrf.Network(os.path.join(folder, fn))
        sl = slice(None, None, max(1, net.f.size // 60))
        out.append((FreqData(2 * np.pi * net.f[sl], net.s[sl, i, j]), n, n, {}))
    return out


def _fits():
    fits = []
    for data, n, nb, kw in _cases():
        pr = fpr._Problem(data, n, nb, kw.get("d", 0), "none", "left", None, None)
        det, res, spec, abcd, dd = pf._fit_pf(pr, 20, 1e-10, 10, "enforce", None)
        fits.append((pr, det, res, spec, abcd, dd))
    return fits


@pytest.fixture(scope="module")
def fits():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _fits()


def _full_check(num, den, Ts, xi_m, ref, dev_ok):
    """The TF decision with the python-control objects (the check before the fast assembly)."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        tf = tf_q(num, den, Ts) if Ts else control.tf(num, den, 0)
        Ptf = np.asarray(tf(xi_m), complex).reshape(-1)
    err = np.abs(Ptf - ref) / np.abs(ref)
    if not (np.all(np.isfinite(err)) and err.max() <= 1e-10 and dev_ok(Ptf)):
        return False
    for conv in (control.ss, as_ss):
        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")
                S = conv(tf)
                Pss = resolvent_response(S.A, S.B, S.C, S.D, xi_m)[0, 0]
        except (ValueError, np.linalg.LinAlgError):
            return False
        err = np.abs(Pss - ref) / np.abs(ref)
        if not (np.all(np.isfinite(err)) and err.max() <= 1e-9 and dev_ok(Pss)):
            return False
    return True


def _tf_inputs(fit):
    pr, det, res, spec, abcd, dd = fit
    est = pf._assemble_pf(pr, dict(det), res, spec, abcd, dd, "x", {}, "enforce")
    num, den = est.details["num"], est.details["den"]
    A, B, C, D = est.details["ss"]
    xi_m = fpr._model_xi(pr)
    # the reference _assemble_pf judges by: the fit's own response (its modal form's response
    # differs by rounding, which decides fits to the rounding level), the observer form's if used
    if est.details.get("realisation") == "observer form":
        ref = resolvent_response(A, B, C, D, xi_m)[0, 0]
    else:
        ref = np.asarray(res.P, complex)[:, 0]
    Gd = pr.data.H3[0, 0]
    tol = max(0.1 * fpr._rms(ref - Gd), 8 * np.finfo(float).eps * fpr._rms(Gd))
    return est, num, den, xi_m, ref, (lambda Pc: bool(fpr._rms(Pc - ref) <= tol))


def test_conversion_emulations_make_python_controls_matrices(fits):
    """_tf_scipy_abcd = engines.lti.as_ss(tf) and _tf_slycot_abcd = control.ss(tf), entry by entry."""
    has_slycot = pf._slycot_available()
    for fit in fits:
        est, num, den, xi_m, ref, dev_ok = _tf_inputs(fit)
        Ts = fit[0].Ts
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tf = tf_q(num, den, Ts) if Ts else control.tf(num, den, 0)
            convs = [(pf._tf_scipy_abcd, as_ss(tf))]
            if has_slycot:
                convs.append((pf._tf_slycot_abcd, control.ss(tf)))
            for conv, S in convs:
                mine = conv(num, den)
                for x, y in zip(mine, (S.A, S.B, S.C, S.D)):
                    np.testing.assert_array_equal(np.asarray(x, float).reshape(np.shape(y)), y)
        with np.errstate(all="ignore"):
            np.testing.assert_array_equal(np.polyval(num, xi_m) / np.polyval(den, xi_m),
                                          np.asarray(tf(xi_m)).reshape(-1))


def test_conversion_emulations_on_awkward_polynomials():
    """Repeated (numerically complex) real roots, a numerator with leading coefficients below
    scipy's 1e-14 trimming level, zero and static numerators, discrete time."""
    dens = [np.poly([-1.0, -1.0, -2 + 1j, -2 - 1j]), np.poly([-1e-3, -1.0, -1e3]),
            np.poly([0.5, 0.5, 0.5]), np.array([1.0])]
    rng = np.random.default_rng(5)
    for den in dens:
        n = den.size - 1
        nums = [rng.normal(size=n + 1), np.zeros(n + 1),
                np.concatenate([[3e-15], rng.normal(size=n)]),
                np.concatenate([np.zeros(n), [2.0]])]
        for num in nums:
            for Ts in (None, 0.1):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    tf = tf_q(num, den, Ts) if Ts else control.tf(num, den, 0)
                    convs = [(pf._tf_scipy_abcd, as_ss(tf))]
                    if pf._slycot_available():
                        convs.append((pf._tf_slycot_abcd, control.ss(tf)))
                    for conv, S in convs:
                        for x, y in zip(conv(num, den), (S.A, S.B, S.C, S.D)):
                            np.testing.assert_array_equal(np.asarray(x, float).reshape(np.shape(y)), y)


@pytest.mark.parametrize("shift", [0.0, 3e-11, 4e-10, 3e-9])
def test_tf_decision_equals_the_full_check(fits, shift):
    """The staged decision (cheapest test first, python-control objects never built) accepts and
    rejects exactly the TFs the check with control.tf / control.ss / as_ss does; the reference
    response shifted by relative amounts around the thresholds (1e-10 for the polynomials, 1e-9
    for the realisations) makes every stage decide."""
    decisions = []
    for fit in fits:
        est, num, den, xi_m, ref, dev_ok = _tf_inputs(fit)
        if shift == 0.0:
            assert (est.details["model_form"] == "tf") == pf._tf_reproduces(
                num, den, xi_m, ref, dev_ok)[0]
        ref = ref * (1 + shift * np.exp(1j * np.arange(ref.size)))
        fast, _ = pf._tf_reproduces(num, den, xi_m, ref, lambda Pc: True)
        full = _full_check(num, den, fit[0].Ts, xi_m, ref, lambda Pc: True)
        assert fast == full
        decisions.append(fast)
    if shift < 1e-10:
        assert any(decisions) and not all(decisions)   # both outcomes are exercised


def test_helpers_without_wrappers_give_the_wrapped_numbers():
    """_polyval_ratio = np.polyval / np.polyval and _balance = scipy.linalg.matrix_balance(permute
    =False), bit for bit (the assembly's checks and observer form rely on the same numbers)."""
    from scipy import linalg

    rng = np.random.default_rng(7)
    x = 1j * np.logspace(-2, 12, 60)
    for L in (1, 2, 10, 31):
        num, den = rng.normal(size=L) * 1e3 ** np.arange(L), rng.normal(size=L)
        with np.errstate(all="ignore"):
            np.testing.assert_array_equal(pf._polyval_ratio(num, den, x),
                                          np.polyval(num, x) / np.polyval(den, x))
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(pf._polyval_ratio(num, den[1:], x),
                                      np.polyval(num, x) / np.polyval(den[1:], x))
    for n in (1, 4, 12):
        A = rng.normal(size=(n, n)) * np.logspace(-4, 4, n)[None, :]
        Ab, T = linalg.matrix_balance(A, permute=False)
        Ab2, t = pf._balance(A)
        np.testing.assert_array_equal(Ab2, Ab)
        np.testing.assert_array_equal(t, np.diag(T))


def test_roots_and_factor_products_give_the_wrapped_numbers():
    """_roots = np.roots (same roots, order and dtype; leading / trailing zeros, degrees 0 and 1)
    and factor_products of lists of floats = of arrays, bit for bit."""
    from engines.poly import factor_products

    rng = np.random.default_rng(11)
    for k in range(400):
        L = k % 13
        p = rng.normal(size=L) * 10.0 ** rng.uniform(-8, 8, L)
        if k % 3 == 0 and L:
            p[rng.integers(0, L + 1):] = 0.0      # trailing zeros: roots at 0
        if k % 4 == 0 and L:
            p[:rng.integers(0, L + 1)] = 0.0      # leading zeros
        r, r0 = pf._roots(p), np.roots(p)
        assert r.dtype == r0.dtype and r.shape == r0.shape
        np.testing.assert_array_equal(r, r0)
        lin = rng.normal(size=L)
        quad = np.where(rng.random(L) < 0.5, 0.0, rng.random(L))
        n = L + int(np.count_nonzero(quad))
        np.testing.assert_array_equal(factor_products(lin.tolist(), quad.tolist(), n),
                                      factor_products(lin, quad, n))


def test_numerators_reproduce_the_partial_fractions(fits):
    """The common-denominator numerators equal the fit's partial fractions (and the data-
    oriented polynomials in s reproduce the model where they are the model)."""
    for pr, det, res, spec, abcd, dd in fits:
        a, num = pf._pf_numerators(res.poles, res.C, spec.rd)
        np.testing.assert_allclose(a, np.real(np.poly(res.poles.all())), rtol=1e-12,
                                   atol=1e-13 * np.abs(a).max())
        P = vf.basis_response(spec, res.poles, res.C)[:, 0] / spec.delay
        Pn = np.polyval(num[0], pr.xi) / np.polyval(a, pr.xi)
        assert np.max(np.abs(Pn - P)) <= 1e-10 * np.max(np.abs(P))


def test_fit_response_is_the_modal_models(fits):
    """res.P (used as the model's response) = the modal realisation's response (the one-element
    realisation against the generic one: tests/test_freqid_vf_kernels.py)."""
    for pr, det, res, spec, abcd, dd in fits:
        A, B, C, D = abcd
        Pm = resolvent_response(A, B, C, D, pr.xi)[0, 0]
        np.testing.assert_allclose(Pm, res.P[:, 0], rtol=1e-11, atol=1e-13 * np.abs(Pm).max())


def _assert_poles_are_eigenvalues(est):
    lam = np.asarray(est.details["poles"])
    ev = np.linalg.eigvals(est.details["ss"][0]) if est.details["ss"][0].size else np.zeros(0)
    assert lam.size == ev.size
    scale = max(np.abs(ev).max(initial=0.0), 1e-300)
    for x in lam:                 # every pole has its own eigenvalue
        k = np.argmin(np.abs(ev - x))
        tol = 1e-10 * abs(x) if abs(x) > 1e-6 * scale else 1e-6 * scale  # delays: nilpotent block
        assert abs(ev[k] - x) <= tol
        ev = np.delete(ev, k)


@pytest.mark.parametrize("kind", ["continuous", "discrete_delays", "delta", "right", "mimo",
                                  "relative_degree_2"])
def test_poles_from_the_fit_are_the_models_eigenvalues(kind):
    rng = np.random.default_rng(3)
    w = np.logspace(-1, 1, 60)
    wd = np.linspace(0.05, 3.0, 60)
    if kind == "mimo":
        H = np.stack([np.stack([_random_response(rng, 6, 5, w) for _ in range(2)]) for _ in range(2)])
        est = fq.fit_ls(FreqData(w, H), 10, 1, weight="none", basis="partial_fraction")
    elif kind in ("discrete_delays", "delta"):
        H = _random_response(rng, 5, 4, wd, Ts=1.0)
        kw = {"d": 2} if kind == "discrete_delays" else {"domain": "delta"}
        est = fq.fit_ls(FreqData(wd, H, Ts=1.0), 5, 4, weight="none", **kw)
    else:
        H = _random_response(rng, 6, 4 if kind == "relative_degree_2" else 6, w * 1e3)
        est = fq.fit_ls(FreqData(w * 1e3, H * (1 + 1e-3 * rng.normal(size=w.size))), 6,
                        4 if kind == "relative_degree_2" else 6, weight="none",
                        mfd="right" if kind == "right" else "left", stable="enforce")
    assert est.details["basis"] == "partial_fraction"
    _assert_poles_are_eigenvalues(est)
    assert est.details["stability"]["stable"] == bool(
        np.all(np.abs(est.details["poles"]) < 1) if kind in ("discrete_delays", "delta")
        else np.all(est.details["poles"].real < 0))


def test_companion_form_at_high_frequency_scales_never_reproduces_the_model():
    """The rule that skips the TF check (continuous time, order >= 3, poles' geometric mean
    modulus >= _TF_MAX_SCALE) drops no TF the check would accept: random stable models of order
    3-13 with their poles' scale a decade *below* the threshold and above (the check's own
    decision, as in _assemble_pf) are all rejected; below the rule's range TFs still pass."""
    rng = np.random.default_rng(2026)
    accepted = {"hopeless": 0, "moderate": 0}
    for k in range(240):
        n = int(rng.integers(pf._TF_MIN_ORDER, 14))
        hopeless = k % 2 == 0
        scale = 10 ** (rng.uniform(np.log10(pf._TF_MAX_SCALE) - 1, 11) if hopeless else rng.uniform(-0.5, 1.5))
        npair = n // 2
        wn = scale * 10 ** rng.uniform(-1, 1, npair)
        z = 10 ** rng.uniform(-3, -0.3, npair)
        pc = -z * wn + 1j * wn * np.sqrt(1 - z ** 2)
        poles = np.concatenate([pc, np.conj(pc), -scale * 10 ** rng.uniform(-1, 1, n % 2)])
        zs = (rng.normal(size=npair) + 1j * rng.normal(size=npair)) * scale
        zeros = np.concatenate([zs, np.conj(zs), rng.normal(size=n % 2) * scale])
        den = np.real(np.poly(poles))
        num = np.real(np.poly(zeros)) * rng.uniform(0.5, 2.0)
        xi = 1j * scale * np.geomspace(0.05, 20, 30)
        ref = num[0] * np.prod(xi[:, None] - zeros, axis=1) / np.prod(xi[:, None] - poles, axis=1)
        if hopeless:   # the scale test itself, on these poles (xi0 = 1: poles in true units)
            pr = type("P", (), {"domain": "continuous", "xi0": 1.0})()
            assert pf._companion_hopeless(pr, vf.Poles(poles[2 * npair:].real, pc)) == \
                (np.exp(np.mean(np.log(np.abs(poles)))) >= pf._TF_MAX_SCALE)
        ok, _ = pf._tf_reproduces(num, den, xi, ref, lambda P: True)
        accepted["hopeless" if hopeless else "moderate"] += ok
    assert accepted["hopeless"] == 0
    assert accepted["moderate"] > 20   # the check does accept TFs at moderate scales


def test_gigahertz_fit_skips_the_transfer_function():
    import skrf

    net = skrf.Network(os.path.join(os.path.dirname(skrf.__file__), "data", "ring slot.s2p"))
    est = fq.fit_ls(FreqData(2 * np.pi * net.f, net.s[:, 0, 0]), 3, 3, weight="none")
    assert est.details["tf_check"].startswith("not tried")
    assert isinstance(est.model, control.StateSpace)
    # the state-space model is the fit
    P = resolvent_response(*est.details["ss"], 2j * np.pi * net.f)[0, 0]
    np.testing.assert_allclose(control.frequency_response(est.model, 2 * np.pi * net.f).complex.ravel(),
                               P, rtol=1e-12)
