"""Polynomials in ascending powers of q^-1 (ALGORITHMS §1.2).

A polynomial ``X(q^-1) = x0 + x1 q^-1 + ... + xn q^-n`` is the 1-D array ``[x0, x1, ..., xn]``
(the ``b``/``a`` convention of ``scipy.signal.lfilter``). These helpers are shared by the CLOSID
engine (:mod:`engines.closid`) and the robust RST design (:mod:`engines.robust`);
:func:`factor_products` by the FREQID partial-fraction assembly (:mod:`engines.freqid`) and its
covariance (:mod:`engines.freqid.uncertainty`).

The functions check only that their arguments are 1-D real coefficient arrays (they sit in
inner loops); non-finite coefficients are passed through, as numpy does.
"""

import numpy as np

from .data import DataError
from .lti import is_stable_discrete
from .types import ArrayLike, ComplexArray, FloatArray

__all__ = ["as_coeffs", "trim", "padd", "pmul", "roots", "is_stable_poly", "pdiv_exact"]


def as_coeffs(name: str, p: ArrayLike) -> FloatArray:
    """``p`` as a 1-D float64 coefficient array (a scalar becomes one coefficient).

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    p : array_like
        Real coefficients, ascending powers of q^-1.

    Returns
    -------
    ndarray
        1-D float array (NaN/inf are kept).

    Raises
    ------
    DataError
        If ``p`` is not a real, at most 1-D array of numbers.

    Examples
    --------
    >>> as_coeffs("a", 2)
    array([2.])
    """
    try:
        arr = np.asarray(p)
    except Exception as exc:  # ragged lists and the like
        raise DataError(f"{name} must be a 1-D array of real coefficients ({exc})") from None
    if arr.dtype == object or arr.dtype.kind not in "biuf":
        raise DataError(f"{name} must be a 1-D array of real coefficients, got dtype {arr.dtype}")
    if arr.ndim > 1:
        raise DataError(f"{name} must be a 1-D array of real coefficients, got shape {arr.shape}")
    return np.atleast_1d(arr.astype(float, copy=False))


def trim(p: ArrayLike) -> FloatArray:
    """Drop trailing (highest-power) zero coefficients, keeping at least one.

    Parameters
    ----------
    p : array_like
        Coefficients, ascending powers of q^-1.

    Returns
    -------
    ndarray
        A new float array; ``[0.]`` if all coefficients are zero (or ``p`` is empty).

    Examples
    --------
    >>> trim([1.0, 0.5, 0.0, 0.0])
    array([1. , 0.5])
    >>> trim([0.0, 0.0])
    array([0.])
    """
    p = as_coeffs("p", p)
    nz = np.flatnonzero(p != 0)
    return p[: nz[-1] + 1].copy() if nz.size else np.zeros(1)


def padd(*ps: ArrayLike) -> FloatArray:
    """Sum of polynomials of different lengths (the shorter ones are zero-padded at the end).

    Parameters
    ----------
    *ps : array_like
        One or more coefficient arrays, ascending powers of q^-1.

    Returns
    -------
    ndarray
        Float array of the length of the longest argument (trailing zeros are kept).

    Examples
    --------
    >>> padd([1.0, -0.5], [0.0, 0.0, 2.0])
    array([ 1. , -0.5,  2. ])
    """
    if not ps:
        raise DataError("padd needs at least one polynomial")
    cs = [as_coeffs(f"ps[{i}]", p) for i, p in enumerate(ps)]
    out = np.zeros(max(len(c) for c in cs))
    for c in cs:
        out[: len(c)] += c
    return out


def pmul(*ps: ArrayLike) -> FloatArray:
    """Product of polynomials (repeated convolution); ``pmul()`` is the constant ``[1.]``.

    Parameters
    ----------
    *ps : array_like
        Coefficient arrays, ascending powers of q^-1.

    Returns
    -------
    ndarray
        Float array of length ``sum(len(p)) - len(ps) + 1``.

    Examples
    --------
    >>> pmul([1.0, -0.5], [1.0, 0.5])
    array([ 1.  ,  0.  , -0.25])
    """
    cs = [as_coeffs(f"ps[{i}]", p) for i, p in enumerate(ps)]
    if any(c.size == 0 for c in cs):
        raise DataError("pmul: every polynomial needs at least one coefficient")
    if not cs:
        return np.ones(1)
    out = cs[0].copy()
    for c in cs[1:]:
        out = np.convolve(out, c)
    return out


def roots(p: ArrayLike) -> ComplexArray:
    """Forward-shift roots ``lambda(p) = {z : p(z^-1) = 0}`` ([HVB] §2.3, ALGORITHMS §1.2).

    Since ``z^n p(z^-1) = p0 z^n + ... + pn``, these are ``numpy.roots`` of the coefficient array
    after the trailing zeros are dropped. A leading zero (a pure delay, ``p0 = 0``) lowers the
    degree of ``z^n p(z^-1)``; as in ``numpy.roots`` no root at infinity is reported.

    Parameters
    ----------
    p : array_like
        Coefficients, ascending powers of q^-1.

    Returns
    -------
    ndarray
        Complex roots (empty for a constant polynomial).

    Examples
    --------
    >>> roots([1.0, -0.5, 0.0])
    array([0.5+0.j])
    >>> roots([3.0]).size
    0
    """
    p = trim(p)
    if p.size <= 1:
        return np.zeros(0, complex)
    return np.roots(p).astype(complex)


