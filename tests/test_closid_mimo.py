"""Multivariable CLOSID (issue 15): exact recovery, Prop. 3.1 refusals, Prop. 5.1, Monte-Carlo.

Plant: 2x2 with an unstable pole (1.2); controllers: a static diagonal gain, a diagonal dynamic
(lead) controller and a diagonal controller with an integrator in channel 1 (unstable C). The
ARX orders below are those for which the closed-loop object lies in the left-MFD model set with
a unique parametrisation (object McMillan degree = p * na), so noise-free data must give the
plant to rounding error.
"""
from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.linalg import block_diag

from engines import closid as cl
from engines.closid import mimo as cm
from engines.data import DataError, TimeData
from engines.estimate import ARX, FIR
from engines.lti import freqresp, is_stable, loop_ss, lsim, poles, tf_q

TS = 1.0
W = np.linspace(0.05, 3.0, 9)
P = control.ss([[1.2, 0.3], [0.0, 0.6]], [[1.0, 0.2], [0.1, 1.0]], [[1.0, 0.0], [0.3, 1.0]],
               np.zeros((2, 2)), TS)


def _diag(*cs):
    ms = [control.ss(c) for c in cs]
    return control.ss(block_diag(*[m.A for m in ms]), block_diag(*[m.B for m in ms]),
                      block_diag(*[m.C for m in ms]), block_diag(*[m.D for m in ms]), TS)


def _lead(k, a, b):
    return tf_q([k, -k * a], [1, -b], TS)


K_STATIC = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.diag([0.8, 0.5]), TS)
K_DYN = _diag(_lead(0.9, 0.5, 0.2), _lead(0.6, 0.3, -0.1))
K_INT = _diag(tf_q([0.7, -0.5], [1, -1.0]), _lead(0.6, 0.3, -0.1))     # integrator: unstable C
CONTROLLERS = {"static": (K_STATIC, 1), "dynamic": (K_DYN, 2), "integrating": (K_INT, 2)}
EXCITATIONS = {"r1": (True, False), "r2": (False, True), "r1+r2": (True, True)}


def loop_data(plant, K, r1=True, r2=False, N=1500, seed=0, noise=None):
    rng = np.random.default_rng(seed)
    p, m = plant.noutputs, plant.ninputs
    R1 = rng.standard_normal((N, m)) if r1 else np.zeros((N, m))
    R2 = rng.standard_normal((N, p)) if r2 else np.zeros((N, p))
    V = np.zeros((N, p)) if noise is None else noise(rng, N, p)
    yu = lsim(loop_ss(plant, K, with_noise=True), np.hstack([R2, R1, V]))
    return TimeData(yu[:, p:], yu[:, :p], r1=R1 if r1 else None, r2=R2 if r2 else None, Ts=TS)


def rel_err(G, plant=P):
    ref = freqresp(plant, W)
    return float(np.abs(freqresp(G, W) - ref).max() / np.abs(ref).max())


def _assert_minimal_plant(est, K, plant=P):
    G = est.model
    assert isinstance(G, control.StateSpace)
    assert (G.noutputs, G.ninputs) == (plant.noutputs, plant.ninputs)
    assert G.nstates == plant.nstates                      # minimal
    assert est.details["stabilized"] is True
    assert np.abs(poles(loop_ss(G, K))).max() < 1


# ============================================================================================
# exact recovery on noise-free data
# ============================================================================================
@pytest.mark.parametrize("ctrl", CONTROLLERS)
@pytest.mark.parametrize("exc", EXCITATIONS)
@pytest.mark.parametrize("obj", cl.OBJECTS)
def test_indirect_exact_each_admissible_object(ctrl, exc, obj):
    K, n = CONTROLLERS[ctrl]
    d = loop_data(P, K, *EXCITATIONS[exc])
    adm = cl.admissible_objects(2, 2, d.r1 is not None, d.r2 is not None)
    if obj not in adm:
        with pytest.raises(DataError, match="r1 also excites|no r2"):
            cl.indirect(d, K, ARX(n, n, 1), object=obj)
        return
    nk = 0 if obj in ("S", "CS") else 1
    est = cl.indirect(d, K, ARX(n, n + 1 - nk, nk), object=obj)
    assert rel_err(est.model) < 1e-8
    _assert_minimal_plant(est, K)
    assert est.details["object_name"] == obj
    # [DY] Cor. 4.2: guarantee for GS with a stable C, for Q with a stably invertible C
    if obj == "GS":
        assert est.details["stabilized_guaranteed"] == (ctrl != "integrating")
    if obj == "CS":
        assert est.details["stabilized_guaranteed"] is True          # all three C^-1 are stable here


def test_indirect_default_object():
    d1 = loop_data(P, K_STATIC, True, False)
    assert cl.indirect(d1, K_STATIC, ARX(1, 1, 1)).details["object_name"] == "GS"
    d2 = loop_data(P, K_STATIC, False, True)
    assert cl.indirect(d2, K_STATIC, ARX(1, 1, 1)).details["object_name"] == "T"


