"""Data types: measured time series and measured frequency responses.

Both types validate on construction and are immutable afterwards (their arrays are read-only),
so a data set on a board can never be corrupted by an engine that works on it.
"""
from __future__ import annotations

import numpy as np
from typing import Any, Literal, overload
from .checks import DataError, as_complex_array, as_float, as_int, as_real_array
from .types import ArrayLike, ComplexArray, FloatArray

__all__ = ["DataError", "TimeData", "FreqData"]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.flags.writeable = False
    return a


@overload
def _signal(name: str, value: ArrayLike, allow_none: Literal[False] = False) -> FloatArray: ...
@overload
def _signal(name: str, value: ArrayLike | None, allow_none: bool) -> FloatArray | None: ...
def _signal(name: str, value: ArrayLike | None, allow_none: bool = False) -> FloatArray | None:

    arr = as_real_array(name, value, ndim=(1, 2), allow_none=allow_none)
    if arr is None:
        return None
    if arr.ndim == 2 and arr.shape[1] == 0:
        raise DataError(f"{name} has no channels (shape {arr.shape}); give an N or N x m array")
    return arr


class TimeData:
    """Time-domain data set: input u, output y and optional references r1, r2.

    Parameters
    ----------
    u : array_like, shape (N,) or (N, m)
        Plant input.
    y : array_like, shape (N,) or (N, p)
        Plant output.
    r1 : array_like, shape like ``u``, optional
        Reference added at the controller output (plant input).
    r2 : array_like, shape like ``y``, optional
        Set-point in front of the controller.
    Ts : float
        Sampling period in seconds, > 0.
    name : str
        Name of the data set (used in the provenance of every estimate).

    Examples
    --------
    >>> import numpy as np
    >>> d = TimeData(np.ones(10), np.zeros(10), Ts=0.1, name="test")
    >>> d.N, d.nu, d.ny, d.Ts
    (10, 1, 1, 0.1)
    """

    __slots__ = ("u", "y", "r1", "r2", "Ts", "name")
    u: FloatArray
    y: FloatArray
    r1: FloatArray | None
    r2: FloatArray | None
    Ts: float
    name: str

    def __init__(self, u: ArrayLike, y: ArrayLike, r1: ArrayLike | None = None, r2: ArrayLike | None = None,
                 Ts: float = 1.0, name: str = "") -> None:

        u = _signal("u", u)
        y = _signal("y", y)
        r1 = _signal("r1", r1, allow_none=True)
        r2 = _signal("r2", r2, allow_none=True)
        N = u.shape[0]
        if N < 2:
            raise DataError(f"u must have at least 2 samples, got {N}")
        for nm, arr in (("y", y), ("r1", r1), ("r2", r2)):
            if arr is not None and arr.shape[0] != N:
                raise DataError(f"{nm} has {arr.shape[0]} samples but u has {N}; all signals must have equal length")
        if r1 is not None and _width(r1) != _width(u):
            raise DataError(f"r1 must have as many channels as u ({_width(u)}), got {_width(r1)}")
        if r2 is not None and _width(r2) != _width(y):
            raise DataError(f"r2 must have as many channels as y ({_width(y)}), got {_width(r2)}")
        Ts = as_float("Ts", Ts, minimum=0.0, strict_min=True)
        if not isinstance(name, str):
            raise DataError(f"name must be a string, got {type(name).__name__}")
        object.__setattr__(self, "u", _readonly(u))
        object.__setattr__(self, "y", _readonly(y))
        object.__setattr__(self, "r1", None if r1 is None else _readonly(r1.reshape(u.shape)))
        object.__setattr__(self, "r2", None if r2 is None else _readonly(r2.reshape(y.shape)))
        object.__setattr__(self, "Ts", Ts)
        object.__setattr__(self, "name", name)

    def __setattr__(self, key, value):
        raise AttributeError("TimeData is immutable; use replace() to make a changed copy")

    # pickling (a process pool's worker gets the data of an action): the slots, set as __init__ sets
    # them (__setattr__ refuses), arrays read-only again
    def __getstate__(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__slots__}

    def __setstate__(self, state: dict[str, Any]) -> None:
        for k, v in state.items():
            object.__setattr__(self, k, _readonly(v) if isinstance(v, np.ndarray) else v)

    # -- shape facts --------------------------------------------------------------------------
    @property
    def N(self) -> int:
        """Number of samples."""
        return self.u.shape[0]

    @property
    def nu(self) -> int:
        """Number of inputs m."""
        return _width(self.u)

    @property
    def ny(self) -> int:
        """Number of outputs p."""
        return _width(self.y)

    @property
    def is_siso(self) -> bool:
        return self.nu == 1 and self.ny == 1

    @property
    def t(self) -> np.ndarray:
        """Time axis in seconds, starting at 0."""
        return np.arange(self.N) * self.Ts

    def signals(self) -> dict[str, FloatArray]:
        """Dict of the present signals by name (u, y, and r1 / r2 when given)."""
        out = {"u": self.u, "y": self.y}
        if self.r1 is not None:
            out["r1"] = self.r1
        if self.r2 is not None:
            out["r2"] = self.r2
        return out

    # -- helpers ------------------------------------------------------------------------------
    def replace(self, **changes: Any) -> TimeData:
        """Return a copy with some fields changed (validated again)."""
        kw = {k: getattr(self, k) for k in self.__slots__}
        kw.update(changes)
        return TimeData(**kw)

    def remove_means(self) -> TimeData:
        """Return a copy with the mean of every signal removed."""
        return self.replace(**{k: v - v.mean(axis=0) for k, v in self.signals().items()})

    def detrend(self) -> TimeData:
        """Return a copy with a least-squares straight line removed from every signal."""
        from scipy.signal import detrend

        return self.replace(**{k: detrend(v, axis=0, type="linear") for k, v in self.signals().items()})

    def select(self, start: int = 0, stop: int | None = None) -> TimeData:
        """Return the samples ``start:stop`` (Python slice semantics, at least 2 samples)."""

        N = self.N
        start = as_int("start", start, -N, N)
        stop = N if stop is None else as_int("stop", stop, -N, N)
        idx = range(N)[slice(start, stop)]
        if len(idx) < 2:
            raise DataError(f"select({start}, {stop}) leaves {len(idx)} samples of {N}; at least 2 are needed")
        sl = slice(idx.start, idx.stop)
        return self.replace(**{k: v[sl] for k, v in self.signals().items()})

    def __len__(self):
        return self.N

    def __eq__(self, other):
        if not isinstance(other, TimeData):
            return NotImplemented
        return (self.Ts == other.Ts and self.name == other.name
                and all(_arr_eq(getattr(self, k), getattr(other, k)) for k in ("u", "y", "r1", "r2")))

    def __hash__(self):
        return id(self)

    def __repr__(self):
        refs = "+".join(k for k in ("r1", "r2") if getattr(self, k) is not None) or "no reference"
        return f"TimeData(name={self.name!r}, N={self.N}, nu={self.nu}, ny={self.ny}, Ts={self.Ts}, {refs})"


