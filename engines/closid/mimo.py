"""Multivariable (p x m) closed-loop identification: the state-space side of :mod:`engines.closid`.

[DY] Van den Hof & de Callafon, "Multivariable closed-loop identification: from indirect
identification to dual-Youla parametrization" (ALGORITHMS §2.2 "Multivariable conditions",
"Stability results", §2.5, §6.7). The public functions of :mod:`engines.closid` dispatch here when
the data have more than one input or output (or when a SISO indirect fit asks for an object other
than ``"GS"``); SISO results of the polynomial code are unchanged.

Loop (ALGORITHMS §1.1): ``y = P u + v``, ``u = r1 + C (r2 - y)`` with ``P`` p x m and ``C`` m x p;
``r = r1 + C r2``. The four closed-loop transfers ([DY] notation in brackets):

=======  ===============================  ==========  =========================================
object   transfer                          excitation  reconstruction ([DY] Prop. 3.1)
=======  ===============================  ==========  =========================================
``GS``   ``P (I + C P)^-1``  [G_0]         r -> y      ``P = G (I - C G)^-1``        (no condition)
``S``    ``(I + C P)^-1``    [S_0]         r -> u      ``P = C^+ (S^-1 - I)``        (p <= m, left inverse)
``T``    ``P (I + C P)^-1 C`` [T_0]        r2 -> y     ``P = T (I - T)^-1 C^+``      (p >= m, right inverse)
``CS``   ``(I + C P)^-1 C``  [Q_0]         r2 -> u     ``P = Q^-1 - C^-1``           (p = m, det C != 0)
=======  ===============================  ==========  =========================================

``P = Q^-1 - C^-1`` is [DY] eq. (9) ``C^-1 [(Q C^-1)^-1 - I]`` multiplied out (the same rational
matrix; one inverse fewer). Everything is done on state-space realisations, so a one-sided inverse
``C^+`` must be proper: for a dynamic controller its feedthrough ``D_c`` must have the needed rank
(full row rank m for the right inverse, full column rank p for the left one, invertible for
``CS``); static gains use the Moore-Penrose inverse. This is a restriction of the state-space
route (an improper inverse could still give a proper plant); the refusal says so.

Numerical choices where the paper is silent:

* Signals driven by ``r = r1 + C r2`` never run ``r2`` through an unstable controller: ``C`` is
  split into stable and unstable modal parts (ordered real Schur form + Sylvester equation),
  ``d_u`` is the characteristic polynomial of the unstable part, and ``d_u r`` is formed from
  ``d_u r1``, the finite impulse response ``d_u C_u`` (Cayley-Hamilton) and ``d_u C_s r2``. Input
  and output of the object are both filtered by the scalar ``d_u``, which leaves it unchanged
  (the MIMO version of :func:`engines.closid.combined_excitation`).
* Coprime factors are the normalised ones by the discrete Riccati formulas
  (:func:`normalized_rcf`, :func:`normalized_lcf`); the dual-Youla and coprime signals use the
  left factors of ``C`` and ``G_x`` so that only stable filters are applied:
  ``x = (D_x + C N_x)^-1 r = Lambda^-1 (D~_c r1 + N~_c r2)``, ``Lambda = D~_c D_x + N~_c N_x``, and
  ``z = (D_c + G_x N_c)^-1 (y - G_x u) = Lambda~^-1 (M~_x y - N~_x u)``,
  ``Lambda~ = M~_x D_c + N~_x N_c``.
* The default auxiliary model for an unstable controller (:func:`stabilized_auxiliary`) is the
  observer-based compensator of the controller, ``G_x = F (zI - A_c - B_c F - L C_c - L D_c F)^-1 L``
  with the Riccati gains of the normalised factorisations; the loop (G_x, C) then has the poles
  ``eig(A_c + B_c F) u eig(A_c + L C_c)`` (separation principle).
* Reconstructed plants are minimal realisations (:func:`engines.lti.minreal`, relative tolerance
  ``tol``); orders before and after are reported.
"""
from __future__ import annotations

import dataclasses

from typing import Any, Callable

import control
import numpy as np
from scipy import linalg, signal

from ..checks import as_choice, as_int
from ..data import DataError, TimeData
from ..correlation import default_lag
from ..estimate.structures import Estimate
from ..lti import as_ss, check_lti, minreal, poles, stable_poles
from ..types import ComplexArray, FloatArray, JSONDict, LTIModel, Structure
from .mimo_algebra import (_RANK_TOL, _abcd, _feedback_pos, _hstack, _inverse, _mk,
                           _parallel, _pinv_ss, _series, _stable_ss, _static, _ts, _vstack,
                           _x_over_y, normalized_lcf, normalized_rcf, simulate,
                           stabilized_auxiliary)

__all__ = [
    "normalized_rcf", "normalized_lcf", "stabilized_auxiliary", "admissible_objects", "OBJECTS",
]

#: the four closed-loop transfers an indirect fit can start from ([DY] Prop. 3.1)
OBJECTS = ("GS", "S", "T", "CS")
_OBJECT_TEXT = {"GS": "r1 -> y, P (I + C P)^-1", "S": "r1 -> u, (I + C P)^-1",
                "T": "r2 -> y, P (I + C P)^-1 C", "CS": "r2 -> u, (I + C P)^-1 C"}
#: relative tolerance of the minimal realisation of the dual-Youla / coprime signal filters
_FILTER_TOL = 1e-10


# ============================================================================================
# validated data and controller
# ============================================================================================
class MSig:
    """Validated p x m closed-loop data (2-D arrays)."""

    def __init__(self, data: TimeData) -> None:
        if not isinstance(data, TimeData):
            raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
        if data.r1 is None and data.r2 is None:
            raise DataError("data has no reference signal: closed-loop identification needs r1 "
                            "and/or r2 (the external excitation); add them to the TimeData")
        N = data.N
        two = (lambda a: None if a is None else np.asarray(a, float).reshape(N, -1))
        self.u, self.y = np.asarray(data.u, float).reshape(N, -1), np.asarray(data.y, float).reshape(N, -1)
        self.r1, self.r2 = two(data.r1), two(data.r2)
        self.N, self.m, self.p, self.Ts, self.name = N, self.u.shape[1], self.y.shape[1], float(data.Ts), data.name
        if not any(np.any(r != 0) for r in (self.r1, self.r2) if r is not None):
            raise DataError("the reference signals of data are identically zero: the loop is not "
                            "excited externally, so no closed-loop method can identify the plant")

    def refs(self) -> tuple[FloatArray, list[str]]:
        """The present references side by side, and their names."""
        parts = [(n, r) for n, r in (("r1", self.r1), ("r2", self.r2)) if r is not None]
        return np.hstack([r for _, r in parts]), [n for n, _ in parts]


