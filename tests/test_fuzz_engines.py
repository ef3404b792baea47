"""Fuzzing of every public engine entry point (issue 9, reliability).

Each entry point is called with a valid base call in which hypothesis replaces some arguments by
hostile values: wrong types, random shapes and dtypes, NaN/inf, empty and huge arrays, absurd
orders, non-monotone frequencies, wrong sampling times, singular / unstable / MIMO /
continuous-time models. The only allowed failure is ``DataError`` with a message; any other
exception, or a call still running after the hang guard's ``CALL_LIMIT_S``, fails the test and
prints the inputs. Hypothesis runs derandomized (fixed seed) with a bounded number of examples.

"Huge" arrays are zero-stride views (``np.broadcast_to``) whose *declared* size exceeds the
limits of ``engines.checks``; they are refused before any copy is made (checked with an
address-space cap, so that a copy fails fast with MemoryError instead of filling memory). Work
bounds are checked by counting the work done (simulations, SVDs), never by wall time; how long
the refusals take is measured by ``bench/fuzz_timing.py``.
"""
from __future__ import annotations

import inspect
import os

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from engines import closid, correlation, evaluate, freqid, lti, orttool, reduce, robust

from engines.closid import mimo as closid_mimo

from engines.freqid import formats as freqid_io

from engines.freqid import weights as freqid_weights
from engines import estimate, experiment, mimo, optimize, scenarios, simulate
from engines.freqid import uncertainty as freqid_uncertainty
from engines.estimate import select as select
from engines.estimate import subspace as subspace
from engines.estimate import uncertainty as uncertainty
from engines.estimate import validation as validation
from engines.checks import MAX_SAMPLES
from tests.fuzzing import FUZZ, address_space_cap, guard, hang_guard
from engines.data import DataError, FreqData, TimeData




# ============================================================================================
# the guard: DataError with a message, or success, within the time limit
# ============================================================================================




# ============================================================================================
# fixtures: one small closed-loop experiment and a zoo of models (built once, small N)
# ============================================================================================
TS = 1.0
G = lti.tf_q([0, 0.5, 0.2], [1, -1.2, 0.5], TS)            # stable plant, poles 0.6 +- 0.37j
C = lti.tf_q([0.4, -0.1], [1, -0.5], TS)                   # stabilising controller (coprime num/den)
N = 200
R1 = simulate.prbs(N, nbits=7, seed=1)
R2 = simulate.square_wave(N, period=40)
D = simulate.closed_loop(G, C, r1=R1, noise=0.05, seed=2, name="cl")           # r1 only
D12 = simulate.closed_loop(G, C, r1=R1, r2=R2, noise=0.05, seed=3, name="cl12")  # r1 and r2
D_OPEN = simulate.open_loop(G, R1, noise=0.05, seed=4, name="ol")
MAG, MAGINFO = scenarios.maglev_experiment(seed=0, N=300)
MAG_K = MAGINFO["controller"]
TH1 = np.array(scenarios.MAGLEV_THETA)

W = np.logspace(-2, np.log10(np.pi), 40)
FD = FreqData(W, lti.freqresp(G, W)[0, 0], Ts=TS, name="G")
WC = np.logspace(-1, 2, 40)
GC = control.tf([1.0], [1.0, 0.4, 1.0])
FDC = FreqData(WC, lti.freqresp(GC, WC)[0, 0], name="Gc")
G22 = control.ss(np.diag([0.5, -0.3]), np.eye(2), [[1.0, 0.2], [0.0, 1.0]], np.zeros((2, 2)), TS)
FD22 = FreqData(W, lti.freqresp(G22, W), Ts=TS, name="G22")

# hostile but well-formed models
UNSTABLE = lti.tf_q([0, 1.0], [1, -1.5], TS)
INTEGRATOR = lti.tf_q([0, 1.0], [1, -1.0], TS)
STATIC = control.tf([2.0], [1.0], TS)
ZERO = control.tf([0.0], [1.0], TS)
DELAY = lti.tf_q([0, 0, 0, 0, 0, 1.0], [1.0], TS)
HIGH = control.ss(np.diag(np.linspace(-0.9, 0.9, 30)), np.ones((30, 1)), np.ones((1, 30)), 0.0, TS)
WRONG_TS = lti.tf_q([0, 0.5], [1, -0.8], 0.1)
CONT = control.tf([1.0], [1.0, 1.0])
CONT_UNSTABLE = control.tf([1.0], [1.0, -1.0])
IMPROPER = control.tf([1.0, 0.0, 0.0], [1.0, 1.0])
TRUE_DT = control.tf([0.5], [1.0, -0.5], True)
NEAR_CANCEL = control.tf(np.poly([0.5, 0.3]), np.poly([0.5 + 1e-12, 0.9]), TS)
MARGINAL = lti.tf_q([0, 1.0], [1, 0, 1.0], TS)              # poles +-j on the unit circle
FRD = control.frd(lti.freqresp(G, W)[0, 0], W)
# a 2x2 loop (unstable plant, static and integrating controllers) for the multivariable CLOSID paths
P22 = control.ss([[1.2, 0.3], [0.0, 0.6]], [[1.0, 0.2], [0.1, 1.0]], [[1.0, 0.0], [0.3, 1.0]], np.zeros((2, 2)), TS)
K22 = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.diag([0.8, 0.5]), TS)
KI22 = control.ss(np.eye(2), np.eye(2), np.diag([0.2, 0.1]), np.diag([0.7, 0.5]), TS)
_R22 = np.random.default_rng(5).standard_normal((N, 4))
_YU22 = lti.lsim(lti.loop_ss(P22, K22), _R22)
D22 = TimeData(_YU22[:, 2:], _YU22[:, :2] + 0.01 * _R22[:, ::-1][:, :2], r1=_R22[:, 2:], r2=_R22[:, :2], name="2x2 cl")
D22_R2 = TimeData(_YU22[:, 2:], _YU22[:, :2], r2=_R22[:, :2], name="2x2 r2")
MODELS22 = [P22, K22, KI22, G22, control.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((2, 0)), np.ones((2, 3)), TS),
            control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.zeros((2, 2)), TS)]

HUGE = np.broadcast_to(np.float64(0.5), (MAX_SAMPLES * 4 + 1,))          # declared 1.6 GB, 8 bytes real
HUGE2 = np.broadcast_to(np.float64(0.5), (MAX_SAMPLES * 4 + 1, 1))

# generic junk for any argument
JUNK = [
    None, True, False, 0, -1, 1, 3, 10**9, -(10**12), 0.5, -2.5, 1e300, np.nan, np.inf, -np.inf, 1j, "x", "",
    [], [[1.0, 2.0], [3.0]], {"a": 1}, (1, 2), np.array([]), np.zeros((0, 3)), np.full(5, np.nan),
    np.array([1.0, np.inf, 2.0]), np.zeros((2, 3, 4)), np.array(["a", "b"]), np.array([1 + 2j, 3j]),
    np.arange(7, dtype=np.int8), np.ones(3, dtype=bool), np.array([object(), 1], dtype=object), object(),
    np.float32(np.nan), np.int64(2), HUGE,
]
FLAG_JUNK = [None, 0, 1, 2, -1, 0.5, np.nan, "x", "", np.bool_(True)]
NAME_JUNK = [None, 3, "", "x" * 1000, "ü"]
ORDERS = [-1, 0, 1, 2, 3, 7, 60, 499, 501, 10**7, 2.0, 2.5, np.nan, "2", None, np.int32(2), True]
MODELS = [G, C, UNSTABLE, INTEGRATOR, STATIC, ZERO, DELAY, HIGH, WRONG_TS, CONT, CONT_UNSTABLE, IMPROPER, TRUE_DT,
          NEAR_CANCEL, MARGINAL, FRD, G22, "G", None, 1.0]
SIGNALS = [R1, R1[:2], R1[:3], np.zeros(N), np.ones(N) * 1e300, np.full(N, 1e-300), np.c_[R1, R1], R1[::-1].copy(),
           np.zeros((N, 0)), R1[:, None], np.arange(N, dtype=np.int64), R1.astype(np.float32), HUGE, HUGE2]


def _td(u, y, **kw):
    return TimeData(u, y, **kw)


TIMEDATA = [
    D, D12, D_OPEN, MAG,
    _td(D.u[:2], D.y[:2], r1=D.r1[:2], name="2 samples"),
    _td(D.u[:12], D.y[:12], r1=D.r1[:12], name="12 samples"),
    _td(np.zeros(N), np.zeros(N), r1=np.zeros(N), name="all zero"),
    _td(D.u * 1e150, D.y * 1e150, r1=D.r1 * 1e150, name="1e150"),
    _td(D.u * 1e-300, D.y * 1e-300, r1=D.r1 * 1e-300, name="tiny"),
    _td(D.u, D.y, r1=D.r1, Ts=0.1, name="wrong Ts"),
    _td(np.c_[D.u, D.u], np.c_[D.y, D.y[::-1]], r1=np.c_[D.r1, D.r1], name="2x2"),
    _td(D.u, np.c_[D.y, D.y], name="1x2 no r"),
    _td(np.ones(N), D.y, r2=np.ones(N), name="constant r2"),
    FD, None, "data", (D.u, D.y), np.c_[D.u, D.y],
]
FREQDATA = [
    FD, FDC, FD22,
    FreqData([1.0], [1.0 + 0j], name="K=1"),
    FreqData(W[:3], np.ones(3), Ts=TS, name="K=3"),
    FreqData(W, np.zeros(W.size), Ts=TS, name="zero H"),
    FreqData(W, np.full(W.size, 1e300), Ts=TS, name="1e300"),
    FreqData(W, np.full(W.size, 1e-300), Ts=TS, name="1e-300"),
    FreqData(W[::-1], FD.H[::-1], Ts=TS, name="reversed"),
    FreqData(WC, FDC.H, Ts=0.01, name="Ts=0.01"),
    FreqData(np.array([1e-300, 1e-200, 1.0]), np.ones(3), name="tiny omega"),
    FreqData(np.array([1.0, 1e300]), np.ones(2), name="huge omega"),
    D, None, "fd",
]
OMEGAS = [W, W[::-1].copy(), np.array([1.0, 1.0, 2.0]), np.array([-1.0, 1.0]), np.array([0.0, 1.0]),
          np.array([4.0, 100.0]), np.array([]), np.array([np.nan]), np.array([1e-300]), np.array([1e300]), 1.0,
          np.zeros((2, 2)), HUGE]


RANDOM_ARRAYS = hnp.arrays(
    dtype=st.sampled_from([np.float64, np.float32, np.int64, np.int8, np.uint8, np.bool_, np.complex128]),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=6),
    elements=None)


# ============================================================================================
# the table of entry points: name -> (callable, valid base kwargs, per-argument extra pools, examples)
# ============================================================================================
def _fit(structure_cls):
    k = sum(p.default is inspect.Parameter.empty for p in inspect.signature(structure_cls).parameters.values())

    def f(orders, x, z=None, Ts=1.0, **kw):
        # the right number of orders (a wrong count is a Python TypeError, not a data error),
        # each of which may be hostile
        orders = tuple(orders) if isinstance(orders, tuple) else (orders,) * k
        orders = (orders + (1,) * k)[:max(k, min(len(orders), k + 1))]
        return structure_cls(*orders, **kw).fit(x, z, Ts=Ts)
    f.__qualname__ = f"{structure_cls.__name__}(...).fit"
    return f


def _n4sid_fit(nx, horizon, feedthrough, kalman, x, z=None, Ts=1.0):
    return estimate.N4SID(nx, horizon=horizon, feedthrough=feedthrough, kalman=kalman).fit(x, z, Ts=Ts)


def _method(obj_pool_name, meth):
    def f(obj, *args, **kwargs):
        return getattr(obj, meth)(*args, **kwargs)
    f.__qualname__ = f"{obj_pool_name}.{meth}"
    return f


ORDER_TUPLES = [(2, 2, 1), (0, 0, 0), (-1, 2, 1), (1, 1, 0), (500, 500, 1), (2, 2, 10**6), (1,), (), (2.5, 2, 1),
                (np.nan, 1, 1), (60, 60, 60), (2, [1, 2], [1, 1]), ("a", "b", "c"), None]
