"""Where file bytes come from: paths, bytes, file objects (size-checked), .mat/.npz variables."""
from __future__ import annotations

import io
import os
import warnings
from pathlib import Path

import numpy as np

from engines.data import DataError

from ..store import MAX_ARRAY_BYTES, read_npz
from typing import Any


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


def read_variables(data: bytes, name: str, ext: str) -> dict[str, Any]:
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
