"""Encoding of boards objects into JSON + named arrays, and back, without pickle.

Everything a session file holds goes through :class:`Packer` (encode) and :class:`Unpacker`
(decode): JSON-able scalars stay in the JSON document, every numpy array goes into a flat dict of
arrays (written as ``arrays.npz`` and read with ``allow_pickle=False``) and is referenced from the
JSON by key. python-control models are stored as their coefficient arrays plus ``dt``:

* ``TransferFunction``: numerator and denominator of every element, as stored (descending z / s);
* ``StateSpace``: A, B, C, D;
* ``FrequencyResponseData``: omega and the complex response (p, m, K).

What cannot be stored this way (arbitrary Python objects in an estimate's ``details``) is dropped
and its key listed under ``"dropped"`` in the encoded document, so nothing is lost silently.
"""
from __future__ import annotations

import dataclasses
import io
import math
import zipfile

import control
import numpy as np

from engines.data import DataError, FreqData, TimeData
from engines.estimate import Estimate
from collections.abc import Mapping
from typing import Any, IO, TYPE_CHECKING
from engines.types import ArrayLike, Get, JSONDict, LTIModel, Put

if TYPE_CHECKING:  # annotations only
    from engines.robust.rst import RST

__all__ = ["Packer", "Unpacker", "encode_lti", "decode_lti", "write_npz", "read_npz",
           "MAX_ARRAY_BYTES", "DETERMINISTIC_DATE"]

#: largest array (bytes, uncompressed) read from any file: refused before it is parsed
MAX_ARRAY_BYTES = 200 * 1024 * 1024
#: zip member timestamp, so that the same session always gives the same bytes
DETERMINISTIC_DATE = (2026, 1, 1, 0, 0, 0)


# --------------------------------------------------------------------------------------------
# npz writing / reading (deterministic, size-checked, never pickled)
# --------------------------------------------------------------------------------------------
def write_npz(fileobj: IO[bytes], arrays: Mapping[str, np.ndarray]) -> None:
    """Write ``arrays`` (dict name -> ndarray) as an ``.npz`` archive readable by ``np.load``.

    Same format as ``np.savez`` (one ``.npy`` member per array, stored uncompressed) but with a
    fixed member timestamp, so identical content gives identical bytes. Object arrays are refused.
    """
    with zipfile.ZipFile(fileobj, "w", compression=zipfile.ZIP_STORED) as zf:
        for key in sorted(arrays):
            arr = np.asarray(arrays[key])
            if arr.dtype == object:
                raise DataError(f"array {key!r} has dtype object; only numeric arrays can be stored")
            info = zipfile.ZipInfo(key + ".npy", date_time=DETERMINISTIC_DATE)
            info.compress_type = zipfile.ZIP_STORED
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asarray(arr, order="C"), allow_pickle=False)


def read_npz(data: bytes | IO[bytes], what: str = "arrays", max_bytes: int = MAX_ARRAY_BYTES) -> dict[str, np.ndarray]:
    """Read an ``.npz`` (bytes or file object) into a dict of arrays, checking sizes first.

    Each member's uncompressed size and its ``.npy`` header (dtype, shape) are checked before the
    array is read, so a huge or malicious file is refused with :class:`DataError` without being
    loaded. Pickled (object) arrays are refused.
    """
    if isinstance(data, (bytes, bytearray, memoryview)):
        fobj: IO[bytes] = io.BytesIO(bytes(data))
    elif hasattr(data, "read") and hasattr(data, "seek"):
        fobj = data
    else:
        # never a path: zipfile would open it (a device such as /dev/zero never ends)
        raise DataError(f"{what}: .npz content must be bytes or a binary file object, got {type(data).__name__}")
    try:
        zf = zipfile.ZipFile(fobj)
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise DataError(f"{what} is not a valid .npz file ({exc})") from None
    out = {}
    with zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                continue
            key = info.filename[:-4]
            if info.file_size > max_bytes:
                raise DataError(f"{what}: array {key!r} has {info.file_size} bytes; at most {max_bytes} are accepted")
            try:
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version == (1, 0):
                        shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
                    else:
                        shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
                    if dtype.hasobject:
                        raise DataError(f"{what}: array {key!r} holds Python objects (pickle); "
                                        "only numeric arrays are accepted")
                    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
                    if nbytes > max_bytes:
                        raise DataError(f"{what}: array {key!r} of shape {shape} needs {nbytes} bytes; "
                                        f"at most {max_bytes} are accepted")
                with zf.open(info) as fh:
                    out[key] = np.lib.format.read_array(fh, allow_pickle=False)
            except DataError:
                raise
            except Exception as exc:  # truncated member, bad header, CRC error, ...
                raise DataError(f"{what}: array {key!r} cannot be read ({type(exc).__name__}: {exc})") from None
    return out