@pytest.mark.parametrize("ctrl", CONTROLLERS)
@pytest.mark.parametrize("exc", EXCITATIONS)
def test_two_stage_exact(ctrl, exc):
    K, n = CONTROLLERS[ctrl]
    d = loop_data(P, K, *EXCITATIONS[exc])
    est = cl.two_stage(d, ARX(1, 1, 1), sensitivity=ARX(n, n + 1, 0))
    assert rel_err(est.model) < 1e-8
    assert est.model.nstates == 2
    assert "stabilized" not in est.details                     # no controller given
    assert cl.two_stage(d, ARX(1, 1, 1), sensitivity=ARX(n, n + 1, 0), controller=K).details["stabilized"]
    assert est.details["sensitivity"].model.ninputs == (2 if exc != "r1+r2" else 4)


@pytest.mark.parametrize("ctrl", CONTROLLERS)
@pytest.mark.parametrize("exc", EXCITATIONS)
def test_dual_youla_exact(ctrl, exc):
    K, n = CONTROLLERS[ctrl]
    d = loop_data(P, K, *EXCITATIONS[exc])
    na = 3 if ctrl == "integrating" else n      # R_0 has the auxiliary's states too for unstable C
    est = cl.dual_youla(d, K, ARX(na, na, 1))
    assert rel_err(est.model) < 1e-8
    _assert_minimal_plant(est, K)
    assert est.details["stabilized_guaranteed"] is True
    Gx = est.details["auxiliary"]
    assert Gx.nstates == (0 if ctrl != "integrating" else 2)
    assert is_stable(loop_ss(Gx, K))


@pytest.mark.parametrize("ctrl", CONTROLLERS)
@pytest.mark.parametrize("exc", EXCITATIONS)
def test_coprime_exact(ctrl, exc):
    K, _ = CONTROLLERS[ctrl]
    d = loop_data(P, K, *EXCITATIONS[exc])
    na = {"static": 2, "dynamic": 4, "integrating": 6}[ctrl]   # all object poles in each row
    est = cl.coprime(d, K, ARX(na, na + 1, 0))
    assert rel_err(est.model) < 1e-8
    _assert_minimal_plant(est, K)


def test_spectral_mimo_consistent():
    d = loop_data(P, K_DYN, True, False, N=40000, seed=3)
    est = cl.spectral(d, lag=200, n_freq=32)
    H = est.model.frdata
    ref = freqresp(P, est.model.omega)
    assert H.shape == (2, 2, 32)
    # Blackman-Tukey with a finite window: small bias, no exact recovery
    assert np.abs(H - ref).max() / np.abs(ref).max() < 0.05
    with pytest.raises(DataError, match="reference channel"):      # 1 reference channel, m = 2
        cl.spectral(TimeData(d.u, d.y[:, :1], r2=d.y[:, :1]))


# ============================================================================================
# coprime factors and the auxiliary model
# ============================================================================================
@pytest.mark.parametrize("sys", [P, K_DYN, K_INT, K_STATIC])
def test_normalized_factors(sys):
    N, M = cl.normalized_rcf(sys)
    Mt, Nt = cl.normalized_lcf(sys)
    for F in (N, M, Mt, Nt):
        assert is_stable(F)
    Nw, Mw, Mtw, Ntw, Gw = (freqresp(F, W) for F in (N, M, Mt, Nt, sys))
    I_r = np.einsum("ijk,ilk->jlk", Nw.conj(), Nw) + np.einsum("ijk,ilk->jlk", Mw.conj(), Mw)
    I_l = np.einsum("ijk,ljk->ilk", Ntw, Ntw.conj()) + np.einsum("ijk,ljk->ilk", Mtw, Mtw.conj())
    assert np.allclose(I_r, np.eye(sys.ninputs)[:, :, None], atol=1e-10)
    assert np.allclose(I_l, np.eye(sys.noutputs)[:, :, None], atol=1e-10)
    for k in range(W.size):
        assert np.allclose(Nw[:, :, k] @ np.linalg.inv(Mw[:, :, k]), Gw[:, :, k], atol=1e-10)
        assert np.allclose(np.linalg.solve(Mtw[:, :, k], Ntw[:, :, k]), Gw[:, :, k], atol=1e-10)


def test_stabilized_auxiliary():
    assert cl.stabilized_auxiliary(K_DYN).nstates == 0
    Gx = cl.stabilized_auxiliary(K_INT)
    assert is_stable(loop_ss(Gx, K_INT))
    with pytest.raises(DataError, match="stable controller"):
        cl.dual_youla(loop_data(P, K_INT), K_INT, ARX(3, 3, 1), auxiliary="zero")
    bad = control.ss([[1.5, 0], [0, 0.2]], np.eye(2), np.eye(2), np.zeros((2, 2)), TS)
    with pytest.raises(DataError, match="not stabilised"):
        cl.dual_youla(loop_data(P, K_STATIC), K_STATIC, ARX(1, 1, 1), auxiliary=10 * bad)