class MCtrl:
    """Validated m x p discrete controller in state space."""

    def __init__(self, controller: LTIModel, sig: MSig | _Dims) -> None:
        check_lti("controller", controller, Ts=sig.Ts, discrete=True)
        if controller.noutputs != sig.m or controller.ninputs != sig.p:
            raise DataError(f"controller must have {sig.m} outputs (one per plant input u) and {sig.p} "
                            f"inputs (one per plant output y) for these data, got {controller.noutputs} "
                            f"outputs x {controller.ninputs} inputs")
        try:
            S = as_ss(controller)
        except (ValueError, TypeError, np.linalg.LinAlgError) as exc:
            raise DataError(f"controller: no state-space realisation ({exc})") from None
        A, B, C, D = _abcd(S)
        self.sys = _mk(A, B, C, D, sig.Ts)
        self.A, self.B, self.C, self.D = A, B, C, D
        self.m, self.p, self.n = sig.m, sig.p, A.shape[0]
        self.stable = _stable_ss(self.sys)

    def rank_D(self) -> int:
        return int(np.linalg.matrix_rank(self.D, _RANK_TOL * max(np.abs(self.D).max(), 1e-300)))

    def settings(self) -> JSONDict:
        return {"A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(), "D": self.D.tolist()}

    def split(self) -> tuple[LTIModel, FloatArray, FloatArray, FloatArray]:
        """Stable and unstable modal parts ``C = C_s + C_u`` (``D`` in ``C_s``)."""
        n = self.n
        T, Z, k = linalg.schur(self.A, output="real", sort=lambda re, im: bool(stable_poles(complex(re, im), True)[0]))
        X = linalg.solve_sylvester(T[:k, :k], -T[k:, k:], -T[:k, k:]) if 0 < k < n else np.zeros((k, n - k))
        V = Z @ np.block([[np.eye(k), X], [np.zeros((n - k, k)), np.eye(n - k)]])
        Bt, Ct = np.linalg.solve(V, self.B), self.C @ V
        Cs = _mk(T[:k, :k], Bt[:k], Ct[:, :k], self.D, self.sys.dt)
        return Cs, T[k:, k:], Bt[k:], Ct[:, k:]

    def reference(self, sig: MSig) -> tuple[FloatArray, FloatArray]:
        """``(r_L, L)``: ``r_L = L (r1 + C r2)`` with the scalar FIR ``L = d_u`` (1 without r2 or
        for a stable controller); only stable filters are used."""
        r1 = sig.r1 if sig.r1 is not None else np.zeros((sig.N, self.m))
        if sig.r2 is None:
            return r1.copy(), np.ones(1)
        if self.stable:
            return r1 + simulate(self.sys, sig.r2), np.ones(1)
        Cs, Au, Bu, Cu = self.split()
        du = np.real(np.poly(np.linalg.eigvals(Au)))
        k = du.size - 1
        # d_u C_u is the FIR sum_j F_j q^-j (Cayley-Hamilton: d_u(A_u) = 0 ends it at degree k)
        h = [np.zeros((self.m, self.p))]
        Ak = np.eye(Au.shape[0])
        for _ in range(k):  # loop over the (few) unstable modes
            h.append(Cu @ Ak @ Bu)
            Ak = Ak @ Au
        F = [sum((du[i] * h[j - i] for i in range(j + 1)), np.zeros((self.m, self.p))) for j in range(k + 1)]
        out = signal.lfilter(du, [1.0], r1, axis=0)
        out += signal.lfilter(du, [1.0], simulate(Cs, sig.r2), axis=0)
        for j in range(1, k + 1):
            out[j:] += sig.r2[: sig.N - j] @ F[j].T
        return out, du


def admissible_objects(m: int, p: int, r1: bool = True, r2: bool = False,
                       controller_rank: int | None = None) -> list[str]:
    """The indirect objects ([DY] Prop. 3.1) that work for a p x m plant with these signals.

    Parameters
    ----------
    m, p : int
        Plant inputs and outputs.
    r1, r2 : bool
        Which references are present.
    controller_rank : int, optional
        Rank of the controller's feedthrough ``D_c`` (default: full, ``min(m, p)``); the
        one-sided inverses of the state-space route need it (module docstring).

    Returns
    -------
    list of str

    Examples
    --------
    >>> admissible_objects(2, 3, r1=True)
    ['GS']
    >>> admissible_objects(2, 3, r1=False, r2=True)
    ['GS', 'T']
    >>> admissible_objects(2, 2, r1=False, r2=True)
    ['GS', 'S', 'T', 'CS']
    """
    m, p = as_int("m", m, 1), as_int("p", p, 1)
    for nm, v in (("r1", r1), ("r2", r2)):
        if not isinstance(v, (bool, np.bool_)):
            raise DataError(f"{nm} must be True or False (whether that reference is present), got {v!r}")
    rk = min(m, p) if controller_rank is None else as_int("controller_rank", controller_rank, 0)
    out = ["GS"]
    if p <= m and rk >= p:     # driven by r = r1 + C r2 like GS ([DY] §3.2)
        out.append("S")
    if r2 and not r1 and p >= m and rk >= m:
        out.append("T")
    if r2 and not r1 and p == m and rk == m:
        out.append("CS")
    return out


# ============================================================================================
# object fit and reconstruction
# ============================================================================================
def fit_object(structure: Structure, x: FloatArray, z: FloatArray, Ts: float, what: str,
               realise: bool = True, **fit_kw: Any) -> tuple[Estimate, LTIModel | None]:
    """``structure.fit(x, z, Ts, **fit_kw)`` with the model as a state space of the right shape
    (``realise=False``: the Estimate alone, model as the structure returned it)."""
    if not hasattr(structure, "fit"):
        raise DataError(f"structure must be an estimator structure with .fit(x, z, Ts) (e.g. "
                        f"engines.estimate.ARX or FIR), got {type(structure).__name__}")
    xx = x[:, 0] if x.shape[1] == 1 else x
    zz = z[:, 0] if z.shape[1] == 1 else z
    try:
        est = structure.fit(xx, zz, Ts=Ts, **fit_kw)
    except DataError as exc:
        raise DataError(f"{what}: {exc}") from None
    model = est.model
    if not isinstance(model, control.LTI) or isinstance(model, control.FrequencyResponseData):
        raise DataError(f"{what}: the structure returned no parametric model")
    if not realise:
        return est, None
    S = as_ss(model)
    if S.noutputs != z.shape[1] or S.ninputs != x.shape[1]:
        raise DataError(f"{what}: the structure returned a {S.noutputs}x{S.ninputs} model, "
                        f"{z.shape[1]}x{x.shape[1]} is needed")
    return est, _mk(*_abcd(S), Ts)


def fit_rows(structure: Structure, x: FloatArray, z: FloatArray, Ts: float, what: str) -> tuple[Estimate, LTIModel]:
    """One multi-input single-output fit per channel of ``z`` (ARX/FIR: a common denominator per
    row), stacked into one state space. Used for the coprime object ``x -> (y, u)``: its McMillan
    degree ``n_P + n_C`` is below ``(p + m) na`` for any full left MFD of p + m outputs, so the
    stacked left-MFD ARX is overparametrised (singular on noise-free data) while the row models
    are not."""
    from ..estimate.structures import ARX, FIR
    from ..estimate.arx import left_mfd_ss
    if not isinstance(structure, (ARX, FIR)):
        return fit_object(structure, x, z, Ts, what)
    ests, rows = [], []
    for i in range(z.shape[1]):   # loop over the (few) output channels
        e, _ = fit_object(structure, x, z[:, i:i + 1], Ts, f"{what}, channel {i + 1}", realise=False)
        # realise A^-1 [B_1 .. B_m] from the polynomials (observer form), not via the MISO TF
        A = np.asarray(e.details["A"], float)
        B = np.asarray(e.details["B"], float).reshape(x.shape[1], -1)
        ests.append(e)
        rows.append(_mk(*_abcd(left_mfd_ss(A[None, None, :], B[None, :, :], Ts)), Ts))
    G = rows[0]
    for Ri in rows[1:]:
        G = _vstack(G, Ri)
    fits = [e.fit for e in ests]
    # a row without covariance, loss or fit leaves the stacked one without it (block_diag of a
    # None would give an object array)
    covs = [e.covariance for e in ests if e.covariance is not None]
    losses = [e.loss for e in ests if e.loss is not None]
    known = [f for f in fits if f is not None]
    est = Estimate(model=G, method=ests[0].method, settings=ests[0].settings,
                   parameters=np.concatenate([e.parameters for e in ests]),
                   covariance=linalg.block_diag(*covs) if len(covs) == len(ests) else None,
                   loss=float(np.mean(losses)) if len(losses) == len(ests) else None,
                   fit=float(np.mean(known)) if len(known) == len(fits) else None,
                   details={"rows": ests, "fit_per_output": fits}, data_name=ests[0].data_name)
    return est, G


def _dim_error(obj, why, adm):
    return DataError(f"object={obj!r} ({_OBJECT_TEXT[obj]}) cannot be used here: {why}. "
                     f"Admissible with these signals and this controller: {', '.join(repr(o) for o in adm)} "
                     "('GS' has no condition, [DY] Prop. 3.1)")


def check_object(obj: str, sig: MSig | _Dims, ctrl: MCtrl) -> tuple[str, list[str]]:
    """Refuse an object whose [DY] Prop. 3.1 condition or excitation is missing."""
    obj = as_choice("object", obj, OBJECTS)
    m, p = sig.m, sig.p
    rk = ctrl.rank_D()
    adm = admissible_objects(m, p, sig.r1 is not None, sig.r2 is not None, rk)
    inv = "" if ctrl.n == 0 else " (state-space route: the controller's feedthrough D_c must have this rank)"
    if obj == "S":
        if p > m:
            raise _dim_error(obj, f"the S reconstruction P = C^+ (S^-1 - I) needs p <= m (a left inverse "
                                  f"of the {m}x{p} controller), here p = {p} > m = {m}", adm)
        if rk < p:
            raise _dim_error(obj, f"the controller has no proper left inverse (rank {rk} < p = {p}){inv}", adm)
    elif obj == "T":
        if p < m:
            raise _dim_error(obj, f"the T reconstruction P = T (I - T)^-1 C^+ needs p >= m (a right "
                                  f"inverse of the {m}x{p} controller), here p = {p} < m = {m}", adm)
        if rk < m:
            raise _dim_error(obj, f"the controller has no proper right inverse (rank {rk} < m = {m}){inv}", adm)
    elif obj == "CS":
        if p != m:
            raise _dim_error(obj, f"the CS (Q) reconstruction P = C^-1 [(Q C^-1)^-1 - I] needs a square "
                                  f"loop, p = m, here p = {p}, m = {m}", adm)
        if rk < m:
            raise _dim_error(obj, f"the controller is not invertible (det C = 0{inv})", adm)
    if obj in ("T", "CS"):
        if sig.r2 is None:
            raise _dim_error(obj, f"{obj} is driven by r2 and the data have no r2", adm)
        if sig.r1 is not None:
            raise _dim_error(obj, f"{obj} is the r2 -> {'y' if obj == 'T' else 'u'} transfer, but r1 "
                                  "also excites the loop (the object input is then r = r1 + C r2)", adm)
    return obj, adm


def _oneside_inverse(ctrl, side):
    """Proper right (C C^+ = I) or left (C^+ C = I) inverse of the controller."""
    D = ctrl.D
    if side == "right":
        Dp = D.T @ np.linalg.inv(D @ D.T)
    else:
        Dp = np.linalg.inv(D.T @ D) @ D.T
    return _pinv_ss(ctrl.sys, Dp)


def reconstruct(obj: str, R: LTIModel, ctrl: MCtrl, tol: float) -> tuple[LTIModel, int, int]:
    """The plant from an identified object ([DY] Prop. 3.1), minimal with tolerance ``tol``."""
    m, p = ctrl.m, ctrl.p
    Cs = ctrl.sys
    if obj == "GS":
        P = _feedback_pos(R, Cs)
    elif obj == "S":
        X = _parallel(_inverse(R, "the identified S"), _static(np.eye(m), R.dt), -1.0)   # C P
        P = _series(X, _oneside_inverse(ctrl, "left"))
    elif obj == "T":
        X = _feedback_pos(R, _static(np.eye(p), R.dt))                                      # P C
        P = _series(_oneside_inverse(ctrl, "right"), X)
    else:  # CS
        P = _parallel(_inverse(R, "the identified CS (Q)"), _inverse(Cs, "the controller"), -1.0)
    G, n0, n1 = minreal(P, tol)
    return _mk(*_abcd(G), R.dt), n0, n1


def loop_poles(P: LTIModel, ctrl: MCtrl) -> ComplexArray:
    """Closed-loop poles of (P, C) as eigenvalues of the interconnection (hidden modes kept)."""
    from ..lti import loop_ss
    return poles(loop_ss(P, ctrl.sys))


def stability_report(obj: str, R: LTIModel, P: LTIModel, ctrl: MCtrl) -> tuple[bool, str, bool, float]:
    """``(guaranteed, reason, stabilized, max |closed-loop pole|)`` for [DY] Prop. 4.1 / Cor. 4.2-4.3."""
    obj_stable = _stable_ss(R)
    if obj == "GS" and ctrl.stable:
        g, why = obj_stable, ("C is stable, so P is stabilised by C iff the identified GS is stable "
                              f"([DY] Cor. 4.2a); GS is {'stable' if obj_stable else 'unstable'}")
    elif obj == "CS" and ctrl.n == 0 or (obj == "CS" and _inv_stable(ctrl)):
        g, why = obj_stable, ("m = p and C^-1 is stable, so P is stabilised by C iff the identified Q "
                              f"is stable ([DY] Cor. 4.2b); Q is {'stable' if obj_stable else 'unstable'}")
    elif obj == "GS":
        g, why = False, ("C is unstable: [DY] Cor. 4.3 needs [I - C G] G^+ stable, which the "
                         "parametrisation of G cannot impose (not checked a priori)")
    else:
        g, why = False, f"[DY] gives no a-priori stability result for the {obj} object"
    cl = loop_poles(P, ctrl)
    rad = float(np.abs(cl).max()) if cl.size else 0.0
    return g, why, bool(rad < 1.0), rad


def _inv_stable(ctrl):
    try:
        return _stable_ss(_inverse(ctrl.sys, "the controller"))
    except DataError:
        return False


def _finish(sig, method, model, obj_est, settings, details):
    return Estimate(model=model, method=method, settings=settings, parameters=obj_est.parameters,
                    covariance=obj_est.covariance, loss=obj_est.loss, fit=obj_est.fit,
                    details=details, data_name=sig.name)


# ============================================================================================
# the methods
# ============================================================================================
def _indirect_signals(sig, ctrl, obj):
    """Default object choice, its check, and ``(obj, admissible, x, z, prefilter)``."""
    if obj is None:
        obj = "GS"
        if sig.r1 is None and "T" in admissible_objects(sig.m, sig.p, False, True, min(sig.m, sig.p)):
            try:
                obj = check_object("T", sig, ctrl)[0]
            except DataError:
                obj = "GS"
    obj, adm = check_object(obj, sig, ctrl)
    if obj in ("GS", "S"):
        x, L = ctrl.reference(sig)
        z = signal.lfilter(L, [1.0], sig.y if obj == "GS" else sig.u, axis=0)
    else:
        x, L = sig.r2.copy(), np.ones(1)
        z = (sig.y if obj == "T" else sig.u).copy()
    return obj, adm, x, z, L


def indirect(sig: MSig, ctrl: MCtrl, structure: Structure, obj: str | None, tol: float,
             cb: Callable[[float, str], object], struct_settings: JSONDict) -> Estimate:
    """Indirect method for p x m data from any admissible object (see the module docstring)."""
    obj, adm, x, z, L = _indirect_signals(sig, ctrl, obj)
    cb(0.1, f"identify {obj} ({_OBJECT_TEXT[obj]})")
    est, R = fit_object(structure, x, z, sig.Ts, f"indirect (object {obj})")
    cb(0.9, "plant from the object ([DY] Prop. 3.1)")
    formula = {"GS": "P = G (I - C G)^-1", "S": "P = C^+ (S^-1 - I)", "T": "P = T (I - T)^-1 C^+",
               "CS": "P = Q^-1 - C^-1  (= C^-1 [(Q C^-1)^-1 - I])"}[obj]
    try:
        G, n0, n1 = reconstruct(obj, R, ctrl, tol)
    except DataError as exc:
        if obj not in ("S", "CS"):
            raise
        # S (r1 -> u) and CS (r2 -> u) are inverted, and u responds to r at once: say what to change
        raise DataError(f"indirect: {exc}{_feedthrough_hint(structure, f'The object {obj} (r -> u)')}") from None
    g, why, stab, rad = stability_report(obj, R, G, ctrl)
    return _finish(sig, "closid.indirect", G, est,
                   {"structure": struct_settings, "controller": ctrl.settings(), "tol": tol, "object": obj},
                   {"x": x, "z": z, "prefilter": L, "object": R, "object_name": obj, "object_estimate": est,
                    "admissible_objects": adm, "plant_formula": formula, "order_before": n0,
                    "order_after": n1, "stabilized": stab, "stabilized_guaranteed": g,
                    "stability_reason": why, "closed_loop_radius": rad, "object_stable": _stable_ss(R),
                    "steps": (f"construct x = {'r (r1 + C r2)' if obj in ('GS', 'S') else 'r2'}, "
                              f"z = {'y' if obj in ('GS', 'T') else 'u'}",
                              f"identify {obj}: x -> z", f"plant {formula}")})


def two_stage(sig: MSig, structure: Structure, sensitivity: Structure, cb: Callable[[float, str], object],
              struct_settings: JSONDict, sens_settings: JSONDict, ctrl: MCtrl | None = None) -> Estimate:
    """Two-stage method for p x m data: stage 1 fits all present references -> u (the m x m
    sensitivity for r1, ``(I + C P)^-1 C`` for r2, both for both), stage 2 the plant from the
    simulated noise-free input. No controller is needed."""
    xr, names = sig.refs()
    cb(0.05, "stage 1: sensitivity (" + ", ".join(names) + ") -> u")
    S_est, S = fit_object(sensitivity, xr, sig.u, sig.Ts, "stage 1 (sensitivity)")
    _check_sensitivity_stable(S, sensitivity)
    B = S_est.details.get("B") if S_est.method == "FIR" else None
    if B is not None and np.ndim(B) == 3:
        # FIR: x = sum_k B_k r(t - k) directly (its realisation has one nilpotent state per tap)
        x = np.zeros((sig.N, B.shape[0]))
        for i in range(B.shape[0]):        # loop over the (few) channel pairs
            for j in range(B.shape[1]):
                x[:, i] += signal.lfilter(B[i, j], [1.0], xr[:, j])
    else:
        x = simulate(S, xr)
    cb(0.5, "stage 2: plant x -> y")
    kw, stage2 = _stage2_options(structure, xr)
    est, P = fit_object(structure, x, sig.y, sig.Ts, "stage 2 (plant)", **kw)
    G, n0, n1 = minreal(P, 1e-9)
    G = _mk(*_abcd(G), sig.Ts)
    extra = {}
    if ctrl is not None:      # no a-priori result ([CL]); the closed-loop poles when C is known
        cl = loop_poles(G, ctrl)
        rad = float(np.abs(cl).max()) if cl.size else 0.0
        extra = {"stabilized": bool(rad < 1.0), "closed_loop_radius": rad, "stabilized_guaranteed": False}
    return _finish(sig, "closid.two_stage", G, est,
                   {"structure": struct_settings, "sensitivity": sens_settings, "controller": None},
                   {"x": x, "z": sig.y, "r": xr, "references": names, "prefilter": np.ones(1),
                    "stage2": stage2, "sensitivity": S_est, "object": G, "object_estimate": est, "order_before": n0,
                    "order_after": n1, **extra, "plant_formula": "G = G(theta)  (x = S_hat r, z = y)",
                    "steps": ("stage 1: identify S: r -> u; construct x = S_hat r, z = y",
                              "identify G: x -> z", "plant G = G(theta_hat)")})


def _stage2_options(structure: Structure, xr: FloatArray) -> tuple[dict[str, Any], str]:
    """Extra fit arguments of stage 2 and what they do.

    Stage 2's noise ``S_o H e`` has the closed-loop poles, so no innovation form of the plant's
    order describes it: N4SID's default (PBSID) levelled off there (issue 27 item 2: relative
    error 0.057, 0.022, 0.034 at N = 2k, 20k, 200k on an unstable 2x2 plant). An ``N4SID`` with
    method "auto" therefore gets the references as instruments (PI-MOESP, consistent for any
    noise independent of r); an explicit method is kept."""
    from ..estimate.subspace import N4SID
    if isinstance(structure, N4SID) and structure.method == "auto":
        return ({"instruments": xr},
                "N4SID: PI-MOESP with the references as instruments, no noise model (the noise "
                "S_o H e has the closed-loop poles)")
    return {}, "as the structure gives it"


def _check_sensitivity_stable(S, structure):
    p = poles(S)
    rad = float(np.abs(p).max()) if p.size else 0.0
    if rad >= 1.0:
        raise DataError(sensitivity_unstable_message(type(structure).__name__, rad))


def sensitivity_unstable_message(name: str, rad: float) -> str:
    """What happened in stage 1 of the two-stage method and what to do about it."""
    where = "on" if abs(rad - 1.0) < 1e-6 else "outside"
    return (f"stage 1: the {name} sensitivity estimate ended with a pole at |z| = {rad:.6g} ({where} the "
            "unit circle), so the noise-free input x = S_hat r cannot be simulated. The true sensitivity "
            "of a stable loop is stable: use an FIR sensitivity (always stable, e.g. FIR(40, 0)), or "
            f"lower the {name} denominator order or give more data so that the fit stays stable")


def _aux(auxiliary, ctrl, sig):
    if auxiliary is None or (isinstance(auxiliary, str) and auxiliary in ("zero", "deadbeat", "stabilized")):
        kind = auxiliary or ("zero" if ctrl.stable else "stabilized")
        if kind == "zero" and not ctrl.stable:
            raise DataError("auxiliary='zero' needs a stable controller (G_x = 0 must be stabilised by "
                            "C); use 'stabilized' or give a model")
        Gx = stabilized_auxiliary(ctrl.sys) if kind != "zero" else _static(np.zeros((sig.p, sig.m)), sig.Ts)
    elif isinstance(auxiliary, str):
        raise DataError(f"auxiliary must be 'zero', 'stabilized' (or 'deadbeat', its SISO name) or a "
                        f"p x m model, got {auxiliary!r}")
    else:
        check_lti("auxiliary", auxiliary, Ts=sig.Ts, discrete=True)
        if auxiliary.noutputs != sig.p or auxiliary.ninputs != sig.m:
            raise DataError(f"auxiliary must be {sig.p}x{sig.m} like the plant, got "
                            f"{auxiliary.noutputs}x{auxiliary.ninputs}")
        Gx = _mk(*_abcd(auxiliary), sig.Ts)
    return Gx


def _factors(ctrl, Gx):
    """Normalised factors of C and G_x and the two Lambda's (checked: C must stabilise G_x)."""
    Nc, Dc = normalized_rcf(ctrl.sys)
    Dct, Nct = normalized_lcf(ctrl.sys)
    Nx, Dx = normalized_rcf(Gx)
    Mxt, Nxt = normalized_lcf(Gx)
    Lam = _parallel(_series(Dx, Dct), _series(Nx, Nct))                 # D~_c D_x + N~_c N_x
    Lamt = _parallel(_series(Dc, Mxt), _series(Nc, Nxt))                # M~_x D_c + N~_x N_c
    Li, Lti = _inverse(Lam, "Lambda = D~_c D_x + N~_c N_x"), _inverse(Lamt, "M~_x D_c + N~_x N_c")
    if not (_stable_ss(Li) and _stable_ss(Lti)):
        raise DataError("the auxiliary model G_x is not stabilised by the controller (Lambda has a "
                        "zero on or outside the unit circle); choose another G_x")
    return {"Gx": Gx, "Nc": Nc, "Dc": Dc, "Dct": Dct, "Nct": Nct, "Nx": Nx, "Dx": Dx, "Mxt": Mxt,
            "Nxt": Nxt, "Lambda": Lam, "Lambda_tilde": Lamt, "Lambda_inv": Li, "Lambda_tilde_inv": Lti}


def _factor_signals(sig, ctrl, auxiliary):
    """Factors and the stable filters of the dual-Youla / coprime methods (module docstring)."""
    F = _factors(ctrl, _aux(auxiliary, ctrl, sig))
    Dct, Nct, Mxt, Nxt, Li, Lti = (F[k] for k in ("Dct", "Nct", "Mxt", "Nxt", "Lambda_inv", "Lambda_tilde_inv"))
    r1 = sig.r1 if sig.r1 is not None else np.zeros((sig.N, sig.m))
    r2 = sig.r2 if sig.r2 is not None else np.zeros((sig.N, sig.p))
    # the stacked filter realisations are far from minimal: reduce them first (stable, so
    # removing their exactly hidden modes changes nothing; the simulation costs O(n^2 N))
    Fx = minreal(_series(_hstack(Dct, Nct), Li), _FILTER_TOL)[0]
    Fz = minreal(_series(_hstack(Mxt, _parallel(_static(np.zeros((sig.p, sig.m)), sig.Ts), Nxt, -1.0)), Lti),
                 _FILTER_TOL)[0]
    x = simulate(Fx, np.hstack([r1, r2]))
    z = simulate(Fz, np.hstack([sig.y, sig.u]))
    return {**F, "x": x, "z": z}


class _Dims:
    """The dimensions (and which references are present) where MCtrl and check_object need no data."""

    r1: bool | None = None
    r2: bool | None = None

    def __init__(self, p, m, Ts):
        self.p, self.m, self.Ts = p, m, Ts


def plant_from_object(kind: str, R: LTIModel, controller: LTIModel, auxiliary: str | LTIModel | None = None,
                      tol: float = 1e-6, obj: str = "GS") -> tuple[LTIModel, int, int]:
    """Step 3 alone for p x m models: ``kind`` "dual_youla" (``R`` p x m, [DY] eq. 18, factors as
    in :func:`dual_youla`) or "indirect" (``R`` the object ``obj``, [DY] Prop. 3.1).
    Returns ``(P, order_before, order_after)``."""
    check_lti("R", R, discrete=True)
    Ts = _ts(R)
    Rs = _mk(*_abcd(R), Ts)
    if kind == "indirect":
        m = R.ninputs if obj in ("GS", "S") else controller.noutputs
        p = R.noutputs if obj in ("GS", "T") else controller.ninputs
        ctrl = MCtrl(controller, _Dims(p, m, Ts))
        want = {"GS": (p, m), "S": (m, m), "T": (p, p), "CS": (m, p)}[obj]
        if (R.noutputs, R.ninputs) != want:
            raise DataError(f"R ({obj}) must be {want[0]}x{want[1]} for this controller, got "
                            f"{R.noutputs}x{R.ninputs}")
        sig = _Dims(p, m, Ts)
        sig.r1, sig.r2 = (True, None) if obj in ("GS", "S") else (None, True)
        check_object(obj, sig, ctrl)
        return reconstruct(obj, Rs, ctrl, tol)
    ctrl = MCtrl(controller, _Dims(R.noutputs, R.ninputs, Ts))
    F = _factors(ctrl, _aux(auxiliary, ctrl, _Dims(R.noutputs, R.ninputs, Ts)))
    return dual_youla_plant(Rs, F, tol)


def dual_youla_plant(R: LTIModel, F: dict[str, LTIModel], tol: float) -> tuple[LTIModel, int, int]:
    """``P = (N_x + D_c R)(D_x - N_c R)^-1`` ([DY] eq. 18) from factor dict ``F``."""
    Xn = _parallel(F["Nx"], _series(R, F["Dc"]))
    Yd = _parallel(F["Dx"], _series(R, F["Nc"]), -1.0)
    P = _x_over_y(_vstack(Xn, Yd), Xn.noutputs)
    G, n0, n1 = minreal(P, tol)
    return _mk(*_abcd(G), R.dt), n0, n1


def dual_youla(sig: MSig, ctrl: MCtrl, structure: Structure, auxiliary: str | LTIModel | None, tol: float,
               cb: Callable[[float, str], object], struct_settings: JSONDict) -> Estimate:
    F = _factor_signals(sig, ctrl, auxiliary)
    cb(0.1, "identify the dual-Youla parameter R: x -> z")
    est, R = fit_object(structure, F["x"], F["z"], sig.Ts, "dual-Youla (object x -> z)")
    cb(0.9, "plant P = (N_x + D_c R)(D_x - N_c R)^-1")
    G, n0, n1 = dual_youla_plant(R, F, tol)
    cl = loop_poles(G, ctrl)
    rad = float(np.abs(cl).max()) if cl.size else 0.0
    obj_stable = _stable_ss(R)
    return _finish(sig, "closid.dual_youla", G, est,
                   {"structure": struct_settings, "controller": ctrl.settings(), "factors": "normalized",
                    "tol": tol, "auxiliary": {k: v.tolist() for k, v in zip("ABCD", _abcd(F["Gx"]))}},
                   {"x": F["x"], "z": F["z"], "object": R, "object_estimate": est, "auxiliary": F["Gx"],
                    "factors": {k: F[k] for k in ("Nc", "Dc", "Dct", "Nct", "Nx", "Dx", "Mxt", "Nxt")},
                    "Lambda_x": F["Lambda"], "plant_formula": "P = (N_x + D_c R)(D_x - N_c R)^-1",
                    "order_before": n0, "order_after": n1, "stabilized": bool(rad < 1.0),
                    "stabilized_guaranteed": obj_stable, "closed_loop_radius": rad,
                    "stability_reason": ("every stable R gives a plant stabilised by C ([DY] Prop. 5.1); "
                                         f"R is {'stable' if obj_stable else 'unstable'}"),
                    "object_stable": obj_stable,
                    "steps": ("construct x = (D_x + C N_x)^-1 r, z = (D_c + G_x N_c)^-1 (y - G_x u)",
                              "identify the dual-Youla parameter R: x -> z",
                              "plant P = (N_x + D_c R)(D_x - N_c R)^-1")})


def _factor_structure(structure: Structure) -> tuple[Structure, str]:
    """The structure the coprime factors are fitted with, and what was done to its feedthrough.

    ``D`` (``x -> u``) has a feedthrough by construction (``u`` responds to ``r`` at once through
    the controller's ``D_c``), so a state-space structure without one cannot represent it and
    ``N D^-1`` would be improper: an ``N4SID`` without feedthrough is fitted with it on (``N``'s
    estimated feedthrough is then near zero for a strictly proper plant).

    An ``N4SID`` with method "auto" is fitted with "pi-moesp" (past inputs ``x`` as instruments,
    consistent for any noise independent of ``r``; ``settings["factor_subspace"]`` and the object
    estimate's ``details["subspace"]`` say so): the noise of ``(y, u)`` has rank p (``u`` is
    ``r`` plus the controller's response to ``y``), so "auto" found the long ARX singular and
    took PO-MOESP, whose past outputs carry that coloured noise. Measured on the demo loop
    (``mimo_experiment``, noise 0.1, 3 seeds): "auto" 0.0190 -> 0.0078 at N = 2k -> 20k (and
    levelling off near 0.0054 in a seed sweep), "pi-moesp" 0.0138 -> 0.0038. An explicit method
    is kept.
    """
    from ..estimate.subspace import N4SID
    if isinstance(structure, N4SID):
        if structure.method == "auto":
            structure = dataclasses.replace(structure, method="pi-moesp")
        if not structure.feedthrough:
            return (dataclasses.replace(structure, feedthrough=True),
                    "turned on: the denominator factor D needs it (u responds to r at once)")
        return structure, "on, as given"
    if hasattr(structure, "nk"):
        return structure, f"as the structure's delay gives it (nk={structure.nk!r})"
    return structure, "as the structure gives it"


def _feedthrough_hint(structure: Structure, what: str = "The factor D (x -> u)") -> str:
    """What to choose when a fitted transfer that needs a direct term (the coprime factor ``D``,
    the indirect objects S and CS, each ``u`` responding to ``r`` at once) has a singular one."""
    if hasattr(structure, "nk"):
        nk = np.atleast_1d(np.asarray(structure.nk))
        if np.any(nk > 0):
            return (f". {what} needs a direct term: choose nk=0 for the structure "
                    f"{type(structure).__name__} (got nk={structure.nk!r})")
        return (f". {what} needs a direct term, which this {type(structure).__name__} "
                "fit did not find: excite more, or try N4SID(nx) with its feedthrough on")
    from ..estimate.subspace import N4SID
    if isinstance(structure, N4SID):
        if not structure.feedthrough:
            return f". {what} needs a direct term: choose N4SID(nx, feedthrough=True)"
        return (f". {what} needs a full-rank feedthrough; N4SID's was estimated "
                "rank deficient: check nx and the excitation")
    return (f". {what} needs a direct term: choose a structure with a feedthrough "
            f"(N4SID(nx), or ARX/FIR/OE with nk=0), not {type(structure).__name__} without one")


def coprime(sig: MSig, ctrl: MCtrl, structure: Structure, auxiliary: str | LTIModel | None, tol: float,
            cb: Callable[[float, str], object], struct_settings: JSONDict) -> Estimate:
    F = _factor_signals(sig, ctrl, auxiliary)
    z = np.hstack([sig.y, sig.u])
    sc = np.sqrt(np.mean(z ** 2, axis=0))
    if np.any(sc == 0):
        raise DataError("coprime: a channel of y or u is identically zero")
    structure, feed = _factor_structure(structure)
    cb(0.1, "identify (N, D): x -> (y, u)")
    est, ND = fit_rows(structure, F["x"], z / sc, sig.Ts, "coprime (object x -> (y, u))")
    A, B, C, D = _abcd(ND)
    ND = _mk(A, B, sc[:, None] * C, sc[:, None] * D, sig.Ts)       # undo the channel scaling
    cb(0.9, "plant P = N D^-1")
    try:
        P = _x_over_y(ND, sig.p)
    except DataError as exc:
        raise DataError(f"coprime: {exc}{_feedthrough_hint(structure)}") from None
    G, n0, n1 = minreal(P, tol)
    G = _mk(*_abcd(G), sig.Ts)
    cl = loop_poles(G, ctrl)
    rad = float(np.abs(cl).max()) if cl.size else 0.0
    Nh = _mk(A, B, sc[:sig.p, None] * C[:sig.p], sc[:sig.p, None] * D[:sig.p], sig.Ts)
    Dh = _mk(A, B, sc[sig.p:, None] * C[sig.p:], sc[sig.p:, None] * D[sig.p:], sig.Ts)
    return _finish(sig, "closid.coprime", G, est,
                   {"structure": struct_settings, "controller": ctrl.settings(), "factors": "normalized",
                    "tol": tol, "auxiliary": {k: v.tolist() for k, v in zip("ABCD", _abcd(F["Gx"]))},
                    "factor_feedthrough": feed,
                    "factor_subspace": est.details.get("subspace") if isinstance(est.details, dict) else None},
                   {"x": F["x"], "z": z, "object": (Nh, Dh), "factor_feedthrough": feed, "N": Nh, "D": Dh, "object_estimate": est,
                    "auxiliary": F["Gx"], "Lambda_x": F["Lambda"], "plant_formula": "P = N D^-1",
                    "order_before": n0, "order_after": n1, "stabilized": bool(rad < 1.0),
                    "stabilized_guaranteed": False, "closed_loop_radius": rad,
                    "stability_reason": "no a-priori result for the coprime-factor method (ALGORITHMS pitfall 8)",
                    "scales": sc,
                    "steps": ("construct x = (D_x + C N_x)^-1 r, z = (y, u)",
                              "identify (N, D): x -> (y, u)", "plant P = N D^-1")})


def lag_window(N: int, lag: int | None, n_freq: int) -> tuple[int, int, FloatArray, FloatArray, ComplexArray]:
    """Blackman-Tukey grid: lag ``M`` (default :func:`engines.correlation.default_lag`, growing like
    ``N^(1/5)``), ``K`` frequencies ``pi k / K``, the Hamming lag window and the DFT matrix ``E``
    (K x 2M+1)."""
    from ..checks import as_int
    M = default_lag(N) if lag is None else as_int("lag", lag, 1, N - 1)
    if M < 1:
        raise DataError(f"spectral: N = {N} samples are too few for a lag window (need N >= 10)")
    K = as_int("n_freq", n_freq, 1, 100_000)
    wn = np.pi * np.arange(1, K + 1) / K
    tau = np.arange(-M, M + 1)
    win = 0.54 + 0.46 * np.cos(np.pi * tau / M)
    return M, K, wn, win, np.exp(-1j * np.outer(wn, tau))


def spectral(sig: MSig, lag: int | None, n_freq: int, period: int | None, cb: Callable[[float, str], object],
             xcovs: Callable[..., Any]) -> Estimate:
    """``G = Phi_yx Phi_ux^+`` with ``x`` all present references stacked (exact when ``Phi_ux`` has
    full row rank m; no controller needed)."""
    from ..checks import as_int
    xr, names = sig.refs()
    nx, N, p, m = xr.shape[1], sig.N, sig.p, sig.m
    if nx < m:
        raise DataError(f"spectral: {nx} reference channel(s) cannot identify a plant with m = {m} "
                        "inputs (Phi_ux needs rank m); excite with r1 (m channels)")
    out = np.hstack([sig.y, sig.u])
    if period is None:
        M, K, wn, win, E = lag_window(N, lag, n_freq)
        cb(0.3, "cross-covariances")
        Phi = np.empty((K, p + m, nx), complex)
        for j in range(nx):   # loop over reference channels
            covs = xcovs(xr[:, j], [out[:, i] for i in range(p + m)], M)
            Phi[:, :, j] = (E @ (win * np.array(covs)).T)
        settings = {"method": "blackman-tukey", "lag": M, "n_freq": K}
    else:
        P = as_int("period", period, 2, N)
        Kp = N // P
        keep = Kp - 1 if Kp >= 2 else Kp
        seg = slice(N - keep * P, N)
        Xf = np.fft.rfft(xr[seg].reshape(keep, P, nx), axis=1)
        Of = np.fft.rfft(out[seg].reshape(keep, P, p + m), axis=1)
        Pxx = np.mean(np.sum(np.abs(Xf) ** 2, axis=2), 0)
        lines = np.flatnonzero(Pxx > 1e-10 * Pxx.max())
        lines = lines[lines > 0]
        if lines.size == 0:
            raise DataError("spectral: the references excite no frequency line in the period")
        Phi = np.einsum("kfi,kfj->fij", Of, Xf.conj())[lines] / keep
        wn = 2 * np.pi * lines / P
        settings = {"method": "periodic", "period": P, "periods_used": keep}
    Pyx, Pux = Phi[:, :p], Phi[:, p:]
    sv = np.linalg.svd(Pux, compute_uv=False)
    if np.any(sv[:, -1] <= 1e-10 * sv[:, 0]) if sv.shape[1] else True:
        raise DataError("spectral: the input is not excited in all m directions by the references at "
                        "some frequency (Phi_ux rank-deficient); with a periodic excitation every input "
                        "channel needs its own excited lines or independent periods")
    H = Pyx @ np.linalg.pinv(Pux)
    omega = wn / sig.Ts
    model = control.FrequencyResponseData(np.moveaxis(H, 0, 2), omega, dt=sig.Ts)
    cb(1.0, "done")
    return Estimate(
        model=model, method="closid.spectral", settings=settings, data_name=sig.name,
        details={"x": xr, "z": out, "references": names, "omega": omega, "Phi_yr": Pyx, "Phi_ur": Pux,
                 "object": {"r_to_y": Pyx, "r_to_u": Pux}, "plant_formula": "G = Phi_yr Phi_ur^+",
                 "steps": ("construct x = (r1, r2), z = (y, u)", "spectral estimates Phi_yr, Phi_ur",
                           "plant G = Phi_yr Phi_ur^+")})


def construct(data: TimeData, controller: LTIModel | None, method: str, obj: str | None = None,
              auxiliary: str | LTIModel | None = None) -> dict[str, Any]:
    """Step 1 alone: the signals ``x``, ``z`` a method would identify its object from."""
    sig = MSig(data)
    ctrl = None if controller is None else MCtrl(controller, sig)
    if method in ("indirect", "coprime", "dual_youla") and ctrl is None:
        raise DataError(f"closid.{method} needs the controller")
    if method == "indirect":
        obj, adm, x, z, _ = _indirect_signals(sig, ctrl, obj)
        return {"x": x, "z": z, "x_name": "r" if obj in ("GS", "S") else "r2",
                "z_name": "y" if obj in ("GS", "T") else "u", "object": obj, "admissible": adm}
    if method in ("coprime", "dual_youla"):
        F = _factor_signals(sig, ctrl, auxiliary)
        if method == "coprime":
            return {"x": F["x"], "z": np.hstack([sig.y, sig.u]), "x_name": "x", "z_name": "(y, u)",
                    "object": "(N, D)"}
        return {"x": F["x"], "z": F["z"], "x_name": "x", "z_name": "z", "object": "R"}
    if method in ("two_stage", "spectral"):
        xr, names = sig.refs()
        return {"x": xr, "z": sig.u if method == "two_stage" else np.hstack([sig.y, sig.u]),
                "x_name": "(" + ", ".join(names) + ")", "z_name": "u" if method == "two_stage" else "(y, u)",
                "object": "S (stage 1)" if method == "two_stage" else "spectra"}
    raise DataError(f"method must be one of 'indirect', 'two_stage', 'coprime', 'dual_youla', 'spectral' for "
                    f"multivariable data (tailor-made is SISO), got {method!r}")


def to_siso_tf(G: LTIModel) -> LTIModel:
    """A 1 x 1 state space as the q^-1 transfer function the SISO code returns."""
    from ..lti import tf_q
    tf = control.ss2tf(G) if G.nstates else control.tf([[G.D[0, 0]]], [[1.0]], G.dt)
    num = np.atleast_1d(np.asarray(tf.num[0][0], float))
    den = np.atleast_1d(np.asarray(tf.den[0][0], float))
    num = np.concatenate([np.zeros(den.size - num.size), num]) if num.size < den.size else num
    return tf_q(num / den[0], den / den[0], G.dt)