# --------------------------------------------------------------------------------------------
# python-control models
# --------------------------------------------------------------------------------------------
def encode_lti(sys: LTIModel, put: Put) -> JSONDict:
    """Encode a python-control model; ``put(array) -> key`` stores an array. Returns a JSON dict."""
    dt = sys.dt
    dtj = True if dt is True else (None if dt is None else float(dt))
    if isinstance(sys, control.FrequencyResponseData):
        return {"type": "frd", "dt": dtj, "omega": put(np.asarray(sys.omega, float)),
                "H": put(np.asarray(sys.frdata if hasattr(sys, "frdata") else sys.fresp, complex))}
    if isinstance(sys, control.TransferFunction):
        p, m = sys.noutputs, sys.ninputs
        num = [[put(np.asarray(sys.num[i][j], float)) for j in range(m)] for i in range(p)]
        den = [[put(np.asarray(sys.den[i][j], float)) for j in range(m)] for i in range(p)]
        return {"type": "tf", "dt": dtj, "num": num, "den": den}
    if isinstance(sys, control.StateSpace):
        return {"type": "ss", "dt": dtj, **{k: put(np.asarray(getattr(sys, k), float)) for k in "ABCD"}}
    raise DataError(f"cannot store a model of type {type(sys).__name__}")


def decode_lti(d: JSONDict, get: Get) -> LTIModel:
    """Inverse of :func:`encode_lti`; ``get(key) -> array``."""
    try:
        typ = d["type"]
        dt = d["dt"]
        if dt is None:
            dt = 0
        if typ == "frd":
            omega = get(d["omega"])
            H = get(d["H"])
            return control.frd(H, omega, dt=dt) if dt else control.frd(H, omega)
        if typ == "tf":
            num = [[get(k) for k in row] for row in d["num"]]
            den = [[get(k) for k in row] for row in d["den"]]
            return control.tf(num, den, dt)
        if typ == "ss":
            A, B, C, D = (get(d[k]) for k in "ABCD")
            return control.ss(A, B, C, D, dt)
    except DataError:
        raise
    except Exception as exc:
        raise DataError(f"stored model cannot be rebuilt ({type(exc).__name__}: {exc})") from None
    raise DataError(f"unknown stored model type {typ!r}")