# ============================================================================================
# [DY] Prop. 5.1: every stable R gives a plant stabilised by C; the indirect GS route does not
# ============================================================================================
def _random_stable(rng, n, p, m):
    A = rng.standard_normal((n, n))
    A *= rng.uniform(0.3, 0.95) / max(np.abs(np.linalg.eigvals(A)).max(), 1e-12)
    return control.ss(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)),
                      rng.standard_normal((p, m)) * rng.integers(0, 2), TS)


@pytest.mark.parametrize("K", [K_INT, K_DYN], ids=["unstable C", "stable C"])
def test_dual_youla_every_stable_R_is_stabilised(K):
    rng = np.random.default_rng(11)
    radii, unstable_plants = [], 0
    for _ in range(100):
        R = _random_stable(rng, int(rng.integers(1, 4)), 2, 2)
        G, _, _ = cl.dual_youla_plant(R, K, tol=1e-12)
        radii.append(np.abs(poles(loop_ss(G, K))).max())
        unstable_plants += not is_stable(G)
    assert max(radii) < 1.0
    assert unstable_plants >= 10          # the set covers unstable plants too
    # the check can fail: the indirect reconstruction from the same stable objects with the
    # unstable C is not always stabilised ([DY] Cor. 4.3 needs an extra condition)
    if K is K_INT:
        bad = 0
        rng = np.random.default_rng(11)
        for _ in range(100):
            R = _random_stable(rng, int(rng.integers(1, 4)), 2, 2)
            try:
                G, _, _ = cl.indirect_plant(R, K, tol=1e-12)
            except DataError:
                continue
            bad += np.abs(poles(loop_ss(G, K))).max() >= 1.0
        assert bad > 0


# ============================================================================================
# [DY] Prop. 3.1 conditions: 3x2 and 2x3 plants
# ============================================================================================
P32 = control.ss(np.diag([1.1, 0.5, -0.4]), [[1.0, 0.0], [0.3, 1.0], [0.0, 0.5]], np.eye(3),
                 np.zeros((3, 2)), TS)                       # p = 3 outputs, m = 2 inputs
K23 = control.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((2, 0)), [[0.6, 0.0, 0.1], [0.0, 0.5, 0.2]], TS)
P23 = control.ss(np.diag([1.1, 0.5, -0.4]), [[1.0, 0.0, 0.2], [0.3, 1.0, 0.0], [0.0, 0.5, 1.0]],
                 [[1.0, 0.0, 0.5], [0.0, 1.0, 0.3]], np.zeros((2, 3)), TS)   # p = 2, m = 3
K32 = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((3, 0)), [[1.1, -0.55], [0.0, 0.3], [0.65, -1.05]], TS)


class HoKalman:
    """A MIMO state-space structure for noise-free tests: long FIR, then the Ho-Kalman
    realisation of order ``n``. Shows that any object with ``.fit(x, z, Ts)`` returning a p x m
    StateSpace is accepted (the 3x3 S object of a 2x3 plant has rank-2 dynamics, which no
    uniform-degree left-MFD ARX parametrises uniquely)."""

    def __init__(self, n, L=40):
        self.n, self.L = n, L

    def settings(self):
        return {"structure": "HoKalman", "n": self.n, "L": self.L}

    def fit(self, x, z, Ts=1.0):
        from engines.estimate import Estimate
        est = FIR(self.L, 0).fit(x, z, Ts=Ts)
        Bm = est.details["B"]                                   # (p, m, L): h_0 .. h_{L-1}
        p, m, r = Bm.shape[0], Bm.shape[1], (self.L - 1) // 2
        H = np.block([[Bm[:, :, i + j + 1] for j in range(r)] for i in range(r)])
        U, sv, Vt = np.linalg.svd(H)
        n = self.n
        O = U[:, :n] * np.sqrt(sv[:n])
        Ct = (np.sqrt(sv[:n])[:, None] * Vt[:n])
        A = np.linalg.pinv(O[:-p]) @ O[p:]
        model = control.ss(A, Ct[:, :m], O[:p], Bm[:, :, 0], Ts)
        return Estimate(model=model, method="HoKalman", settings=self.settings(), parameters=est.parameters,
                        covariance=est.covariance, loss=est.loss, fit=est.fit)


def test_loops_of_the_nonsquare_plants_are_stable():
    assert is_stable(loop_ss(P32, K23)) and is_stable(loop_ss(P23, K32))


def test_T_object_on_3x2_plant_exact_and_S_refused():
    d = loop_data(P32, K23, False, True)
    est = cl.indirect(d, K23, ARX(1, 1, 1), object="T")
    assert rel_err(est.model, P32) < 1e-8 and est.model.nstates == 3
    with pytest.raises(DataError, match=r"object='S'.*needs p <= m.*p = 3 > m = 2.*Admissible.*'GS', 'T'"):
        cl.indirect(d, K23, ARX(1, 2, 0), object="S")
    with pytest.raises(DataError, match=r"object='CS'.*square loop, p = m, here p = 3, m = 2"):
        cl.indirect(d, K23, ARX(1, 2, 0), object="CS")


