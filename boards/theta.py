"""THETA matrices: the model format of Matlab's System Identification Toolbox, version 4.

CLOSID, FREQID and ORTTOOL exchanged models with the SITB v4 in this format ([CL] §2, [FQ] §2.3,
[OT] §3.6: ORTTOOL saves its results "either in the state space format or the Theta format").
ALGORITHMS §3.10 asks for the polynomial (input-output) variant; its layout, from the SITB v4
help text of ``theta``, for the model ``A y = sum_i B_i/F_i u_i(t - nk_i) + C/D e``:

=========  =====================================================================================
row 1      ``lambda`` (variance of e), ``T`` (sampling interval), ``nu``, ``na``, ``nb`` (nu
           entries), ``nc``, ``nd``, ``nf`` (nu entries), ``nk`` (nu entries)
row 2      ``FPE``, year, month, day, hour, minute, command code (below 20 for black-box models)
row 3      the parameters ``a, b (all inputs), c, d, f`` without the leading ones and zeros
rows 4..   the ``n x n`` covariance of the parameters (``n`` = the sum of all orders)
=========  =====================================================================================

The matrix has ``3 + n`` rows and ``max(n, 7, 6 + 3 nu)`` columns, unused entries zero.
An all-zero covariance means "no covariance" (what ``poly2th`` writes).

Choices where the format leaves room (documented in docs/app.md):

* only discrete-time models (``T > 0``) with inputs (``nu >= 1``) are read: the model board holds
  input-output models and identboard's polynomial models are discrete;
* exported FPE is 0 (not known from an Estimate alone) and the command code is 0;
* a model that is not an ARX/ARMAX/OE/BJ/FIR estimate (a CLOSID plant, a FREQID fit, an imported
  transfer function) is written as the OE model ``B/F`` of its transfer function, with zero
  (= unknown) covariance;
* an ORTTOOL result ``G = alpha_0 + sum_k alpha_k V_k`` is written as an OE model: ``F`` is the
  characteristic polynomial of the basis (fixed, so its variance is zero) and the numerator is
  linear in the expansion coefficients, ``b = L alpha``, so ``cov(b) = L cov(alpha) L^T`` exactly.
"""
from __future__ import annotations

import datetime as _dt
import io
import re

import control
import numpy as np
from scipy import signal

from engines.data import DataError
from engines.estimate import Estimate
from engines.lti import dt_of, is_discrete, q_coeffs, tf_q
from typing import Any
from engines.types import ArrayLike, FloatArray

__all__ = ["parse_theta", "to_theta", "load_theta", "theta_bytes", "parse_theta_text", "THETA_VARIABLES"]

#: variable names under which a THETA matrix is looked for in .mat / .npz files
THETA_VARIABLES = ("theta", "th", "THETA", "TH")
#: the structures whose estimates carry THETA-ordered parameters
_KINDS = ("ARX", "ARMAX", "OE", "BJ", "FIR")
_MAX_N = 2000


def _int_entry(row1, j, what):
    v = row1[j]
    if not np.isfinite(v) or v < 0 or v != np.round(v) or v > _MAX_N:
        raise DataError(f"THETA row 1, entry {j + 1} ({what}) must be a non-negative integer, got {v!r}")
    return int(v)


