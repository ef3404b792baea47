"""Import and export: CSV, NumPy ``.npz`` and MATLAB ``.mat`` files.

Readers
-------
load_time_data(source, ...)       time data (u, y, r1, r2) -> engines.data.TimeData
load_frequency_data(source, ...)  frequency responses -> engines.data.FreqData, including the
                                  MVFR, FREQFUNC and VARYING layouts of FREQID (ALGORITHMS §3.10)
load_lti(source, ...)             models / controllers from ``[num; den]`` (descending powers of z,
                                  ALGORITHMS §1.2) or ``[A B; C D]`` with the state dimension
Writers
-------
save_item(item, path)             every board item to .mat, .npz or .csv
item_bytes(item, fmt)             the same, as bytes (for downloads)
to_control(item)                  the python-control object of a model or controller item

Every reader takes a path, or bytes with a ``filename`` (for the extension), checks the file size
(:data:`MAX_FILE_BYTES`) and every array's size before parsing, and raises
:class:`engines.data.DataError` naming the problem for a bad file. Nothing is ever unpickled.

The FREQID matrix layouts are converted by the pure array functions of ``engines.freqid_io``
(``from_mvfr``, ``from_freqfunc``, ``from_varying`` and their inverses).
"""
from __future__ import annotations

import io
import os
import re
import warnings
from pathlib import Path

import control
import numpy as np

from engines.checks import as_float, as_real_array
from engines.data import DataError, FreqData, TimeData
from engines.lti import check_lti, dt_of

from .store import MAX_ARRAY_BYTES, _is_rst, read_npz, write_npz

__all__ = [
    "load_time_data", "load_frequency_data", "load_lti", "load_rst", "save_item", "item_bytes",
    "to_control", "read_variables", "parse_matrix_text", "numden_to_tf", "abcd_to_ss",
    "MAX_FILE_BYTES", "MAX_ARRAY_BYTES", "FORMATS",
]

#: largest file accepted by any reader (bytes); larger files are refused before they are parsed
MAX_FILE_BYTES = 50 * 1024 * 1024
FORMATS = ("mat", "npz", "csv")
_TEXT_EXT = ("csv", "txt", "dat", "tsv")


# ============================================================================================
# sources
# ============================================================================================
def _read_source(source, filename=None, max_bytes=None):
    """Return (bytes, display name, extension) of a path / bytes / file object."""
    max_bytes = MAX_FILE_BYTES if max_bytes is None else max_bytes
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if not path.is_file():
            raise DataError(f"file {str(path)!r} does not exist or is not a file")
        size = path.stat().st_size
        if size > max_bytes:
            raise DataError(f"file {path.name!r} has {size} bytes; files over {max_bytes} bytes are refused")
        name = filename or path.name
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    elif isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
        name = filename or ""
    elif hasattr(source, "read"):
        data = source.read(max_bytes + 1)
        if isinstance(data, str):
            data = data.encode()
        name = filename or getattr(source, "name", "") or ""
    else:
        raise DataError(f"source must be a path, bytes or a file object, got {type(source).__name__}")
    if len(data) > max_bytes:
        raise DataError(f"file {name!r} has more than {max_bytes} bytes; larger files are refused")
    if len(data) == 0:
        raise DataError(f"file {name!r} is empty")
    ext = Path(str(name)).suffix.lower().lstrip(".")
    if not ext:
        raise DataError("the file type is unknown: give a filename ending in .csv, .txt, .npz or .mat")
    return data, str(name), ext


def read_variables(data, name, ext):
    """Variables of a .mat or .npz file as a dict name -> ndarray (or str), size-checked."""
    if ext == "npz":
        raw = read_npz(data, what=f"file {name!r}")
        return {k: (str(v.ravel()[0]) if v.dtype.kind == "U" and v.size == 1 else v) for k, v in raw.items()}
    if ext == "mat":
        return _read_mat(data, name)
    raise DataError(f"file {name!r}: variables can be read from .mat and .npz files, not .{ext}")


