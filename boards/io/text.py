"""CSV and text tables: ``# key = value`` metadata lines, header, numbers; typed matrices."""
from __future__ import annotations

import re
import warnings

import numpy as np

from engines.data import DataError

from .sources import _text
from typing import Any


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
    meta: dict[str, Any] = {}
    lines: list[str] = []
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
    fields = _fields(first, delim)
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
    if arr is None:  # not a clean numeric table: name its first bad row as the user counts them
        bad = _bad_row(body, delim, ncol, header)
        if bad:
            raise DataError(f"file {name!r}: {bad}")
        # every field is a number (some quoted): read them one by one
        arr = np.array([[float(f) for f in _fields(ln, delim)] for ln in body], dtype=float).reshape(len(body), ncol)
    if arr.shape[1] != ncol:
        raise DataError(f"file {name!r}: the header has {ncol} columns but the rows have {arr.shape[1]}")
    if not np.all(np.isfinite(arr)):
        r, c = np.argwhere(~np.isfinite(arr))[0]
        col = header[c] if header else f"column {c + 1}"
        raise DataError(f"file {name!r}: {col!r} contains NaN or inf at data row {r + 1}; only finite numbers are accepted")
    return header, arr, meta


def _fields(line, delim):
    """The fields of one row, stripped of blanks and quotes."""
    return [f.strip().strip('"').strip("'") for f in (line.split(delim) if delim else line.split())]


def _bad_row(body, delim, ncol, header):
    """The first data row with a wrong number of fields or a field that is not a number, said with
    the row counted from 1 at the first data row (numpy's own messages count from 0), or None."""
    for r, ln in enumerate(body, start=1):
        fields = _fields(ln, delim)
        if len(fields) != ncol:
            return (f"data row {r} (counted from 1 after the header) has {len(fields)} field{'' if len(fields) == 1 else 's'}, the "
                    f"{'header' if header else 'first row'} has {ncol}; every row needs one number per column")
        for c, f in enumerate(fields):
            if _not_number(f):
                col = repr(header[c]) if header else f"column {c + 1}"
                return (f"data row {r} (counted from 1 after the header), {col}: {f[:40]!r} is not a number; "
                        "only numbers are accepted below the header")
    return None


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


def parse_matrix_text(text: str, name: str = "text") -> Any:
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
