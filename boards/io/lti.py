"""Models and controllers from ``[num; den]``, ``[A B; C D]`` (+ state dimension), RST files."""
from __future__ import annotations

import os
import re

import control
import numpy as np

from engines.checks import as_float, as_real_array
from engines.data import DataError
from engines.lti import check_lti

from ..store import _is_rst
from .sources import _TEXT_EXT, _numeric, _read_source, _scalar, _text, read_variables
from .text import parse_matrix_text
from .time_data import _meta_float
from typing import Any, TYPE_CHECKING
from engines.types import ArrayLike, LTIModel, Source

if TYPE_CHECKING:  # annotations only
    from engines.robust.rst import RST


# ============================================================================================
# models and controllers
# ============================================================================================
def numden_to_tf(num: ArrayLike, den: ArrayLike, Ts: float = 1.0, powers: str = "z") -> LTIModel:
    """SISO transfer function from numerator / denominator coefficient vectors.

    Parameters
    ----------
    num, den : array_like
        Coefficients. With ``powers="z"`` (CLOSID's ``[num; den]``, python-control) in
        descending powers of z (or s); with ``powers="q-1"`` in ascending powers of q^-1
        (``lfilter``). Vectors of unequal length are padded the right way for their reading:
        in front for descending z, at the end for ascending q^-1 (the pitfall of ALGORITHMS §1.2).
    Ts : float
        Sampling period; 0 for a continuous-time model (``powers="z"`` then means powers of s).

    Returns
    -------
    control.TransferFunction
        With numerator and denominator of equal length.

    Examples
    --------
    >>> G = numden_to_tf([0.5], [1, -0.9], Ts=1.0)          # 0.5 / (z - 0.9)
    >>> H = numden_to_tf([0.5], [1, -0.9], powers="q-1")    # 0.5 / (1 - 0.9 q^-1)
    >>> round(float(abs(G(1j))), 4), round(float(abs(H(1j))), 4)
    (0.3716, 0.3716)
    """
    num = as_real_array("num", num, ndim=1, atleast_1d=True)
    den = as_real_array("den", den, ndim=1, atleast_1d=True)
    Ts = as_float("Ts", Ts, 0.0)
    if num.size == 0 or den.size == 0:
        raise DataError("num and den must not be empty")
    if not np.any(den):
        raise DataError("the denominator is zero")
    n = max(num.size, den.size)
    if powers == "z":
        num = np.pad(num, (n - num.size, 0))
        den = np.pad(den, (n - den.size, 0))
        lead = np.flatnonzero(den)[0]
        if np.any(num[:lead]):
            raise DataError(f"the model is improper: the numerator has degree {n - 1 - np.flatnonzero(num)[0]} but the "
                            f"denominator only {n - 1 - lead} (descending powers of z); a causal model needs "
                            "deg num <= deg den — pad the numerator with zeros in front")
    elif powers == "q-1":
        if den[0] == 0:
            raise DataError("in ascending powers of q^-1 the denominator's constant term den[0] must be nonzero")
        if Ts == 0:
            raise DataError("powers='q-1' needs a discrete-time model (Ts > 0)")
        num = np.pad(num, (0, n - num.size))
        den = np.pad(den, (0, n - den.size))
    else:
        raise DataError(f"powers must be 'z' (descending powers of z) or 'q-1' (ascending powers of q^-1), got {powers!r}")
    return control.tf(num, den, Ts)


def abcd_to_ss(M: ArrayLike, nstates: int, Ts: float = 1.0) -> LTIModel:
    """State-space model from the system matrix ``[A B; C D]`` and the state dimension."""
    M = as_real_array("the system matrix [A B; C D]", M, ndim=2)
    r, c = M.shape
    from engines.checks import as_int

    n = as_int("nstates", nstates, 0, min(r, c) - 1 if min(r, c) > 0 else 0)
    if r - n < 1 or c - n < 1:
        raise DataError(f"a {r}x{c} system matrix with nstates = {n} leaves no outputs or inputs")
    Ts = as_float("Ts", Ts, 0.0)
    A, B, C, D = M[:n, :n], M[:n, n:], M[n:, :n], M[n:, n:]
    return control.ss(A, B, C, D, Ts)


def _system_matrix(M):
    """μ-tools SYSTEM matrix -> (A B; C D, n), or None if M is not one."""
    if M.ndim != 2 or M.shape[0] < 2 or M.shape[1] < 2:
        return None
    if not (np.isinf(M[-1, -1]) and M[-1, -1] < 0):
        return None
    n = M[0, -1]
    if n != np.round(n) or n < 0:
        raise DataError("not a μ-tools SYSTEM matrix: its last column must start with the state dimension")
    return M[:-1, :-1], int(n)


