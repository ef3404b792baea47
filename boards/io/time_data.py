"""Time data files (u, y, r1, r2 columns or variables) -> engines.data.TimeData."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from engines.checks import as_float
from engines.data import DataError, TimeData

from .sources import _TEXT_EXT, _numeric, _read_source, _scalar, read_variables
from .text import _table
from collections.abc import Mapping
from typing import Any
from engines.types import Source


# ============================================================================================
# time data
# ============================================================================================
_TIME_NAMES = ("t", "time", "tijd", "seconds", "t_s", "time_s")
_ROLES = ("u", "y", "r1", "r2")


def _role_columns(header, columns):
    """Map roles u/y/r1/r2/t to lists of column indices."""
    low = [re.sub(r"\s*\(.*\)\s*$", "", h).strip().lower() for h in header]
    out: dict[str, list[Any]] = {}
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


def load_time_data(source: Source, Ts: float | None = None, filename: str | None = None,
                   columns: Mapping[str, Any] | None = None, variables: Mapping[str, str] | None = None,
                   name: str | None = None) -> TimeData:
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