RST_PID = robust.RST([1.0, -1.0], [0.5, -0.3], [0.2])
P2 = np.array([[1e-4, 3e-4], [3e-4, 4e-3]])
REGION = robust.DRegion(0.05, 0.7)
RST_POOL = [MAG_K, RST_PID, robust.RST([1.0], [0.0]), robust.RST([1.0, -2.0], [10.0]), C, UNSTABLE, CONT, G22,
            "K", None]
THETAS = [TH1, TH1[:1], np.r_[TH1, 1.0], np.array([np.nan, 1.0]), np.array([1e300, 1e300]), np.zeros(2),
          np.array([-2.0, 0.9]), np.array([[2.0, 0.9]])]
PMATS = [P2, np.zeros((2, 2)), -np.eye(2), np.array([[1.0, 2.0], [0.0, 1.0]]), np.eye(3), np.full((2, 2), np.nan),
         np.eye(2) * 1e300, np.eye(2) * 1e-300, np.array([[1.0, 1.0], [1.0, 1.0]])]
REGIONS = [REGION, robust.DRegion(0.9, 0.1), robust.DRegion(1e-9, 1e-9), robust.DRegion(3.0, 0.99), (0.05, 0.7)]
POLES = [[0.5], [0.5, 0.5], [0.6 + 0.3j, 0.6 - 0.3j], [0.0], [0.99999], [1.0], [1.5], [-0.999], [0.6 + 0.3j],
         [0.5] * 60, np.array([]), [np.nan], G, CONT, UNSTABLE, FRD]


def _ls():
    F = robust.data_filter(MAG, MAG_K, "armax", 2)
    return robust.filtered_ls(MAG, MAG_K, F, "maglev"), F


LS, MAGF = _ls()
ELL = robust.ellipsoid(LS, 0.99)
FF = freqid_io.to_freqfunc(FD)
EST_ARX = estimate.ARX(2, 2, 1).fit(D_OPEN)
EST_ORT = orttool.fit(D_OPEN, [0.6, 0.6], 2)
SCAN = select.scan(D_OPEN, "OE", nb=range(1, 3), nf=range(1, 3), nk=1)
EST_OE = estimate.OE(2, 2, 1).fit(D_OPEN)
EST_N4 = estimate.N4SID(2).fit(D_OPEN)
EST_FQ = freqid.fit_ls(FreqData(W, lti.freqresp(G, W)[0, 0] * (1 + 0.01 * np.cos(7 * W)), Ts=TS), 2, 2)
ESTIMATES = [EST_ARX, EST_OE, EST_N4, EST_ORT, EST_FQ, estimate.spectral(D_OPEN), None, G, "est"]

def _rosen_resjac(x, jac=True):
    """Chained Rosenbrock residuals of any length (J = -de/dx) for the LM fuzz case."""
    e = np.concatenate([10.0 * (x[1:] - x[:-1] ** 2), 1.0 - x])
    if not jac:
        return e, None
    n = x.size
    J = np.zeros((max(n - 1, 0) + n, n))
    k = np.arange(n - 1)
    J[k, k] = 20.0 * x[:-1]
    J[k, k + 1] = -10.0
    J[n - 1 + np.arange(n), np.arange(n)] = 1.0
    return e, J