def _lti_from_matrix(M, form, nstates, Ts, label):
    M = np.asarray(M, dtype=float)
    if M.ndim == 1:
        raise DataError(f"{label} is a vector; give [num; den] as a 2-row matrix or [A B; C D] with nstates")
    if M.ndim != 2:
        raise DataError(f"{label} has shape {M.shape}; a matrix ([num; den] or [A B; C D]) is needed")
    forms = ("auto", "numden", "abcd", "system")
    if form not in forms:
        raise DataError(f"form must be one of {', '.join(map(repr, forms))}, got {form!r}")
    if form in ("auto", "system") and nstates is None:
        sysm = _system_matrix(M) if M.ndim == 2 else None
        if sysm is not None:
            if not np.all(np.isfinite(sysm[0])):
                raise DataError(f"{label} (a μ-tools SYSTEM matrix) contains NaN or inf")
            return abcd_to_ss(sysm[0], sysm[1], Ts)
        if form == "system":
            raise DataError(f"{label} is not a μ-tools SYSTEM matrix (bottom-right entry -inf)")
    if not np.all(np.isfinite(M)):
        raise DataError(f"{label} contains NaN or inf")
    if form == "abcd" or (form == "auto" and nstates is not None):
        if nstates is None:
            raise DataError(f"{label}: the form [A B; C D] needs the state dimension nstates")
        return abcd_to_ss(M, nstates, Ts)
    if M.shape[0] != 2:
        raise DataError(f"{label} has shape {M.shape}; [num; den] has 2 rows (descending powers of z); "
                        "for [A B; C D] give form='abcd' and nstates")
    return numden_to_tf(M[0], M[1], Ts)


def _lti_from_vars(var, fname, form, nstates, Ts, variable):
    """Model or RST controller from the variables of a .mat/.npz file."""
    if Ts is None:
        for key in ("Ts", "ts", "dt"):
            if key in var and not isinstance(var[key], str):
                Ts = _scalar(fname, key, var[key])
                break
    Ts = 1.0 if Ts is None else Ts
    if nstates is None:
        for key in ("nstates", "n", "nx"):
            if key in var and not isinstance(var[key], str):
                nstates = int(round(_scalar(fname, key, var[key])))
                break
    if variable is not None:
        if variable not in var:
            raise DataError(f"file {fname!r} has no variable {variable!r} (it has {', '.join(sorted(var))})")
        return _lti_from_matrix(_numeric(fname, variable, var[variable], system=True), form, nstates, Ts,
                                f"variable {variable!r}")
    if form in ("auto", "numden"):
        for key in ("numden", "nd", "tf"):
            if key in var:
                return _lti_from_matrix(_numeric(fname, key, var[key]), "numden", None, Ts, f"variable {key!r}")
        if "num" in var and "den" in var:
            return numden_to_tf(_numeric(fname, "num", var["num"]).ravel(), _numeric(fname, "den", var["den"]).ravel(), Ts)
    if form in ("auto", "rst") and all(k in var for k in ("R", "S", "T")):
        from ..store import decode_rst

        arrs = {k: _numeric(fname, k, var[k]).ravel() for k in ("R", "S", "T")}
        return decode_rst({"R": "R", "S": "S", "T": "T", "Ts": Ts}, arrs.__getitem__)
    if form in ("auto", "abcd") and all(k in var for k in "ABCD"):
        A, B, C, D = (np.atleast_2d(_numeric(fname, k, var[k])) for k in "ABCD")
        try:
            return control.ss(A, B, C, D, Ts)
        except Exception as exc:
            raise DataError(f"file {fname!r}: A, B, C, D do not fit together ({exc})") from None
    if form in ("auto", "abcd", "system"):
        for key in ("abcd", "system", "sys", "S", "model", "controller"):
            if key in var and not isinstance(var[key], str):
                return _lti_from_matrix(_numeric(fname, key, var[key], system=True), "auto" if form == "auto" else form,
                                        nstates, Ts, f"variable {key!r}")
    raise DataError(f"file {fname!r} holds no model: give numden ([num; den]), num + den, A B C D, "
                    f"or abcd + nstates (variables found: {', '.join(sorted(var)) or 'none'})")