def is_stable_poly(p: ArrayLike, radius: float | None = None, causal: bool = False) -> bool:
    """True when every forward-shift root of the polynomial ``p`` is stable: modulus below
    :data:`engines.lti.STABILITY_RADIUS` (the engines' one tolerance), or strictly below ``radius``.

    Parameters
    ----------
    p : array_like
        Coefficients, ascending powers of q^-1.
    radius : float, optional
        A different stability radius on purpose (e.g. a design's margin); default the engines' one.
    causal : bool, optional
        Also require a nonzero constant term ``p0`` (relative to ``1e-14 * max(1, max|p|)``),
        i.e. that ``p`` is a valid causal denominator; an empty ``p`` is then not stable.

    Returns
    -------
    bool

    Examples
    --------
    >>> is_stable_poly([1.0, -0.5])
    True
    >>> is_stable_poly([1.0, -2.0]), is_stable_poly([1.0, -1.0])
    (False, False)
    >>> is_stable_poly([0.0, 1.0]), is_stable_poly([0.0, 1.0], causal=True)
    (True, False)
    """
    p = as_coeffs("p", p)
    if causal and (p.size == 0 or abs(p[0]) < 1e-14 * max(1.0, np.abs(p).max())):
        return False
    r = roots(p)
    if radius is None:
        return is_stable_discrete(r)
    return r.size == 0 or bool(np.all(np.abs(r) < radius))


def pdiv_exact(num: ArrayLike, den: ArrayLike, tol: float = 1e-9) -> FloatArray | None:
    """Quotient ``num / den`` if ``den`` divides ``num`` exactly, else None.

    Parameters
    ----------
    num, den : array_like
        Coefficients, ascending powers of q^-1 (trailing zeros are ignored).
    tol : float, optional
        Largest accepted remainder coefficient, relative to ``max(1, max|num|)``.

    Returns
    -------
    ndarray or None
        Trimmed quotient, or None when the remainder exceeds the tolerance or ``den`` has the
        higher degree.

    Examples
    --------
    >>> pdiv_exact([1.0, 0.0, -0.25], [1.0, 0.5])
    array([ 1. , -0.5])
    >>> pdiv_exact([1.0, 0.0, -0.25], [1.0, 0.4]) is None
    True
    """
    num, den = trim(num), trim(den)
    if den.size > num.size:
        return None
    # division in ascending powers of q^-1 is division of the reversed (descending z) coefficients
    q, r = np.polydiv(num[::-1], den[::-1])
    if np.max(np.abs(r), initial=0.0) > tol * max(1.0, np.abs(num).max()):
        return None
    return trim(np.asarray(q)[::-1])


def factor_products(lin: FloatArray | list[float], quad: FloatArray | list[float], n: int) -> FloatArray:
    """Leave-one-out products of the factors ``f_k(x) = 1 + lin_k x + quad_k x^2``.

    Column ``k < nf`` of the result holds ``prod_{j != k} f_j`` and column ``nf`` the product of
    all factors, in ascending powers of ``x`` down the column (zero-padded to ``n + 1`` rows; ``n``
    at least the degree of the full product). For the poles of a real rational function,
    ``x = xi^-1`` and ``f_k`` a real pole ``r`` (``lin = -r``, ``quad = 0``) or a pair ``a, conj(a)``
    (``lin = -2 Re a``, ``quad = |a|^2``); the columns are then also the coefficients of the monic
    polynomials in ``xi`` (descending powers).

    All products are built together, one factor per step (a loop over the factors, vectorised over
    the products, as ``np.poly`` builds one); powers along the first axis keep every update on
    contiguous rows. No validation (an inner-loop helper).

    Parameters
    ----------
    lin, quad : ndarray or list of float
        1-D real arrays (or lists of floats) of the same length ``nf``: the coefficients of ``x``
        and ``x^2``.
    n : int
        Number of rows minus one.

    Returns
    -------
    ndarray
        (n + 1, nf + 1) float array.

    Examples
    --------
    >>> factor_products(np.array([-0.5, 2.0]), np.array([0.0, 1.0]), 3)
    array([[ 1. ,  1. ,  1. ],
           [ 2. , -0.5,  1.5],
           [ 1. ,  0. ,  0. ],
           [ 0. ,  0. , -0.5]])
    """
    # python floats: the same float64 products without numpy scalar indexing per factor
    lin_f = lin.tolist() if isinstance(lin, np.ndarray) else lin
    quad_f = quad.tolist() if isinstance(quad, np.ndarray) else quad
    nf = len(lin_f)
    R = np.zeros((n + 1, nf + 1))
    R[0] = 1.0
    R0, R1, R2, Rq = R[:-1], R[1:], R[2:], R[:-2]     # the shifted views, made once
    for j, (lj, qj) in enumerate(zip(lin_f, quad_f)):  # loop over the factors
        keep = R[:, j].copy()                    # the product without factor j
        if qj:
            t = qj * Rq                          # before the update: both terms use the old rows
            R1 += lj * R0
            R2 += t
        else:
            R1 += lj * R0
        R[:, j] = keep
    return R