# --------------------------------------------------------------------------------------------
# generic values
# --------------------------------------------------------------------------------------------
class Packer:
    """Collect arrays while encoding values to JSON-able structures.

    ``prefix`` keeps keys of different items apart; ``dropped`` lists what could not be stored.
    """

    def __init__(self, arrays: dict[str, np.ndarray] | None = None, prefix: str = "a") -> None:
        self.arrays = {} if arrays is None else arrays
        self.prefix = prefix
        self.dropped: list[str] = []

    def put(self, arr: ArrayLike) -> str:
        key = f"{self.prefix}{len(self.arrays):05d}"
        while key in self.arrays:  # shared dict between packers with the same prefix
            key = key + "_"
        arr = np.asarray(arr)
        if arr.dtype == object:
            raise DataError("object arrays cannot be stored")
        self.arrays[key] = arr
        return key

    def value(self, v: Any, where: str = "value") -> Any:
        """Encode ``v``; returns a JSON-able object, or raises _Unstorable."""
        if v is None or isinstance(v, (bool, str)):
            return v
        if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
            return int(v)
        if isinstance(v, np.bool_):
            return bool(v)
        if isinstance(v, (float, np.floating)):
            f = float(v)
            return f if math.isfinite(f) else {"__float__": repr(f)}
        if isinstance(v, (complex, np.complexfloating)):
            return {"__complex__": [float(v.real), float(v.imag)]}
        if isinstance(v, np.ndarray):
            if v.dtype == object:
                raise _Unstorable(where)
            return {"__array__": self.put(v)}
        if isinstance(v, (list, tuple)):
            items = [self.value(x, f"{where}[{i}]") for i, x in enumerate(v)]
            return items if isinstance(v, list) else {"__tuple__": items}
        if isinstance(v, dict):
            if not all(isinstance(k, str) for k in v):
                raise _Unstorable(where)
            return {"__dict__": {k: self.value(x, f"{where}.{k}") for k, x in v.items()}}
        if isinstance(v, (control.TransferFunction, control.StateSpace, control.FrequencyResponseData)):
            return {"__lti__": encode_lti(v, self.put)}
        if isinstance(v, TimeData):
            return {"__timedata__": encode_timedata(v, self.put)}
        if isinstance(v, FreqData):
            return {"__freqdata__": encode_freqdata(v, self.put)}
        if _is_rst(v):
            return {"__rst__": encode_rst(v, self.put)}
        if isinstance(v, Estimate):
            return {"__estimate__": encode_estimate(v, self)}
        if dataclasses.is_dataclass(v) and hasattr(v, "settings") and callable(v.settings):
            # an estimator structure (ARX(2, 2, 1), ...): stored as its settings dict
            try:
                return {"__structure__": self.value(v.settings(), where)}
            except _Unstorable:
                raise _Unstorable(where) from None
        if dataclasses.is_dataclass(v) and not isinstance(v, type) and type(v).__module__.startswith("engines."):
            # a small engine result (e.g. coprime factors): its init fields, rebuilt by class name
            fields = {f.name: self.value(getattr(v, f.name), f"{where}.{f.name}")
                      for f in dataclasses.fields(v) if f.init}
            return {"__dataclass__": {"module": type(v).__module__, "class": type(v).__qualname__,
                                      "fields": fields}}
        raise _Unstorable(where)

    def mapping(self, d: Mapping[Any, Any] | None, where: str) -> JSONDict:
        """Encode a dict entry by entry, dropping (and recording) entries that cannot be stored."""
        out = {}
        for k, v in (d or {}).items():
            if not isinstance(k, str):
                self.dropped.append(f"{where}.{k!r}")
                continue
            try:
                out[k] = self.value(v, f"{where}.{k}")
            except _Unstorable:
                self.dropped.append(f"{where}.{k}")
        return out


def _rebuild_dataclass(module, qualname, fields):
    import importlib

    if not isinstance(module, str) or not module.startswith("engines.") or "." in qualname:
        raise DataError(f"session file: refusing to rebuild {module}.{qualname} (only engines.* classes)")
    cls = getattr(importlib.import_module(module), qualname, None)
    if cls is None or not dataclasses.is_dataclass(cls) or not isinstance(cls, type):
        raise DataError(f"session file: {module}.{qualname} is not a known engine result")
    return cls(**fields)


class _Unstorable(Exception):
    pass


class Unpacker:
    """Decode what :class:`Packer` encoded, looking arrays up in ``arrays``."""

    def __init__(self, arrays: Mapping[str, np.ndarray]) -> None:
        self.arrays = arrays

    def get(self, key: str) -> np.ndarray:
        if not isinstance(key, str) or key not in self.arrays:
            raise DataError(f"session file is damaged: array {key!r} is missing from arrays.npz")
        return self.arrays[key]

    def _dataclass(self, x):
        fields = {k: self.value(e) for k, e in x["fields"].items()}
        return _rebuild_dataclass(x["module"], x["class"], fields)

    def value(self, v: Any) -> Any:
        if isinstance(v, list):
            return [self.value(x) for x in v]
        if not isinstance(v, dict):
            return v
        if len(v) != 1:
            raise DataError("session file is damaged: an encoded value has an unexpected form")
        (tag, x), = v.items()
        if tag == "__float__":
            return float(x)
        if tag == "__complex__":
            return complex(x[0], x[1])
        if tag == "__array__":
            return self.get(x)
        if tag == "__tuple__":
            return tuple(self.value(e) for e in x)
        if tag == "__dict__":
            return {k: self.value(e) for k, e in x.items()}
        if tag == "__lti__":
            return decode_lti(x, self.get)
        if tag == "__timedata__":
            return decode_timedata(x, self.get)
        if tag == "__freqdata__":
            return decode_freqdata(x, self.get)
        if tag == "__rst__":
            return decode_rst(x, self.get)
        if tag == "__estimate__":
            return decode_estimate(x, self)
        if tag == "__dataclass__":
            return self._dataclass(x)
        if tag == "__structure__":
            from engines.estimate import structure_from_dict

            return structure_from_dict(self.value(x))
        raise DataError(f"session file is damaged: unknown value tag {tag!r}")


