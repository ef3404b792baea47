"""Frequency-response files, including FREQID's MVFR / FREQFUNC / VARYING layouts -> FreqData."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from engines.data import DataError, FreqData

from .sources import _TEXT_EXT, _numeric, _read_source, _scalar, read_variables
from .text import _table
from .time_data import _meta_float
from engines.types import Source


# ============================================================================================
# frequency data: layout converters (engines.freqid.formats, ALGORITHMS §3.10)
# ============================================================================================
def _layout(fn, *args, **kw):
    from engines.freqid import formats as freqid_io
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
        mt = re.fullmatch(r"([a-z_]+?)(?:[_ ]?(\d)(\d))?", h)
        if mt and mt.group(1) in _RESP:
            what = _RESP[mt.group(1)]
            if what == "ph" and unit.startswith("rad"):
                what = "phr"
            if what == "mag" and unit == "db":
                what = "db"
            i, k = (int(mt.group(2)), int(mt.group(3))) if mt.group(2) else (1, 1)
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


def load_frequency_data(source: Source, Ts: float | None = None, filename: str | None = None, layout: str = "auto",
                        variable: str | None = None, omega_variable: str | None = None, orientation: str = "auto",
                        phase_unit: str = "deg", hz: bool = False, name: str | None = None) -> FreqData:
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
        MVFR stacking (see ``engines.freqid.formats.from_mvfr``).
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
