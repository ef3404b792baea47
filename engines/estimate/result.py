"""The result of every estimator of identboard: :class:`Estimate` (model, parameters, covariance —
computed on first use when deferred —, loss, fit, details) and :func:`nrmse_fit`.
"""
from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..types import ArrayLike, FloatArray
from .lagged import _sqdist

__all__ = ["Estimate", "nrmse_fit"]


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
