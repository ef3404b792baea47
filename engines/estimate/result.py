"""The result of every estimator of identboard: :class:`Estimate` (model, parameters, covariance —
computed on first use when deferred —, loss, fit, details) and :func:`nrmse_fit`.
"""
from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from .. import display as dsp
from ..lti import is_discrete, poles, stable_poles
from ..types import ArrayLike, FloatArray
from .lagged import _sqdist

__all__ = ["Estimate", "nrmse_fit", "settings_label"]

#: the order arguments of a structure's settings, in the order a label names them
_ORDER_KEYS = ("na", "nb", "nc", "nd", "nf", "nk", "nx")
#: models with more states are displayed without their poles (an eigenvalue problem per display)
_MAX_DISPLAY_STATES = 200


@dataclass
class Estimate:
    """Result of every estimation in identboard.

    Attributes
    ----------
    model : control.LTI or control.FrequencyResponseData
        The identified model (for CLOSID methods: the plant).
    method : str
        Short name of the method, e.g. ``"ARX"`` or ``"closid.indirect"``.
    settings : dict
        Orders and options the method was called with (JSON-serialisable values).
    parameters : ndarray or None
        Estimated parameter vector (SITB order: a, b, c, d, f).
    covariance : ndarray or None
        Covariance matrix of ``parameters``.
    loss : float or None
        Value of the criterion at the estimate (mean squared prediction error for PEM).
    fit : float or None
        NRMSE fit (%) of the simulated output to the measured output.
    details : dict
        Intermediate objects (polynomials, constructed signals, identified closed-loop object...).
    data_name : str
        Name of the data set the estimate came from.

    Notes
    -----
    An engine may leave part of ``covariance`` and ``details`` to be computed on first use
    (:meth:`defer`: FREQID's Gauss-approximation covariance costs as much as a small fit and
    scripts fitting many models often never read it); reading either attribute, ``repr``,
    comparison, ``dataclasses.replace``, copies, pickles and session files all see the complete
    values.
    """

    model: Any
    method: str
    settings: dict = field(default_factory=dict)
    parameters: np.ndarray | None = None
    covariance: np.ndarray | None = None
    loss: float | None = None
    fit: float | None = None
    details: dict = field(default_factory=dict)
    data_name: str = ""

    @property
    def std(self) -> FloatArray | None:
        """Standard deviations of the parameters (None without covariance)."""
        if self.covariance is None:
            return None
        return np.sqrt(np.clip(np.diag(self.covariance), 0, None))

    def defer(self, complete: Callable[[Estimate], None]) -> None:
        """Have ``complete(self)`` fill in ``covariance`` and/or ``details`` entries when either is
        first read (once; it reads and sets them like any caller)."""
        # one lock per estimate (not a field: no pickle, copy, replace or comparison sees it), set
        # before the pending function so a reader that sees the one finds the other
        self.__dict__["_lock"] = threading.RLock()
        self.__dict__["_pending"] = complete

    def complete(self) -> Estimate:
        """Compute what :meth:`defer` left for later now (nothing if nothing is pending); returns
        the estimate. For callers that want the cost in a known place, e.g. a worker thread."""
        self._complete()
        return self

    @property
    def deferred(self) -> bool:
        """True while part of ``covariance`` / ``details`` waits to be computed (:meth:`defer`)."""
        pending = self.__dict__.get("_pending")
        return pending is not None and pending is not _RUNNING

    def _repr_html_(self) -> str:
        """A compact table for Jupyter: method, structure, data, fit, loss, stability, poles,
        parameters (± std when the covariance is already there: a deferred one is not computed
        on display), settings collapsed."""
        rows: list[tuple[str, Any]] = [("method", self.method), ("structure", settings_label(self.settings)),
                                       ("data", self.data_name or "—"),
                                       ("fit", "—" if self.fit is None else f"{dsp.num(self.fit)} %"),
                                       ("loss", dsp.num(self.loss))]
        rows += _stability_rows(self.model)
        parts: list[Any] = [dsp.kv_table(rows)]
        if self.parameters is not None:
            parts.append(self._parameter_table(np.ravel(np.asarray(self.parameters))))
        if self.settings:
            parts.append(dsp.details("settings", dsp.kv_table((k, _short(v)) for k, v in self.settings.items())))
        return dsp.block(f"Estimate ({self.method})", *parts)

    def _parameter_table(self, par: np.ndarray) -> dsp.HTML:
        names = _parameter_names(self.settings, par.size)
        if self.deferred:   # reading covariance would run the deferred computation: say how instead
            return dsp.HTML(dsp.parameter_table(names, par)
                            + dsp.note("± std: call .std / .covariance (computed on first use)"))
        std = self.std
        return dsp.parameter_table(names, par, std if std is not None and std.size == par.size else None)

    def __getstate__(self) -> dict:
        # pickling and copying see the complete values (a pending function need not pickle)
        self._complete()
        return {k: v for k, v in self.__dict__.items() if k not in ("_pending", "_lock")}

    def _complete(self) -> None:
        if self.__dict__.get("_pending") is None:
            return
        with self.__dict__["_lock"]:   # two threads reading it: one computes, the other waits
            complete = self.__dict__.get("_pending")
            if complete is None or complete is _RUNNING:   # done, or read from inside complete
                return
            self.__dict__["_pending"] = _RUNNING
            try:
                complete(self)
            finally:
                del self.__dict__["_pending"]


