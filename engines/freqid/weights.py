"""FREQID frequency weightings and the weighting-editor operations ([FQ] §3.2; ALGORITHMS §3.7).

A weighting has the shape of the data (one ``p x m`` array per frequency) and is applied element
by element (Schur weighting, [MFD] eq. 4). The default is the inverse of the data, so that the fit
minimises a relative error.

The editor operations of FREQID (smooth, integrate, differentiate, drag with a Shape profile) are
not defined in [FQ]; the definitions below are the proposals of ALGORITHMS §3.7. They all act on
``|S|`` on a log-log scale, only inside the marked interval ``[w_a, w_b]`` (rad/s), and only on the
selected element (``element=(i, j)``; all elements when None). Each takes the weighting either as
an array of the data's shape (then ``omega`` is required) or as a :class:`FreqData`, and returns
the same kind of object.
"""
from __future__ import annotations

import numpy as np

from ..checks import as_choice, as_complex_array, as_float, as_int, as_real_array
from ..data import DataError, FreqData
from ..types import ArrayLike, FloatArray

__all__ = ["inverse_weight", "weight_array", "smooth", "integrate", "differentiate", "shape"]


def inverse_weight(data: FreqData, clip: float = 1e-6) -> FloatArray:
    """The default FREQID weighting ``S_ij(w) = 1 / |G_ij(w)|`` (relative error, [FQ] §3.1).

    Parameters
    ----------
    data : FreqData
    clip : float
        Values of ``|G_ij|`` below ``clip * max_w |G_ij|`` are raised to that level before
        inverting (pitfall 21: notches and weak couplings would otherwise dominate the fit).

    Returns
    -------
    ndarray, real, the shape of ``data.H``

    Raises
    ------
    DataError
        If the data contain exact zeros (inverse weighting is undefined there; use ``"none"`` or an
        explicit weighting).

    Examples
    --------
    >>> import numpy as np
    >>> inverse_weight(FreqData([1.0, 2.0], [2.0, 0.5j]))
    array([0.5, 2. ])
    """
    if not isinstance(data, FreqData):
        raise DataError(f"data must be an engines.data.FreqData, got {type(data).__name__}")
    clip = as_float("clip", clip, 0.0, 1.0)
    mag = np.abs(data.H)
    if np.any(mag == 0):
        idx = np.argwhere(mag == 0)[0]
        raise DataError(f"the data contain exact zeros (first at index {tuple(int(x) for x in idx)}, "
                        f"w = {data.omega[idx[-1]]:g} rad/s): the 'inverse' weighting 1/|G| is undefined "
                        "there; use weight='none' or give an explicit weighting")
    floor = clip * mag.max(axis=-1, keepdims=True)
    return 1.0 / np.maximum(mag, floor)


def weight_array(data: FreqData, weight: str | FreqData | ArrayLike, clip: float = 1e-6) -> FloatArray:
    """Resolve a weight argument to a real non-negative ``(p, m, K)`` array."""
    if not isinstance(data, FreqData):
        raise DataError(f"data must be an engines.data.FreqData, got {type(data).__name__}")
    p, m = data.shape
    K = data.K
    if isinstance(weight, str):
        kind = as_choice("weight", weight, ("inverse", "none"))
        if kind == "none":
            return np.ones((p, m, K))
        return inverse_weight(data, clip).reshape(p, m, K)
    if isinstance(weight, FreqData):
        if weight.K != K or not np.allclose(weight.omega, data.omega, rtol=1e-12, atol=0):
            raise DataError("weight is a FreqData on other frequencies than the data; a weighting "
                            "must have the data's frequency grid")
        weight = weight.H
    try:
        W = np.asarray(weight)
    except Exception as exc:
        raise DataError(f"weight must be 'inverse', 'none' or an array ({exc})") from None
    if W.dtype == object or W.dtype.kind not in "biufc":
        raise DataError(f"weight must be 'inverse', 'none' or a numeric array, got {weight!r:.60}")
    # the shape test first: it bounds the size before the float copy
    if W.shape not in ((K,), (p, m, K)) or (W.ndim == 1 and (p, m) != (1, 1)):
        raise DataError(f"weight has shape {W.shape} but the data have shape {data.H.shape}; a weighting "
                        "must have the data's shape (one value per element and frequency)")
    W = np.abs(W) if W.dtype.kind == "c" else W.astype(float)
    if not np.all(np.isfinite(W)):
        raise DataError("weight contains NaN or inf; only finite values are accepted")
    if np.any(W < 0):
        raise DataError("weight must be non-negative")
    if not np.any(W > 0):
        raise DataError("weight is zero everywhere; nothing would be fitted")
    return W.reshape(p, m, K).astype(float)


