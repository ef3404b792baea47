"""CLOSID's closed-loop signals ([CL] §2; ALGORITHMS §1.1, §2.0): validated SISO data and controller
(``_Sig``, ``_Ctrl``), the reference ``r = r1 + C r2`` computed without running an unstable
controller, :func:`combined_excitation` and :func:`construct_signals` (the ``x`` and ``z`` of
each method).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy import signal

from ..checks import as_choice
from ..data import DataError, TimeData
from ..lti import check_lti, q_coeffs, stable_poles, tf_q
from ..poly import roots as _proots
from . import mimo as _mimo
from .mimo import OBJECTS
from ..types import FloatArray, LTIModel

__all__ = ["combined_excitation", "construct_signals"]


def _shift(s, k):
    """s delayed by k samples (zeros in front)."""
    if k == 0:
        return s
    out = np.zeros_like(s)
    if k < s.shape[0]:
        out[k:] = s[: s.shape[0] - k]
    return out


def _lags(s, lags):
    return np.column_stack([_shift(s, k) for k in lags]) if len(lags) else np.zeros((s.shape[0], 0))


def _filt(b, a, x):
    return signal.lfilter(np.asarray(b, float), np.asarray(a, float), x)


# ============================================================================================
# argument handling
# ============================================================================================
class _Sig:
    """Validated SISO closed-loop data."""

    def __init__(self, data):
        if not isinstance(data, TimeData):
            raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
        if not data.is_siso:
            raise DataError(f"data must be SISO (one u, one y) for CLOSID, got {data.nu} inputs "
                            f"and {data.ny} outputs")
        if data.r1 is None and data.r2 is None:
            raise DataError("data has no reference signal: closed-loop identification needs r1 "
                            "and/or r2 (the external excitation); add them to the TimeData")
        flat = (lambda a: None if a is None else np.asarray(a, float).reshape(-1))
        self.u, self.y = np.asarray(data.u, float).reshape(-1), np.asarray(data.y, float).reshape(-1)
        self.r1, self.r2 = flat(data.r1), flat(data.r2)
        self.Ts, self.name, self.N = float(data.Ts), data.name, data.N
        if not any(np.any(r != 0) for r in (self.r1, self.r2) if r is not None):
            raise DataError("the reference signals of data are identically zero: the loop is not "
                            "excited externally, so no closed-loop method can identify the plant")


class _Ctrl:
    """Validated controller C = n_c / d_c (q^-1 polynomials, equal length, d_c(0) = 1)."""

    def __init__(self, controller, Ts):
        check_lti("controller", controller, Ts=Ts, discrete=True, siso=True)
        try:
            nc, dc = q_coeffs(controller)
        except DataError as exc:
            raise DataError(f"controller: {exc}") from None
        self.sys = tf_q(nc, dc, Ts)
        self.nc, self.dc = nc, dc
        roots = _proots(dc)
        unst = ~stable_poles(roots, discrete=True)
        self.stable = not np.any(unst)
        self.du = np.real(np.poly(roots[unst])) if np.any(unst) else np.ones(1)
        self.ds = np.real(np.poly(roots[~unst])) if np.any(~unst) else np.ones(1)

    def w(self, sig):
        """w = d_c r1 + n_c r2 = d_c r: an FIR combination, safe for any controller."""
        out = np.zeros(sig.N)
        if sig.r1 is not None:
            out += _filt(self.dc, [1.0], sig.r1)
        if sig.r2 is not None:
            out += _filt(self.nc, [1.0], sig.r2)
        return out

    def settings(self):
        return {"num": self.nc.tolist(), "den": self.dc.tolist()}


def combined_excitation(data: TimeData, controller: LTIModel | None = None) -> tuple[FloatArray, FloatArray]:
    """The combined excitation ``r = r1 + C r2`` and the prefilter it needs.

    Returns ``(r_L, L)`` with ``r_L = L r`` and ``L`` an FIR polynomial in q^-1: ``L = 1`` when only
    ``r1`` is present or ``C`` is stable; otherwise ``L = d_u``, the factor of the controller
    denominator with the roots on or outside the unit circle, so that
    ``r_L = d_u r1 + (n_c / d_s) r2`` needs only stable filters ([CL] pitfall: never run ``r2``
    through an unstable controller). Objects identified from ``r`` are unchanged when their input
    and output are both filtered by ``L``.

    With no controller: ``r1`` if only r1 is present, ``r2`` if only r2 is present (a valid
    external excitation for the methods that do not need ``C``); both present needs ``controller``.

    Parameters
    ----------
    data : TimeData
    controller : control.LTI, optional

    Returns
    -------
    r_L : ndarray, shape (N,)
    L : ndarray
        FIR prefilter in ascending powers of q^-1.
    """
    sig = _Sig(data)
    if controller is None:
        if sig.r1 is not None and sig.r2 is not None:
            raise DataError("data has both r1 and r2: give the controller to form r = r1 + C r2")
        return _the_reference(sig).copy(), np.ones(1)
    ctrl = _Ctrl(controller, sig.Ts)
    return _reference(sig, ctrl)


def _the_reference(sig):
    """The one reference present (_Sig ensures there is one)."""
    r = sig.r1 if sig.r1 is not None else sig.r2
    assert r is not None  # for mypy: _Sig refuses data without r1 and r2
    return r


def _reference(sig, ctrl):
    if sig.r2 is None:
        return _the_reference(sig).copy(), np.ones(1)
    rL = _filt(ctrl.nc, ctrl.ds, sig.r2)
    if sig.r1 is not None:
        rL += _filt(ctrl.du, [1.0], sig.r1)
    return rL, ctrl.du


def _is_mimo(data):
    return isinstance(data, TimeData) and not data.is_siso


def construct_signals(data: TimeData, controller: LTIModel | None = None, method: str = "indirect",
                      object: str | None = None, auxiliary: str | LTIModel | None = None) -> dict[str, Any]:
    """Step 1 of a method for multivariable data: the object's input ``x`` and output ``z``.

    The same signals the method builds (and reports in ``details``) before identifying its
    object, for display before step 2.

    Parameters
    ----------
    data : TimeData
        Multivariable (p x m) closed-loop data.
    controller : control.LTI, optional
        Needed by indirect, coprime and dual-Youla.
    method : {"indirect", "two_stage", "coprime", "dual_youla", "spectral"}
    object : {"GS", "S", "T", "CS"}, optional
        Indirect only (see :func:`indirect`).
    auxiliary : control.LTI or str, optional
        Coprime / dual-Youla only.

    Returns
    -------
    dict
        ``x`` (N, .), ``z`` (N, .), ``x_name``, ``z_name``, ``object`` (its name).

    Examples
    --------
    >>> from engines.scenarios import mimo_experiment
    >>> d, info = mimo_experiment(seed=0, N=200)
    >>> s = construct_signals(d, info["controller"], "indirect", object="GS")
    >>> s["x"].shape, s["z"].shape, s["object"]
    ((200, 2), (200, 2), 'GS')
    """
    if not _is_mimo(data):
        raise DataError("construct_signals is for multivariable data; SISO data: combined_excitation or the "
                        "method's details")
    if object is not None:
        object = as_choice("object", object, OBJECTS)
    method = as_choice("method", method, ("indirect", "two_stage", "coprime", "dual_youla", "spectral"))
    return _mimo.construct(data, controller, method, object, auxiliary)
