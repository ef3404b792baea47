"""FREQID data layouts: MVFR, FREQFUNC and VARYING matrices ([FQ] §2.2; ALGORITHMS §3.10).

Pure functions from arrays to :class:`FreqData` and back; the file readers in ``boards/`` call
them after loading a matrix from a ``.mat``/``.npz`` file. The sources do not define the layouts;
the ones chosen here:

MVFR (Maciejowski's Multivariable Frequency Domain toolbox; frequency vector given separately,
always rad/s)
    ``"vertical"``: ``(K p) x m``, the blocks ``G(w_1), ..., G(w_K)`` stacked on top of each other;
    ``"horizontal"``: ``p x (K m)``, the blocks side by side. ``layout="auto"`` decides from the
    length of ``omega`` and refuses shapes that fit both (give ``layout`` then).
FREQFUNC (System Identification Toolbox v4, contains its frequencies)
    Row 0: column codes; rows 1..K: data. For output ``ky`` and input ``ku`` (1-based) the codes
    ``1000 (ky - 1) + [100 + ku, ku, 50 + ku, 20 + ku, 70 + ku]`` mark the columns frequency
    (rad/s), amplitude, s.d. of amplitude, phase (degrees), s.d. of phase. ``ku = 0`` marks a
    spectrum (refused here). s.d. columns are optional on import and written as zeros.
VARYING (mu-tools, contains its frequencies)
    ``(p K + 1) x (m + 1)``: the K blocks stacked vertically in the upper left ``p K x m`` part, the
    frequencies in the first K rows of the last column, K in the bottom-left entry and ``inf`` in
    the bottom-right entry (other entries 0).
"""
from __future__ import annotations

import numpy as np

from ..checks import as_choice, as_complex_array, as_real_array
from ..data import DataError, FreqData
from ..types import ArrayLike, ComplexArray, FloatArray

__all__ = ["from_mvfr", "to_mvfr", "from_freqfunc", "to_freqfunc", "from_varying", "to_varying"]


def _matrix(name, M, real=False):
    arr = as_real_array(name, M, ndim=2) if real else as_complex_array(name, M)
    if arr.ndim != 2:
        raise DataError(f"{name} must be a 2-D matrix, got shape {arr.shape}")
    return arr


def _check_data(data):
    if not isinstance(data, FreqData):
        raise DataError(f"data must be an engines.data.FreqData, got {type(data).__name__}")


def from_mvfr(matrix: ArrayLike, omega: ArrayLike, Ts: float | None = None, name: str = "",
              layout: str = "auto") -> FreqData:
    """FreqData from an MVFR matrix and its frequency vector (rad/s).

    Parameters
    ----------
    matrix : array_like, complex, ``(K p) x m`` or ``p x (K m)``
    omega : array_like, shape (K,)
    Ts : float or None
    name : str
    layout : "auto", "vertical" or "horizontal"

    Examples
    --------
    >>> import numpy as np
    >>> M = np.vstack([np.eye(2) * k for k in (1, 2, 3)])      # 3 frequencies of a 2x2 response
    >>> from_mvfr(M, [1.0, 2.0, 3.0]).H[:, :, 2]
    array([[3.+0.j, 0.+0.j],
           [0.+0.j, 3.+0.j]])
    """
    M = _matrix("matrix", matrix)
    omega = as_real_array("omega", omega, ndim=1)
    layout = as_choice("layout", layout, ("auto", "vertical", "horizontal"))
    K = omega.size
    if K == 0:
        raise DataError("omega is empty")
    R, C = M.shape
    v_ok = R % K == 0 and R > 0
    h_ok = C % K == 0 and C > 0
    if layout == "auto":
        if v_ok and h_ok:
            if K == 1:  # both readings give the same p x m block
                layout = "vertical"
            else:
                raise DataError(f"the MVFR matrix {R}x{C} with K = {K} frequencies fits both the vertical "
                                f"({R // K}x{C} blocks) and the horizontal ({R}x{C // K} blocks) layout; "
                                "give layout='vertical' or 'horizontal'")
        elif v_ok:
            layout = "vertical"
        elif h_ok:
            layout = "horizontal"
        else:
            raise DataError(f"an MVFR matrix for K = {K} frequencies must have K*p rows or K*m columns, "
                            f"got {R}x{C}")
    if layout == "vertical":
        if not v_ok:
            raise DataError(f"vertical MVFR layout needs a multiple of K = {K} rows, got {R}")
        p, m = R // K, C
        H = M.reshape(K, p, m).transpose(1, 2, 0)
    else:
        if not h_ok:
            raise DataError(f"horizontal MVFR layout needs a multiple of K = {K} columns, got {C}")
        p, m = R, C // K
        H = M.reshape(p, K, m).transpose(0, 2, 1)
    if (p, m) == (1, 1):
        H = H[0, 0]
    return FreqData(omega, H, Ts=Ts, name=name)