def _lti_source(source, filename, form, nstates, Ts, variable, powers):
    if isinstance(source, control.LTI):
        if isinstance(source, control.FrequencyResponseData):
            return source
        return check_lti("source", source)
    if isinstance(source, np.ndarray) or isinstance(source, (list, tuple)):
        try:
            M = np.asarray(source, dtype=float)
        except (ValueError, TypeError):
            raise DataError("the matrix has rows of different lengths or non-numbers; pad [num; den] with zeros "
                            "in front so both rows have equal length") from None
        return _lti_from_matrix(M, form, nstates, 1.0 if Ts is None else Ts, "the matrix")
    if isinstance(source, str) and not os.path.exists(source) and filename is None and \
            not re.search(r"\.(mat|npz|csv|txt|dat)$", source.strip(), re.I):
        M, meta = parse_matrix_text(source, "the text")
        return _lti_from_text_meta(M, meta, form, nstates, Ts, "the text")
    data, fname, ext = _read_source(source, filename)
    if ext in ("mat", "npz"):
        return _lti_from_vars(read_variables(data, fname, ext), fname, form, nstates, Ts, variable)
    if ext in _TEXT_EXT:
        M, meta = parse_matrix_text(_text(data, fname), f"file {fname!r}")
        return _lti_from_text_meta(M, meta, form, nstates, Ts, f"file {fname!r}")
    raise DataError(f"file {fname!r}: models can be read from .mat, .npz and text (.csv, .txt) files, not .{ext}")


def _lti_from_text_meta(M, meta, form, nstates, Ts, label):
    if Ts is None and "ts" in meta:
        Ts = _meta_float(meta, "ts", label)
    if nstates is None and "nstates" in meta:
        nstates = int(round(_meta_float(meta, "nstates", label)))
    if form == "auto" and meta.get("form") in ("numden", "abcd", "system"):
        form = meta["form"]
    return _lti_from_matrix(M, form, nstates, 1.0 if Ts is None else Ts, label)


def load_lti(source: Any, form: str = "auto", nstates: int | None = None, Ts: float | None = None,
             filename: str | None = None, variable: str | None = None, powers: str = "z") -> LTIModel | RST:
    """Read a model or controller.

    Parameters
    ----------
    source : path, bytes, file object, array_like, str or control.LTI
        A file (.mat / .npz with variables ``numden`` or ``num``/``den`` or ``A``, ``B``, ``C``,
        ``D`` or ``abcd`` + ``nstates``, optionally ``Ts``; a text file holding the matrix), a
        matrix in ``[num; den]`` or ``[A B; C D]`` form, or the matrix as text
        (``"[0 0.5; 1 -0.9]"``).
    form : {"auto", "numden", "abcd", "system"}
        ``[num; den]`` (2 rows, descending powers of z, ALGORITHMS §1.2), ``[A B; C D]`` (needs
        ``nstates``), or the μ-tools SYSTEM matrix. ``auto``: abcd when ``nstates`` is given, a
        SYSTEM matrix when its corner is -inf, else numden.
    nstates : int, optional
        State dimension of ``[A B; C D]``.
    Ts : float, optional
        Sampling period (0 = continuous time); default a ``Ts`` in the file, else 1.0.
    filename : str, optional
        With bytes: the file name (for the extension).
    variable : str, optional
        Name of the matrix variable in a .mat/.npz file.

    Returns
    -------
    control.TransferFunction or control.StateSpace
        An RST controller file (variables R, S, T) gives C = S/R; use :func:`load_rst` to keep T.

    Examples
    --------
    >>> G = load_lti([[0, 0.5], [1, -0.9]])     # 0.5 / (z - 0.9), Ts = 1
    >>> round(float(G(1).real), 12)
    5.0
    """
    out = _lti_source(source, filename, form, nstates, Ts, variable, powers)
    if _is_rst(out):
        from engines.lti import tf_q

        Tsr = getattr(out, "Ts", None) or (1.0 if Ts is None else Ts)
        return tf_q(np.atleast_1d(out.S), np.atleast_1d(out.R), Tsr)
    return out


def load_rst(source: Source, filename: str | None = None, Ts: float | None = None) -> RST:
    """Read an RST controller (variables R, S, T in ascending powers of q^-1) from .mat/.npz."""
    data, fname, ext = _read_source(source, filename)
    var = read_variables(data, fname, ext)
    if not all(k in var for k in ("R", "S", "T")):
        raise DataError(f"file {fname!r} has no RST controller (variables R, S and T)")
    return _lti_from_vars(var, fname, "rst", None, Ts, None)