# --------------------------------------------------------------------------------------------
# weighting editor
# --------------------------------------------------------------------------------------------
def _unpack(weight, omega):
    if isinstance(weight, FreqData):
        if omega is not None and not np.array_equal(as_real_array("omega", omega, ndim=1), weight.omega):
            raise DataError("omega differs from the frequencies of the weighting FreqData; omit omega")
        return np.abs(weight.H), weight.omega, weight
    try:
        W = np.asarray(weight)
    except Exception as exc:  # ragged lists and the like
        raise DataError(f"weight must be a FreqData or an array of numbers ({exc})") from None
    if W.dtype.kind == "c":
        W = np.abs(as_complex_array("weight", W))  # size and finiteness checked before the copy
    W = as_real_array("weight", W, ndim=(1, 3))
    if omega is None:
        raise DataError("omega (rad/s) is required when the weighting is an array")
    omega = as_real_array("omega", omega, ndim=1)
    if W.shape[-1] != omega.size:
        raise DataError(f"weight has {W.shape[-1]} frequencies but omega has {omega.size}")
    if np.any(omega < 0) or np.any(np.diff(omega) <= 0):
        raise DataError("omega must be non-negative and strictly increasing")
    if np.any(W < 0):
        raise DataError("weight must be non-negative")
    return W, omega, None


def _pack(S, omega, template):
    if template is None:
        return S
    return template.replace(H=S)


def _interval(omega, w_a, w_b):
    w_a = as_float("w_a", w_a, 0.0, strict_min=True)
    w_b = as_float("w_b", w_b, 0.0, strict_min=True)
    if w_b <= w_a:
        raise DataError(f"the interval must have w_a < w_b, got [{w_a:g}, {w_b:g}] rad/s")
    inside = (omega >= w_a) & (omega <= w_b)
    if not inside.any():
        raise DataError(f"no frequency lies in [{w_a:g}, {w_b:g}] rad/s")
    return w_a, w_b, inside


def _elements(S, element):
    """Index tuples of the elements to edit."""
    p, m = (1, 1) if S.ndim == 1 else S.shape[:2]
    if element is None:
        return [(...,)] if S.ndim == 1 else [(i, j) for i in range(p) for j in range(m)]
    # no `element in (...)` test: numpy scalars and arrays compare element-wise
    if isinstance(element, (str, bytes, dict)) or (isinstance(element, np.ndarray) and element.ndim != 1):
        raise DataError(f"element must be None or a pair (i, j), got {element!r:.60}")
    try:
        i, j = element
    except (TypeError, ValueError):
        raise DataError(f"element must be None or a pair (i, j), got {element!r:.60}") from None
    i = as_int("element[0]", i, 0, p - 1)
    j = as_int("element[1]", j, 0, m - 1)
    return [(...,)] if S.ndim == 1 else [(i, j)]


def _apply(weight, omega, w_a, w_b, element, fn):
    S, omega, template = _unpack(weight, omega)
    w_a, w_b, inside = _interval(omega, w_a, w_b)
    out = np.array(S, float, copy=True)
    for idx in _elements(out, element):  # loop over elements, vectorised over frequency
        out[idx] = fn(out[idx], omega, w_a, w_b, inside)
    return _pack(out, omega, template)


def smooth(weight: FreqData | ArrayLike, w_a: float, w_b: float, omega: ArrayLike | None = None, k: int = 3,
           element: tuple[int, int] | None = None) -> FreqData | FloatArray:
    """Smooth the weighting inside ``[w_a, w_b]``: centred moving average of ``log|S|`` over ±k points.

    Points near the markers average over neighbours outside the interval, so the result joins the
    unchanged weighting continuously.

    Examples
    --------
    >>> import numpy as np
    >>> w = np.logspace(0, 2, 9)
    >>> S = np.array([1, 1, 1, 10, 1, 1, 1, 1, 1.0])
    >>> float(smooth(S, 1.0, 100.0, omega=w, k=1)[3]) < 10
    True
    """
    k = as_int("k", k, 1, 1000)

    def fn(s, w, a, b, inside):
        if np.any(s[inside] == 0):
            raise DataError("smooth works on log|S|; the weighting is zero inside the interval")
        L = np.log(np.where(s > 0, s, np.nan))
        L = np.where(np.isnan(L), np.nanmin(L) if np.any(~np.isnan(L)) else 0.0, L)
        pad = np.pad(L, k, mode="edge")
        c = np.cumsum(np.concatenate([[0.0], pad]))
        avg = (c[2 * k + 1:] - c[:-2 * k - 1]) / (2 * k + 1)
        r = s.copy()
        r[inside] = np.exp(avg[inside])
        return r

    return _apply(weight, omega, w_a, w_b, element, fn)