def to_mvfr(data: FreqData, layout: str = "vertical") -> tuple[ComplexArray, FloatArray]:
    """(MVFR matrix, omega) of a FreqData; the inverse of :func:`from_mvfr`.

    Examples
    --------
    >>> import numpy as np
    >>> d = FreqData([1.0, 2.0], np.ones((2, 3, 2)))
    >>> to_mvfr(d)[0].shape, to_mvfr(d, "horizontal")[0].shape
    ((4, 3), (2, 6))
    """
    _check_data(data)
    layout = as_choice("layout", layout, ("vertical", "horizontal"))
    H = data.H3
    p, m, K = H.shape
    if layout == "vertical":
        M = H.transpose(2, 0, 1).reshape(K * p, m)
    else:
        M = H.transpose(0, 2, 1).reshape(p, K * m)
    return M.copy(), data.omega.copy()


def from_freqfunc(matrix: ArrayLike, Ts: float | None = None, name: str = "") -> FreqData:
    """FreqData from a SITB-v4 FREQFUNC matrix (codes in row 0, see the module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> F = np.array([[101, 1, 21], [1.0, 2.0, 90.0], [2.0, 1.0, 0.0]])
    >>> np.round(from_freqfunc(F).H, 12)
    array([0.+2.j, 1.+0.j])
    """
    F = _matrix("matrix", matrix, real=True)
    if F.shape[0] < 2:
        raise DataError(f"a FREQFUNC matrix needs a code row and at least one data row, got {F.shape}")
    if F.shape[1] < 3:
        raise DataError(f"a FREQFUNC matrix needs at least three columns (frequency, amplitude and phase of "
                        f"one transfer element), got shape {F.shape}")
    codes = F[0]
    if not np.all(codes == np.round(codes)) or np.any(codes < 0):
        raise DataError("the first row of a FREQFUNC matrix must hold non-negative integer column codes")
    codes = codes.astype(int)
    ky = codes // 1000 + 1
    rest = codes % 1000
    kinds = {0: "amp", 100: "freq", 50: "sdamp", 20: "phase", 70: "sdphase"}
    table = {}
    for c, (y, r) in enumerate(zip(ky, rest)):  # loop over columns (few)
        base = next(bb for bb in (100, 70, 50, 20, 0) if bb <= r)
        ku = r - base
        if ku == 0:
            raise DataError(f"column {c} (code {codes[c]}) belongs to a spectrum (input 0); only "
                            "frequency functions are accepted")
        if ku >= 20:
            raise DataError(f"column {c} has an unknown FREQFUNC code {codes[c]}")
        key = (y, ku, kinds[base])
        if key in table:
            raise DataError(f"FREQFUNC code {codes[c]} appears twice")
        table[key] = c
    pairs = sorted({(y, u) for (y, u, _) in table})
    p = max(y for y, _ in pairs)
    m = max(u for _, u in pairs)
    data = F[1:]
    omega = None
    H = np.zeros((p, m, data.shape[0]), complex)
    for (y, u) in pairs:  # loop over transfer elements
        for need in ("freq", "amp", "phase"):
            if (y, u, need) not in table:
                raise DataError(f"FREQFUNC matrix lacks the {need} column of output {y}, input {u}")
        w = data[:, table[(y, u, "freq")]]
        if omega is None:
            omega = w
        elif not np.allclose(w, omega, rtol=1e-12, atol=0):
            raise DataError("the FREQFUNC elements have different frequency vectors; they must share one")
        H[y - 1, u - 1] = data[:, table[(y, u, "amp")]] * np.exp(1j * np.deg2rad(data[:, table[(y, u, "phase")]]))
    if len(pairs) != p * m:
        raise DataError(f"FREQFUNC matrix has {len(pairs)} transfer elements; a full {p}x{m} response is needed")
    assert omega is not None  # for mypy: every column made a table entry, so pairs is not empty
    if (p, m) == (1, 1):
        H = H[0, 0]
    return FreqData(omega, H, Ts=Ts, name=name)


