"""Steps 8-9: the internal-model controller (12) with theta_Q from (13) ([HVB] §3, §6.5; ALGORITHMS §5.7)."""
from __future__ import annotations

from dataclasses import dataclass
import numpy as np
from scipy import signal
from ..checks import as_int
from ..data import DataError, TimeData
from ..poly import pdiv_exact as _pdiv_exact, padd as _padd, pmul as _pmul
from ..poly import roots as _roots, trim as _trimb
from .rst import RST, as_rst, _as_structure, _poly, _reference, _siso_data, _stable, closed_loop_poly, unmodeled_response
from .design import diophantine
from ..types import ArrayLike, LTIModel, StructureSpec
from .. import display as dsp
from .tables import poles_row, rst_rows


#: [HVB] §6.5's reductions of STD(e_u) by the internal-model controller, measured on the real
#: magnetic suspension, per deg Q (theta_Q = (q0 .. q_degQ): dim theta_Q = deg Q + 1): 1.7 % with
#: dim theta_Q = 1 (deg Q = 0), 18.66 % with dim theta_Q = 2 (deg Q = 1), both with R_fix = 1,
#: S_fix = 1 + q^-1, each against step 7's 0.1704e-4 m
HVB_EU_REDUCTION = {0: 1.7, 1: 18.66}


def paper_reduction_text(deg_q: int) -> str:
    """How [HVB] §6.5's STD(e_u) reduction compares, for a Q of degree ``deg_q``.

    Examples
    --------
    >>> paper_reduction_text(1)
    'the paper, on the real process: 18.66 % at deg Q = 1 (dim θ_Q = 2)'
    >>> paper_reduction_text(2)
    'the paper, on the real process: 1.7 % at deg Q = 0, 18.66 % at deg Q = 1; it reports no deg Q = 2'
    """
    if deg_q in HVB_EU_REDUCTION:
        return f"the paper, on the real process: {HVB_EU_REDUCTION[deg_q]:g} % at deg Q = {deg_q} (dim θ_Q = {deg_q + 1})"
    return ("the paper, on the real process: " + ", ".join(f"{v:g} % at deg Q = {k}" for k, v in HVB_EU_REDUCTION.items())
            + f"; it reports no deg Q = {deg_q}")


# --------------------------------------------------------------------------------------------
# steps 8-9: internal model
# --------------------------------------------------------------------------------------------
@dataclass
class InternalModel:
    """Result of :func:`internal_model` ([HVB] §3.2, eq. 12-13).

    Attributes
    ----------
    controller : RST
        ``R = (R1 - Q B_d S_fix) R_fix``, ``S = (S1 + Q A R_fix) S_fix``, T of the loop controller.
    theta_Q : ndarray
        ``(q0 .. q_degQ)``.
    R1, S1 : ndarray
        The particular solution (from the controller in the loop).
    eps, eps1, eps2 : ndarray
        Equation error and its two filtered versions of (13).
    std_before, std_after : float
        STD of ``e_u`` on the data for Q = 0 and for the estimated Q (in-sample, eq. 13).
    Ac : ndarray
        ``A_c(theta2, eta)`` of the controller in the loop.
    covariance, std : ndarray
        Covariance ``sigma^2 (Phi^T Phi)^-1`` of ``theta_Q`` (``sigma^2`` the residual variance
        of (13) with ``dim theta_Q`` degrees of freedom removed) and its standard deviations.
    e_before, e_after : ndarray
        ``e_u`` of (13) for Q = 0 (``eps1``) and for the estimated Q, from sample ``start`` on.
    start : int
        First sample used in the sums (``skip + deg_q``).
    particular : str
        ``"controller"`` when R_fix | R and S_fix | S of the loop controller (Q = 0 gives that
        controller), ``"recomputed"`` when the particular solution came from the Diophantine
        equation instead.
    poles_before, poles_after : ndarray
        Nominal closed-loop poles ``roots(A(theta2) R + B_d(theta2) S)`` with the loop
        controller and with the new one (equal: Q does not move them).
    pole_shift : float
        Largest distance between matched nominal poles (a check of the algebra, ~1e-12).
    """

    controller: RST
    theta_Q: np.ndarray
    R1: np.ndarray
    S1: np.ndarray
    eps: np.ndarray
    eps1: np.ndarray
    eps2: np.ndarray
    std_before: float
    std_after: float
    Ac: np.ndarray
    covariance: np.ndarray | None = None
    std: np.ndarray | None = None
    e_before: np.ndarray | None = None
    e_after: np.ndarray | None = None
    start: int = 0
    particular: str = "controller"
    poles_before: np.ndarray | None = None
    poles_after: np.ndarray | None = None
    pole_shift: float = 0.0

    def _repr_html_(self) -> str:
        names = [f"q{i}" for i in range(np.size(self.theta_Q))]
        rows = [("STD(e_u) before", dsp.num(self.std_before)), ("STD(e_u) after", dsp.num(self.std_after)),
                ("particular solution", self.particular), *rst_rows(self.controller)]
        if self.poles_after is not None:
            rows.append(poles_row("nominal closed-loop poles", self.poles_after))
        return dsp.block("Internal model (steps 8-9)", dsp.parameter_table(names, self.theta_Q, self.std), dsp.kv_table(rows))