ENTRIES = {
    # ---- engines.data --------------------------------------------------------------------
    "TimeData": (TimeData, dict(u=D.u, y=D.y, r1=D.r1, r2=None, Ts=1.0, name="x"),
                 dict(u=SIGNALS, y=SIGNALS, r1=SIGNALS, r2=SIGNALS, Ts=[0.0, -1.0, 1e-300, 1e300]), 60),
    "FreqData": (FreqData, dict(omega=W, H=FD.H, Ts=1.0, name="x"),
                 dict(omega=OMEGAS, H=[FD22.H, FD.H[:3], np.zeros((2, 2, 3)), np.full(W.size, np.nan), FD.H.real]),
                 60),
    "TimeData.select": (_method("TimeData", "select"), dict(obj=D, start=0, stop=None),
                        dict(obj=TIMEDATA[:13], start=[-N, N, N + 1, -N - 1, 199, 10**30],
                             stop=[-N, N, N + 1, 1, 0, 10**30]), 30),
    "TimeData.replace": (_method("TimeData", "replace"), dict(obj=D, Ts=2.0),
                         dict(Ts=[0.0, -1.0, 1e-300, 1e300]), 20),
    "TimeData.remove_means": (_method("TimeData", "remove_means"), dict(obj=D), dict(obj=TIMEDATA[:13]), 15),
    "TimeData.detrend": (_method("TimeData", "detrend"), dict(obj=D), dict(obj=TIMEDATA[:13]), 15),
    "FreqData.select": (_method("FreqData", "select"), dict(obj=FD, w_min=None, w_max=None),
                        dict(obj=FREQDATA[:12], w_min=[0.1, 10.0, np.nan, -1.0, 1e300],
                             w_max=[0.1, 1e-9, np.nan, -1.0, 1e300]), 30),
    # ---- engines.estimate ----------------------------------------------------------------
    "ARX.fit": (_fit(estimate.ARX), dict(orders=(2, 2, 1), x=D_OPEN, z=None, Ts=1.0),
                dict(orders=ORDER_TUPLES, x=TIMEDATA + SIGNALS, z=SIGNALS, Ts=[0.0, -1.0, 0.1]), 40),
    "FIR.fit": (_fit(estimate.FIR), dict(orders=(5, 0), x=D_OPEN, z=None, Ts=1.0),
                dict(orders=ORDER_TUPLES, x=TIMEDATA + SIGNALS, z=SIGNALS, Ts=[0.0, -1.0, 0.1]), 40),
    "ARMAX.fit": (_fit(estimate.ARMAX), dict(orders=(2, 2, 1, 1), x=D_OPEN, z=None, Ts=1.0),
                  dict(orders=ORDER_TUPLES + [(2, 2, 2, 1), (1, 1, 5, 1), (3, 3, 3, 0)],
                       x=TIMEDATA + SIGNALS, z=SIGNALS, Ts=[0.0, 0.1]), 25),
    "OE.fit": (_fit(estimate.OE), dict(orders=(2, 2, 1), x=D_OPEN, z=None, Ts=1.0),
               dict(orders=ORDER_TUPLES + [(5, 5, 1), (1, 8, 0)], x=TIMEDATA + SIGNALS, z=SIGNALS, Ts=[0.0, 0.1]), 25),
    "BJ.fit": (_fit(estimate.BJ), dict(orders=(2, 1, 1, 2, 1), x=D_OPEN, z=None, Ts=1.0),
               dict(orders=ORDER_TUPLES + [(2, 2, 2, 2, 1), (1, 0, 0, 1, 0), (4, 4, 4, 4, 1)],
                    x=TIMEDATA + SIGNALS, z=SIGNALS, Ts=[0.0, 0.1]), 25),
    "N4SID.fit": (_n4sid_fit, dict(nx=2, horizon=None, feedthrough=False, kalman=True, x=D_OPEN, z=None, Ts=1.0),
                  dict(nx=ORDERS + ["auto", "AUTO", "x", 200, 2.5], horizon=ORDERS + [2, 3, 200],
                       feedthrough=[True, 1, "no"], kalman=[False, 0, None], x=TIMEDATA + SIGNALS, z=SIGNALS,
                       Ts=[0.0, -1.0, 0.1]), 30),
    "scan": (select.scan, dict(data=D_OPEN, family="ARX", criterion="mdl", validation=None, executor=None,
                               progress=None, na=range(1, 3), nb=range(1, 3), nk=1),
             dict(data=TIMEDATA, family=["OE", "FIR", "N4SID", "BJ", "ARMAX", "nope", 3],
                  criterion=["aic", "aicc", "fpe", "validation", "bic"], validation=TIMEDATA,
                  executor=[3, "", "not an address"], progress=[3, lambda f, m: False],
                  na=[range(0), range(-1, 2), range(0, 3), 10**6, "2", [1, 2.5], np.arange(3)],
                  nb=[range(0), range(1, 200), 0, [0, 1]], nk=[range(0, 3), -1, 10**7]), 40),
    "Scan.structure": (lambda index: SCAN.structure(index), dict(index=0), dict(index=ORDERS), 15),
    "prediction_errors": (validation.prediction_errors, dict(estimate=EST_ARX, data=D_OPEN),
                          dict(estimate=[EST_ARX, EST_ORT, None, G], data=TIMEDATA), 30),
    "residual_test": (evaluate.residual_test, dict(estimate=EST_ARX, data=D_OPEN, lags=25, confidence=0.99),
                      dict(estimate=ESTIMATES, data=TIMEDATA, lags=ORDERS + [N, 10**9],
                           confidence=[0.0, 1.0, -1.0, np.nan, 0.5]), 40),
    "unstable_prediction": (validation.unstable_prediction,
                            dict(model=UNSTABLE, U=R1[:, None], Y=R1[:, None]),
                            dict(model=MODELS + [None, "x"], U=[R1, R1[:2, None], np.c_[R1, R1], None, "x",
                                                               np.full((N, 1), np.nan)],
                                 Y=[R1, R1[:3, None], None, np.full((N, 1), np.inf)]), 30),
    "compare": (evaluate.compare, dict(models=[EST_ARX, G], data=D_OPEN),
                dict(models=[[], {}, [EST_OE, EST_OE], {"a": G}, [UNSTABLE], [CONT], [G22], ESTIMATES, "x", None]
                     + MODELS, data=TIMEDATA), 40),
    "bode_bands": (evaluate.bode_bands, dict(estimate=EST_OE, omega=None, confidence=0.95),
                   dict(estimate=ESTIMATES, omega=OMEGAS, confidence=[0.0, 1.0, np.nan, 2.0]), 30),
    "step_bands": (evaluate.step_bands, dict(estimate=EST_N4, n=30, confidence=0.95),
                   dict(estimate=ESTIMATES, n=ORDERS + [10**9], confidence=[0.0, 1.0, np.nan]), 30),
    "pole_ellipses": (evaluate.pole_ellipses, dict(estimate=EST_ARX, confidence=0.95, n_points=16),
                      dict(estimate=ESTIMATES, confidence=[0.0, 1.0, np.nan], n_points=ORDERS), 30),
    "sandwich_covariance": (uncertainty.sandwich_covariance, dict(psi=np.ones((50, 2)) + np.arange(100).reshape(50, 2),
                                                                  v=np.sin(np.arange(50.0)), maxlag=5, R=None),
                            dict(psi=SIGNALS + [np.zeros((50, 2)), np.ones((50, 3, 2))], v=SIGNALS,
                                 maxlag=ORDERS + [10**9], R=[np.eye(2), np.eye(3), np.zeros((2, 2))]), 30),
    "modal_parametrisation": (freqid_uncertainty.modal_parametrisation, dict(model=G), dict(model=MODELS), 30),
    "modal_model": (freqid_uncertainty.modal_model,
                    dict(spec=freqid_uncertainty.modal_parametrisation(G),
                         theta=freqid_uncertainty.modal_parametrisation(G)["theta"]),
                    dict(spec=[{}, None, {"n_real": -1, "n_pairs": 0, "dt": 1.0}, {"n_real": 10**9, "n_pairs": 0, "dt": 1}],
                         theta=SIGNALS + [np.zeros(5), [np.nan] * 5]), 30),
    "model_of": (evaluate.model_of, dict(estimate=EST_OE, theta=EST_OE.parameters),
                 dict(estimate=ESTIMATES, theta=SIGNALS + [np.zeros(3), [np.nan] * 4]), 30),
    "estimate.spectral": (estimate.spectral, dict(x=D_OPEN, z=None, Ts=1.0, method="blackman-tukey", lag=None,
                                                  omega=None, n_freq=128, nperseg=None),
                          dict(x=TIMEDATA + SIGNALS, z=SIGNALS, method=["welch", "etfe", "nope", 3],
                               lag=ORDERS, omega=OMEGAS, n_freq=ORDERS, nperseg=ORDERS), 40),
    # ---- engines.simulate ----------------------------------------------------------------
    "prbs": (simulate.prbs, dict(N=100, nbits=7, clock=1, amplitude=1.0, offset=0.0, seed=0, period=None),
             dict(N=ORDERS + [MAX_SAMPLES + 1, 10**12], nbits=ORDERS, clock=ORDERS, period=ORDERS,
                  seed=[-1, 2**70, "s", np.random.default_rng(0)]), 40),
    "random_binary": (simulate.random_binary, dict(N=100, amplitude=1.0, clock=1, offset=0.0, seed=0),
                      dict(N=ORDERS + [10**12], clock=ORDERS + [10**9]), 30),
    "multisine": (simulate.multisine, dict(N=128, frequencies=None, band=(0.1, 1.0), Ts=1.0, amplitude=1.0,
                                           phases="schroeder", seed=0, period=None, rms=None),
                  dict(N=ORDERS + [10**12], frequencies=OMEGAS + [[1, 2, 3], [0.1, 0.1]],
                       band=[(0.0, 1.0), (1.0, 0.1), (0.1, 100.0), (np.nan, 1), (0.1,), 3.0],
                       Ts=[0.0, -1.0, 1e-300], phases=["random", "zero", "nope", np.zeros(3)],
                       period=ORDERS, rms=[0.0, -1.0, np.inf]), 40),
    "square_wave": (simulate.square_wave, dict(N=100, period=10, amplitude=1.0, Ts=1.0, period_s=None, offset=0.0,
                                               duty=0.5),
                    dict(N=ORDERS + [10**12], period=ORDERS, period_s=[0.0, -1.0, 1e-9, 1e300],
                         duty=[0.0, 1.0, -0.5, 2.0, np.nan], Ts=[0.0, 1e-300]), 40),
    "white_noise": (simulate.white_noise, dict(N=100, std=1.0, channels=1, seed=0),
                    dict(N=ORDERS + [10**12], std=[-1.0, 0.0, np.inf], channels=ORDERS + [10**6]), 30),
    "coloured_noise": (simulate.coloured_noise, dict(N=100, filter=lti.tf_q([1.0], [1, -0.5]), std=1.0, channels=1,
                                                     seed=0),
                       dict(N=ORDERS + [10**12], filter=MODELS, std=[-1.0, 0.0, np.inf], channels=ORDERS), 40),
    "closed_loop": (simulate.closed_loop, dict(plant=G, controller=C, r1=R1, r2=None, noise=0.1, noise_model=None,
                                               seed=0, N=None, Ts=None, allow_unstable=False),
                    dict(plant=MODELS, controller=MODELS, r1=SIGNALS, r2=SIGNALS,
                         noise=[-1.0, np.inf, np.zeros(N), np.zeros(3), np.zeros((N, 2))],
                         noise_model=MODELS, N=ORDERS + [10**12], Ts=[0.1, 0.0, -1.0], allow_unstable=[True]), 60),
    "open_loop": (simulate.open_loop, dict(plant=G, u=R1, noise=0.1, noise_model=None, seed=0, Ts=None,
                                           allow_unstable=False),
                  dict(plant=MODELS, u=SIGNALS, noise=[-1.0, np.inf, np.zeros(3)], noise_model=MODELS,
                       Ts=[0.1, 0.0], allow_unstable=[True]), 50),
    "as_rng": (simulate.as_rng, dict(seed=0), dict(seed=[-1, 2**200, 1.5, np.random.default_rng(1)]), 20),
    "maglev_experiment": (scenarios.maglev_experiment, dict(seed=0, controller=None, N=200, Ts=0.005, noise_std=0.15,
                                                           theta=scenarios.MAGLEV_THETA, unmodelled_pole=0.1,
                                                           noise_pole=0.5, amplitude=1.5, period=1.0),
                          dict(controller=RST_POOL, N=ORDERS + [10**12], Ts=[0.0, 1.0, 1e-300], noise_std=[-1.0],
                               theta=THETAS, unmodelled_pole=[1.0, -1.0, 2.0], noise_pole=[1.0, -1.0, 5.0],
                               amplitude=[1e300], period=[0.0, 1e-9, 1e300]), 40),
    "wafer_stepper_modes": (scenarios.wafer_stepper_modes, dict(seed=0), dict(seed=[-1, 1.5, "x", 2**70]), 15),
    "wafer_stepper_frf": (scenarios.wafer_stepper_frf, dict(seed=0, K=30, noise=0.01, f_min=1.0, f_max=2000.0),
                          dict(seed=[-1, 1.5], K=ORDERS + [10**9], noise=[-1.0, np.nan, 2.0],
                               f_min=[0.0, -1.0, np.inf], f_max=[0.5, np.nan, 1e400]), 25),
    "maglev_plant": (scenarios.maglev_plant, dict(theta=scenarios.MAGLEV_THETA, unmodelled_pole=0.1, Ts=0.005),
                     dict(theta=THETAS, unmodelled_pole=[1.0, -1.0], Ts=[0.0, 1e300]), 20),
    # ---- engines.lti ---------------------------------------------------------------------
    "tf_q": (lti.tf_q, dict(b=[0, 0.5], a=[1, -0.8], Ts=1.0),
             dict(b=SIGNALS + [[], [1e300]], a=[[0.0, 1.0], [], [1.0, np.nan], [1e-300]] + SIGNALS, Ts=[0.0, -1.0]), 30),
    "q_coeffs": (lti.q_coeffs, dict(sys=G), dict(sys=MODELS), 25),
    "check_lti": (lti.check_lti, dict(name="G", sys=G, Ts=1.0, discrete=True, siso=True),
                  dict(sys=MODELS, Ts=[0.1, 0.0, -1.0, np.nan]), 25),
    "as_ss": (lti.as_ss, dict(sys=G), dict(sys=MODELS), 25),
    "poles": (lti.poles, dict(sys=G), dict(sys=MODELS), 25),
    # ---- engines.mimo --------------------------------------------------------------------
    "element_fit": (mimo.element_fit, dict(data=FD, sys=G), dict(data=FREQDATA, sys=MODELS), 25),
    "element_response": (mimo.element_response, dict(sys=G, omega=W),
                         dict(sys=MODELS, omega=[[], [np.nan], [-1.0], np.ones((2, 2)), "x"]), 25),
    "element_poles_zeros": (mimo.element_poles_zeros, dict(sys=G), dict(sys=MODELS), 25),
    "mcmillan_degree": (mimo.mcmillan_degree, dict(sys=G, tol=1e-9), dict(sys=MODELS, tol=[-1.0, np.nan]), 25),
    "is_stable": (lti.is_stable, dict(sys=G, margin=0.0), dict(sys=MODELS, margin=[-1.0, 2.0, np.nan]), 25),
    "loop_ss": (lti.loop_ss, dict(plant=G, controller=C, with_noise=False), dict(plant=MODELS, controller=MODELS), 40),
    "lti.lsim": (lti.lsim, dict(sys=G, U=R1, x0=None),
                 dict(sys=MODELS, U=SIGNALS, x0=[np.zeros(2), np.zeros(7), np.full(2, np.nan)]), 40),
    "lti.minreal": (lti.minreal, dict(sys=G, tol=1e-6), dict(sys=MODELS, tol=[-1.0, 0.0, 1e300, np.nan]), 30),
    "dt_of": (lti.dt_of, dict(sys=G), dict(sys=MODELS), 15),
    "is_discrete": (lti.is_discrete, dict(sys=G), dict(sys=MODELS), 15),
    "lti.freqresp": (lti.freqresp, dict(sys=G, omega=W), dict(sys=MODELS, omega=OMEGAS), 30),
    # ---- engines.evaluate ----------------------------------------------------------------
    "four_transfers": (evaluate.four_transfers, dict(plant=G, controller=C, minimal=False, tol=None),
                       dict(plant=MODELS, controller=MODELS, minimal=[True], tol=[-1.0, 1e300]), 40),
    "closed_loop_poles": (evaluate.closed_loop_poles, dict(plant=G, controller=C),
                          dict(plant=MODELS, controller=MODELS), 40),
    "simulate_loop": (evaluate.simulate_loop, dict(plant=G, controller=C, data=D, allow_unstable=False),
                      dict(plant=MODELS, controller=MODELS, data=TIMEDATA, allow_unstable=[True]), 40),
    "correlation_test": (evaluate.correlation_test, dict(plant=G, controller=C, data=D, maxlag=25, confidence=0.99,
                                                         reference="auto"),
                         dict(plant=MODELS, controller=MODELS, data=TIMEDATA, maxlag=ORDERS + [N, 10**9],
                              confidence=[0.0, 1.0, -1.0, 0.5, np.nan], reference=["r1", "r2", "r", "bad"]), 50),
    "step_responses": (evaluate.step_responses, dict(plant=G, controller=C, n=50, allow_unstable=False),
                       dict(plant=MODELS, controller=MODELS, n=ORDERS + [10**9], allow_unstable=[True]), 40),
    "rst_responses": (evaluate.rst_responses, dict(plant=G, controller=robust.RST([1, -0.5], [0.4, -0.1], [0.3]), n=50,
                                                   omega=None, allow_unstable=False),
                      dict(plant=MODELS, controller=MODELS + [None, "x", robust.RST([1, -1], [50.0], [1.0])],
                           n=ORDERS + [10**9], omega=OMEGAS, allow_unstable=[True]), 40),
    "is_rst": (evaluate.is_rst, dict(controller=robust.RST([1], [0.4])), dict(controller=MODELS + [None, "x", 1.0]), 15),
    "xcov": (correlation.xcov, dict(a=R1, b=R1, maxlag=5, remove_means=False),
             dict(a=SIGNALS, b=SIGNALS, maxlag=ORDERS + [10**9], remove_means=[1, "x"]), 30),
    "lti.stable_poles": (lti.stable_poles, dict(p=[0.5, -0.2], discrete=True),
                         dict(p=SIGNALS + [[np.nan], "x", None], discrete=[0, "yes", None]), 30),
    "lti.is_stable_discrete": (lti.is_stable_discrete, dict(p=[0.5, -0.2]), dict(p=SIGNALS + [[np.nan], "x", None]), 25),
    "lti.is_stable_continuous": (lti.is_stable_continuous, dict(p=[-0.5, -2.0]),
                                 dict(p=SIGNALS + [[np.nan], "x", None, [1j]]), 25),
    "lti.unstable_poles": (lti.unstable_poles, dict(p=[0.5, 2.0], discrete=True),
                           dict(p=SIGNALS + [[np.nan], "x", None], discrete=[0, "yes", None]), 25),
    "lti.ss_without_dummy_state": (lti.ss_without_dummy_state, dict(sys=G), dict(sys=MODELS), 25),
    "lti.poles_and_zeros": (lti.poles_and_zeros, dict(model=G), dict(model=MODELS), 25),
    "frequency_grid": (evaluate.frequency_grid, dict(objs=[G, FD], n=100),
                       dict(objs=[[G, CONT], [FRD], [], [ZERO], [FD], FREQDATA, [EST_ARX], None, "x"] + MODELS,
                            n=ORDERS + [10**9]), 30),
    "loop_is_stable": (evaluate.loop_is_stable, dict(plant=G, controller=C),
                       dict(plant=MODELS, controller=MODELS), 30),
    "signal_spectra": (evaluate.signal_spectra, dict(data=D_OPEN, nperseg=256),
                       dict(data=TIMEDATA + [None, G], nperseg=[0, 7, -1, 10**9, np.nan, 2.5]), 30),
    "response_length": (evaluate.response_length, dict(sys=G, lo=20, hi=2000),
                        dict(sys=MODELS, lo=[0, -1, 10**9], hi=[0, 1, 10**9]), 30),
    "bode": (evaluate.bode, dict(models=[G, C], omega=None),
             dict(models=[[G, CONT], [FRD], [], G, [ZERO], [HIGH, G22], ["x"], {"a": G}, [IMPROPER], [DELAY]] + MODELS,
                  omega=OMEGAS), 40),
    "frequency_response": (evaluate.frequency_response, dict(models=[G], omega=None),
                           dict(models=[[G, CONT], [FRD], [], G, [ZERO], [G22]] + MODELS, omega=OMEGAS), 30),
    "default_omega": (evaluate.default_omega, dict(models=[G], n=200),
                      dict(models=[[G, CONT], [FRD], [], [ZERO], [MARGINAL], [INTEGRATOR]] + MODELS,
                           n=ORDERS + [10**9]), 30),
    "poles_zeros": (evaluate.poles_zeros, dict(model=G), dict(model=MODELS + [EST_ARX]), 25),
    "impulse_response": (evaluate.impulse_response, dict(model=G, n=50, Ts=None),
                         dict(model=MODELS, n=ORDERS + [10**9], Ts=[0.0, -1.0, 0.1, 1e-300]), 40),
    "prediction_error": (evaluate.prediction_error, dict(model=G, data=D_OPEN, noise_model=None),
                         dict(model=MODELS + [EST_ARX], data=TIMEDATA, noise_model=MODELS), 40),
    # ---- engines.closid ------------------------------------------------------------------
    "two_stage": (closid.two_stage, dict(data=D, structure=estimate.ARX(2, 2, 1), sensitivity=estimate.FIR(20, 0),
                                         controller=None),
                  dict(data=TIMEDATA, structure=[estimate.OE(2, 2, 1), estimate.FIR(5), estimate.ARX(60, 60, 1),
                                                 "ARX", None, {"kind": "ARX"}],
                       sensitivity=[estimate.ARX(2, 2, 0), estimate.FIR(150, 0), None, "FIR"],
                       controller=MODELS), 30),
    "indirect": (closid.indirect, dict(data=D, controller=C, structure=estimate.ARX(3, 3, 1), tol=1e-6),
                 dict(data=TIMEDATA, controller=MODELS,
                      structure=[estimate.OE(3, 3, 1), estimate.FIR(5), estimate.ARX(40, 40, 1), "ARX", None],
                      tol=[-1.0, 0.0, 1e300, np.nan]), 30),
    "tailor_made": (closid.tailor_made, dict(data=D, controller=C, nb=2, nf=2, nk=1, init=None, max_iter=20),
                    dict(data=TIMEDATA, controller=MODELS, nb=ORDERS, nf=ORDERS, nk=ORDERS,
                         init=[np.zeros(4), np.ones(3), np.full(4, np.nan), [0, 0, 5, 5], "arx"],
                         max_iter=ORDERS + [10**9]), 30),
    "coprime": (closid.coprime, dict(data=D, controller=C, structure=estimate.ARX(2, 2, 1), auxiliary=None,
                                     factors="normalized", tol=1e-6),
                dict(data=TIMEDATA, controller=MODELS, structure=[estimate.OE(2, 2, 1), estimate.FIR(5), "ARX"],
                     auxiliary=MODELS, factors=["polynomial", "nope", None], tol=[-1.0, np.nan]), 30),
    "dual_youla": (closid.dual_youla, dict(data=D, controller=C, structure=estimate.ARX(2, 2, 1), auxiliary=None,
                                           factors="normalized", tol=1e-6),
                   dict(data=TIMEDATA, controller=MODELS, structure=[estimate.OE(2, 2, 1), estimate.FIR(5), "ARX"],
                        auxiliary=MODELS, factors=["polynomial", "nope", None], tol=[-1.0, np.nan]), 30),
    "closid.spectral": (closid.spectral, dict(data=D, controller=None, lag=None, n_freq=64, period=None),
                        dict(data=TIMEDATA, controller=MODELS, lag=ORDERS + [10**9], n_freq=ORDERS + [10**9],
                             period=ORDERS + [N, N // 2]), 30),
    "indirect mimo": (closid.indirect, dict(data=D22_R2, controller=K22, structure=estimate.ARX(1, 1, 1), tol=1e-6,
                                            object="T"),
                      dict(data=TIMEDATA + [D22, D22_R2], controller=MODELS22 + MODELS,
                           structure=[estimate.OE(1, 1, 1), estimate.FIR(5), estimate.ARX(30, 30, 0), "ARX", None],
                           object=["GS", "S", "T", "CS", "Q", None, 3]), 30),
    "two_stage mimo": (closid.two_stage, dict(data=D22, structure=estimate.ARX(1, 1, 1),
                                              sensitivity=estimate.ARX(1, 2, 0), controller=None),
                       dict(data=TIMEDATA + [D22, D22_R2], structure=[estimate.BJ(1, 1, 1, 1, 1), estimate.FIR(3)],
                            sensitivity=[estimate.OE(1, 1, 0), estimate.FIR(2, 0)], controller=MODELS22), 30),
    "dual_youla mimo": (closid.dual_youla, dict(data=D22, controller=KI22, structure=estimate.ARX(2, 2, 1),
                                                auxiliary=None, factors="normalized", tol=1e-6),
                        dict(data=TIMEDATA + [D22, D22_R2], controller=MODELS22, auxiliary=MODELS22 + ["zero", "x"],
                             factors=["polynomial", "unit"], structure=[estimate.FIR(3), estimate.OE(1, 1, 1)]), 30),
    "coprime mimo": (closid.coprime, dict(data=D22, controller=K22, structure=estimate.ARX(2, 3, 0),
                                          auxiliary=None, factors="normalized", tol=1e-6),
                     dict(data=TIMEDATA + [D22, D22_R2], controller=MODELS22, auxiliary=MODELS22 + ["stabilized"],
                          structure=[estimate.FIR(3), estimate.ARX(1, 1, 1)]), 30),
    "spectral mimo": (closid.spectral, dict(data=D22, controller=None, lag=None, n_freq=16, period=None),
                      dict(data=[D22, D22_R2], controller=MODELS22, lag=ORDERS, period=ORDERS + [N // 2]), 30),
    "loop_magnitudes": (evaluate.loop_magnitudes, dict(plant=P22, controller=KI22, omega=None),
                        dict(plant=MODELS22 + MODELS, controller=MODELS22 + MODELS, omega=OMEGAS), 30),
    "correlation_matrix": (evaluate.correlation_matrix, dict(plant=P22, controller=K22, data=D22, maxlag=10,
                                                             confidence=0.99),
                           dict(plant=MODELS22 + MODELS, controller=MODELS22, data=TIMEDATA + [D22, D22_R2],
                                maxlag=ORDERS, confidence=[0.0, 1.0, np.nan, -1, 2]), 30),
    "mimo_experiment": (scenarios.mimo_experiment, dict(seed=0, N=200, noise_std=0.05, noise_pole=0.8, Ts=0.05),
                        dict(seed=ORDERS, N=ORDERS + [10**9], noise_std=[-1.0, np.nan, 1e300], noise_pole=[1.0, -1.0, np.nan],
                             Ts=[0.0, -1.0, np.nan]), 25),
    "mimo_plant": (scenarios.mimo_plant, dict(Ts=0.05), dict(Ts=[0.0, -1.0, np.nan, "x"]), 10),
    "flexible_plant": (scenarios.flexible_plant, dict(Ts=0.004), dict(Ts=[0.0, -1.0, np.nan, "x", 1e300]), 10),
    "wafer_stepper_element": (scenarios.wafer_stepper_element, dict(i=0, j=0, Ts=0.0004, seed=0),
                              dict(i=ORDERS, j=ORDERS, Ts=[0.0, -1.0, np.nan, "x"], seed=[-1, "x", 2.5]), 20),
    "default_lag": (correlation.default_lag, dict(N=1000), dict(N=ORDERS + [10**30, -10**30]), 20),
    "mimo_controller": (scenarios.mimo_controller, dict(Ts=0.05), dict(Ts=[0.0, -1.0, np.nan, "x"]), 10),
    "construct_signals": (closid.construct_signals, dict(data=D22, controller=KI22, method="dual_youla", object=None,
                                                         auxiliary=None),
                          dict(data=TIMEDATA + [D22, D22_R2], controller=MODELS22 + MODELS,
                               method=["indirect", "two_stage", "coprime", "spectral", "tailor_made", "x", None],
                               object=["GS", "S", "T", "CS", "Q", 1], auxiliary=MODELS22 + ["zero", "x"]), 30),
    "normalized_rcf": (closid.normalized_rcf, dict(sys=P22), dict(sys=MODELS + MODELS22), 30),
    "normalized_lcf": (closid.normalized_lcf, dict(sys=P22), dict(sys=MODELS + MODELS22), 30),
    "stabilized_auxiliary": (closid.stabilized_auxiliary, dict(controller=KI22), dict(controller=MODELS + MODELS22), 30),
    "admissible_objects": (closid.admissible_objects, dict(m=2, p=3, r1=True, r2=False, controller_rank=None),
                           dict(m=ORDERS, p=ORDERS, r1=FLAG_JUNK, r2=FLAG_JUNK, controller_rank=ORDERS), 30),
    "normalized_coprime": (closid.normalized_coprime, dict(sys=G), dict(sys=MODELS), 30),
    "polynomial_coprime": (closid.polynomial_coprime, dict(sys=G), dict(sys=MODELS), 30),
    "deadbeat_auxiliary": (closid.deadbeat_auxiliary, dict(controller=C), dict(controller=MODELS), 25),
    "combined_excitation": (closid.combined_excitation, dict(data=D12, controller=C),
                            dict(data=TIMEDATA, controller=MODELS), 25),
    "stabilizes": (closid.stabilizes, dict(controller=C, plant=G), dict(controller=MODELS, plant=MODELS), 30),
    "cancel_common_factors": (closid.cancel_common_factors, dict(num=[1.0, -0.5], den=[1.0, -0.5, 0.06], tol=1e-6),
                              dict(num=SIGNALS + [[], [0.0]], den=SIGNALS + [[0.0, 1.0], [], [0.0]],
                                   tol=[-1.0, np.nan, 1e300]), 30),
    "theta_set_matrix": (closid.theta_set_matrix, dict(controller=C, nb=2, nf=2, nk=1),
                         dict(controller=MODELS, nb=ORDERS, nf=ORDERS, nk=ORDERS), 30),
    "indirect_plant": (closid.indirect_plant, dict(R=lti.tf_q([0, 0.5, 0.2], [1, -0.8, 0.3]), controller=C, tol=1e-6),
                       dict(R=MODELS, controller=MODELS, tol=[-1.0, np.nan]), 30),
    "dual_youla_plant": (closid.dual_youla_plant, dict(R=lti.tf_q([0, 0.1], [1, -0.3]), controller=C, auxiliary=None,
                                                       factors="normalized", tol=1e-6),
                         dict(R=MODELS, controller=MODELS, auxiliary=MODELS, factors=["polynomial", "x"]), 30),
    # ---- engines.experiment ----------------------------------------------------------------
    "experiment.prbs": (experiment.prbs, dict(N=None, n_bits=7, clock=1, amplitude=1.0, seed=0),
                        dict(N=ORDERS + [10**12], n_bits=ORDERS, clock=ORDERS, amplitude=[0.0, -1.0, np.nan]), 30),
    "experiment.rbs": (experiment.rbs, dict(N=100, band=(0.0, 1.0), amplitude=1.0, Ts=1.0, seed=0),
                       dict(N=ORDERS + [10**12], band=[(1.0, 0.1), (0.0, 1e-9), (np.nan, 1), 3.0, (0, 100.0)],
                            amplitude=[0.0, np.inf], Ts=[0.0, -1.0]), 30),
    "experiment.multisine": (experiment.multisine, dict(N=128, Ts=1.0, band=(0.1, 1.0), lines=None, amplitude=1.0,
                                                        phases="min_crest", weights=None, period=None, seed=0,
                                                        iterations=20),
                             dict(N=ORDERS + [10**12], band=[(1.0, 0.1), (0.1, 100.0), (np.nan, 1)],
                                  lines=[[0], [1, 1], [1.5], [10**6]], phases=["nope", np.zeros(3)],
                                  weights=[np.zeros(3), -np.ones(2)], period=ORDERS, iterations=ORDERS + [10**9]), 30),
    "chirp": (experiment.chirp, dict(N=100, Ts=1.0, band=(0.1, 2.0), amplitude=1.0, method="linear"),
              dict(N=ORDERS + [10**12], band=[(0.0, 10.0), (np.nan, 1), (0.0, 1.0)],
                   method=["logarithmic", "x"], amplitude=[0.0, -1.0]), 30),
    "crest_factor": (experiment.crest_factor, dict(x=np.sin(np.arange(50.0))), dict(x=SIGNALS + [np.zeros(5)]), 20),
    "spectrum": (experiment.spectrum, dict(x=np.sin(np.arange(50.0)), Ts=1.0, period=None, tol=1e-10),
                 dict(x=SIGNALS, period=ORDERS + [10**9], tol=[-1.0, 2.0, np.nan]), 25),
    "predict": (experiment.predict, dict(plant=G, noise=0.1, controller=C, excitation=R1, N=500, structure=estimate.OE(3, 3),
                                         method="indirect", auxiliary=None, factors="normalized", filter=None,
                                         skip=10, grid=256),
                dict(plant=MODELS, noise=[-1.0, (0.1, UNSTABLE), (0.1, None), "x"], controller=MODELS + [MAG_K],
                     excitation=SIGNALS + [{"r9": R1}, {"r1": R1, "r2": R1[:5]}],
                     method=["open", "dual_youla", "two_stage", "holmberg", "x"],
                     structure=[estimate.ARX(2, 2), estimate.OE(1, 1), "maglev", estimate.FIR(3)],
                     grid=ORDERS + [10**9], filter=[[1.0, 2.0], "x"]), 40),
    "run": (experiment.run, dict(plant=G, noise=0.1, controller=C, excitation=R1, N=200, seed=0, Ts=None, name=None),
            dict(plant=MODELS, noise=[-1.0, (0.1, UNSTABLE), "x"], controller=MODELS + [MAG_K, None],
                 excitation=SIGNALS + [{"r2": R1}, {"r9": R1}], N=ORDERS + [10**12], seed=[-1, "x"]), 30),
    "shortest": (experiment.shortest, dict(plant=scenarios.maglev_plant(), noise=0.1, controller=MAG_K,
                                           excitation=simulate.square_wave(200, period=200, amplitude=1.5),
                                           region=robust.DRegion(0.2, 0.7), structure="maglev", Rfix=[1, -1],
                                           Sfix=1.0, confidence=0.99, target_margin=1.0, probability=0.8, N_min=50,
                                           N_max=2000, filter=None, n_curve=4,
                                           design_options={"starts": 1, "maxfev": 20, "target": 1.05}),
                 dict(region=[None, "x"], target_margin=[0.0, -1.0, np.nan], probability=[0.0, 1.0],
                      N_min=ORDERS, N_max=ORDERS, n_curve=ORDERS + [10**9], design_options=[{"nope": 1}, "x"],
                      controller=MODELS), 15),
    "pilot_filter": (experiment.pilot_filter, dict(plant=scenarios.maglev_plant(), noise=0.1, controller=MAG_K,
                                                   excitation=simulate.square_wave(200, period=200, amplitude=1.5),
                                                   N=400, seed=1, structure="armax", order=2),
                     dict(plant=[None, "x", ([1.0], [0.0, 1.0])], noise=[-1.0, np.nan, "x"], controller=MODELS + [None],
                          excitation=SIGNALS, N=ORDERS, seed=[-1, "x"], structure=["x", None, 3], order=ORDERS), 20),
    # ---- engines.freqid ------------------------------------------------------------------
    "fit_ls": (freqid.fit_ls, dict(data=FD, na=2, nb=2, weight="inverse", mfd="left", domain=None, d=0,
                                   iterations=5, tol=1e-10, refine=3, stable=None),
               dict(data=FREQDATA, na=ORDERS, nb=ORDERS, weight=["none", None, np.ones(40), np.ones(3), FD, "x",
                                                                np.full(40, np.nan), -np.ones(40), np.zeros(40)],
                    mfd=["right", "x"], domain=["discrete", "continuous", "x"], d=ORDERS, iterations=ORDERS + [10**9],
                    tol=[-1.0, np.nan], refine=ORDERS + [10**9], stable=[True, False, "x", "enforce"],
                    basis=["partial_fraction", "polynomial", "x", None]), 40),
    # ---- engines.optimize ----------------------------------------------------------------
    "levenberg_marquardt": (optimize.levenberg_marquardt,
                            dict(resjac=_rosen_resjac, x0=np.array([-1.2, 1.0, 0.5]), max_iter=20, tol=1e-10,
                                 feasible=None, floor=0.0, step_tol=0.0, mu0=1e-4, mu_up=10.0, mu_down=10.0,
                                 mu_min=1e-12, max_tries=10, progress=None),
                            dict(resjac=[_rosen_resjac, None, 3], x0=[np.zeros(1), np.zeros(0), [np.inf], np.ones((2, 2))],
                                 max_iter=ORDERS + [10**9], tol=[-1.0, np.nan], feasible=[lambda x: False, 3],
                                 floor=[-1.0, 1e9], mu0=[0.0, -1.0], mu_up=[1.0, 0.5], max_tries=[0, 10**9],
                                 progress=[lambda it, V: None, 3], rest_tol=[-1.0, np.nan, 0.5],
                                 shrink=[-0.1, 1.0, np.nan, 0.25]), 30),
    "qr_r": (optimize.qr_r, dict(M=np.arange(12.0).reshape(4, 3), overwrite=False),
             dict(M=[np.zeros(3), np.full((3, 2), np.nan), np.ones((2, 2, 2)), "x", None, [[1, np.inf]]],
                  overwrite=[True, 3]), 20),
    "fit_max": (freqid.fit_max, dict(data=FD, na=2, nb=2, weight="inverse", domain=None, d=0, iterations=5,
                                     refine=3, tol=1e-6, stable=False, n_sides=16, margin=1e-3),
                dict(data=FREQDATA, na=ORDERS, nb=ORDERS, weight=["none", np.ones(3), np.zeros(40)],
                     domain=["continuous", "x"], iterations=ORDERS + [10**9], refine=ORDERS + [10**9],
                     stable=[True], n_sides=ORDERS + [10**9], margin=[-1.0, np.nan, 10.0],
                     basis=["partial_fraction", "polynomial", "x", None]), 30),
    "criterion": (freqid.criterion, dict(data=FD, model=G, weight="inverse", kind="ls"),
                  dict(data=FREQDATA, model=MODELS, weight=["none", np.ones(3)], kind=["max", "x"]), 30),
    "inverse_weight": (freqid_weights.inverse_weight, dict(data=FD, clip=1e-6),
                       dict(data=FREQDATA, clip=[0.0, -1.0, np.nan, 1e300]), 25),
    "weight_array": (freqid_weights.weight_array, dict(data=FD, weight="inverse", clip=1e-6),
                     dict(data=FREQDATA, weight=JUNK + [FD, FD22, np.ones(40), np.ones((1, 1, 40))]), 40),
    "smooth": (freqid_weights.smooth, dict(weight=FD, w_a=0.1, w_b=1.0, omega=None, k=3, element=None),
               dict(weight=FREQDATA + [np.ones(40)], w_a=[1.0, -1.0, np.nan, 1e300], w_b=[0.1, 1e-300, np.nan],
                    omega=OMEGAS, k=ORDERS, element=[(0, 0), (5, 5), 0, "x", (0, 0, 0)]), 40),
    "integrate": (freqid_weights.integrate, dict(weight=FD, w_a=0.1, w_b=1.0, omega=None, element=None),
                  dict(weight=FREQDATA + [np.ones(40)], w_a=[1.0, -1.0, np.nan], w_b=[0.1, np.nan], omega=OMEGAS,
                       element=[(0, 0), (5, 5), "x"]), 30),
    "differentiate": (freqid_weights.differentiate, dict(weight=FD, w_a=0.1, w_b=1.0, omega=None, element=None),
                      dict(weight=FREQDATA + [np.ones(40)], w_a=[1.0, -1.0, np.nan], w_b=[0.1, np.nan],
                           omega=OMEGAS, element=[(0, 0), (5, 5), "x"]), 30),
    "shape": (freqid_weights.shape, dict(weight=FD, w_a=0.1, w_b=1.0, w_drag=0.5, level_db=10.0, omega=None,
                                         profile="linear", element=None),
              dict(weight=FREQDATA + [np.ones(40)], w_a=[1.0, np.nan], w_b=[0.1, np.nan],
                   w_drag=[-1.0, 5.0, np.nan], level_db=[1e300, -1e300, np.nan, 1e4], omega=OMEGAS,
                   profile=["cubic", "x", None], element=[(0, 0), (5, 5)]), 30),
    "from_mvfr": (freqid_io.from_mvfr, dict(matrix=np.vstack([FD.H]), omega=W, Ts=1.0, name="x", layout="auto"),
                  dict(matrix=[FD22.H.reshape(2, -1), np.zeros((0, 0)), np.zeros((3, 40)), np.zeros((40, 7)), HUGE2]
                       + SIGNALS, omega=OMEGAS, Ts=[0.0, 1e-3, -1.0], layout=["vertical", "horizontal", "x"]), 40),
    "from_freqfunc": (freqid_io.from_freqfunc, dict(matrix=FF, Ts=1.0, name="x"),
                      dict(matrix=[FF[::-1], FF[:, [0, 0, 1]], np.c_[FF[:, 0], -FF[:, 1:]], np.zeros((0, 2)),
                                   np.zeros((5, 1)), np.r_[FF[:1] + 0.5, FF[1:]], np.r_[[[7, 3, 9999, 1, 1]], FF[1:]],
                                   np.r_[[[101, 1, 21]], [[np.nan, 1, 1]]], np.c_[W, FD.H], HUGE2] + SIGNALS, Ts=[0.0, 1e-3]), 40),
    "from_varying": (freqid_io.from_varying, dict(matrix=freqid_io.to_varying(FD), Ts=1.0, name="x"),
                     dict(matrix=[freqid_io.to_varying(FD22), np.zeros((0, 0)), np.zeros((5, 5)), np.ones((41, 2)),
                                  HUGE2] + SIGNALS, Ts=[0.0, 1e-3]), 40),
    "to_mvfr": (freqid_io.to_mvfr, dict(data=FD, layout="vertical"), dict(data=FREQDATA, layout=["horizontal", "x"]),
                20),
    "to_freqfunc": (freqid_io.to_freqfunc, dict(data=FD), dict(data=FREQDATA), 15),
    "to_varying": (freqid_io.to_varying, dict(data=FD), dict(data=FREQDATA), 15),
    # ---- engines.orttool -----------------------------------------------------------------
    "basis": (orttool.basis, dict(poles=[0.6, 0.6 + 0.2j, 0.6 - 0.2j], n=1, Ts=1.0),
              dict(poles=POLES, n=ORDERS + [10**9], Ts=[0.0, -1.0, np.nan]), 40),
    "inner": (orttool.inner, dict(poles=[0.5, 0.3], Ts=1.0), dict(poles=POLES, Ts=[0.0, -1.0]), 30),
    "laguerre": (orttool.laguerre, dict(a=0.5, n=4, Ts=1.0),
                 dict(a=[1.0, -1.0, 1.5, np.nan, 0.5j, [0.5, 0.2], 0.0], n=ORDERS + [10**9], Ts=[0.0]), 30),
    "kautz": (orttool.kautz, dict(pole_pair=(0.5 + 0.3j, 0.5 - 0.3j), n=2, Ts=1.0),
              dict(pole_pair=[(0.5 + 0.3j,), (1.0 + 1j, 1.0 - 1j), (0.5, 0.3), 0.5 + 0.3j, (np.nan, 0), (0.5 + 0.3j,
                                                                                                         0.5 + 0.3j)],
                   n=ORDERS + [10**9], Ts=[0.0]), 30),
    "basis_poles": (orttool.basis_poles, dict(source=[0.5, 0.3], Ts=None, name="poles"),
                    dict(source=POLES + [EST_ARX, EST_ORT], Ts=[0.0, 0.1, -1.0, 1e-300]), 30),
    "arx_poles": (orttool.arx_poles, dict(data=D_OPEN, order=2, max_radius=0.995),
                  dict(data=TIMEDATA, order=ORDERS, max_radius=[0.0, 1.0, 2.0, -1.0, np.nan]), 30),
    "stabilize_poles": (orttool.stabilize_poles, dict(poles=[0.5, 1.5], max_radius=0.995),
                        dict(poles=POLES, max_radius=[0.0, 1.0, 2.0, -1.0, np.nan]), 30),
    "basis_impulse_responses": (orttool.basis_impulse_responses, dict(poles=[0.5, 0.3], n=2, length=50),
                                dict(poles=POLES, n=ORDERS + [10**9], length=ORDERS + [10**9, MAX_SAMPLES + 1]), 30),
    "orttool.fit": (orttool.fit, dict(data=D_OPEN, poles=[0.6, 0.6], n=2, initial_conditions="auto", alpha0=True,
                                      covariance="sandwich", ic_range=(0.05, 0.95), sv_tol=1e-3),
                    dict(data=TIMEDATA, poles=POLES, n=ORDERS + [10**9],
                         initial_conditions=["none", [0, 1], [99], "x", [], np.array([True, False])],
                         alpha0=[False, "x"], covariance=["white", "none", "x"],
                         ic_range=[(0.9, 0.1), (0.0, 1.0), (-1, 2), 0.5, (np.nan, 1)], sv_tol=[-1.0, 0.0, 1e300]), 40),
    "initial_condition_test": (orttool.initial_condition_test, dict(data=D_OPEN, poles=[0.6, 0.6], n=2),
                               dict(data=TIMEDATA, poles=POLES, n=ORDERS), 25),
    "max_functions": (orttool.max_functions, dict(data=D_OPEN, poles=[0.6, 0.6], eps=0.01, initial_conditions=False),
                      dict(data=TIMEDATA, poles=POLES, eps=[0.0, -1.0, 1.0, 2.0, np.nan],
                           initial_conditions=[True, "x"]), 30),
    "iterate": (orttool.iterate, dict(data=D_OPEN, poles=[0.6, 0.6], n=2, iterations=2, reduce_to=2),
                dict(data=TIMEDATA, poles=POLES, n=ORDERS, iterations=ORDERS + [10**9], reduce_to=ORDERS,
                     method=["singular_perturbation", "x"], initial_conditions=["auto", "x"],
                     max_radius=[0.0, 2.0, np.nan]), 30),
    "frequency_uncertainty": (orttool.frequency_uncertainty, dict(estimate=EST_ORT, omega=W, level=1.0),
                              dict(estimate=[EST_ARX, None, G], omega=OMEGAS, level=[-1.0, 0.0, np.nan, 1e300]), 25),
    "magnitude_bounds": (orttool.magnitude_bounds, dict(estimate=EST_ORT, omega=W, level=3.0),
                         dict(estimate=[EST_ARX, None, G], omega=OMEGAS, level=[-1.0, 0.0, np.nan, 1e300]), 25),
    # ---- engines.reduce ------------------------------------------------------------------
    "hankel_singular_values": (reduce.hankel_singular_values, dict(sys=G), dict(sys=MODELS), 30),
    "balanced_truncation": (reduce.balanced_truncation, dict(sys=HIGH, order=3),
                            dict(sys=MODELS, order=ORDERS), 40),
    "singular_perturbation": (reduce.singular_perturbation, dict(sys=HIGH, order=3),
                              dict(sys=MODELS, order=ORDERS), 40),
    "frequency_weighted": (reduce.frequency_weighted, dict(sys=HIGH, order=3, input_weight=None, output_weight=None),
                           dict(sys=MODELS, order=ORDERS, input_weight=MODELS, output_weight=MODELS), 40),
    "approximate_realization": (reduce.approximate_realization, dict(sys=HIGH, order=3, n_markov=None, Ts=1.0),
                                dict(sys=MODELS + [np.ones(20), np.zeros(20), R1, np.ones((20, 2, 2)), HUGE],
                                     order=ORDERS, n_markov=ORDERS + [10**9], Ts=[0.0, -1.0, 0.1]), 40),
    "reduce": (reduce.reduce, dict(sys=HIGH, order=3, method="balanced_truncation"),
               dict(sys=MODELS, order=ORDERS, method=["singular_perturbation", "frequency_weighted",
                                                      "approximate_realization", "x", None]), 40),
    "stable_unstable_split": (reduce.stable_unstable_split, dict(sys=G), dict(sys=MODELS), 30),
    "bilinear": (reduce.bilinear, dict(sys=CONT, alpha=1.0, inverse=False),
                 dict(sys=MODELS, alpha=[0.0, -1.0, np.nan, 1e300], inverse=[True, "x"]), 30),
    # ---- engines.robust ------------------------------------------------------------------
    "RST": (robust.RST, dict(R=[1.0, -1.0], S=[0.5, -0.3], T=None),
            dict(R=SIGNALS + [[0.0, 1.0], [], [1e-300]], S=SIGNALS + [[]], T=SIGNALS + [[], [0.0]]), 40),
    "RST.from_lti": (robust.RST.from_lti, dict(C=C, T=None), dict(C=MODELS, T=SIGNALS + [[0.0]]), 25),
    "RST.from_dict": (robust.RST.from_dict, dict(d=RST_PID.to_dict()),
                      dict(d=[{}, {"R": [1]}, {"R": "x", "S": [1]}, {"R": [1], "S": [1], "T": [np.nan]}, None, []]),
                      20),
    "RST.to_lti": (_method("RST", "to_lti"), dict(obj=RST_PID, Ts=1.0),
                   dict(obj=RST_POOL[:4], Ts=[0.0, -1.0, np.nan]), 20),
    "PlantStructure.general": (robust.PlantStructure.general, dict(na=2, nb=2, d=1),
                               dict(na=ORDERS, nb=ORDERS, d=ORDERS), 30),
    "closed_loop_poly": (robust.closed_loop_poly, dict(theta=TH1, controller=MAG_K, structure="maglev"),
                         dict(theta=THETAS, controller=RST_POOL, structure=["general", (2, 2, 1), "x", None]), 30),
    "unmodeled_response": (robust.unmodeled_response, dict(data=MAG, controller=MAG_K, theta=TH1, structure="maglev",
                                                           reference=None),
                           dict(data=TIMEDATA, controller=RST_POOL, theta=THETAS, reference=SIGNALS), 30),
    "data_filter": (robust.data_filter, dict(data=MAG, controller=MAG_K, structure="armax", order=2, reference=None),
                    dict(data=TIMEDATA, controller=RST_POOL, structure=["arx", "oe", "x", None], order=ORDERS,
                         reference=SIGNALS), 30),
    "filtered_ls": (robust.filtered_ls, dict(data=MAG, controller=MAG_K, filter=MAGF, parametrization="maglev",
                                             skip=10),
                    dict(data=TIMEDATA, controller=RST_POOL,
                         filter=[MAGF.Ac, [1.0, -2.5, 1.2], [1.0], [0.0, 1.0], [1.0, np.nan], "x", None, G],
                         parametrization=[(2, 2, 1), (1, 1, 0), (60, 60, 1), "x", None], skip=ORDERS + [10**9]), 30),
    "validate": (robust.validate, dict(ls=LS, filt=MAGF, n_dominant=None, tol=0.05),
                 dict(ls=[None, MAGF], filt=[LS, None, [1.0, -0.5]], n_dominant=ORDERS, tol=[-1.0, np.nan]), 20),
    "compare_poles": (robust.compare_poles, dict(poles_model=[0.5, 0.3], poles_filter=[0.51, 0.29], n_dominant=None,
                                                 tol=0.05),
                      dict(poles_model=POLES, poles_filter=POLES, n_dominant=ORDERS, tol=[-1.0, np.nan, 0.0]), 30),
    "ellipsoid": (robust.ellipsoid, dict(ls=LS, confidence=0.99),
                  dict(ls=[None, MAGF, "x"], confidence=[0.0, 1.0, -1.0, np.nan, 1e-300, 1 - 1e-16]), 20),
    "Ellipsoid": (robust.Ellipsoid, dict(center=TH1, P=P2), dict(center=THETAS, P=PMATS), 30),
    "ellipsoid_from_covariance": (robust.ellipsoid_from_covariance,
                                  dict(theta=TH1, covariance=P2, confidence=0.99, structure="maglev"),
                                  dict(theta=THETAS, covariance=PMATS, confidence=[0.0, 1.0, np.nan, -1.0],
                                       structure=["nope", None, (2, 2, 1), 3]), 30),
    "boundary_poles": (robust.boundary_poles, dict(ell=ELL, controller=MAG_K, n=120, structure=None),
                       dict(ell=[None, P2, "x"], controller=RST_POOL, n=[0, 2, -1, 10**9, np.nan, 2.5],
                            structure=["nope", (2, 2, 1), 3]), 30),
    "DRegion": (robust.DRegion, dict(omega_min=0.05, zeta_min=0.7),
                dict(omega_min=[0.0, -1.0, np.pi, 4.0, np.nan, 1e300, 1e-300],
                     zeta_min=[0.0, 1.0, -0.1, np.nan, 1e-300]), 30),
    "DRegion.contains": (_method("DRegion", "contains"), dict(obj=REGION, z=[0.5, 0.9j]),
                         dict(z=[np.nan, [], HUGE, "x", np.zeros((2, 2)), 1e300, 0.0]), 20),
    "as_rst": (robust.as_rst, dict(name="controller", controller=MAG_K, Ts=None),
               dict(name=["K", ""], controller=[G, GC, None, "x", 3, np.ones(3), control.tf([1.0], [1.0, 1.0], 0.5)],
                    Ts=[TS, 2 * TS, -1.0, np.nan, 0.0, "x"]), 30),
    "diophantine": (robust.diophantine, dict(A=[1.0, -2.02, 1.0], B=[0.0, 0.92, 0.92], Ac=[1.0, -1.5, 0.7, -0.1],
                                             Rfix=1.0, Sfix=1.0),
                    dict(A=[[1.0], [0.0, 1.0], [1.0, np.nan], []] + SIGNALS, B=[[0.0], [1.0, -2.02, 1.0], []],
                         Ac=[[1.0], [0.0], [1.0] + [0.1] * 60], Rfix=[[1, -1], [0.0], [1, -2.02, 1.0]],
                         Sfix=[[1, 1], [0.0], []]), 40),
    "place": (robust.place, dict(theta=TH1, poles=[0.9, 0.6, 0.4, 0.2], structure="maglev", Rfix=[1, -1], Sfix=1.0,
                                 T="unit"),
              dict(theta=THETAS, poles=POLES, structure=["general", (2, 2, 1), "x"], Rfix=[[0.0], [1, -2.02, 1.0]],
                   Sfix=[[0.0], [1, 1]], T=["x", None, [1.0], "static"]), 40),
    "robust_margin": (robust.robust_margin, dict(controller=MAG_K, theta=TH1, P=P2, region=REGION, structure="maglev",
                                                 n=200, refine=True),
                      dict(controller=RST_POOL, theta=THETAS, P=PMATS + [ELL], region=REGIONS, n=ORDERS + [10**9],
                           refine=[False]), 40),
    "margin_profile": (robust.margin_profile, dict(controller=MAG_K, theta=TH1, P=P2, region=REGION, n=100),
                       dict(controller=RST_POOL, theta=THETAS, P=PMATS, region=REGIONS, n=ORDERS + [10**9]), 30),
    "sample_check": (robust.sample_check, dict(controller=MAG_K, ell=ELL, region=REGION, n=100, seed=0,
                                               surface_fraction=0.5),
                     dict(controller=RST_POOL, ell=[None, P2, robust.Ellipsoid(TH1, P2 * 1e300)], region=REGIONS,
                          n=ORDERS + [10**9], surface_fraction=[-1.0, 2.0, np.nan]), 30),
    "design": (robust.design, dict(theta=TH1, P=ELL, region=REGION, Rfix=[1, -1], Sfix=1.0, structure="maglev",
                                   target=1.05, n_grid=100, n_check=200, starts=1, maxfev=30, seed=0),
               dict(theta=THETAS, P=PMATS, region=REGIONS, Rfix=[[0.0], [1, -2.02, 1.0]], target=[-1.0, np.nan, 1e300],
                    n_grid=ORDERS + [10**9], n_check=ORDERS + [10**9], starts=ORDERS + [10**9],
                    maxfev=ORDERS + [10**9]), 12),
    "internal_model": (robust.internal_model, dict(data2=MAG, controller=MAG_K, theta2=TH1, deg_q=0, Rfix=1.0,
                                                   Sfix=(1.0, 1.0), structure="maglev", skip=20),
                       dict(data2=TIMEDATA, controller=RST_POOL, theta2=THETAS, deg_q=ORDERS,
                            Sfix=[(1.0,), (0.0, 0.0), 1.0, "x"], skip=ORDERS + [10**9]), 30),
    "unmodeled_comparison": (robust.unmodeled_comparison,
                             dict(data_before=MAG, data_after=MAG, controller_before=MAG_K, controller_after=MAG_K,
                                  theta=TH1, structure="maglev", skip=20),
                             dict(data_before=TIMEDATA, data_after=TIMEDATA, controller_before=RST_POOL,
                                  controller_after=RST_POOL, theta=THETAS, skip=ORDERS + [10**9]), 30),
}

# every public function of every engine module must be in the table (or be a plain dataclass)
_COVERED_ELSEWHERE = {"N4SID", "ElementFit",  # as "N4SID.fit"
                      "FAMILIES", "CRITERIA", "HVB_EU_REDUCTION",  # constants
                      # the paper's figures as a sentence (an int in, a str out): tests/test_robust_steps89.py
                      "paper_reduction_text",
                      "Scan",  # result of scan; its method as "Scan.structure"
                      # need a pool / cluster / scheduler timeouts: their bad input in tests/test_select.py
                      "map_chunks", "dask_client",
                      "ResidualTest", "Comparison", "RSTResponses", "BodeBands", "StepBands", "PoleEllipses",  # result types
                      "DataError", "Estimate", "nrmse_fit", "structure_from_dict", "CANCEL_TOL", "METHODS", "OBJECTS",
                      "LoopMagnitudes", "CorrelationMatrix",
                      "CoprimeFactors", "LoopSimulation", "CorrelationTest", "StepResponses", "Bode",
                      "FrequencyResponse", "PoleZero", "ImpulseResponse", "PredictionError", "PlantStructure",
                      "DataFilter", "FilteredLS", "Validation", "SampleCheck", "Design", "InternalModel",
                      "UnmodeledComparison", "LMResult",
                      "N_OMEGA", "DECADES",  # engines.lti constants
                      "Spectrum", "Prediction", "Shortest", "METHODS",  # engines.experiment result types
                      # the lab's registry (lab_plants, astrom_plant take no arguments: nothing to fuzz)
                      "LabPlant", "LAB_PLANTS", "ASTROM_TS", "FLEXIBLE_TS", "WAFER_TS", "lab_plants", "astrom_plant",
                      "maglev_controller", "MAGLEV_THETA", "MAGLEV_THETA2", "MAGLEV_ETA_I", "MAGLEV_TS",
                      # array kernels behind lti.minreal / lti.freqresp (fuzzed through those)
                      "minreal_abcd", "resolvent_response"}


def test_every_public_entry_point_is_fuzzed():
    covered = {fn for fn, *_ in ENTRIES.values()}
    names = {getattr(fn, "__name__", "") for fn in covered} | set(ENTRIES)
    missing = []
    for mod in (closid, closid_mimo, correlation, evaluate, freqid, freqid_io, freqid_weights, lti, optimize, orttool,
                reduce, robust, simulate, scenarios, experiment, subspace, select, validation, uncertainty, mimo, freqid_uncertainty):
        for n in mod.__all__:
            obj = getattr(mod, n)
            if n in _COVERED_ELSEWHERE or obj in covered or n in names:
                continue
            missing.append(f"{mod.__name__}.{n}")
    assert not missing, f"entry points without a fuzz case: {missing}"


# ============================================================================================
# the fuzz test: each entry point, base call with some arguments replaced by hostile values
# ============================================================================================
def _fuzz_kwargs(draw, base, pools):
    kw = dict(base)
    names = list(base) + [k for k in pools if k not in base]
    # replace 1..3 arguments (most bugs are one bad argument; combinations find the rest)
    k = draw(st.integers(1, min(3, len(names))))
    for name in draw(st.lists(st.sampled_from(names), min_size=k, max_size=k, unique=True)):
        # the object of a method call comes from its pool only (None.select is no engine bug)
        # flags get scalar junk, the argument-name labels of check helpers get strings
        junk = [] if name == "obj" else FLAG_JUNK if isinstance(base.get(name), bool) else \
            NAME_JUNK if name == "name" else JUNK
        choices = list(pools.get(name, [])) + junk
        if not choices:
            continue
        if junk is JUNK and draw(st.integers(0, 4)) == 0:
            kw[name] = draw(RANDOM_ARRAYS)     # random shape, dtype and values (NaN/inf included)
        else:
            kw[name] = draw(st.sampled_from(choices))
    return kw


# entry name -> reason: known bugs in files this fuzzer may not edit; strict=False, so a fix shows
# up as XPASS (all found so far are fixed; keep the mechanism for new findings)
XFAIL = {}
HUGE_XFAIL = {}
#: examples per entry point = table value x this (IDENTBOARD_FUZZ_SCALE=10 for a deep run outside CI)
EXAMPLES_SCALE = float(os.environ.get("IDENTBOARD_FUZZ_SCALE", "1.5"))


@pytest.mark.parametrize("entry", [
    pytest.param(e, marks=pytest.mark.xfail(strict=False, reason=XFAIL[e])) if e in XFAIL else e
    for e in sorted(ENTRIES)])
def test_fuzz_entry_point(entry):
    fn, base, pools, n = ENTRIES[entry]
    n = int(n * EXAMPLES_SCALE)
    # the base call itself must succeed: the fuzz cases are then "one step off a valid call"
    out = guard(fn, **base)
    assert not isinstance(out, DataError), f"base call of {entry} refused: {out}"

    @settings(max_examples=n, **FUZZ)
    @given(st.data())
    def run(data):
        kw = _fuzz_kwargs(data.draw, base, pools)
        guard(fn, **kw)

    run()


# ============================================================================================
# huge arrays: refused before any work (declared size over the limit, zero-stride views)
# ============================================================================================
HUGE_CASES = [
    ("TimeData u", lambda: TimeData(HUGE, HUGE)),
    ("TimeData 2-D", lambda: TimeData(HUGE2, HUGE2)),
    ("FreqData omega", lambda: FreqData(HUGE, HUGE)),
    ("FreqData H", lambda: FreqData(W, np.broadcast_to(np.complex128(1), (MAX_SAMPLES + 1,)))),
    ("ARX.fit arrays", lambda: estimate.ARX(2, 2, 1).fit(HUGE, HUGE)),
    ("FIR.fit arrays", lambda: estimate.FIR(2).fit(HUGE, HUGE)),
    ("spectral arrays", lambda: estimate.spectral(HUGE, HUGE)),
    ("N4SID.fit arrays", lambda: estimate.N4SID(2).fit(HUGE, HUGE)),
    ("open_loop u", lambda: simulate.open_loop(G, HUGE)),
    ("closed_loop r1", lambda: simulate.closed_loop(G, C, r1=HUGE)),
    ("closed_loop N", lambda: simulate.closed_loop(G, C, N=10**12)),
    ("prbs N", lambda: simulate.prbs(10**12)),
    ("multisine N", lambda: simulate.multisine(10**12)),
    ("white_noise N", lambda: simulate.white_noise(10**12)),
    ("white_noise channels", lambda: simulate.white_noise(10**6, channels=10**6)),
    ("square_wave N", lambda: simulate.square_wave(10**12, period=10)),
    ("lsim U", lambda: lti.lsim(G, HUGE)),
    ("freqresp omega", lambda: lti.freqresp(G, HUGE)),
    ("bode omega", lambda: evaluate.bode([G], HUGE)),
    ("step_responses n", lambda: evaluate.step_responses(G, C, n=10**12)),
    ("impulse_response n", lambda: evaluate.impulse_response(G, n=10**12)),
    ("default_omega n", lambda: evaluate.default_omega([G], n=10**12)),
    ("basis_impulse_responses length", lambda: orttool.basis_impulse_responses([0.5], 2, 10**12)),
    ("tf_q b", lambda: lti.tf_q(HUGE, [1.0])),
    ("RST R", lambda: robust.RST(HUGE, [1.0])),
    ("from_freqfunc", lambda: freqid_io.from_freqfunc(np.broadcast_to(0.5, (MAX_SAMPLES * 4 + 1, 2)))),
    ("from_mvfr", lambda: freqid_io.from_mvfr(HUGE2, HUGE)),
    ("approximate_realization markov", lambda: reduce.approximate_realization(HUGE, 2)),
    ("sample_check n", lambda: robust.sample_check(MAG_K, ELL, REGION, n=10**12)),
    ("DRegion.contains", lambda: REGION.contains(np.broadcast_to(0.5 + 0j, (MAX_SAMPLES * 4 + 1,)))),
]


@pytest.mark.parametrize("case", [
    pytest.param(c, marks=pytest.mark.xfail(strict=False, reason=HUGE_XFAIL[c[0]])) if c[0] in HUGE_XFAIL else c
    for c in HUGE_CASES], ids=[c[0] for c in HUGE_CASES])
def test_huge_input_refused_before_work(case):
    name, call = case
    with hang_guard(what=name), address_space_cap():
        try:
            call()
        except DataError as exc:
            assert str(exc).strip()
        except MemoryError:
            pytest.fail(f"{name}: the huge input was copied (MemoryError) before it was refused")
        except Exception as exc:
            pytest.fail(f"{name}: {type(exc).__name__}: {exc}")
        else:
            pytest.fail(f"{name}: a huge input was accepted")


# ============================================================================================
# random data sets and orders into the identification methods (singular, rank-deficient,
# badly scaled, very short data; absurd but allowed orders)
# ============================================================================================
@st.composite
def random_timedata(draw, refs=True):
    n = draw(st.integers(2, 300))
    kind = draw(st.sampled_from(["noise", "constant", "zero", "step", "scaled", "repeated", "closed", "mimo",
                                 "wrong Ts"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    if kind == "closed":
        return simulate.closed_loop(G, C, r1=rng.standard_normal(n), noise=0.1, seed=1)
    u = rng.standard_normal(n)
    y = rng.standard_normal(n)
    if kind == "constant":
        u = np.full(n, 3.0)
    elif kind == "zero":
        u, y = np.zeros(n), np.zeros(n)
    elif kind == "step":
        u = (np.arange(n) >= n // 2).astype(float)
    elif kind == "scaled":
        s = 10.0 ** draw(st.integers(-150, 150))
        u, y = u * s, y / s
    elif kind == "repeated":
        y = u.copy()
    elif kind == "mimo":
        u, y = np.c_[u, rng.standard_normal(n)], np.c_[y, u]
    elif kind == "wrong Ts":
        return TimeData(u, y, r1=u.copy(), Ts=0.1, name=kind)
    r1 = u.copy() if refs and draw(st.booleans()) else None
    r2 = y.copy() if refs and r1 is None else None
    return TimeData(u, y, r1=r1, r2=r2, name=kind)


ORDER = st.integers(0, 8)
IDENT = {
    "ARX": lambda d, o: estimate.ARX(o[0], o[1], o[2]).fit(d),
    "FIR": lambda d, o: estimate.FIR(o[0], o[2]).fit(d),
    "ARMAX": lambda d, o: estimate.ARMAX(o[0], o[1], o[3], o[2], maxiter=10).fit(d),
    "OE": lambda d, o: estimate.OE(o[1], o[0], o[2], maxiter=10).fit(d),
    "BJ": lambda d, o: estimate.BJ(o[1], o[3], o[3], o[0], o[2], maxiter=10).fit(d),
    "spectral": lambda d, o: estimate.spectral(d, lag=o[0] or None),
    "two_stage": lambda d, o: closid.two_stage(d, estimate.ARX(o[0], o[1], o[2]), sensitivity=estimate.FIR(o[3], 0),
                                               controller=C),
    "indirect": lambda d, o: closid.indirect(d, C, estimate.ARX(o[0], o[1], o[2])),
    "tailor_made": lambda d, o: closid.tailor_made(d, C, o[1], o[0], o[2], max_iter=10),
    "coprime": lambda d, o: closid.coprime(d, C, estimate.ARX(o[0], o[1], o[2])),
    "dual_youla": lambda d, o: closid.dual_youla(d, C, estimate.ARX(o[0], o[1], o[2])),
    "closid.spectral": lambda d, o: closid.spectral(d, C if o[3] % 2 else None, n_freq=16),
    "orttool.fit": lambda d, o: orttool.fit(d, [0.5] * max(o[0], 1), max(o[1], 1)),
    "max_functions": lambda d, o: orttool.max_functions(d, [0.5] * max(o[0], 1)),
    "arx_poles": lambda d, o: orttool.arx_poles(d, o[0]),
    "data_filter": lambda d, o: robust.data_filter(d.replace(Ts=scenarios.MAGLEV_TS), MAG_K, "armax", o[0]),
    "filtered_ls": lambda d, o: robust.filtered_ls(d.replace(Ts=scenarios.MAGLEV_TS), MAG_K, MAGF.Ac, (o[0], o[1], 1)),
    "correlation_test": lambda d, o: evaluate.correlation_test(G, C, d, maxlag=o[0] + 1),
    "prediction_error": lambda d, o: evaluate.prediction_error(G, d),
}


IDENT_XFAIL = {}


@pytest.mark.parametrize("method", [
    pytest.param(m, marks=pytest.mark.xfail(strict=False, reason=IDENT_XFAIL[m])) if m in IDENT_XFAIL else m
    for m in sorted(IDENT)])
def test_fuzz_identification_random_data(method):
    fn = IDENT[method]

    @settings(max_examples=int(20 * EXAMPLES_SCALE), **FUZZ)
    @given(random_timedata(), st.tuples(ORDER, ORDER, st.integers(0, 3), ORDER))
    def run(data, orders):
        guard(fn, data, orders)

    run()


@st.composite
def random_freqdata(draw):
    K = draw(st.integers(1, 60))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    discrete = draw(st.booleans())
    top = np.pi if discrete else 10.0 ** draw(st.integers(-3, 6))
    w = np.sort(rng.uniform(0, 1, K)) * top
    w = np.unique(w[w > 0])
    if w.size == 0:
        w = np.array([top / 2])
    kind = draw(st.sampled_from(["noise", "zero", "constant", "scaled", "model"]))
    H = rng.standard_normal(w.size) + 1j * rng.standard_normal(w.size)
    if kind == "zero":
        H = np.zeros(w.size, complex)
    elif kind == "constant":
        H = np.ones(w.size, complex)
    elif kind == "scaled":
        H = H * 10.0 ** draw(st.integers(-150, 150))
    elif kind == "model":
        H = lti.freqresp(G if discrete else GC, w)[0, 0]
    return FreqData(w, H, Ts=1.0 if discrete else None)


@pytest.mark.parametrize("method", ["fit_ls", "fit_max", "inverse_weight"])
def test_fuzz_freqid_random_data(method):
    fns = {"fit_ls": lambda d, na, nb: freqid.fit_ls(d, na, nb, iterations=5, refine=3),
           "fit_max": lambda d, na, nb: freqid.fit_max(d, na, nb, iterations=5, refine=3),
           "inverse_weight": lambda d, na, nb: freqid_weights.inverse_weight(d)}

    @settings(max_examples=int(25 * EXAMPLES_SCALE), **FUZZ)
    @given(random_freqdata(), ORDER, ORDER)
    def run(data, na, nb):
        guard(fns[method], data, na, nb)

    run()


# ============================================================================================
# work bounds: the largest allowed arguments end in time, larger ones are refused up front
# ============================================================================================
OVER_LIMIT = {
    "design starts x maxfev": lambda: robust.design(TH1, ELL, REGION, Rfix=[1, -1], starts=100, maxfev=10**6),
    "design n_grid": lambda: robust.design(TH1, ELL, REGION, Rfix=[1, -1], starts=3, maxfev=1000, n_grid=10**6),
    "design n_check": lambda: robust.design(TH1, ELL, REGION, Rfix=[1, -1], starts=100, n_check=10**7, maxfev=10),
    "sample_check n": lambda: robust.sample_check(MAG_K, ELL, REGION, n=10**7),
    "step_responses n": lambda: evaluate.step_responses(G, C, n=MAX_SAMPLES),
    "impulse_response n": lambda: evaluate.impulse_response(CONT, n=MAX_SAMPLES, Ts=0.01),
    "cancel_common_factors degree": lambda: closid.cancel_common_factors(np.r_[1.0, np.zeros(200)],
                                                                         np.r_[1.0, 0.5, np.zeros(199)]),
    "indirect huge orders": lambda: closid.indirect(
        simulate.closed_loop(G, C, r1=simulate.prbs(3000, seed=1), noise=0.1, seed=2), C, estimate.ARX(60, 60, 1)),
}


@pytest.mark.parametrize("case", sorted(OVER_LIMIT))
def test_work_bounds_refused_up_front(case):
    out = guard(OVER_LIMIT[case])   # a refusal after the work would meet the hang guard (or the bench)
    if case != "indirect huge orders":      # this one may also succeed (cancellation bounded by degree)
        assert isinstance(out, DataError), f"{case}: accepted"


def _counting(monkeypatch, module, name):
    """Replace ``module.name`` by a wrapper that counts its calls; returns the list of counts."""
    real, calls = getattr(module, name), [0]

    def counted(*args, **kwargs):
        calls[0] += 1
        return real(*args, **kwargs)
    monkeypatch.setattr(module, name, counted)
    return calls


def test_largest_allowed_responses_take_bounded_work(monkeypatch):
    """The largest allowed responses are computed with a bounded number of simulations (one per
    input channel, whatever n) and the largest allowed cancellation with at most one SVD per
    candidate degree: the work is counted, not timed."""
    from engines.evaluate import loop as ev_loop, responses as ev_responses

    sims = _counting(monkeypatch, ev_loop, "lsim")       # the modules that simulate
    out = guard(evaluate.step_responses, G, C, n=evaluate.MAX_RESPONSE_SAMPLES)
    assert not isinstance(out, DataError) and out.T.shape[0] == evaluate.MAX_RESPONSE_SAMPLES
    assert sims[0] == 2                     # SISO loop: one simulation per loop input (r, d)
    sims = _counting(monkeypatch, ev_responses, "lsim")
    out = guard(evaluate.impulse_response, G, n=evaluate.MAX_RESPONSE_SAMPLES)
    assert not isinstance(out, DataError) and out.h.shape[0] == evaluate.MAX_RESPONSE_SAMPLES
    assert sims[0] == 1
    svds = _counting(monkeypatch, np.linalg, "svd")
    deg = closid.siso.CANCEL_MAX_DEGREE
    out = guard(closid.cancel_common_factors, np.r_[1.0, np.full(deg, 0.1)], np.r_[1.0, np.full(deg, 0.05)])
    assert not isinstance(out, DataError)
    assert 1 <= svds[0] <= deg


# ============================================================================================
# the findings of earlier fuzz runs, as explicit regression cases (hypothesis may stop drawing them)
# ============================================================================================
FIXED_FINDINGS = {
    "weight omega str": lambda: freqid_weights.smooth(FD, 0.1, 1.0, omega="x"),
    "weight omega dict": lambda: freqid_weights.integrate(FD, 0.1, 1.0, omega={"a": 1}),
    "weight omega object": lambda: freqid_weights.differentiate(FD, 0.1, 1.0, omega=np.array([object(), 1])),
    "weight omega complex": lambda: freqid_weights.shape(FD, 0.1, 1.0, 0.5, 10.0, omega=1j),
    "weight omega huge": lambda: freqid_weights.smooth(np.ones(40), 0.1, 1.0, omega=HUGE),
    "weight ragged": lambda: freqid_weights.smooth([[1.0, 2.0], [3.0]], 0.1, 1.0, omega=W),
    "element np.int64": lambda: freqid_weights.smooth(FD, 0.1, 1.0, element=np.int64(2)),
    "element 0-d": lambda: freqid_weights.integrate(FD, 0.1, 1.0, element=np.array(0)),
    "element str": lambda: freqid_weights.integrate(FD22, 0.1, 1.0, element="ab"),
    "element dict": lambda: freqid_weights.integrate(FD22, 0.1, 1.0, element={"a": 0, "b": 0}),
    "level_db overflow": lambda: freqid_weights.shape(FD, 0.1, 1.0, 0.5, 1e300),
    "weight_array data int": lambda: freqid_weights.weight_array(3, "inverse"),
    "weight_array data 0-d": lambda: freqid_weights.weight_array(np.array(1.0), "none"),
    "weight_array data (0,6)": lambda: freqid_weights.weight_array(np.zeros((0, 6)), "none"),
    "weight_array weight huge": lambda: freqid_weights.weight_array(FD, HUGE),
    "from_freqfunc no columns": lambda: freqid_io.from_freqfunc(np.zeros((5, 0))),
    "from_freqfunc 2 columns": lambda: freqid_io.from_freqfunc(np.array([[101, 1], [1.0, 1.0]])),
    "FIR order 0-d float": lambda: estimate.FIR(np.array(2.5)),
    "ARX order 0-d negative": lambda: estimate.ARX(1, np.array(-1)),
    "ARX 2-D order": lambda: estimate.ARX(1, np.ones((2, 2), int)),
}


@pytest.mark.parametrize("case", sorted(FIXED_FINDINGS))
def test_fixed_findings_refused(case):
    out = guard(FIXED_FINDINGS[case])
    assert isinstance(out, DataError), f"{case}: accepted ({out!r:.100})"


def test_fixed_findings_accepted_correctly():
    # a 0-d integer array is one order
    est = estimate.FIR(np.array(3), np.int64(1)).fit(D_OPEN)
    assert est.settings["nb"] == 3 and est.settings["nk"] == 1 and est.parameters.size == 3
    assert guard(freqid_weights.smooth, FD, 0.1, 1.0, element=np.array([0, 0])).H.shape == FD.H.shape
    # an omega equal to the FreqData's own is accepted with any real dtype
    assert guard(freqid_weights.integrate, FD, 0.1, 1.0, omega=list(FD.omega)).K == FD.K


def test_armax_with_nb_zero_is_arma():
    """ARMAX(na, 0, nc, nk) is the ARMA model A z = C e for every nk (nk = 0 used to crash lfilter):
    the estimates agree for all nk and lie within 4 standard deviations of the truth (fixed seed)."""
    from scipy.signal import lfilter
    rng = np.random.default_rng(3)
    n = 4000
    u, e = rng.standard_normal(n), rng.standard_normal(n)
    y = lfilter([1.0, 0.5], [1.0, -0.7], e)
    ests = [estimate.ARMAX(1, 0, 1, nk=nk).fit(u, y) for nk in (0, 1, 3)]
    for est in ests:
        # same optimum from different starts (the long ARX of the start sees the delayed input)
        np.testing.assert_allclose(est.parameters, ests[0].parameters, rtol=0, atol=1e-4 * est.std.min())
        assert np.all(np.abs(est.parameters - [-0.7, 0.5]) < 4 * est.std), (est.parameters, est.std)
        assert not np.any(est.details["B"])
        assert not np.any(lti.freqresp(est.model, W))       # no input path
        zq = np.exp(-1j * W)                                # noise model C/A at q^-1 = e^{-iw}
        np.testing.assert_allclose(lti.freqresp(est.details["noise_model"], W)[0, 0],
                                   (1 + est.parameters[1] * zq) / (1 + est.parameters[0] * zq), rtol=1e-10)
    np.testing.assert_allclose(ests[0].details["C"], [1.0, ests[0].parameters[1]])
    np.testing.assert_allclose(ests[0].details["A"], [1.0, ests[0].parameters[0]])