def _read_mat(data, name):
    import scipy.io as sio

    if data[:8] == b"\x89HDF\r\n\x1a\n" or b"MATLAB 7.3" in data[:128]:
        raise DataError(f"file {name!r} is a MATLAB v7.3 (HDF5) file; save it with save(..., '-v7') instead")
    try:
        info = sio.whosmat(io.BytesIO(data))
    except Exception as exc:
        raise DataError(f"file {name!r} is not a readable MATLAB .mat file ({type(exc).__name__}: {exc})") from None
    for var, shape, cls in info:
        n = int(np.prod(shape, dtype=np.int64)) * 16
        if n > MAX_ARRAY_BYTES:
            raise DataError(f"file {name!r}: variable {var!r} of shape {shape} is too large "
                            f"(over {MAX_ARRAY_BYTES} bytes)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            raw = sio.loadmat(io.BytesIO(data), squeeze_me=False, struct_as_record=True, mat_dtype=False)
    except Exception as exc:
        raise DataError(f"file {name!r} cannot be read as a .mat file ({type(exc).__name__}: {exc})") from None
    out = {}
    for k, v in raw.items():
        if k.startswith("__"):
            continue
        if isinstance(v, np.ndarray) and v.dtype.kind == "U":
            out[k] = str(v.ravel()[0]) if v.size else ""
        else:
            out[k] = v
    return out


def _text(data, name):
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        try:
            return data.decode("latin-1")
        except Exception:
            raise DataError(f"file {name!r} is not a text file") from None


def _numeric(name, var, value, complex_ok=False, system=False):
    """A variable as a finite numeric ndarray, with a message naming file and variable."""
    if isinstance(value, str):
        raise DataError(f"file {name!r}: variable {var!r} is text ({value!r}); a numeric array is needed")
    arr = np.asarray(value)
    if arr.dtype == object or arr.dtype.kind in "OVSU" or arr.dtype.names:
        raise DataError(f"file {name!r}: variable {var!r} is a struct, cell or text array; a numeric array is needed")
    if arr.dtype.kind == "c" and not complex_ok:
        if np.all(arr.imag == 0):
            arr = arr.real
        else:
            raise DataError(f"file {name!r}: variable {var!r} is complex; real numbers are needed")
    if arr.dtype.kind not in "biufc":
        raise DataError(f"file {name!r}: variable {var!r} has dtype {arr.dtype}; numbers are needed")
    arr = arr.astype(complex if arr.dtype.kind == "c" else float)
    if arr.size == 0:
        raise DataError(f"file {name!r}: variable {var!r} is empty")
    fin = np.isfinite(arr)
    if system and arr.ndim == 2 and arr.size > 1 and np.isneginf(arr[-1, -1].real):
        fin[-1, -1] = True  # the -inf corner of a μ-tools SYSTEM matrix
    if not np.all(fin):
        bad = np.argwhere(~fin)[0]
        raise DataError(f"file {name!r}: variable {var!r} contains NaN or inf (first at index {tuple(int(i) for i in bad)})")
    return arr


def _scalar(name, var, value):
    arr = _numeric(name, var, value)
    if arr.size != 1:
        raise DataError(f"file {name!r}: variable {var!r} must be a scalar, got shape {arr.shape}")
    return float(arr.ravel()[0])


# ============================================================================================
# CSV / text tables
# ============================================================================================
_META = re.compile(r"^\s*#\s*([A-Za-z_][A-Za-z0-9_]*)\s*[=:]\s*(.*?)\s*$")


def _sort_line(s, meta, lines):
    """File one stripped text line: blank lines are skipped, ``#``/``%`` comments may carry
    ``# key = value`` metadata (into ``meta``), anything else is a data row (into ``lines``)."""
    if not s:
        return
    if s.startswith("#") or s.startswith("%"):
        m = _META.match(s.replace("%", "#", 1))
        if m:
            meta[m.group(1).lower()] = m.group(2)
        return
    lines.append(s)


def _table(data, name):
    """Parse a CSV/text table: returns (header list or None, float array (N, c), metadata dict)."""
    text = _text(data, name)
    meta = {}
    lines = []
    raw = text.splitlines()
    # comment lines and the header usually sit at the top: scan those line by line, and take the
    # rest as it is when it holds no comments and no blank lines (fast path for large files)
    k = 0
    while k < len(raw) and len(lines) < 2:
        _sort_line(raw[k].strip(), meta, lines)
        k += 1
    rest = raw[k:]
    tail = "\n".join(rest)
    if "#" in tail or "%" in tail or "\n\n" in tail or (rest and not rest[-1].strip()) or \
            any(not ln.strip() for ln in rest[:1]):
        for ln in rest:
            _sort_line(ln.strip(), meta, lines)
    else:
        lines.extend(rest)
    if not lines:
        raise DataError(f"file {name!r} has no data rows")
    first = lines[0]
    delim = "," if "," in first else (";" if ";" in first else ("\t" if "\t" in first else None))
    fields = [f.strip().strip('"').strip("'") for f in (first.split(delim) if delim else first.split())]
    header = None
    if any(_not_number(f) for f in fields):
        header = fields
        body = lines[1:]
    else:
        body = lines
    if not body:
        raise DataError(f"file {name!r} has a header row but no data rows")
    ncol = len(fields)
    arr = _fast_table(body, delim, ncol)
    try:
        if arr is None:  # not a clean numeric table: numpy's parser names the bad row and column
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                arr = np.loadtxt(io.StringIO("\n".join(body)), delimiter=delim, ndmin=2, dtype=float)
    except ValueError as exc:
        raise DataError(f"file {name!r}: {exc} (rows counted from the first data row)") from None
    if arr.shape[1] != ncol:
        raise DataError(f"file {name!r}: the header has {ncol} columns but the rows have {arr.shape[1]}")
    if not np.all(np.isfinite(arr)):
        r, c = np.argwhere(~np.isfinite(arr))[0]
        col = header[c] if header else f"column {c + 1}"
        raise DataError(f"file {name!r}: {col!r} contains NaN or inf at data row {r + 1}; only finite numbers are accepted")
    return header, arr, meta


def _fast_table(body, delim, ncol):
    """Parse a clean numeric table with numpy's C text parser; None if it is not clean."""
    nrows = len(body)
    # every row must have exactly ncol fields, or values would shift between rows
    widths = set(map(len, map(str.split, body))) if delim is None else {ln.count(delim) + 1 for ln in body}
    if widths != {ncol}:
        return None
    text = "\n".join(body)
    if delim is not None:
        text = text.replace(delim, " ")
    if '"' in text or "'" in text:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # older numpy warns (and stops) at the first non-number
            flat = np.fromstring(text, dtype=float, sep=" ")
    except ValueError:  # numpy 2: text that is not a number
        return None
    if flat.size != nrows * ncol:
        return None
    arr = flat.reshape(nrows, ncol)
    return arr


def _not_number(s):
    try:
        float(s)
        return False
    except ValueError:
        return True


def parse_matrix_text(text, name="text"):
    """Parse a matrix written as text: Matlab style ``[0 0.5; 1 -0.9]`` or one row per line.

    Returns (matrix (r, c) float array, metadata dict from ``# key = value`` comment lines).
    """
    if not isinstance(text, str):
        raise DataError(f"{name} must be text, got {type(text).__name__}")
    meta = {}
    rows = []
    for ln in text.splitlines():
        s = ln.strip()
        if s.startswith("#") or s.startswith("%"):
            m = _META.match(s.replace("%", "#", 1))
            if m:
                meta[m.group(1).lower()] = m.group(2)
            continue
        s = s.replace("[", " ").replace("]", " ")
        for part in s.split(";"):
            part = part.strip().strip(",")
            if part:
                rows.append(part)
    if not rows:
        raise DataError(f"{name} contains no numbers")
    parsed = []
    for i, r in enumerate(rows):
        toks = [t for t in re.split(r"[,\s\t]+", r) if t]
        vals = []
        for t in toks:
            try:
                vals.append(float(t))
            except ValueError:
                raise DataError(f"{name}: row {i + 1} contains {t!r}, which is not a number") from None
        parsed.append(vals)
    widths = {len(r) for r in parsed}
    if len(widths) != 1:
        raise DataError(f"{name}: the rows have different lengths {sorted(widths)}; a matrix needs equal rows "
                        "(pad [num; den] with zeros in front: descending powers of z)")
    M = np.array(parsed, dtype=float)
    if not np.all(np.isfinite(M)):
        raise DataError(f"{name} contains NaN or inf; only finite numbers are accepted")
    return M, meta


# ============================================================================================
# time data
# ============================================================================================
_TIME_NAMES = ("t", "time", "tijd", "seconds", "t_s", "time_s")
_ROLES = ("u", "y", "r1", "r2")


def _role_columns(header, columns):
    """Map roles u/y/r1/r2/t to lists of column indices."""
    low = [re.sub(r"\s*\(.*\)\s*$", "", h).strip().lower() for h in header]
    out = {}
    if columns:
        if isinstance(columns, dict):
            for role, cols in columns.items():
                cols = [cols] if isinstance(cols, (str, int)) else list(cols)
                idx = []
                for c in cols:
                    if isinstance(c, int):
                        idx.append(c)
                    elif c in header:
                        idx.append(header.index(c))
                    elif c.lower() in low:
                        idx.append(low.index(c.lower()))
                    else:
                        raise DataError(f"column {c!r} (for {role}) is not in the header {header}")
                out[role] = idx
            return out
        raise DataError("columns must be a dict role -> column name(s), e.g. {'u': 'voltage', 'y': 'position'}")
    for i, h in enumerate(low):
        if h in _TIME_NAMES:
            out.setdefault("t", []).append(i)
            continue
        m = re.fullmatch(r"(u|y|r1|r2)(?:[_ ]?(\d+))?", h)
        if m:
            out.setdefault(m.group(1), []).append((int(m.group(2) or 0), i))
    for role in _ROLES:
        if role in out:
            out[role] = [i for _, i in sorted(out[role])]
    return out


def _time_ts(t, name):
    t = np.asarray(t, float).ravel()
    if t.size < 2:
        raise DataError(f"file {name!r}: the time column needs at least 2 samples")
    d = np.diff(t)
    Ts = (t[-1] - t[0]) / (t.size - 1)
    if Ts <= 0 or np.max(np.abs(d - Ts)) > 1e-6 * Ts:
        raise DataError(f"file {name!r}: the time column is not uniformly increasing "
                        f"(steps from {d.min():g} to {d.max():g}); give Ts or resample the data")
    return float(Ts)


def _meta_float(meta, key, name):
    if key not in meta:
        return None
    try:
        return float(meta[key])
    except ValueError:
        raise DataError(f"file {name!r}: comment '{key} = {meta[key]}' is not a number") from None


def load_time_data(source, Ts=None, filename=None, columns=None, variables=None, name=None):
    """Read time data from CSV, ``.npz`` or ``.mat``.

    Parameters
    ----------
    source : path, bytes or file object
    Ts : float, optional
        Sampling period; otherwise a ``Ts`` variable / ``# Ts = …`` comment, or the spacing of
        a time column (``t`` / ``time``).
    filename : str, optional
        Needed with bytes, for the extension.
    columns : dict, optional
        CSV: role -> column name(s), e.g. ``{"u": "voltage", "y": ["pos1", "pos2"]}``. By default
        the header names the columns ``u``, ``y``, ``r1``, ``r2`` (``u1``, ``u2``, … for several
        channels) and ``t``/``time``.
    variables : dict, optional
        ``.npz``/``.mat``: role -> variable name (default the variables ``u``, ``y``, ``r1``,
        ``r2``, ``Ts`` and ``t``).
    name : str, optional
        Name of the data set (default: the file name without extension).

    Returns
    -------
    engines.data.TimeData

    Examples
    --------
    >>> d = load_time_data(b"u,y\\n1,0\\n0,0.5\\n1,0.4\\n", Ts=0.1, filename="x.csv")
    >>> d.N, d.Ts
    (3, 0.1)
    """
    data, fname, ext = _read_source(source, filename)
    stem = Path(fname).stem if name is None else name
    if ext in _TEXT_EXT:
        header, arr, meta = _table(data, fname)
        if header is None:
            if not isinstance(columns, (list, tuple)):
                raise DataError(f"file {fname!r} has no header row; name the columns (u, y, r1, r2, t) in a "
                                "first row, or pass columns=['u', 'y', ...]")
            if len(columns) != arr.shape[1]:
                raise DataError(f"columns names {len(columns)} columns but file {fname!r} has {arr.shape[1]}")
            header, columns = list(columns), None
        roles = _role_columns(header, columns)
        sig = {}
        for role in _ROLES:
            if role in roles:
                idx = roles[role]
                sig[role] = arr[:, idx[0]] if len(idx) == 1 else arr[:, idx]
        tcol = arr[:, roles["t"][0]] if "t" in roles else None
    elif ext in ("npz", "mat"):
        var = read_variables(data, fname, ext)
        meta = {}
        names = {"u": "u", "y": "y", "r1": "r1", "r2": "r2", "Ts": "Ts", "t": "t"}
        if variables:
            if not isinstance(variables, dict):
                raise DataError("variables must be a dict role -> variable name, e.g. {'u': 'uin', 'y': 'yout'}")
            for k, v in variables.items():
                if k not in names:
                    raise DataError(f"variables: unknown role {k!r}; roles are {', '.join(names)}")
                if v not in var:
                    raise DataError(f"file {fname!r} has no variable {v!r} (it has {', '.join(sorted(var)) or 'none'})")
            names.update(variables)
        sig = {}
        for role in _ROLES:
            vn = names[role]
            if vn in var:
                a = _numeric(fname, vn, var[vn])
                if a.ndim > 2:
                    raise DataError(f"file {fname!r}: variable {vn!r} has shape {a.shape}; a vector or N x m matrix is needed")
                if a.ndim == 2 and 1 in a.shape:
                    a = a.ravel()
                elif a.ndim == 2 and a.shape[0] < a.shape[1]:
                    a = a.T  # Matlab users often store channels as rows
                sig[role] = a
        tcol = _numeric(fname, names["t"], var[names["t"]]).ravel() if names["t"] in var else None
        for key in (names["Ts"], "ts", "h", "dt"):
            if key in var and not isinstance(var[key], str):
                meta["ts"] = str(_scalar(fname, key, var[key]))
                break
        if "name" in var and isinstance(var["name"], str) and name is None:
            stem = var["name"]
    else:
        raise DataError(f"file {fname!r}: time data can be read from .csv, .txt, .npz and .mat files, not .{ext}")
    missing = [r for r in ("u", "y") if r not in sig]
    if missing:
        raise DataError(f"file {fname!r} has no {' and no '.join(missing)} signal; name the columns/variables "
                        "u and y (or pass columns= / variables=)")
    if Ts is None:
        Ts = _meta_float(meta, "ts", fname)
        if Ts is None and tcol is not None:
            Ts = _time_ts(tcol, fname)
        if Ts is None:
            raise DataError(f"file {fname!r} gives no sampling period: pass Ts=…, or add a time column t")
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    try:
        return TimeData(Ts=Ts, name=stem, **sig)
    except DataError as exc:
        raise DataError(f"file {fname!r}: {exc}") from None


# ============================================================================================
# frequency data: layout converters (engines.freqid_io, ALGORITHMS §3.10)
# ============================================================================================
def _layout(fn, *args, **kw):
    from engines import freqid_io

    fd = getattr(freqid_io, fn)(*args, **kw)
    return fd.omega, fd.H


# ============================================================================================
# frequency data: files
# ============================================================================================
_W_NAMES = {"omega": 1.0, "w": 1.0, "frequency": 1.0, "freq": 1.0, "rad/s": 1.0, "omega_rad_s": 1.0,
            "hz": 2 * np.pi, "f": 2 * np.pi, "f_hz": 2 * np.pi, "freq_hz": 2 * np.pi, "frequency_hz": 2 * np.pi}
_RESP = {"real": "re", "re": "re", "imag": "im", "im": "im", "imaginary": "im",
         "mag": "mag", "magnitude": "mag", "amp": "mag", "amplitude": "mag", "abs": "mag", "gain": "mag",
         "db": "db", "mag_db": "db", "magnitude_db": "db", "gain_db": "db", "amp_db": "db",
         "phase": "ph", "phi": "ph", "phase_deg": "ph", "phase_rad": "phr", "angle": "ph"}


def _freq_from_table(header, arr, fname, phase_unit):
    low = [h.strip().lower() for h in header]
    wcol, wscale = None, 1.0
    resp = {}
    for j, h in enumerate(low):
        unit = ""
        mu = re.search(r"\((.*?)\)", h)
        if mu:
            unit = mu.group(1).strip()
            h = re.sub(r"\s*\(.*?\)\s*", "", h)
        if h in _W_NAMES and wcol is None:
            wcol = j
            wscale = _W_NAMES[h]
            if unit == "hz":
                wscale = 2 * np.pi
            elif unit in ("rad/s", "rad s^-1"):
                wscale = 1.0
            continue
        m = re.fullmatch(r"([a-z_]+?)(?:[_ ]?(\d)(\d))?", h)
        if m and m.group(1) in _RESP:
            what = _RESP[m.group(1)]
            if what == "ph" and unit.startswith("rad"):
                what = "phr"
            if what == "mag" and unit == "db":
                what = "db"
            i, k = (int(m.group(2)), int(m.group(3))) if m.group(2) else (1, 1)
            resp[(what, i, k)] = j
    if wcol is None:
        raise DataError(f"file {fname!r} has no frequency column: name it omega / w / frequency (rad/s) or hz / f (Hz)")
    pairs = sorted({(i, k) for (_, i, k) in resp})
    if not pairs:
        raise DataError(f"file {fname!r} has no response columns: give real/imag or magnitude/phase columns")
    p, m = max(i for i, _ in pairs), max(k for _, k in pairs)
    if len(pairs) != p * m or min(min(pr) for pr in pairs) < 1:
        raise DataError(f"file {fname!r} has response columns for {len(pairs)} of {p}x{m} input-output pairs")
    K = arr.shape[0]
    H = np.empty((p, m, K), complex)
    # absurd dB or magnitudes overflow to inf here and are refused by FreqData with a DataError
    with np.errstate(over="ignore", invalid="ignore"):
        for i, k in pairs:
            _element_response(H, arr, resp, i, k, phase_unit, fname)
    return arr[:, wcol] * wscale, (H[0, 0] if (p, m) == (1, 1) else H)


def _element_response(H, arr, resp, i, k, phase_unit, fname):
    """Fill H[i-1, k-1] from the real/imag or magnitude/phase columns of one element."""
    has = {w for (w, a, b) in resp if (a, b) == (i, k)}
    col = lambda w: arr[:, resp[(w, i, k)]]  # noqa: E731
    if {"re", "im"} <= has:
        H[i - 1, k - 1] = col("re") + 1j * col("im")
    elif ("mag" in has or "db" in has) and ("ph" in has or "phr" in has):
        mag = col("mag") if "mag" in has else 10 ** (col("db") / 20)
        if "phr" in has:
            ph = col("phr")
        else:
            ph = col("ph")
            ph = ph if phase_unit == "rad" else np.deg2rad(ph)
        H[i - 1, k - 1] = mag * np.exp(1j * ph)
    else:
        raise DataError(f"file {fname!r}: element ({i},{k}) needs real and imag, or magnitude and phase columns")


def load_frequency_data(source, Ts=None, filename=None, layout="auto", variable=None, omega_variable=None,
                        orientation="auto", phase_unit="deg", hz=False, name=None):
    """Read a measured frequency response from CSV, ``.npz`` or ``.mat``.

    Parameters
    ----------
    source : path, bytes or file object
    Ts : float, optional
        Sampling period for discrete-time data (default: a ``Ts`` variable / comment, else
        continuous time).
    filename : str, optional
        Needed with bytes, for the extension.
    layout : {"auto", "plain", "mvfr", "freqfunc", "varying"}
        ``.npz``/``.mat``: ``plain`` = a frequency vector (``omega``/``w``, rad/s) and a complex
        response ``H`` of shape (K,) or (p, m, K) (also (K, p, m)); the FREQID layouts of
        ALGORITHMS §3.10. ``auto`` tries plain, then VARYING, FREQFUNC and MVFR.
    variable, omega_variable : str, optional
        Names of the response matrix and of the frequency vector.
    orientation : {"auto", "vertical", "horizontal"}
        MVFR stacking (see ``engines.freqid_io.from_mvfr``).
    phase_unit : {"deg", "rad"}
        CSV phase columns without a unit in their name.
    hz : bool
        Frequencies of a plain/MVFR file are in Hz (FREQID's MVFR is always rad/s).
    name : str, optional

    Returns
    -------
    engines.data.FreqData
    """
    data, fname, ext = _read_source(source, filename)
    stem = Path(fname).stem if name is None else name
    if phase_unit not in ("deg", "rad"):
        raise DataError(f"phase_unit must be 'deg' or 'rad', got {phase_unit!r}")
    layouts = ("auto", "plain", "mvfr", "freqfunc", "varying")
    if layout not in layouts:
        raise DataError(f"layout must be one of {', '.join(map(repr, layouts))}, got {layout!r}")
    file_Ts = None
    if ext in _TEXT_EXT:
        header, arr, meta = _table(data, fname)
        if header is None:
            raise DataError(f"file {fname!r} has no header row; name the columns, e.g. omega,real,imag "
                            "or hz,magnitude_db,phase_deg")
        omega, H = _freq_from_table(header, arr, fname, phase_unit)
        file_Ts = _meta_float(meta, "ts", fname)
        if "name" in meta and name is None:
            stem = meta["name"]
    elif ext in ("npz", "mat"):
        var = read_variables(data, fname, ext)
        for key in ("Ts", "ts"):
            if key in var and not isinstance(var[key], str):
                file_Ts = _scalar(fname, key, var[key])
                if file_Ts == 0:
                    file_Ts = None
                break
        if "name" in var and isinstance(var["name"], str) and name is None:
            stem = var["name"]
        omega, H = _freq_from_vars(var, fname, layout, variable, omega_variable, orientation, hz)
    else:
        raise DataError(f"file {fname!r}: frequency data can be read from .csv, .txt, .npz and .mat files, not .{ext}")
    Ts = file_Ts if Ts is None else Ts
    try:
        return FreqData(omega, H, Ts=Ts, name=stem)
    except DataError as exc:
        raise DataError(f"file {fname!r}: {exc}") from None


_META_VARS = {"Ts", "ts", "dt", "is_weight", "nstates", "kind", "name", "method", "fit", "loss"}


def _freq_from_vars(var, fname, layout, variable, omega_variable, orientation, hz):
    def pick(names, what):
        for n in names:
            if n in var:
                return n
        return None

    wname = omega_variable or pick(("omega", "w", "freq", "frequency", "W"), "frequency")
    if omega_variable and omega_variable not in var:
        raise DataError(f"file {fname!r} has no variable {omega_variable!r}")
    if variable and variable not in var:
        raise DataError(f"file {fname!r} has no variable {variable!r} (it has {', '.join(sorted(var))})")
    scale = 2 * np.pi if hz else 1.0
    numeric = {k: v for k, v in var.items() if not isinstance(v, str)}

    def as_omega():
        if wname is None:
            raise DataError(f"file {fname!r} has no frequency vector (omega / w); name it with omega_variable=")
        w = _numeric(fname, wname, var[wname])
        if w.ndim == 2 and 1 in w.shape:
            w = w.ravel()
        if w.ndim != 1:
            raise DataError(f"file {fname!r}: the frequency vector {wname!r} must be a vector, got shape {w.shape}")
        return w * scale

    if layout in ("plain", "auto"):
        hname = variable or pick(("H", "G", "h", "g", "frf", "resp", "response", "frd"), "response")
        if hname is not None and wname is not None:
            w = as_omega()
            Hm = _numeric(fname, hname, var[hname], complex_ok=True)
            K = w.size
            if Hm.ndim == 2 and 1 in Hm.shape and Hm.size == K:
                return w, Hm.ravel()
            if Hm.ndim == 1 and Hm.size == K:
                return w, Hm
            if Hm.ndim == 3 and Hm.shape[2] == K:
                return w, (Hm[0, 0] if Hm.shape[:2] == (1, 1) else Hm)
            if Hm.ndim == 3 and Hm.shape[0] == K:
                Hm = Hm.transpose(1, 2, 0)
                return w, (Hm[0, 0] if Hm.shape[:2] == (1, 1) else Hm)
            if layout == "plain":
                raise DataError(f"file {fname!r}: the response {hname!r} has shape {Hm.shape}, which does not fit "
                                f"{K} frequencies; (K,), (p, m, K) or (K, p, m) are accepted")
        elif layout == "plain":
            raise DataError(f"file {fname!r} needs a frequency vector (omega) and a response (H) for layout 'plain'")
    candidates = [variable] if variable else [k for k in numeric if k != wname]
    if layout in ("varying", "auto"):
        for k in candidates:
            M = np.asarray(numeric.get(k, var.get(k)))
            if M.ndim == 2 and M.shape[0] >= 2 and M.shape[1] >= 2 and M.dtype.kind in "fc" and np.isinf(M[-1, -1].real):
                return _layout("from_varying", M)
        if layout == "varying":
            raise DataError(f"file {fname!r} holds no VARYING matrix (bottom-right entry inf)")
    if layout in ("freqfunc", "auto"):
        errors = []
        for k in candidates:
            M = np.asarray(numeric.get(k, var.get(k)))
            # a FREQFUNC matrix has a frequency column and at least one value column
            if M.ndim == 2 and M.shape[0] >= 2 and M.shape[1] >= 2 and M.dtype.kind in "biuf":
                try:
                    return _layout("from_freqfunc", M)
                except DataError as exc:
                    errors.append(f"{k}: {exc}")
        if layout == "freqfunc":
            raise DataError(f"file {fname!r} holds no readable FREQFUNC matrix ({'; '.join(errors) or 'no 2-D real variable'})")
    if layout in ("mvfr", "auto"):
        w = as_omega() if (wname is not None or layout == "mvfr") else None
        if w is not None:
            errors = []
            for k in candidates:
                if k in _META_VARS and not variable:
                    continue
                M = _numeric(fname, k, var[k], complex_ok=True)
                if M.ndim == 2:
                    try:
                        return _layout("from_mvfr", M, w, layout=orientation)
                    except DataError as exc:
                        if variable:
                            raise
                        errors.append(f"{k}: {exc}")
            if errors and layout == "mvfr":
                raise DataError(f"file {fname!r}: no MVFR matrix fits: {'; '.join(errors)}")
        if layout == "mvfr":
            raise DataError(f"file {fname!r} holds no MVFR matrix")
    raise DataError(f"file {fname!r}: no frequency response found (variables: {', '.join(sorted(var)) or 'none'}); "
                    "give omega + H, or a VARYING / FREQFUNC / MVFR matrix (layout=, variable=)")


# ============================================================================================
# models and controllers
# ============================================================================================
def numden_to_tf(num, den, Ts=1.0, powers="z"):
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


def abcd_to_ss(M, nstates, Ts=1.0):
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
        from .store import decode_rst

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


def load_lti(source, form="auto", nstates=None, Ts=None, filename=None, variable=None, powers="z"):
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


def load_rst(source, filename=None, Ts=None):
    """Read an RST controller (variables R, S, T in ascending powers of q^-1) from .mat/.npz."""
    data, fname, ext = _read_source(source, filename)
    var = read_variables(data, fname, ext)
    if not all(k in var for k in ("R", "S", "T")):
        raise DataError(f"file {fname!r} has no RST controller (variables R, S and T)")
    return _lti_from_vars(var, fname, "rst", None, Ts, None)


# ============================================================================================
# export
# ============================================================================================
def to_control(item):
    """The python-control object of a model or controller item."""
    if item.kind == "model":
        return item.model
    if item.kind == "controller":
        return item.lti
    raise DataError(f"a {item.kind} item has no python-control model; only models and controllers do")


def _lti_arrays(sys):
    """Variables describing an LTI (numden for SISO TF-able models, always A B C D)."""
    out = {"Ts": float(dt_of(sys))}
    if isinstance(sys, control.FrequencyResponseData):
        H = np.asarray(sys.frdata if hasattr(sys, "frdata") else sys.fresp)
        return {**out, "omega": np.asarray(sys.omega, float), "H": H}
    if sys.ninputs == 1 and sys.noutputs == 1:
        tf = sys if isinstance(sys, control.TransferFunction) else control.ss2tf(sys)
        num = np.atleast_1d(np.asarray(tf.num[0][0], float))
        den = np.atleast_1d(np.asarray(tf.den[0][0], float))
        n = max(num.size, den.size)
        num = np.pad(num, (n - num.size, 0))
        den = np.pad(den, (n - den.size, 0))
        out["numden"] = np.vstack([num, den])
    from engines.lti import as_ss

    ss = as_ss(sys)
    A, B, C, D = (np.atleast_2d(np.asarray(getattr(ss, k), float)) for k in "ABCD")
    n = ss.nstates
    A = A.reshape(n, n)
    B = B.reshape(n, ss.ninputs)
    C = C.reshape(ss.noutputs, n)
    out.update(A=A, B=B, C=C, D=D, nstates=n, abcd=np.block([[A, B], [C, D]]))
    return out


def _item_vars(item):
    v = {"kind": item.kind, "name": item.name}
    if item.kind == "data":
        d = item.data
        v.update({k: np.asarray(a) for k, a in d.signals().items()})
        v.update(Ts=d.Ts, t=d.t)
    elif item.kind == "frequency":
        d = item.data
        v.update(omega=np.asarray(d.omega), H=np.asarray(d.H3), is_weight=int(item.is_weight))
        if d.Ts is not None:
            v["Ts"] = d.Ts
    elif item.kind == "controller":
        v.update(_lti_arrays(item.lti))
        if item.is_rst:
            c = item.controller
            v.update(R=np.atleast_1d(np.asarray(c.R, float)), S=np.atleast_1d(np.asarray(c.S, float)),
                     T=np.atleast_1d(np.asarray(c.T, float)))
        v["Ts"] = item.Ts
    elif item.kind == "model":
        e = item.estimate
        v.update(_lti_arrays(e.model))
        v["method"] = e.method
        for k in ("parameters", "covariance"):
            if getattr(e, k) is not None:
                v[k] = np.asarray(getattr(e, k))
        for k in ("fit", "loss"):
            if getattr(e, k) is not None:
                v[k] = float(getattr(e, k))
    else:
        raise DataError(f"unknown item kind {item.kind!r}")
    return v


def _csv_bytes(item):
    lines = [f"# kind = {item.kind}", f"# name = {item.name}"]
    fmt = "%.17g"
    if item.kind == "data":
        d = item.data
        cols, names = [d.t], ["t"]
        for k, a in d.signals().items():
            a2 = a.reshape(d.N, -1)
            if a2.shape[1] == 1:
                names.append(k)
            else:
                names += [f"{k}{j + 1}" for j in range(a2.shape[1])]
            cols.append(a2)
        lines.append(f"# Ts = {d.Ts!r}")
        body = np.column_stack(cols)
        header = ",".join(names)
    elif item.kind == "frequency" or (item.kind == "model" and isinstance(item.model, control.FrequencyResponseData)):
        if item.kind == "frequency":
            omega, H, Ts = item.data.omega, item.data.H3, item.data.Ts
        else:
            m = item.model
            omega, H = np.asarray(m.omega), np.asarray(m.frdata if hasattr(m, "frdata") else m.fresp)
            Ts = dt_of(m) or None
        p, m_ = H.shape[:2]
        names, cols = ["omega"], [omega]
        for i in range(p):
            for k in range(m_):
                suf = "" if (p, m_) == (1, 1) else f"_{i + 1}{k + 1}"
                names += [f"real{suf}", f"imag{suf}"]
                cols += [H[i, k].real, H[i, k].imag]
        if Ts is not None:
            lines.append(f"# Ts = {Ts!r}")
        body = np.column_stack(cols)
        header = ",".join(names)
    else:
        sys = to_control(item)
        arr = _lti_arrays(sys)
        lines.append(f"# Ts = {arr['Ts']!r}")
        if "numden" in arr:
            lines.append("# form = numden  (descending powers of z, equal-length rows)")
            body = arr["numden"]
        else:
            lines += ["# form = abcd", f"# nstates = {arr['nstates']}"]
            body = arr["abcd"]
        header = None
    buf = io.StringIO()
    buf.write("\n".join(lines) + "\n")
    if header:
        buf.write(header + "\n")
    np.savetxt(buf, np.atleast_2d(body), delimiter=",", fmt=fmt)
    return buf.getvalue().encode()


def item_bytes(item, fmt):
    """File contents of an item exported as ``fmt`` ("mat", "npz" or "csv")."""
    from .items import Item

    if not isinstance(item, Item):
        raise DataError(f"item must be a boards Item, got {type(item).__name__}")
    if fmt not in FORMATS:
        raise DataError(f"fmt must be one of {', '.join(map(repr, FORMATS))}, got {fmt!r}")
    if fmt == "csv":
        return _csv_bytes(item)
    v = _item_vars(item)
    buf = io.BytesIO()
    if fmt == "npz":
        write_npz(buf, {k: (np.asarray(x) if not isinstance(x, str) else np.asarray(x, dtype="U")) for k, x in v.items()})
    else:
        import scipy.io as sio

        if item.kind == "frequency":
            from engines.freqid_io import to_varying

            v["varying"] = to_varying(item.data)
        sio.savemat(buf, v, do_compression=True, oned_as="column")
    return buf.getvalue()


def save_item(item, path):
    """Export an item to ``path``; the format follows the extension (.mat, .npz, .csv).

    Data sets: u, y, r1, r2, Ts, t. Frequency data: omega, H (p x m x K), Ts (and a μ-tools
    VARYING matrix in .mat files). Models and controllers: Ts, A, B, C, D, nstates, ``abcd``
    ([A B; C D]) and for SISO ``numden`` (descending powers of z, equal-length rows); RST
    controllers also R, S, T; models also method, parameters, covariance, fit and loss. CSV files
    start with ``# key = value`` comment lines that the readers understand.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    data = item_bytes(item, fmt)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path