def test_S_object_on_2x3_plant_exact_and_T_refused():
    d = loop_data(P23, K32, True, False)
    est = cl.indirect(d, K32, HoKalman(3), object="S")
    assert rel_err(est.model, P23) < 1e-8 and est.model.nstates == 3
    d2 = loop_data(P23, K32, False, True)
    with pytest.raises(DataError, match=r"object='T'.*needs p >= m.*p = 2 < m = 3.*Admissible.*'GS', 'S'"):
        cl.indirect(d2, K32, ARX(1, 1, 1), object="T")
    with pytest.raises(DataError, match=r"object='CS'.*p = m"):
        cl.indirect(d2, K32, ARX(1, 1, 1), object="CS")


def test_inverse_conditions_of_the_controller():
    d = loop_data(P, K_DYN, False, True)
    strictly_proper = _diag(tf_q([0, 0.5], [1, -0.2]), tf_q([0, 0.4], [1, 0.1]))
    for obj, what in (("T", "right inverse"), ("CS", "not invertible"), ("S", "left inverse")):
        with pytest.raises(DataError, match=what):
            cl.indirect(d, strictly_proper, ARX(2, 2, 1), object=obj)
    singular = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), [[1.0, 1.0], [1.0, 1.0]], TS)
    with pytest.raises(DataError, match="not invertible"):
        cl.indirect(d, singular, ARX(1, 1, 1), object="CS")
    with pytest.raises(DataError, match="r2 -> u transfer, but r1 also"):
        cl.indirect(loop_data(P, K_DYN, True, True), K_DYN, ARX(2, 3, 0), object="CS")
    with pytest.raises(DataError, match="driven by r2 and the data have no r2"):
        cl.indirect(loop_data(P, K_DYN, True, False), K_DYN, ARX(2, 2, 1), object="T")
    with pytest.raises(DataError, match="object"):
        cl.indirect(d, K_DYN, ARX(2, 2, 1), object="Q")


def test_siso_objects_all_work():
    G = tf_q([0, 0.5, 0.3], [1, -1.2, 0.5])
    C = tf_q([0.3, -0.2], [1, -0.5])
    N = 600
    r2 = np.random.default_rng(2).standard_normal(N)
    yu = lsim(loop_ss(G, C), np.column_stack([r2, 0 * r2]))
    d = TimeData(yu[:, 1], yu[:, 0], r2=r2)
    for obj, st in (("T", ARX(3, 3, 1)), ("CS", ARX(3, 4, 0)), ("S", ARX(3, 4, 0)), ("GS", ARX(3, 3, 1))):
        est = cl.indirect(d, C, st, object=obj)
        assert isinstance(est.model, control.TransferFunction)
        assert np.abs(freqresp(est.model, W) - freqresp(G, W)).max() < 1e-8, obj


def test_mimo_refusals():
    d = loop_data(P, K_STATIC)
    from engines.estimate import OE
    with pytest.raises(DataError, match="single-input single-output"):
        cl.indirect(d, K_STATIC, OE(1, 1, 1))
    with pytest.raises(DataError, match="controller must have 2 outputs"):
        cl.indirect(d, K23, ARX(1, 1, 1))
    with pytest.raises(DataError, match="factors='normalized'"):
        cl.dual_youla(d, K_STATIC, ARX(1, 1, 1), factors="polynomial")


def test_two_stage_unstable_sensitivity_message():
    assert "pole at |z| = 1 (on the" in cm.sensitivity_unstable_message("OE", 1.0)
    msg = cm.sensitivity_unstable_message("ARX", 1.3)
    assert "outside the unit circle" in msg and "FIR" in msg and "ARX denominator order" in msg


# ============================================================================================
# Monte-Carlo with coloured noise: closed-loop methods consistent, direct ARX biased
# ============================================================================================
def _coloured(rng, N, p):
    from scipy.signal import lfilter
    return 0.5 * lfilter([1.0], [1.0, -0.9], rng.standard_normal((N, p)), axis=0)


WM = np.array([0.1, 0.5, 1.0, 2.0])


def _err_vec(G):
    E = freqresp(G, WM) - freqresp(P, WM)
    return np.concatenate([E.real.ravel(), E.imag.ravel()])


