"""Export of board items to .mat, .npz and .csv (and the python-control object of an item)."""
from __future__ import annotations

import io
import os
from pathlib import Path

import control
import numpy as np

from engines.data import DataError
from engines.lti import dt_of

from ..store import write_npz
from .sources import FORMATS
from engines.types import LTIModel
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # annotations only
    from ..items import Item


# ============================================================================================
# export
# ============================================================================================
def to_control(item: Item) -> LTIModel:
    """The python-control object of a model or controller item."""
    if item.kind == "model":
        return item.model  # type: ignore[attr-defined]  # kind "model": a ModelItem
    if item.kind == "controller":
        return item.lti  # type: ignore[attr-defined]  # kind "controller": a ControllerItem
    raise DataError(f"a {item.kind} item has no python-control model; only models and controllers do")


def _lti_arrays(sys):
    """Variables describing an LTI (numden for SISO TF-able models, always A B C D)."""
    out: dict[str, Any] = {"Ts": float(dt_of(sys))}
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


def item_bytes(item: Item, fmt: str) -> bytes:
    """File contents of an item exported as ``fmt`` ("mat", "npz" or "csv")."""
    from ..items import Item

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
            from engines.freqid.formats import to_varying

            v["varying"] = to_varying(item.data)  # type: ignore[attr-defined]  # a FrequencyItem
        sio.savemat(buf, v, do_compression=True, oned_as="column")
    return buf.getvalue()


def save_item(item: Item, path: str | Path) -> Path:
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