class FreqData:
    """Measured frequency response.

    Parameters
    ----------
    omega : array_like, shape (K,)
        Frequencies in rad/s; non-negative (0 = the DC value), finite and unique. Sorted on construction (H permuted
        with them). For discrete-time data (``Ts`` given) not above the Nyquist frequency pi/Ts.
    H : array_like, complex, shape (K,) or (p, m, K)
        Frequency response, SISO or p x m.
    Ts : float or None
        Sampling period of discrete-time data; None for continuous time.
    name : str

    Examples
    --------
    >>> import numpy as np
    >>> w = np.array([2.0, 1.0])
    >>> d = FreqData(w, 1 / (1j * w + 1))
    >>> d.omega
    array([1., 2.])
    """

    __slots__ = ("omega", "H", "Ts", "name")
    omega: FloatArray
    H: ComplexArray
    Ts: float | None
    name: str

    def __init__(self, omega: ArrayLike, H: ArrayLike, Ts: float | None = None, name: str = "") -> None:

        omega = as_real_array("omega", omega, ndim=1)
        H = as_complex_array("H", H)
        K = omega.shape[0]
        if K < 1:
            raise DataError("omega must contain at least one frequency")
        if H.ndim == 1:
            if H.shape[0] != K:
                raise DataError(f"H has {H.shape[0]} values but omega has {K} frequencies")
        elif H.ndim == 3:
            if H.shape[2] != K:
                raise DataError(f"H has shape {H.shape}; the last axis must have the {K} frequencies of omega")
            if H.shape[0] < 1 or H.shape[1] < 1:
                raise DataError(f"H has shape {H.shape}; p and m must be at least 1")
        else:
            raise DataError(f"H must have shape (K,) or (p, m, K), got {H.shape}")
        if np.any(omega < 0):
            raise DataError("omega must contain non-negative frequencies (rad/s) only; negative values "
                            "are not accepted (w = 0, the DC value, is)")
        if Ts is not None:
            Ts = as_float("Ts", Ts, minimum=0.0, strict_min=True)
            nyq = np.pi / Ts
            if np.any(omega > nyq * (1 + 1e-9)):
                raise DataError(f"omega has frequencies above the Nyquist frequency pi/Ts = {nyq:g} rad/s "
                                f"(max {omega.max():g}); discrete-time data must stay at or below it")
        order = np.argsort(omega, kind="stable")
        omega = omega[order]
        H = H[..., order]
        if K > 1 and np.any(np.diff(omega) <= 0):
            dup = omega[1:][np.diff(omega) <= 0][0]
            raise DataError(f"omega must contain unique frequencies; {dup:g} rad/s appears more than once")
        if not isinstance(name, str):
            raise DataError(f"name must be a string, got {type(name).__name__}")
        object.__setattr__(self, "omega", _readonly(omega))
        object.__setattr__(self, "H", _readonly(H))
        object.__setattr__(self, "Ts", Ts)
        object.__setattr__(self, "name", name)

    def __setattr__(self, key, value):
        raise AttributeError("FreqData is immutable; use replace() to make a changed copy")

    # pickling (a process pool's worker gets the data of an action): the slots, set as __init__ sets
    # them (__setattr__ refuses), arrays read-only again
    def __getstate__(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__slots__}

    def __setstate__(self, state: dict[str, Any]) -> None:
        for k, v in state.items():
            object.__setattr__(self, k, _readonly(v) if isinstance(v, np.ndarray) else v)

    @property
    def K(self) -> int:
        """Number of frequencies."""
        return self.omega.shape[0]

    @property
    def shape(self) -> tuple[int, int]:
        """(p, m) of the response."""
        return (1, 1) if self.H.ndim == 1 else self.H.shape[:2]

    @property
    def is_siso(self) -> bool:
        return self.shape == (1, 1)

    @property
    def is_discrete(self) -> bool:
        return self.Ts is not None

    @property
    def H3(self) -> ComplexArray:
        """The response as a (p, m, K) array (a view for MIMO, reshaped for SISO)."""
        return self.H.reshape(1, 1, -1) if self.H.ndim == 1 else self.H

    def replace(self, **changes: Any) -> FreqData:
        kw = {k: getattr(self, k) for k in self.__slots__}
        kw.update(changes)
        return FreqData(**kw)

    def select(self, w_min: float | None = None, w_max: float | None = None) -> FreqData:
        """Return the frequencies in [w_min, w_max] (rad/s)."""

        lo = -np.inf if w_min is None else as_float("w_min", w_min)
        hi = np.inf if w_max is None else as_float("w_max", w_max)
        keep = (self.omega >= lo) & (self.omega <= hi)
        if not keep.any():
            raise DataError(f"no frequency of {self.name or 'the data'} lies in [{w_min}, {w_max}] rad/s")
        return self.replace(omega=self.omega[keep], H=self.H[..., keep])

    def __len__(self):
        return self.K

    def __eq__(self, other):
        if not isinstance(other, FreqData):
            return NotImplemented
        return (self.Ts == other.Ts and self.name == other.name and _arr_eq(self.omega, other.omega)
                and _arr_eq(self.H, other.H))

    def __hash__(self):
        return id(self)

    def __repr__(self):
        dom = f"Ts={self.Ts}" if self.is_discrete else "continuous"
        return (f"FreqData(name={self.name!r}, K={self.K}, shape={self.shape}, "
                f"omega=[{self.omega[0]:g}, {self.omega[-1]:g}] rad/s, {dom})")


def _width(a):
    return 1 if a.ndim == 1 else a.shape[1]


def _arr_eq(a, b):
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and np.array_equal(a, b)