def _orders(M):
    """(lambda, T, nu, na, nb, nc, nd, nf, nk) of row 1, checked against the matrix size."""
    row1 = M[0]
    if row1.size < 7:
        raise DataError(f"THETA row 1 has {row1.size} entries; at least 7 (lambda, T, nu, na, nb, ...) are needed")
    lam, T = row1[0], row1[1]
    if not np.isfinite(lam) or lam < 0:
        raise DataError(f"THETA row 1, entry 1 (noise variance lambda) must be finite and >= 0, got {lam!r}")
    if not np.isfinite(T) or T <= 0:
        raise DataError(f"THETA row 1, entry 2 (sampling interval T) must be a positive number, got {T!r}; "
                        "continuous-time THETA matrices (T <= 0) are not read")
    nu = _int_entry(row1, 2, "nu")
    if nu == 0:
        raise DataError("THETA row 1: nu = 0 is a time-series model; only input-output models are read")
    if row1.size < 6 + 3 * nu:
        raise DataError(f"THETA row 1 has {row1.size} entries; nu = {nu} needs 6 + 3 nu = {6 + 3 * nu}")
    j = 3
    na = _int_entry(row1, j, "na")
    nb = [_int_entry(row1, j + 1 + i, f"nb of input {i + 1}") for i in range(nu)]
    j += 1 + nu
    nc = _int_entry(row1, j, "nc")
    nd = _int_entry(row1, j + 1, "nd")
    j += 2
    nf = [_int_entry(row1, j + i, f"nf of input {i + 1}") for i in range(nu)]
    j += nu
    nk = [_int_entry(row1, j + i, f"nk of input {i + 1}") for i in range(nu)]
    return float(lam), float(T), nu, na, nb, nc, nd, nf, nk