def to_freqfunc(data: FreqData) -> FloatArray:
    """SITB-v4 FREQFUNC matrix of a FreqData (phase in degrees, unwrapped; s.d. columns zero).

    Examples
    --------
    >>> import numpy as np
    >>> to_freqfunc(FreqData([1.0, 2.0], [1j, 1.0]))[0].tolist()
    [101.0, 1.0, 51.0, 21.0, 71.0]
    """
    _check_data(data)
    H = data.H3
    p, m, K = H.shape
    cols = []
    codes = []
    for y in range(1, p + 1):  # loop over elements
        for u in range(1, m + 1):
            h = H[y - 1, u - 1]
            off = 1000 * (y - 1)
            codes += [off + 100 + u, off + u, off + 50 + u, off + 20 + u, off + 70 + u]
            cols += [data.omega, np.abs(h), np.zeros(K), np.rad2deg(np.unwrap(np.angle(h))), np.zeros(K)]
    return np.vstack([np.asarray(codes, float), np.column_stack(cols)])


def from_varying(matrix: ArrayLike, Ts: float | None = None, name: str = "") -> FreqData:
    """FreqData from a mu-tools VARYING matrix (layout in the module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[1, 1.0], [2, 2.0], [2, np.inf]])      # 1x1 response at 2 frequencies
    >>> from_varying(V).omega
    array([1., 2.])
    """
    try:
        V = np.asarray(matrix)
    except Exception as exc:
        raise DataError(f"matrix must be an array ({exc})") from None
    if V.ndim != 2 or V.shape[0] < 2 or V.shape[1] < 2 or V.dtype.kind not in "biufc":
        raise DataError(f"a VARYING matrix must be a numeric (p K + 1) x (m + 1) matrix, got shape {V.shape}")
    if V.dtype.kind != "c":
        V = V.astype(float)
    corner = V[-1, -1]
    if not (np.isinf(corner.real) and corner.real > 0):
        raise DataError("not a VARYING matrix: its bottom-right entry must be inf")
    Kf = V[-1, 0].real
    if not (np.isfinite(Kf) and Kf == round(Kf) and Kf >= 1):
        raise DataError("not a VARYING matrix: its bottom-left entry must be the number of points")
    K = int(Kf)
    rows = V.shape[0] - 1
    if rows % K:
        raise DataError(f"VARYING matrix has {rows} data rows, not a multiple of the {K} points")
    p, m = rows // K, V.shape[1] - 1
    omega = V[:K, -1].real
    blocks = as_complex_array("matrix", V[:-1, :-1])
    H = blocks.reshape(K, p, m).transpose(1, 2, 0)
    if (p, m) == (1, 1):
        H = H[0, 0]
    return FreqData(omega, H, Ts=Ts, name=name)


def to_varying(data: FreqData) -> ComplexArray:
    """mu-tools VARYING matrix of a FreqData (complex; inverse of :func:`from_varying`).

    Examples
    --------
    >>> import numpy as np
    >>> to_varying(FreqData([1.0, 2.0], [1.0, 2.0])).shape
    (3, 2)
    """
    _check_data(data)
    H = data.H3
    p, m, K = H.shape
    V = np.zeros((p * K + 1, m + 1), complex)
    V[:-1, :-1] = H.transpose(2, 0, 1).reshape(K * p, m)
    V[:K, -1] = data.omega
    V[-1, 0] = K
    V[-1, -1] = np.inf
    return V