def test_monte_carlo_consistent_vs_direct_biased():      # ~3 s: not marked slow
    seeds = range(8)
    methods = {   # FIR objects: no noise model to get wrong (the closed-loop poles are fast)
        "indirect": lambda d, di: cl.indirect(d, K_STATIC, FIR(25, 1)).model,
        "dual_youla": lambda d, di: cl.dual_youla(d, K_STATIC, FIR(25, 1)).model,
        "coprime": lambda d, di: cl.coprime(d, K_STATIC, FIR(25, 0)).model,
        "dual_youla unstable C": lambda d, di: cl.dual_youla(di, K_INT, FIR(70, 1)).model,
        "direct ARX": lambda d, di: ARX(1, 1, 1).fit(d.u, d.y).model,
    }
    errs = {k: [] for k in methods}
    for s in seeds:
        d = loop_data(P, K_STATIC, True, False, N=20000, seed=100 + s, noise=_coloured)
        di = loop_data(P, K_INT, True, False, N=20000, seed=200 + s, noise=_coloured)
        for k, f in methods.items():
            errs[k].append(_err_vec(f(d, di)))
    t2 = {}
    for k, e in errs.items():
        e = np.array(e)
        se = e.std(axis=0, ddof=1) / np.sqrt(e.shape[0])
        t2[k] = float(np.mean((e.mean(axis=0) / se) ** 2))   # ~ (n-1)/(n-3) = 1.4 if unbiased
    for k in ("indirect", "dual_youla", "coprime", "dual_youla unstable C"):
        assert t2[k] < 4.0, t2
    assert t2["direct ARX"] > 50.0, t2


# ============================================================================================
# multivariable evaluation (engines.evaluate)
# ============================================================================================
def test_loop_magnitudes_and_poles_and_steps():
    from engines import evaluate as ev
    lm = ev.loop_magnitudes(P, K_INT, omega=W)
    tr = ev.four_transfers(P, K_INT)
    assert lm.magnitude.shape == (4, 4, W.size)
    assert np.allclose(lm.magnitude[:2, 2:], np.abs(freqresp(tr["GS"], W)))
    assert np.allclose(lm.magnitude[2:, :2], np.abs(freqresp(tr["CS"], W)))
    S = freqresp(tr["S"], W)
    assert np.allclose(lm.singular_values["S"], np.linalg.svd(np.moveaxis(S, 2, 0), compute_uv=False))
    assert lm.row_names == ["y1", "y2", "u1", "u2"] and lm.col_names[2:] == ["r1_1", "r1_2"]
    cp = ev.closed_loop_poles(P, K_INT)
    assert cp.size == 4 and np.allclose(np.sort_complex(cp), np.sort_complex(poles(loop_ss(P, K_INT))))
    st = ev.step_responses(P, K_DYN, n=400)
    assert st.GS.shape == (400, 2, 2)
    # final values = DC gains of the blocks
    dc = freqresp(tr["T"], [0.0])[:, :, 0].real
    assert np.allclose(ev.step_responses(P, K_DYN, n=400).T[-1], np.real(freqresp(ev.four_transfers(P, K_DYN)["T"], [0.0])[:, :, 0]), atol=1e-6)
    assert np.all(np.isfinite(dc))


def test_correlation_matrix_flags_a_wrong_model():
    from engines import evaluate as ev
    d = loop_data(P, K_INT, True, True, N=6000, seed=4, noise=_coloured)
    good = ev.correlation_matrix(P, K_INT, d, maxlag=20)
    assert good.R.shape == (41, 4, 2) and good.reference == "Du r"
    wrong = control.ss(P.A, P.B * np.array([[1.0, 1.5]]), P.C, P.D, TS)  # second input gain off
    bad = ev.correlation_matrix(wrong, K_INT, d, maxlag=20)
    assert bad.outside.max() >= 0.4 and good.outside.max() <= 0.05
    assert np.argmax(bad.outside.max(axis=0)) == 1      # the reference channel of that input


def test_mimo_demo_experiment():
    from engines import scenarios
    d, info = scenarios.mimo_experiment(seed=1, N=3000, noise_std=0.0)
    P0, C0 = info["plant"], info["controller"]
    assert d.nu == d.ny == 2 and d.r1.shape == d.r2.shape == (3000, 2)
    assert np.abs(np.linalg.eigvals(P0.A)).max() > 1 and not is_stable(C0)      # unstable plant and C
    assert is_stable(loop_ss(P0, C0))
    # noise-free: the dual-Youla method returns the plant (the default auxiliary handles the integrators)
    est = cl.dual_youla(d, C0, ARX(3, 3, 1))
    assert rel_err(est.model, P0) < 1e-8 and est.model.nstates == 2
    dn, _ = scenarios.mimo_experiment(seed=1, N=3000)
    assert np.std(dn.y - d.y) > 0.01                                             # the noise is there


def test_schur_simulation_matches_the_recursion():
    rng = np.random.default_rng(0)
    for n in (1, 3, 8, 20):
        A = rng.standard_normal((n, n))
        A *= 0.95 / np.abs(np.linalg.eigvals(A)).max()
        S = control.ss(A, rng.standard_normal((n, 2)), rng.standard_normal((3, n)), rng.standard_normal((3, 2)), TS)
        U = rng.standard_normal((300, 2))
        x, Y = np.zeros(n), []
        for t in range(300):
            Y.append(S.C @ x + S.D @ U[t])
            x = S.A @ x + S.B @ U[t]
        assert np.abs(cm.simulate(S, U) - np.array(Y)).max() < 1e-10
    # repeated eigenvalues (two identical integrating channels): where a modal basis is singular
    K2 = control.ss(np.eye(2), np.eye(2), np.diag([0.2, 0.2]), np.diag([0.7, 0.5]), TS)
    Li = cm._factors(cm.MCtrl(K2, cm.MSig(loop_data(P, K2))), cl.stabilized_auxiliary(K2))["Lambda_inv"]
    U = rng.standard_normal((200, 2))
    x, Y = np.zeros(Li.nstates), []
    for t in range(200):
        Y.append(Li.C @ x + Li.D @ U[t])
        x = Li.A @ x + Li.B @ U[t]
    assert np.abs(cm.simulate(Li, U) - np.array(Y)).max() < 1e-10
    assert np.array_equal(cm.simulate(Li, U.tolist()), cm.simulate(Li, U))  # a list is an input too