_RUNNING = object()


def _deferred_field(name: str) -> property:
    """A dataclass field read through :meth:`Estimate._complete` (the value lives in __dict__)."""
    key = "_" + name

    def get(self: Estimate) -> Any:
        self._complete()
        return self.__dict__[key]

    def put(self: Estimate, value: Any) -> None:
        self.__dict__[key] = value
    return property(get, put, doc=f"See the class docstring ({name}).")


# after the dataclass has made __init__, __eq__ and __repr__, which go through the attributes
Estimate.covariance = _deferred_field("covariance")  # type: ignore[assignment]
Estimate.details = _deferred_field("details")  # type: ignore[assignment]


def settings_label(settings: dict) -> str:
    """The structure an estimate's ``settings`` name, as a short label: ``ARX(2,2,1)``,
    ``OE(2,2,1)`` (a CLOSID method's plant structure), ``na=4, nb=3`` (FREQID's degrees),
    ``4 basis functions of 2 poles`` (ORTTOOL), or ``"—"``.

    Examples
    --------
    >>> settings_label({"structure": "ARX", "na": 2, "nb": 2, "nk": 1})
    'ARX(2,2,1)'
    >>> settings_label({"structure": {"structure": "OE", "nb": 2, "nf": 2, "nk": 1}, "tol": 1e-6})
    'OE(2,2,1)'
    >>> settings_label({"na": 4, "nb": 3, "structure": False})
    'na=4, nb=3'
    """
    if not isinstance(settings, dict):
        return "—"
    st = settings.get("structure")
    if isinstance(st, dict):
        return settings_label(st)
    keys = [k for k in _ORDER_KEYS if k in settings]
    if isinstance(st, str):
        return f"{st}({','.join(str(settings[k]) for k in keys)})"
    if keys:
        return ", ".join(f"{k}={settings[k]}" for k in keys)
    if "n" in settings and isinstance(settings.get("poles"), list):   # ORTTOOL's basis
        return f"{settings['n']} basis functions of {len(settings['poles'])} poles"
    return "—"


def _parameter_names(settings: dict, n: int) -> list[str]:
    """SITB names ``a1 .. b_nk .. c1 .. d1 .. f1`` of a polynomial structure's parameters, else
    ``theta1 ..`` (also when the count does not match, e.g. several outputs)."""
    st = settings.get("structure")
    if isinstance(st, dict):
        return _parameter_names(st, n)
    names: list[str] = []
    if st in ("ARX", "ARMAX", "OE", "BJ", "FIR"):
        nk = int(settings.get("nk") or 0)
        for key, letter, first in (("na", "a", 1), ("nb", "b", nk), ("nc", "c", 1), ("nd", "d", 1), ("nf", "f", 1)):
            k = settings.get(key)
            if isinstance(k, int):
                names += [f"{letter}{first + i}" for i in range(k)]
    return names if len(names) == n else [f"theta{i + 1}" for i in range(n)]


def _stability_rows(model: Any) -> list[tuple[str, Any]]:
    """``stability`` and ``poles`` rows of a displayed model (none for a frequency response)."""
    if isinstance(model, control.FrequencyResponseData):
        return [("model", f"frequency response, {np.size(model.omega)} frequencies")]
    if not isinstance(model, control.LTI):
        return []
    if isinstance(model, control.TransferFunction):
        order = sum(np.size(d) - 1 for row in model.den for d in row)
    else:
        order = int(getattr(model, "nstates", 0) or 0)
    if order > _MAX_DISPLAY_STATES:
        return [("poles", f"order {order} (not computed on display)")]
    p = poles(model)
    discrete = is_discrete(model)
    n_unstable = int(np.count_nonzero(~stable_poles(p, discrete)))
    verdict = "stable" if n_unstable == 0 else f"unstable ({n_unstable} unstable pole{'s' * (n_unstable > 1)})"
    time = f"discrete, Ts = {dsp.num(model.dt)}" if discrete else "continuous"
    return [("stability", f"{verdict}; {time}"), ("poles", dsp.nums(np.round(p, 4), 4))]


def _short(value: Any, limit: int = 120) -> str:
    text = str(value)
    return text if len(text) <= limit else text[:limit - 1] + "…"


def nrmse_fit(z: ArrayLike, zhat: ArrayLike) -> float:
    """NRMSE fit in percent: ``100 (1 - ||z - zhat|| / ||z - mean(z)||)``.

    Examples
    --------
    >>> nrmse_fit([0.0, 2.0], [0.5, 1.5])
    50.0
    """
    z = np.asarray(z, float)
    zhat = np.asarray(zhat, float)
    if z.ndim == 1 and zhat.shape == z.shape:
        num = math.sqrt(_sqdist(z, zhat))
        den = math.sqrt(_sqdist(z, z.mean()))
    else:
        num = float(np.linalg.norm(z - zhat))
        den = float(np.linalg.norm(z - z.mean(axis=0)))
    if den == 0:
        return 0.0 if num > 0 else 100.0
    return float(100.0 * (1.0 - num / den))