def internal_model(data2: TimeData, controller: RST | LTIModel, theta2: ArrayLike, deg_q: int = 0,
                   Rfix: ArrayLike = 1.0, Sfix: ArrayLike = (1.0, 1.0), structure: StructureSpec = "maglev",
                   skip: int = 20) -> InternalModel:
    """Steps 8-9: the Q-parametrised controller of (12) with Q estimated from (13).

    Parameters
    ----------
    data2 : TimeData
        Second experiment, made with the robust controller in the loop (step 8).
    controller : RST or control.LTI
        The controller of that experiment; it is the particular solution ``{R1 R_fix, S1 S_fix}``
        (R_fix must divide R and S_fix must divide S; otherwise the particular solution is
        recomputed from the Diophantine equation with the same A_c).
    theta2 : array_like
        Plant re-estimated from data2 (steps 2-3 on the second experiment).
    deg_q : int
        ``deg Q`` (``dim theta_Q = deg_q + 1``).
    Rfix, Sfix : array_like
        Fixed factors kept by the new controller (the paper: ``R_fix = 1``, ``S_fix = 1 + q^-1``).
    structure : "maglev", (na, nb, d) or PlantStructure
    skip : int
        Start-up samples dropped from the sums.

    Returns
    -------
    InternalModel

    Notes
    -----
    ``A R + B_d S = (A R1 + B_d S1 S_fix) R_fix`` for every Q: the nominal closed-loop poles do
    not move; only the unmodeled response e_u is reshaped. ``eps = A(theta2) y - B_d(theta2) u``
    with its mean removed (R_fix = 1 has no integrator, ALGORITHMS §5.7).
    """
    u, y = _siso_data(data2)
    structure = _as_structure("structure", structure)
    theta2 = structure.check_theta("theta2", theta2)
    rst = as_rst("controller", controller, data2.Ts)
    deg_q = as_int("deg_q", deg_q, 0, 50)
    skip = as_int("skip", skip, 0, max(data2.N - 1, 0))
    Rfix = _trimb(_poly("Rfix", Rfix, monic=True))
    Rfix = Rfix / Rfix[0]
    Sfix = _trimb(_poly("Sfix", Sfix))
    A, B = structure.polys(theta2)
    Ac = closed_loop_poly(theta2, rst, structure)
    if not _stable(Ac):
        raise DataError("A_c(theta2, eta) is unstable: the model theta2 is not stabilised by the controller")
    R1 = _pdiv_exact(rst.R, Rfix)
    S1 = _pdiv_exact(rst.S, Sfix)
    particular = "controller"
    if R1 is None or S1 is None:
        R, S = diophantine(A, B, Ac, Rfix, Sfix)
        R1, S1 = _pdiv_exact(R, Rfix), _pdiv_exact(S, Sfix)
        particular = "recomputed"
    assert R1 is not None and S1 is not None  # diophantine's R, S contain Rfix, Sfix by construction
    eps = signal.lfilter(A, [1.0], y) - signal.lfilter(B, [1.0], u)
    eps = eps - eps[skip:].mean()
    eps1 = signal.lfilter(_pmul(R1, Rfix), Ac, eps)
    eps2 = signal.lfilter(_pmul(_pmul(B, Sfix), Rfix), Ac, eps)
    N = data2.N
    start = skip + deg_q
    if N - start <= deg_q + 2:
        raise DataError(f"internal_model: deg_q = {deg_q} needs more than {start + deg_q + 2} samples, got {N}")
    Phi = np.column_stack([np.concatenate([np.zeros(k), eps2[:N - k]]) for k in range(deg_q + 1)])[start:]
    target = eps1[start:]
    if np.any(np.sum(Phi * Phi, axis=0) == 0):
        raise DataError("internal_model: eps2 is identically zero (no unmodeled response in the data)")
    thQ, *_ = np.linalg.lstsq(Phi, target, rcond=None)
    Q = thQ
    Rn = _pmul(_padd(R1, -_pmul(Q, _pmul(B, Sfix))), Rfix)
    Sn = _pmul(_padd(S1, _pmul(Q, _pmul(A, Rfix))), Sfix)
    new = RST(_trimb(Rn), _trimb(Sn), rst.T)
    resid = target - Phi @ thQ
    dof = max(target.size - thQ.size, 1)
    cov = float(resid @ resid) / dof * np.linalg.pinv(Phi.T @ Phi)
    p_before, p_after, shift = _nominal_poles(theta2, rst, new, structure)
    return InternalModel(controller=new, theta_Q=thQ, R1=R1, S1=S1, eps=eps, eps1=eps1, eps2=eps2,
                         std_before=float(np.std(target)), std_after=float(np.std(resid)), Ac=Ac,
                         covariance=cov, std=np.sqrt(np.clip(np.diag(cov), 0, None)), e_before=target,
                         e_after=resid, start=start, particular=particular, poles_before=p_before,
                         poles_after=p_after, pole_shift=shift)