def test_fit_rows_stacks_the_rows_and_drops_a_missing_covariance():
    """One ARX per output channel, stacked: the covariance is block-diagonal (floats); a row
    without covariance leaves the stack without one (it was an object array holding None)."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(3)
    x = rng.standard_normal((600, 1))
    z = np.column_stack([lfilter([0.0, 1.0], [1.0, -0.5], x[:, 0]), lfilter([0.0, 0.4], [1.0, 0.3], x[:, 0])])
    z += 0.01 * rng.standard_normal(z.shape)
    est, G = cm.fit_rows(ARX(1, 1, 1), x, z, TS, "test")
    rows = est.details["rows"]
    assert (G.noutputs, G.ninputs) == (2, 1) and est.covariance.dtype == float
    assert np.array_equal(est.covariance, block_diag(*[e.covariance for e in rows]))
    assert est.loss == pytest.approx(np.mean([e.loss for e in rows]))

    calls = {"n": 0}

    class SecondRowWithout(ARX):
        def fit(self, *args, **kw):
            e = super().fit(*args, **kw)
            calls["n"] += 1
            if calls["n"] == 2:
                e.covariance = None
            return e

    est2, _ = cm.fit_rows(SecondRowWithout(1, 1, 1), x, z, TS, "test")
    assert est2.covariance is None and est2.parameters.size == est.parameters.size


def test_construct_signals_are_those_of_the_methods():
    d = loop_data(P, K_INT, True, True)
    for method, kw, st in (("indirect", {"object": "S"}, ARX(2, 3, 0)), ("dual_youla", {}, ARX(3, 3, 1)),
                           ("coprime", {}, ARX(6, 7, 0))):
        sig = cl.construct_signals(d, K_INT, method, **kw)
        est = getattr(cl, method)(d, K_INT, st, **kw)
        assert np.array_equal(sig["x"], est.details["x"]) and np.array_equal(sig["z"], est.details["z"])
    s2 = cl.construct_signals(d, None, "two_stage")
    assert s2["x"].shape == (d.N, 4) and s2["x_name"] == "(r1, r2)"
    with pytest.raises(DataError, match="needs the controller"):
        cl.construct_signals(d, None, "dual_youla")


# ============================================================================================
# the session and the model board
# ============================================================================================
def test_session_mimo_closid_objects_rollback_and_icons(tmp_path):
    from boards import icons
    from boards.demo import build_demo
    from boards.session import Session
    s = build_demo()
    d, c = s.data.by_name("MIMO loop"), s.controllers.by_name("MIMO PI controller")
    it = s.identify_closid("indirect", data_id=d.id, controller_id=c.id, structure=ARX(2, 3, 0), object="S")
    assert it.estimate.details["object_name"] == "S" and (it.model.noutputs, it.model.ninputs) == (2, 2)
    assert "object" in s.log[-1] and "'S'" in s.log[-1]
    n_models, n_log = len(s.models.items), len(s.log)
    with pytest.raises(DataError, match="r1 also excites"):       # both references: T is refused
        s.identify_closid("indirect", data_id=d.id, controller_id=c.id, structure=ARX(2, 2, 1), object="T")
    assert len(s.models.items) == n_models and len(s.log) == n_log   # rolled back
    dy = s.identify_closid("dual_youla", data_id=d.id, controller_id=c.id, structure=ARX(3, 3, 1))
    assert dy.estimate.details["stabilized"]
    # thumbnails: a 2 x 2 matrix of curves, different from the SISO single curve
    rgb = dy.icon_rgb()
    assert rgb.shape == (icons.ICON_H, icons.ICON_W, 3)
    w = np.logspace(-2, 1, 50)
    H = freqresp(dy.model, w)
    assert np.array_equal(icons.draw_model_icon(w, H[:1, :1], "#123456"), icons.draw_curve(w, H[0, 0], "#123456"))
    assert not np.array_equal(icons.draw_curve_matrix(w, H, "#123456"), icons.draw_curve(w, H[0, 0], "#123456"))
    path = tmp_path / "s.idb"
    s.save(path)
    s2 = Session.load(path)
    m2 = s2.models.by_name(dy.name)
    assert m2.model.nstates == dy.model.nstates
    assert np.allclose(freqresp(m2.model, w), H)


# ============================================================================================
# the desk: CLOSID panel with MIMO data and the MIMO evaluation views (no browser)
# ============================================================================================
@pytest.fixture
def mimo_ui():
    from unittest.mock import MagicMock

    from app.client import ClientUI
    from boards.session import Session
    from tests.test_app import FakeGui
    client = MagicMock()
    client.client_id = 7
    client.gui = FakeGui()
    ui = ClientUI(client, Session.demo())
    yield ui
    ui.close()


def test_closid_panel_mimo_object_signals_and_views(mimo_ui):
    import plotly.graph_objects as go

    import figures as views
    from app.panel_base import _choice_label
    s = mimo_ui.session
    d, c = s.data.by_name("MIMO loop"), s.controllers.by_name("MIMO PI controller")
    p = mimo_ui.open_tool("closid")
    assert not p.mimo_object.visible                     # SISO working data: no object chooser
    p.data.value, p.controller.value = _choice_label(d), _choice_label(c)
    p._visibility()
    assert p.mimo_object.visible
    p.mimo_object.value = "S (r1 → u)"
    p.orders["na"].value, p.orders["nb"].value, p.orders["nk"].value = 2, 3, 0
    assert p.options()["object"] == "S"
    p._construct()
    fig = p.plots["signals"].figure
    assert isinstance(fig, go.Figure) and len(fig.data) == 4          # x1, x2, z1, z2: one row each
    item = mimo_ui.actions.closid(p._method(), data_id=d.id, controller_id=c.id, **p.options())
    p._show_result(item)
    assert item.estimate.details["object_name"] == "S" and item.model.noutputs == 2
    p.method.value = "two-stage"
    p._visibility()
    assert not p.mimo_object.visible
    # the evaluation views of the closed loop for a MIMO model (dual-Youla: stabilised by C)
    dy = mimo_ui.actions.closid("dual_youla", data_id=d.id, controller_id=c.id, structure=ARX(3, 3, 1))
    cur = [(dy.name, dy.color, dy.model)]
    for k, n_traces in (("cl_transfers", 16), ("cl_poles", 2), ("steps", 16), ("corr", 16), ("io_sim", 8)):
        fig = views.view(k, cur, c, d)
        assert len(fig.data) == n_traces, k
    with pytest.raises(DataError):
        views.closed_loop_transfers(cur, s.controllers.by_name("PI controller").lti)   # SISO controller


# ============================================================================================
# with the MIMO state-space structure (N4SID of the model-selection issue)
# ============================================================================================
@pytest.mark.parametrize("method", ["indirect S", "indirect GS", "dual_youla", "coprime", "two_stage"])
def test_methods_with_n4sid_exact(method):
    from engines.estimate import N4SID
    d = loop_data(P, K_INT, True, False, N=2000)
    if method == "indirect GS":
        est = cl.indirect(d, K_INT, N4SID(4), object="GS")
    elif method == "indirect S":
        est = cl.indirect(d, K_INT, N4SID(4, feedthrough=True), object="S")
    elif method == "dual_youla":
        est = cl.dual_youla(d, K_INT, N4SID(6))
    elif method == "coprime":
        est = cl.coprime(d, K_INT, N4SID(6, feedthrough=True))    # one stacked (y, u) model
    else:
        # stage 2 stays ARX: a subspace fit simulates the unstable plant from x0 ([CL]'s caveat)
        est = cl.two_stage(d, ARX(1, 1, 1), sensitivity=N4SID(4, feedthrough=True))
    assert rel_err(est.model) < 1e-8
    assert est.model.nstates == 2


def _demo_rel_err(G):
    from engines.scenarios import mimo_plant
    return rel_err(G, mimo_plant())


@pytest.mark.parametrize("noise, tol", [(0.0, 1e-10), (0.01, 1e-2)])
def test_coprime_n4sid_without_feedthrough_turns_it_on(noise, tol):
    """Issue 27 item 3: the factor D (x -> u) has a feedthrough by construction, so an N4SID
    without one used to be refused ("singular feedthrough"); the factors are now fitted with it
    on. Measured (seeds 0-2, N = 1000/2000): noise-free <= 2.1e-13, noise 0.01 <= 4.1e-3."""
    from engines.estimate import N4SID
    from engines.scenarios import mimo_controller, mimo_experiment
    d, _ = mimo_experiment(seed=1, N=1500, noise_std=noise)
    # object x -> (y, u): plant 2 + controller 2 + deadbeat auxiliary 2 states
    est = cl.coprime(d, mimo_controller(), N4SID(6))
    assert _demo_rel_err(est.model) < tol
    assert est.settings["structure"]["feedthrough"] is False          # the user's choice, as given
    assert est.details["object_estimate"].settings["feedthrough"] is True
    assert est.details["factor_feedthrough"].startswith("turned on")
    assert est.settings["factor_feedthrough"] == est.details["factor_feedthrough"]
    if noise == 0.0:
        assert est.model.nstates == 2


@pytest.mark.parametrize("structure, option", [(ARX(4, 4, 1), "nk=0"), (FIR(20, 1), "nk=0")])
def test_coprime_structure_without_feedthrough_names_the_option(structure, option):
    from engines.scenarios import mimo_controller, mimo_experiment
    d, _ = mimo_experiment(seed=0, N=800, noise_std=0.0)
    with pytest.raises(DataError, match=r"factor D \(x -> u\) needs a direct term: choose " + option):
        cl.coprime(d, mimo_controller(), structure)


def test_two_stage_fir_sensitivity_input_is_the_simulated_one():
    d = loop_data(P, K_DYN, True, True, N=1200)
    est = cl.two_stage(d, ARX(1, 1, 1), sensitivity=FIR(30, 0))
    S = est.details["sensitivity"].model
    assert np.allclose(est.details["x"], cm.simulate(S, est.details["r"]), atol=1e-10)
    assert rel_err(est.model) < 1e-3          # FIR truncation only (closed-loop poles |z| < 0.73)


def test_spectral_mimo_periodic_refuses_a_single_periodic_experiment():
    # one periodic experiment excites one input direction per DFT line: Phi_ux has rank 1 < m
    N, Pd = 2048, 256
    base = np.random.default_rng(5).standard_normal((Pd, 2))
    r1 = np.tile(base, (N // Pd, 1))
    yu = lsim(loop_ss(P, K_DYN), np.hstack([np.zeros((N, 2)), r1]))
    d = TimeData(yu[:, 2:], yu[:, :2], r1=r1)
    with pytest.raises(DataError, match="not excited in all m directions"):
        cl.spectral(d, period=Pd)


def test_transfer_function_matrix_controllers_are_converted():
    K_tf_static = control.tf([[[0.8], [0.0]], [[0.0], [0.5]]], [[[1], [1]], [[1], [1]]], TS)
    K_tf_dyn = control.tf([[[0.9, -0.45], [0.0]], [[0.0], [0.6, -0.18]]], [[[1, -0.2], [1]], [[1], [1, 0.1]]], TS)
    est = cl.indirect(loop_data(P, K_STATIC), K_tf_static, ARX(1, 1, 1))
    assert rel_err(est.model) < 1e-8
    est = cl.dual_youla(loop_data(P, K_DYN), K_tf_dyn, ARX(2, 2, 1))       # K_tf_dyn is K_DYN
    assert rel_err(est.model) < 1e-8


def test_cor_4_2_stable_objects_with_stable_C_or_stable_C_inverse():
    """[DY] Cor. 4.2: stable C -> every stable GS gives a plant stabilised by C; m = p with C^-1
    stable -> every stable Q (CS) does; the guarantee flag says so."""
    rng = np.random.default_rng(3)
    Cinv_stable = K_DYN                                # zeros 0.5 and 0.3: C^-1 stable
    for _ in range(50):
        R = _random_stable(rng, int(rng.integers(1, 4)), 2, 2)
        G, _, _ = cl.indirect_plant(R, K_DYN, tol=1e-12, object="GS")
        assert np.abs(poles(loop_ss(G, K_DYN))).max() < 1
        R2 = control.ss(R.A, R.B, R.C, np.eye(2) + 0.1 * rng.standard_normal((2, 2)), TS)   # Q(inf) invertible
        G2, _, _ = cl.indirect_plant(R2, Cinv_stable, tol=1e-12, object="CS")
        assert np.abs(poles(loop_ss(G2, Cinv_stable))).max() < 1


def test_user_auxiliary_model():
    d = loop_data(P, K_INT, True, False)
    Gx = control.ss(P.A * 0.9, P.B, P.C, P.D, TS)      # a rough model of the plant, stabilised by C
    assert is_stable(loop_ss(Gx, K_INT))
    est = cl.dual_youla(d, K_INT, ARX(3, 3, 1), auxiliary=Gx)      # R_0: n_P + n_C + n_x = 6 states
    assert rel_err(est.model) < 1e-8 and est.details["auxiliary"].nstates == 2


def test_siso_indirect_reports_the_cor_4_2_guarantee():
    G = tf_q([0, 0.5, 0.3], [1, -1.2, 0.5])
    r1 = np.random.default_rng(4).standard_normal(500)
    for C, expected in ((tf_q([0.3, -0.2], [1, -0.5]), True), (tf_q([0.3, -0.2], [1, -1.0]), False)):
        yu = lsim(loop_ss(G, C), np.column_stack([0 * r1, r1]))
        est = cl.indirect(TimeData(yu[:, 1], yu[:, 0], r1=r1), C, ARX(3, 3, 1))
        assert est.details["stabilized"] and est.details["stabilized_guaranteed"] is expected


def test_object_S_with_a_delay_hints_nk_0():
    """Issue 30 item 8: the object S (r1 -> u) responds to r1 at once; fitted with the default nk = 1
    its feedthrough is singular and the message says to choose nk = 0."""
    K, n = CONTROLLERS["static"]
    d = loop_data(P, K, True, False)
    with pytest.raises(DataError, match=r"singular direct feedthrough.*The object S \(r -> u\) needs a direct "
                                        r"term: choose nk=0 for the structure ARX \(got nk=1\)"):
        cl.indirect(d, K, ARX(n, n), object="S")