# --------------------------------------------------------------------------------------------
# estimates
# --------------------------------------------------------------------------------------------
def encode_estimate(e: Estimate, packer: Packer) -> JSONDict:
    """JSON + arrays of an Estimate; details that cannot be stored are dropped and listed."""
    outer = packer.dropped
    packer.dropped = []
    settings = packer.mapping(e.settings, "settings")
    details = packer.mapping({k: v for k, v in (e.details or {}).items() if k != "_not_stored"}, "details")
    dropped = [d.split(".", 1)[1] for d in packer.dropped if d.startswith("details.")]
    dropped_settings = [d.split(".", 1)[1] for d in packer.dropped if d.startswith("settings.")]
    prev = e.details.get("_not_stored") if isinstance(e.details, dict) else None
    if prev:
        dropped = sorted(set(dropped) | set(prev))
    packer.dropped = outer
    return {
        "model": encode_lti(e.model, packer.put),
        "method": e.method,
        "settings": settings,
        "parameters": None if e.parameters is None else packer.put(np.asarray(e.parameters)),
        "covariance": None if e.covariance is None else packer.put(np.asarray(e.covariance)),
        "loss": packer.value(e.loss),
        "fit": packer.value(e.fit),
        "details": details,
        "data_name": e.data_name,
        "dropped": sorted(set(dropped) | {f"settings.{s}" for s in dropped_settings}),
    }


def decode_estimate(p: JSONDict, unp: Unpacker) -> Estimate:
    details = {}
    dropped = list(p.get("dropped", []))
    for k, v in p.get("details", {}).items():
        try:
            details[k] = unp.value(v)
        except Exception:  # an engine class changed since the file was written: drop this entry only
            dropped.append(k)
    if dropped:
        details["_not_stored"] = sorted(set(dropped))
    return Estimate(
        model=decode_lti(p["model"], unp.get),
        method=p["method"],
        settings={k: unp.value(v) for k, v in p.get("settings", {}).items()},
        parameters=None if p.get("parameters") is None else unp.get(p["parameters"]),
        covariance=None if p.get("covariance") is None else unp.get(p["covariance"]),
        loss=unp.value(p.get("loss")),
        fit=unp.value(p.get("fit")),
        details=details,
        data_name=p.get("data_name", ""),
    )



def _arrays_equal(a, b):
    """Exact equality of two dicts of arrays (same keys, dtypes, shapes and values; NaN == NaN)."""
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        if x.dtype != y.dtype or x.shape != y.shape or not np.array_equal(x, y, equal_nan=x.dtype.kind in "fc"):
            return False
    return True


# --------------------------------------------------------------------------------------------
# data sets and RST controllers
# --------------------------------------------------------------------------------------------
def encode_timedata(d: TimeData, put: Put) -> JSONDict:
    out = {"Ts": d.Ts, "name": d.name}
    for k, v in d.signals().items():
        out[k] = put(np.asarray(v))
    return out


def decode_timedata(d: JSONDict, get: Get) -> TimeData:
    sig = {k: get(d[k]) for k in ("u", "y", "r1", "r2") if d.get(k) is not None}
    return TimeData(Ts=d["Ts"], name=d.get("name", ""), **sig)


def encode_freqdata(d: FreqData, put: Put) -> JSONDict:
    return {"Ts": d.Ts, "name": d.name, "omega": put(np.asarray(d.omega)), "H": put(np.asarray(d.H))}


def decode_freqdata(d: JSONDict, get: Get) -> FreqData:
    return FreqData(get(d["omega"]), get(d["H"]), Ts=d["Ts"], name=d.get("name", ""))


def _is_rst(obj):
    from engines.robust import RST

    return isinstance(obj, RST)


def encode_rst(c: RST, put: Put) -> JSONDict:
    # the sampling time of an RST controller is kept by the item that holds it (ControllerItem.Ts)
    return {k: put(np.atleast_1d(np.asarray(getattr(c, k), float))) for k in ("R", "S", "T")}


def decode_rst(d: JSONDict, get: Get) -> RST:
    from engines.robust import RST

    return RST(*(get(d[k]) for k in ("R", "S", "T")))