def parse_theta(M: ArrayLike, label: str = "THETA") -> Estimate:
    """The model of a THETA matrix as an :class:`engines.estimate.Estimate`.

    Parameters
    ----------
    M : array_like
        The ``(3 + n) x max(n, 7, 6 + 3 nu)`` THETA matrix (module docstring).
    label : str
        Name used in the error messages.

    Returns
    -------
    Estimate
        ``model`` ``B_i/(A F_i)`` (1 x nu transfer function), ``parameters`` in THETA order,
        ``covariance`` (None when the file's covariance is all zero), ``settings`` of the matching
        structure (ARX/ARMAX/OE/BJ, else ``"PEM"``), ``details`` with ``A, B, C, D, F``,
        ``lambda``, ``fpe``, ``date`` and ``noise_model`` ``C/(A D)``.

    Raises
    ------
    DataError
        Naming the row that is wrong (orders vs the number of rows, a non-square covariance,
        NaN, a non-symmetric covariance, ...).

    Examples
    --------
    >>> th = [[0.01, 0.1, 1, 2, 2, 0, 0, 0, 1],
    ...       [0.0, 2026, 12, 15, 12, 0, 0, 0, 0],
    ...       [-1.5, 0.7, 1.0, 0.5, 0, 0, 0, 0, 0],
    ...       *[[0.0] * 9] * 4]
    >>> e = parse_theta(th)
    >>> e.method, e.settings["na"], e.details["A"].tolist(), e.details["B"].tolist()
    ('ARX', 2, [1.0, -1.5, 0.7], [0.0, 1.0, 0.5])
    """
    try:
        M = np.array(M, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{label} must be a numeric matrix (rows of equal length)") from None
    if M.ndim != 2:
        raise DataError(f"{label} must be a 2-D matrix, got {M.ndim} dimension(s)")
    if M.shape[0] < 3:
        raise DataError(f"{label} has {M.shape[0]} row(s); a THETA matrix has at least 3 (orders, FPE/date, parameters)")
    for i in range(min(2, M.shape[0])):
        if not np.all(np.isfinite(M[i])):
            raise DataError(f"{label} row {i + 1} contains NaN or inf")
    lam, T, nu, na, nb, nc, nd, nf, nk = _orders(M)
    n = na + sum(nb) + nc + nd + sum(nf)
    if n == 0:
        raise DataError(f"{label} row 1: all orders are zero (no parameters)")
    ncov = M.shape[0] - 3
    if ncov != n:
        raise DataError(f"{label} rows 4..{M.shape[0]}: the covariance has {ncov} row(s) but the orders of row 1 "
                        f"(na={na}, nb={nb}, nc={nc}, nd={nd}, nf={nf}) give n = {n} parameters; "
                        f"an n x n covariance (3 + n = {3 + n} rows in all) is needed")
    if M.shape[1] < n:
        raise DataError(f"{label} row 3 has {M.shape[1]} entries but the orders give n = {n} parameters "
                        f"(the covariance rows 4..{3 + n} must be {n} x {n})")
    par = M[2, :n].copy()
    if not np.all(np.isfinite(M[2])):
        raise DataError(f"{label} row 3 (the parameters) contains NaN or inf")
    P = M[3:, :n].copy()
    for i in range(n):
        if not np.all(np.isfinite(M[3 + i])):
            raise DataError(f"{label} row {4 + i} (covariance) contains NaN or inf")
    scale = max(1.0, float(np.abs(P).max()))
    if not np.allclose(P, P.T, rtol=1e-8, atol=1e-12 * scale):
        i, k = (int(x) for x in np.unravel_index(np.argmax(np.abs(P - P.T)), P.shape))
        raise DataError(f"{label} rows 4..{3 + n}: the covariance is not symmetric "
                        f"(row {4 + i}, column {k + 1}: {P[i, k]!r} vs {P[k, i]!r})")
    if np.any(np.diag(P) < 0):
        i = int(np.argmax(np.diag(P) < 0))
        raise DataError(f"{label} row {4 + i}: negative variance {P[i, i]!r} on the diagonal of the covariance")
    cov = None if not np.any(P) else 0.5 * (P + P.T)
    # split the parameters: a, b_1..b_nu, c, d, f_1..f_nu
    cuts = np.cumsum([0, na] + nb + [nc, nd] + nf)
    parts = [par[cuts[i]:cuts[i + 1]] for i in range(len(cuts) - 1)]
    one = np.ones(1)
    A = np.concatenate([one, parts[0]])
    Bs = [np.concatenate([np.zeros(nk[i]), parts[1 + i]]) if nb[i] else np.zeros(max(nk[i], 1))
          for i in range(nu)]
    C = np.concatenate([one, parts[1 + nu]])
    D = np.concatenate([one, parts[2 + nu]])
    Fs = [np.concatenate([one, parts[3 + nu + i]]) for i in range(nu)]
    dens = [np.convolve(A, F) for F in Fs]
    if nu == 1:
        model = tf_q(Bs[0], dens[0], T)
    else:
        nums, dns = [], []
        for b, a in zip(Bs, dens):
            L = max(b.size, a.size)
            nums.append(list(np.pad(b, (0, L - b.size))))
            dns.append(list(np.pad(a, (0, L - a.size))))
        model = control.tf([nums], [dns], T)
    if nu == 1 and nc == nd == nf[0] == 0:
        kind, settings = "ARX", {"structure": "ARX", "na": na, "nb": nb[0], "nk": nk[0]}
    elif nu > 1 and nc == nd == 0 and not any(nf):
        kind, settings = "ARX", {"structure": "ARX", "na": na, "nb": list(nb), "nk": list(nk)}
    elif nu == 1 and nd == nf[0] == 0:
        kind, settings = "ARMAX", {"structure": "ARMAX", "na": na, "nb": nb[0], "nc": nc, "nk": nk[0]}
    elif nu == 1 and na == nc == nd == 0:
        kind, settings = "OE", {"structure": "OE", "nb": nb[0], "nf": nf[0], "nk": nk[0]}
    elif nu == 1 and na == 0:
        kind, settings = "BJ", {"structure": "BJ", "nb": nb[0], "nc": nc, "nd": nd, "nf": nf[0], "nk": nk[0]}
    else:
        kind, settings = "PEM", {"structure": "PEM", "na": na, "nb": list(nb), "nc": nc, "nd": nd,
                                 "nf": list(nf), "nk": list(nk)}
    date = [int(x) for x in M[1, 1:6]] if M.shape[1] >= 6 else []
    details = {"A": A, "B": Bs[0] if nu == 1 else np.array([np.pad(b, (0, max(map(len, Bs)) - b.size)) for b in Bs]),
               "C": C, "D": D, "F": Fs[0] if nu == 1 else np.array([np.pad(f, (0, max(map(len, Fs)) - f.size)) for f in Fs]),
               "lambda": lam, "fpe": float(M[1, 0]), "date": date, "noise_model": tf_q(C, np.convolve(A, D), T),
               "theta_command": float(M[1, 6]) if M.shape[1] > 6 else 0.0}
    return Estimate(model=model, method=kind, settings=settings, parameters=par, covariance=cov, details=details)


# --------------------------------------------------------------------------------------------
# export
# --------------------------------------------------------------------------------------------
def _layout(lam, T, nu, na, nb, nc, nd, nf, nk, par, cov, fpe=0.0, date=(0, 0, 0, 0, 0), command=0.0):
    n = par.size
    r = max(n, 7, 6 + 3 * nu)
    M = np.zeros((3 + n, r))
    M[0, :6 + 3 * nu] = [lam, T, nu, na, *nb, nc, nd, *nf, *nk]
    M[1, :7] = [fpe, *date, command]
    M[2, :n] = par
    if cov is not None:
        M[3:, :n] = cov
    return M


def _date(created):
    if not created:
        return (0, 0, 0, 0, 0)
    try:
        t = _dt.datetime.fromisoformat(str(created))
    except ValueError:
        return (0, 0, 0, 0, 0)
    return (t.year, t.month, t.day, t.hour, t.minute)


def _scalar_lambda(e):
    lam = (e.details or {}).get("lambda")
    try:
        # lam None: np.size(None) is 1, then float() raises the TypeError caught below
        lam = float(np.asarray(lam, float).reshape(-1)[0]) if np.size(lam) == 1 else 0.0  # type: ignore[arg-type]
    except (TypeError, ValueError):
        lam = 0.0
    return lam if np.isfinite(lam) and lam >= 0 else 0.0


def _orders_of(e):
    """(na, nb, nc, nd, nf, nk) lists of an ARX/ARMAX/OE/BJ/FIR Estimate, or None."""
    s = e.settings or {}
    kind = s.get("structure")
    if kind not in _KINDS or e.parameters is None:
        return None
    g = lambda k: s.get(k, 0)  # noqa: E731
    nb, nk = g("nb"), g("nk")
    nb = list(nb) if isinstance(nb, (list, tuple)) else [int(nb)]
    nk = list(nk) if isinstance(nk, (list, tuple)) else [int(nk)] * len(nb)
    na = int(g("na")) if kind in ("ARX", "ARMAX") else 0
    nc = int(g("nc")) if kind in ("ARMAX", "BJ") else 0
    nd = int(g("nd")) if kind == "BJ" else 0
    nf = [int(g("nf"))] if kind in ("OE", "BJ") else [0] * len(nb)
    if len(nf) != len(nb):
        return None
    return na, [int(b) for b in nb], nc, nd, nf, [int(k) for k in nk]


def _orttool_oe(e, T):
    """ORTTOOL result G = alpha_0 + sum alpha_k V_k as the OE model B/F with cov(b) = L cov(alpha) L^T."""
    m = e.model
    A = np.atleast_2d(np.asarray(m.A, float))
    B = np.asarray(m.B, float).reshape(-1, 1)
    nx = A.shape[0]
    # numerator of each basis function over the common denominator det(zI - A) (columns of L)
    L = np.zeros((nx + 1, nx + 1))
    F = np.poly(A) if nx else np.ones(1)
    L[:, 0] = F                                 # alpha_0: the direct term
    for k in range(nx):
        Ck = np.zeros((1, nx))
        Ck[0, k] = 1.0
        num, _ = signal.ss2tf(A, B, Ck, np.zeros((1, 1)))
        L[:, 1 + k] = num[0]
    alpha = np.asarray(e.parameters, float).reshape(-1)
    if alpha.size != nx + 1:
        raise DataError(f"ORTTOOL result has {alpha.size} coefficients for {nx} basis functions (+ alpha_0)")
    b = L @ alpha
    alpha0 = bool((e.settings or {}).get("alpha0", True))
    nk = 0 if alpha0 else 1
    b = b[nk:]
    covb = None
    if e.covariance is not None:
        Pa = np.asarray(e.covariance, float)
        covb = (L @ Pa @ L.T)[nk:, nk:]
    n = b.size + nx
    cov = np.zeros((n, n))
    if covb is not None:
        cov[:b.size, :b.size] = 0.5 * (covb + covb.T)
    par = np.concatenate([b, F[1:]])
    return _layout(_scalar_lambda(e), T, 1, 0, [b.size], 0, 0, [nx], [nk], par, cov)


def to_theta(estimate: Estimate, created: str | None = None) -> FloatArray:
    """The THETA matrix of a polynomial model (module docstring for the layout and the choices).

    Parameters
    ----------
    estimate : Estimate
        An ARX/ARMAX/OE/BJ/FIR estimate (parameters and covariance written as they are), an
        ORTTOOL result (``method="orttool.fit"``, written as OE with the exact covariance), or
        any discrete SISO model (written as OE ``B/F`` without covariance).
    created : str, optional
        ISO-8601 time written as the date of row 2.

    Returns
    -------
    ndarray

    Examples
    --------
    >>> e = parse_theta([[0.01, 0.1, 1, 1, 1, 0, 0, 0, 1], [0] * 9, [-0.9, 0.5] + [0] * 7,
    ...                  [0.1, 0.02] + [0] * 7, [0.02, 0.3] + [0] * 7])
    >>> np.round(to_theta(e)[2:, :2], 3).tolist()
    [[-0.9, 0.5], [0.1, 0.02], [0.02, 0.3]]
    """
    if not isinstance(estimate, Estimate):
        raise DataError(f"estimate must be an engines.estimate.Estimate, got {type(estimate).__name__}")
    m = estimate.model
    if isinstance(m, control.FrequencyResponseData):
        raise DataError("a frequency response (nonparametric model) has no THETA form; fit a parametric model first")
    if not is_discrete(m):
        raise DataError("THETA export needs a discrete-time model; this one is continuous-time")
    if m.noutputs != 1:
        raise DataError(f"the THETA polynomial format holds single-output models; this one has {m.noutputs} outputs")
    T = float(dt_of(m))
    date = _date(created)
    if estimate.method == "orttool.fit" and isinstance(m, control.StateSpace):
        M = _orttool_oe(estimate, T)
        M[1, 1:6] = date
        return M
    orders = _orders_of(estimate)
    det = estimate.details or {}
    if orders is not None:
        na, nb, nc, nd, nf, nk = orders
        par = np.asarray(estimate.parameters, float).reshape(-1)
        n = na + sum(nb) + nc + nd + sum(nf)
        if par.size == n and len(nb) == m.ninputs:
            cov = estimate.covariance
            if cov is not None:
                cov = np.asarray(cov, float)
                if cov.shape != (n, n):
                    cov = None
            fpe = float(det.get("fpe", 0.0)) if np.isfinite(det.get("fpe", 0.0)) else 0.0
            return _layout(_scalar_lambda(estimate), T, len(nb), na, nb, nc, nd, nf, nk, par, cov,
                           fpe=fpe, date=date)
    if m.ninputs != 1:
        raise DataError(f"this {estimate.method} model has {m.ninputs} inputs and no THETA-ordered parameters; "
                        "only single-input transfer functions are written as OE")
    b, f = q_coeffs(m)
    b = np.trim_zeros(np.asarray(b, float), "b")
    f = np.trim_zeros(np.asarray(f, float), "b")
    f0 = f[0]
    b, f = b / f0, f / f0
    nz = np.flatnonzero(b)
    if nz.size == 0:
        raise DataError("the model is identically zero; it has no THETA form")
    nk = int(nz[0])
    b = b[nk:]
    par = np.concatenate([b, f[1:]])
    return _layout(_scalar_lambda(estimate), T, 1, 0, [b.size], 0, 0, [f.size - 1], [nk], par, None, date=date)


# --------------------------------------------------------------------------------------------
# text and files
# --------------------------------------------------------------------------------------------
_SPLIT = re.compile(r"[,\s]+")


def parse_theta_text(text: str, label: str = "the text") -> FloatArray:
    """The THETA matrix typed as text: rows separated by newlines or ``;``, entries by spaces or
    commas, optional brackets, ``#`` / ``%`` comments; short rows are padded with zeros.

    Examples
    --------
    >>> parse_theta_text("[0.01 1 1 1 1 0 0 0 1; 0; -0.9 0.5; 0 0; 0 0]").shape
    (5, 9)
    """
    if not isinstance(text, str):
        raise DataError(f"{label} must be a string, got {type(text).__name__}")
    if len(text) > 10_000_000:
        raise DataError(f"{label} has {len(text)} characters; at most 10,000,000 are accepted")
    rows: list[list[float]] = []
    for ln in re.split(r"[;\n]", text):
        ln = re.sub(r"[#%].*", "", ln).replace("[", " ").replace("]", " ").strip()
        if not ln:
            continue
        vals = []
        for tok in _SPLIT.split(ln):
            if not tok:
                continue
            try:
                vals.append(float(tok))
            except ValueError:
                raise DataError(f"{label}, THETA row {len(rows) + 1}: {tok!r} is not a number") from None
        rows.append(vals)
    if not rows:
        raise DataError(f"{label} holds no THETA matrix (no numbers)")
    width = max(len(r) for r in rows)
    if width * len(rows) > 4_000_000:
        raise DataError(f"{label}: the THETA matrix would have {len(rows)} x {width} entries; too large")
    return np.array([r + [0.0] * (width - len(r)) for r in rows])


def load_theta(source: Any, filename: str | None = None, variable: str | None = None) -> Estimate:
    """An Estimate from a THETA matrix: an array, typed text, or a .mat / .npz / text file.

    Parameters
    ----------
    source : array_like, str (text), path or bytes
    filename : str, optional
        With bytes: the file name (for the extension).
    variable : str, optional
        Variable of a .mat/.npz file; default the first of :data:`THETA_VARIABLES` present.
    """
    from . import io as bio

    if isinstance(source, np.ndarray) or isinstance(source, (list, tuple)):
        return parse_theta(source)
    if isinstance(source, str) and filename is None and not re.search(r"\.(mat|npz|csv|txt|dat)$", source.strip(), re.I):
        return parse_theta(parse_theta_text(source))
    data, fname, ext = bio._read_source(source, filename)
    if ext in ("mat", "npz"):
        var = bio.read_variables(data, fname, ext)
        names = [variable] if variable is not None else [k for k in THETA_VARIABLES if k in var]
        if not names or names[0] not in var:
            raise DataError(f"file {fname!r} holds no THETA matrix: a variable named "
                            f"{' or '.join(map(repr, [variable] if variable else THETA_VARIABLES))} is needed "
                            f"(variables found: {', '.join(sorted(var)) or 'none'})")
        M = var[names[0]]
        if isinstance(M, str):
            raise DataError(f"file {fname!r}: variable {names[0]!r} is text, not a THETA matrix")
        M = np.asarray(M)
        if M.dtype.kind == "c":
            raise DataError(f"file {fname!r}: variable {names[0]!r} is complex; a THETA matrix is real")
        if M.dtype.kind not in "fiub":
            raise DataError(f"file {fname!r}: variable {names[0]!r} is not numeric")
        return parse_theta(M, label=f"THETA {names[0]!r} of {fname!r}")
    if ext in bio._TEXT_EXT:
        return parse_theta(parse_theta_text(bio._text(data, fname), f"file {fname!r}"), label=f"THETA of {fname!r}")
    raise DataError(f"file {fname!r}: a THETA matrix is read from .mat, .npz or text files, not .{ext}")


def theta_bytes(estimate: Estimate, fmt: str = "mat", name: str = "", created: str | None = None) -> bytes:
    """File contents of the THETA matrix of a model: ``fmt`` "mat" (variable ``theta``) or "txt"."""
    M = to_theta(estimate, created=created)
    if fmt == "txt":
        buf = io.StringIO()
        buf.write(f"# THETA matrix (SITB v4 polynomial model) of {name or estimate.method}\n# form = theta\n")
        np.savetxt(buf, M, fmt="%.17g")
        return buf.getvalue().encode()
    if fmt != "mat":
        raise DataError(f"fmt must be 'mat' or 'txt', got {fmt!r}")
    import scipy.io as sio

    out = io.BytesIO()
    sio.savemat(out, {"theta": M, "kind": "model", "name": name}, do_compression=True)
    return out.getvalue()