def integrate(weight: FreqData | ArrayLike, w_a: float, w_b: float, omega: ArrayLike | None = None,
              element: tuple[int, int] | None = None) -> FreqData | FloatArray:
    """Add an integrator (−20 dB/decade) inside ``[w_a, w_b]``: multiply by ``w_a / w`` inside and
    by ``w_a / w_b`` above, so the level stays continuous (ALGORITHMS §3.7).

    Examples
    --------
    >>> import numpy as np
    >>> w = np.array([1.0, 10.0, 100.0])
    >>> integrate(np.ones(3), 1.0, 10.0, omega=w)
    array([1. , 0.1, 0.1])
    """
    def fn(s, w, a, b, inside):
        f = np.where(w < a, 1.0, np.where(w <= b, a / w, a / b))
        return s * f

    return _apply(weight, omega, w_a, w_b, element, fn)


def differentiate(weight: FreqData | ArrayLike, w_a: float, w_b: float, omega: ArrayLike | None = None,
                  element: tuple[int, int] | None = None) -> FreqData | FloatArray:
    """Add a differentiator (+20 dB/decade) inside ``[w_a, w_b]``: multiply by ``w / w_a`` inside
    and by ``w_b / w_a`` above.

    Examples
    --------
    >>> import numpy as np
    >>> w = np.array([1.0, 10.0, 100.0])
    >>> differentiate(np.ones(3), 1.0, 10.0, omega=w)
    array([ 1., 10., 10.])
    """
    def fn(s, w, a, b, inside):
        f = np.where(w < a, 1.0, np.where(w <= b, w / a, b / a))
        return s * f

    return _apply(weight, omega, w_a, w_b, element, fn)


def shape(weight: FreqData | ArrayLike, w_a: float, w_b: float, w_drag: float, level_db: float,
          omega: ArrayLike | None = None, profile: str = "linear",
          element: tuple[int, int] | None = None) -> FreqData | FloatArray:
    """Drag the weighting at ``w_drag`` to ``level_db`` (dB of |S|), spreading the change over
    ``[w_a, w_b]`` with the Shape profile ([FQ] §3.2; ALGORITHMS §3.7 proposal).

    The change in dB is ``Delta = level_db - 20 log10 |S(w_drag)|`` at the dragged frequency (the
    grid point nearest to ``w_drag`` in log frequency) and is spread as

    * ``"linear"``: linear in ``log w`` from 0 at each marker to ``Delta`` at ``w_drag`` (triangle);
    * ``"cosine"``: raised cosine in ``log w`` with the same end points (smooth at the markers);
    * ``"flat"``: ``Delta`` everywhere between the markers (a step at the markers).

    Examples
    --------
    >>> import numpy as np
    >>> w = np.logspace(0, 2, 5)
    >>> S = shape(np.ones(5), 1.0, 100.0, 10.0, 20.0, omega=w)
    >>> np.round(20 * np.log10(S), 6).tolist()
    [0.0, 10.0, 20.0, 10.0, 0.0]
    """
    profile = as_choice("profile", profile, ("linear", "cosine", "flat"))
    w_drag = as_float("w_drag", w_drag, 0.0, strict_min=True)
    level_db = as_float("level_db", level_db)

    def fn(s, w, a, b, inside):
        if not a <= w_drag <= b:
            raise DataError(f"w_drag = {w_drag:g} rad/s must lie between the markers [{a:g}, {b:g}]")
        with np.errstate(divide="ignore"):   # w = 0 (DC) is never inside the positive markers
            lw = np.log(w)
        kd = int(np.argmin(np.abs(lw - np.log(w_drag))))
        if s[kd] <= 0:
            raise DataError("the weighting is zero at the dragged frequency; its level in dB is undefined")
        wd = w[kd]
        delta = level_db - 20 * np.log10(s[kd])
        la, lb, ld = np.log(a), np.log(b), np.log(wd)
        x = np.zeros_like(w)
        left = inside & (w <= wd)
        right = inside & (w > wd)
        x[left] = (lw[left] - la) / (ld - la) if ld > la else 1.0
        x[right] = (lb - lw[right]) / (lb - ld) if lb > ld else 1.0
        if profile == "linear":
            prof = x
        elif profile == "cosine":
            prof = 0.5 * (1 - np.cos(np.pi * x))
        else:
            prof = inside.astype(float)
        with np.errstate(over="ignore"):
            r = s * 10.0 ** (delta * prof / 20.0)
        if not np.all(np.isfinite(r)):
            raise DataError(f"level_db = {level_db:g} dB makes the weighting overflow; give a finite level "
                            "(at most a few hundred dB)")
        return r

    return _apply(weight, omega, w_a, w_b, element, fn)