def _trim_small(p, rtol=1e-12):
    """Drop trailing coefficients that are round-off (the Q terms cancel in A R + B_d S)."""
    p = np.asarray(p, float)
    big = np.abs(p) > rtol * np.abs(p).max()
    return p[:np.flatnonzero(big)[-1] + 1]


def _nominal_poles(theta, old, new, structure):
    """Closed-loop poles of the model theta with the old and the new controller, matched."""
    a = _roots(_trim_small(closed_loop_poly(theta, old, structure)))
    b = _roots(_trim_small(closed_loop_poly(theta, new, structure)))
    if a.size != b.size:
        return a, b, float("inf")
    # greedy matching (few poles): each pole of a to the nearest unused pole of b
    left = list(b)
    shift = 0.0
    for z in a:
        k = int(np.argmin([abs(z - w) for w in left]))
        shift = max(shift, abs(z - left.pop(k)))
    return a, b, float(shift)


@dataclass
class UnmodeledComparison:
    """Result of :func:`unmodeled_comparison`: ``e_u`` of two controllers on the same reference.

    Attributes
    ----------
    t : ndarray
        Time (s) of the samples compared (after the start-up ``skip``).
    e_before, e_after : ndarray
        Unmodeled responses ``e_u = y - B_d T/A_c r`` ([HVB] (4)-(5)) of the two experiments.
    std_before, std_after : float
        Their standard deviations ([HVB] §6: STD(e_u)).
    reduction : float
        ``1 - std_after/std_before`` (the paper: 0.1866 on its maglev, §6.5).
    """

    t: np.ndarray
    e_before: np.ndarray
    e_after: np.ndarray
    std_before: float
    std_after: float
    reduction: float

    def _repr_html_(self) -> str:
        rows = [("STD(e_u) before", dsp.num(self.std_before)), ("STD(e_u) after", dsp.num(self.std_after)),
                ("reduction", f"{dsp.num(100 * self.reduction, 3)} %"), ("samples", np.size(self.t))]
        return dsp.block("Unmodeled response", dsp.kv_table(rows))


def unmodeled_comparison(data_before: TimeData, data_after: TimeData, controller_before: RST | LTIModel,
                         controller_after: RST | LTIModel, theta: ArrayLike, structure: StructureSpec = "maglev",
                         skip: int = 20) -> UnmodeledComparison:
    """STD(e_u) of two experiments on the same reference, for the same model theta ([HVB] §6.5).

    Parameters
    ----------
    data_before, data_after : TimeData
        The experiments with ``controller_before`` (e.g. the robust controller) and with
        ``controller_after`` (e.g. the internal-model controller); the same length, sampling
        period and reference r (rebuilt from r1/r2 and each controller's R, S, T).
    controller_before, controller_after : RST or control.LTI
    theta : array_like
        The model used for ``y_m`` in both (the paper: theta2 of the second experiment).
    structure : "maglev", (na, nb, d) or PlantStructure
    skip : int
        Start-up samples left out.

    Returns
    -------
    UnmodeledComparison

    Examples
    --------
    >>> from engines.scenarios import maglev_experiment, maglev_controller
    >>> d, _ = maglev_experiment(seed=3)
    >>> c = unmodeled_comparison(d, d, maglev_controller(), maglev_controller(), (2.0203, 0.9217))
    >>> round(c.reduction, 12)
    0.0
    """
    for nm, d in (("data_before", data_before), ("data_after", data_after)):
        if not isinstance(d, TimeData):
            raise DataError(f"{nm} must be a TimeData, got {type(d).__name__}")
    if data_before.N != data_after.N or data_before.Ts != data_after.Ts:
        raise DataError(f"the two experiments differ in length or sampling period ({data_before.N} samples at "
                        f"{data_before.Ts} s vs {data_after.N} at {data_after.Ts} s); the same reference is needed")
    skip = as_int("skip", skip, 0, max(data_before.N - 2, 0))
    k0 = as_rst("controller_before", controller_before, data_before.Ts)
    k1 = as_rst("controller_after", controller_after, data_after.Ts)
    r0 = _reference(data_before, k0, None)
    r1 = _reference(data_after, k1, None)
    scale = max(float(np.abs(r0).max()), 1e-300)
    if float(np.abs(r0 - r1).max()) > 1e-6 * scale:
        raise DataError("the two experiments do not share the reference r (rebuilt from r1/r2 with each "
                        "controller's R, S, T); STD(e_u) is compared on the same reference only")
    e0 = unmodeled_response(data_before, k0, theta, structure, reference=r0)[0][skip:]
    e1 = unmodeled_response(data_after, k1, theta, structure, reference=r0)[0][skip:]
    s0, s1 = float(np.std(e0)), float(np.std(e1))
    return UnmodeledComparison(t=data_before.t[skip:], e_before=e0, e_after=e1, std_before=s0, std_after=s1,
                               reduction=1.0 - s1 / s0 if s0 > 0 else 0.0)
