"""Items: the objects on the workbench's boards.

Four kinds, as in the Delft toolboxes' GUIs:

* :class:`DataItem` — a time-domain data set (:class:`engines.data.TimeData`);
* :class:`FrequencyItem` — a measured frequency response or a frequency weighting
  (:class:`engines.data.FreqData`);
* :class:`ControllerItem` — a discrete-time python-control LTI controller or an RST controller;
* :class:`ModelItem` — an identified model with its :class:`engines.estimate.Estimate`.

Every item has a unique ``id``, a ``name``, a ``color`` (``"#rrggbb"``), a ``description``, its
``created`` time (ISO 8601) and its ``origin`` (how it came to be). The payload (data, controller,
estimate) is never changed in place; a changed object is a new item.
"""
from __future__ import annotations

import datetime as _dt
import re
import uuid

import control
import numpy as np

from engines.data import DataError, FreqData, TimeData
from engines.estimate import Estimate
from engines.lti import check_lti, dt_of, freqresp, is_discrete, is_stable, poles, tf_q

from . import icons
from .store import (Packer, _arrays_equal, _is_rst, decode_estimate, decode_freqdata, decode_lti,
                    decode_rst, decode_timedata, encode_estimate, encode_freqdata, encode_lti, encode_rst,
                    encode_timedata)
from typing import Any, TYPE_CHECKING
import numpy.typing as npt
from engines.types import FloatArray, JSONDict, LTIModel

if TYPE_CHECKING:  # annotations only
    from .store import Unpacker
    from engines.robust.rst import RST

__all__ = ["Item", "DataItem", "FrequencyItem", "ControllerItem", "ModelItem", "KINDS", "new_id",
           "PALETTE", "item_from_state"]

KINDS = ("data", "frequency", "controller", "model")

#: default colours per kind, picked in turn (dark enough to read on the light icon background)
PALETTE = {
    "data": ["#1f77b4", "#17becf", "#2c5f8a", "#4a90c2"],
    "frequency": ["#2ca02c", "#6b8e23", "#1b7a4a", "#8c9f2c"],
    "controller": ["#d62728", "#e377c2", "#9e2a2b", "#c44e52"],
    "model": ["#ff7f0e", "#9467bd", "#8c564b", "#bcbd22"],
}
_counters = {k: 0 for k in KINDS}
_HEX = re.compile(r"^#[0-9a-fA-F]{6}$")


def new_id() -> str:
    """A fresh item id (12 hex digits of a uuid4)."""
    return uuid.uuid4().hex[:12]


def _now():
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()


def _next_color(kind):
    pal = PALETTE[kind]
    c = pal[_counters[kind] % len(pal)]
    _counters[kind] += 1
    return c


def _check_text(name, value, allow_empty=True, max_len=10_000):
    if not isinstance(value, str):
        raise DataError(f"{name} must be a string, got {type(value).__name__}")
    if not allow_empty and not value.strip():
        raise DataError(f"{name} must not be empty")
    if len(value) > max_len:
        raise DataError(f"{name} has {len(value)} characters; at most {max_len} are accepted")
    return value


def _fmt(x, digits=4):
    if x is None:
        return "—"
    if isinstance(x, complex) or np.iscomplexobj(x):
        x = complex(x)
        if abs(x.imag) < 1e-12 * max(1.0, abs(x.real)):
            return f"{x.real:.{digits}g}"
        return f"{x.real:.{digits}g} {'+' if x.imag >= 0 else '−'} {abs(x.imag):.{digits}g}i"
    return f"{float(x):.{digits}g}"


def _fmt_poles(p, max_show=12):
    p = np.asarray(p)
    if p.size == 0:
        return "none"
    # one of each conjugate pair, sorted by magnitude
    keep = p[(p.imag >= -1e-12)]
    keep = keep[np.argsort(-np.abs(keep))]
    parts = []
    for z in keep[:max_show]:
        if abs(z.imag) > 1e-12 * max(1.0, abs(z)):
            parts.append(f"{z.real:.4g} ± {abs(z.imag):.4g}i")
        else:
            parts.append(f"{z.real:.4g}")
    more = "" if keep.size <= max_show else f", … ({keep.size - max_show} more)"
    return ", ".join(parts) + more


def _omega_grid(sys, n=200):
    """Log-spaced frequencies (rad/s) showing the dynamics of ``sys``."""
    if is_discrete(sys):
        nyq = np.pi / dt_of(sys)
        return np.logspace(np.log10(nyq) - 3, np.log10(nyq), n)
    pz = np.concatenate([poles(sys), _zeros(sys)])
    mags = np.abs(pz[np.isfinite(pz)])
    mags = mags[mags > 1e-9]
    if mags.size == 0:
        lo, hi = -2.0, 2.0
    else:
        lo, hi = np.log10(mags.min()) - 1, np.log10(mags.max()) + 1
    return np.logspace(lo, hi, n)


def _zeros(sys):
    try:
        z = np.asarray(control.zeros(sys[0, 0] if (sys.ninputs > 1 or sys.noutputs > 1) else sys), complex)
    except Exception:
        z = np.zeros(0, complex)
    return z


class Item:
    """Base class of every board item.

    Parameters
    ----------
    name : str
        Shown under the icon.
    color : str, optional
        ``"#rrggbb"``; by default the next colour of the kind's palette.
    description : str
    origin : str
        How the item came to be ("imported from file X", "estimated by M from data D …").
    id : str, optional
        Unique id; a fresh one by default.
    created : str, optional
        ISO-8601 creation time; now by default.
    """

    kind: str = ""  # set by each subclass

    def __init__(self, name: str = "", color: str | None = None, description: str = "", origin: str = "",
                 id: str | None = None, created: str | None = None) -> None:
        self.id = new_id() if id is None else _check_text("id", id, allow_empty=False, max_len=64)
        self.name = _check_text("name", name, max_len=200)
        self._color = ""  # set by the color setter next
        self.color = _next_color(self.kind) if color is None else color
        self.description = _check_text("description", description)
        self.origin = _check_text("origin", origin)
        self.created = _now() if created is None else _check_text("created", created, allow_empty=False, max_len=64)
        self._icon: npt.NDArray[np.uint8] | None = None

    # -- colour and icon ---------------------------------------------------------------------
    @property
    def color(self) -> str:
        return self._color

    @color.setter
    def color(self, value: str) -> None:
        if not isinstance(value, str) or not _HEX.match(value):
            raise DataError(f"color must be a hex colour '#rrggbb', got {value!r}")
        self._color = value.lower()
        self._icon = None  # the icon is drawn in the item's colour

    def touch(self) -> None:
        """Forget the cached icon (call after any change that affects the drawing)."""
        self._icon = None

    def icon_rgb(self) -> npt.NDArray[np.uint8]:
        """The item's icon, uint8 array of shape (96, 128, 3); cached until the item changes."""
        if self._icon is None:
            img = self._draw_icon()
            img.flags.writeable = False
            self._icon = img
        return self._icon

    def icon_png(self) -> bytes:
        """The icon as PNG bytes."""
        return icons.to_png(self.icon_rgb())

    def _draw_icon(self):
        raise NotImplementedError

    # -- text --------------------------------------------------------------------------------
    def info(self) -> str:
        """Markdown text describing the item (what the toolboxes showed on a click on the name)."""
        lines = [f"**{self.name}** ({self.kind})", ""]
        if self.description:
            lines += [self.description, ""]
        lines += [f"- origin: {self.origin or '—'}", f"- created: {self.created}"]
        lines += [f"- {line}" for line in self._info_lines()]
        return "\n".join(lines)

    def _info_lines(self):
        return []

    # -- copy and storage --------------------------------------------------------------------
    def copy(self, name: str | None = None) -> Item:
        """A copy with a new id, the name "… (copy)" and origin "copied from …"."""
        state = self._payload_state()
        new = type(self)._from_payload(state, name=self.name + " (copy)" if name is None else name,
                                       color=self.color, description=self.description,
                                       origin=f"copied from {self.name} ({self.id})")
        return new

    def _payload_state(self):
        """Keyword arguments that rebuild the payload (objects are immutable, so shared)."""
        raise NotImplementedError

    @classmethod
    def _from_payload(cls, state, **common):
        return cls(**state, **common)

    def to_state(self, packer: Packer) -> JSONDict:
        """JSON-able dict of the item; arrays go into ``packer``."""
        return {"kind": self.kind, "id": self.id, "name": self.name, "color": self.color,
                "description": self.description, "created": self.created, "origin": self.origin,
                "payload": self._encode(packer)}

    def _encode(self, packer):
        raise NotImplementedError

    def __eq__(self, other):
        if not isinstance(other, Item) or type(other) is not type(self):
            return NotImplemented
        pa, pb = Packer(prefix="x"), Packer(prefix="x")
        sa, sb = self.to_state(pa), other.to_state(pb)
        return sa == sb and _arrays_equal(pa.arrays, pb.arrays)

    __hash__ = object.__hash__

    def __repr__(self):
        return f"{type(self).__name__}(id={self.id!r}, name={self.name!r})"


def _common(state):
    return {k: state[k] for k in ("id", "name", "color", "description", "created", "origin")}


class DataItem(Item):
    """A time-domain data set on the data board.

    Parameters
    ----------
    data : engines.data.TimeData
    name : str, optional
        Defaults to ``data.name``.
    scenario : dict, optional
        For simulated data: ``{"function": name in engines.scenarios, "settings": {...}}``, the
        call that made them (JSON values). The robust panel's step 8 re-runs it with another
        controller ("run a second experiment" on the scenario's own plant).
    **kw
        See :class:`Item`.
    """

    kind = "data"

    def __init__(self, data: TimeData, name: str | None = None, scenario: JSONDict | None = None, **kw: Any) -> None:
        if not isinstance(data, TimeData):
            raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
        if scenario is not None and not (isinstance(scenario, dict) and isinstance(scenario.get("function"), str)
                                         and isinstance(scenario.get("settings"), dict)):
            raise DataError("scenario must be a dict with 'function' (a name) and 'settings' (a dict)")
        self.data = data
        self.scenario = scenario
        super().__init__(name=(data.name or "data") if name is None else name, **kw)

    def _payload_state(self):
        return {"data": self.data, "scenario": self.scenario}

    def _encode(self, packer):
        out = encode_timedata(self.data, packer.put)
        if self.scenario is not None:
            out["scenario"] = self.scenario
        return out

    @classmethod
    def _decode(cls, state, unp):
        p = state["payload"]
        return cls(decode_timedata(p, unp.get), scenario=p.get("scenario"), **_common(state))

    def _draw_icon(self):
        y, u = self.data.y, self.data.u
        img = icons.draw_envelope(y if y.ndim == 1 else y[:, 0], self.color)
        p, m = (1 if y.ndim == 1 else y.shape[1]), (1 if u.ndim == 1 else u.shape[1])
        return img if p * m == 1 else icons.add_badge(img, icons.dims_badge(p, m), self.color)

    def _info_lines(self):
        d = self.data
        sig = ", ".join(d.signals())
        lines = [f"samples: {d.N} (Ts = {d.Ts:g} s, {d.N * d.Ts:g} s)",
                 f"inputs: {d.nu}, outputs: {d.ny}; signals: {sig}"]
        for k, v in d.signals().items():
            v2 = v.reshape(d.N, -1)
            lines.append(f"{k}: mean {_fmt(v2.mean())}, std {_fmt(v2.std())}, "
                         f"range [{_fmt(v2.min())}, {_fmt(v2.max())}]")
        return lines


class FrequencyItem(Item):
    """A measured frequency response (or a frequency weighting) on the frequency board.

    Parameters
    ----------
    data : engines.data.FreqData
    is_weight : bool
        True for a weighting function made with the weighting editor.
    """

    kind = "frequency"

    def __init__(self, data: FreqData, is_weight: bool = False, name: str | None = None, **kw: Any) -> None:
        if not isinstance(data, FreqData):
            raise DataError(f"data must be an engines.data.FreqData, got {type(data).__name__}")
        if not isinstance(is_weight, (bool, np.bool_)):
            raise DataError(f"is_weight must be True or False, got {is_weight!r}")
        self.data = data
        self.is_weight = bool(is_weight)
        super().__init__(name=(data.name or ("weight" if is_weight else "frequency data")) if name is None else name,
                         **kw)

    def _payload_state(self):
        return {"data": self.data, "is_weight": self.is_weight}

    def _encode(self, packer):
        return {**encode_freqdata(self.data, packer.put), "is_weight": self.is_weight}

    @classmethod
    def _decode(cls, state, unp):
        p = state["payload"]
        return cls(decode_freqdata(p, unp.get), is_weight=bool(p.get("is_weight", False)), **_common(state))

    def _draw_icon(self):
        return icons.draw_model_icon(self.data.omega, self.data.H3, self.color)

    def _info_lines(self):
        d = self.data
        p, m = d.shape
        dom = f"discrete time, Ts = {d.Ts:g} s" if d.is_discrete else "continuous time"
        return [("weighting function" if self.is_weight else "measured frequency response"),
                f"{d.K} frequencies from {d.omega[0]:.4g} to {d.omega[-1]:.4g} rad/s; {p} output(s) x {m} input(s)",
                dom,
                f"|H11| from {_fmt(np.abs(d.H3[0, 0]).min())} to {_fmt(np.abs(d.H3[0, 0]).max())}"]


def _lti_info(sys, label="order"):
    lines = []
    if isinstance(sys, control.FrequencyResponseData):
        w = np.asarray(sys.omega)
        lines.append(f"nonparametric frequency response: {w.size} frequencies from {w.min():.4g} to {w.max():.4g} rad/s")
        return lines
    dom = f"discrete time, Ts = {dt_of(sys):g} s" if is_discrete(sys) else "continuous time"
    p = poles(sys)
    lines.append(f"{label}: {p.size} ({sys.noutputs} output(s) x {sys.ninputs} input(s)), {dom}")
    if is_stable(sys):
        lines.append("stable")
    elif is_stable(sys, margin=-1e-9):
        lines.append("marginally stable (poles on the stability boundary, e.g. an integrator)")
    else:
        lines.append("**unstable**")
    lines.append(f"poles: {_fmt_poles(p)}")
    if sys.ninputs == 1 and sys.noutputs == 1:
        lines.append(f"zeros: {_fmt_poles(_zeros(sys))}")
    return lines


class ControllerItem(Item):
    """A controller on the controller board.

    Parameters
    ----------
    controller : control.TransferFunction or control.StateSpace (discrete time), or RST
        An RST controller is any object with polynomials ``R``, ``S``, ``T`` in q^-1
        (``engines.robust.RST``); its sampling period is its ``Ts`` attribute or the ``Ts``
        argument.
    Ts : float, optional
        Sampling period for an RST controller without one (default 1.0).
    """

    kind = "controller"

    def __init__(self, controller: RST | LTIModel, Ts: float | None = None, name: str = "controller",
                 **kw: Any) -> None:
        if _is_rst(controller):
            for k in ("R", "S", "T"):
                arr = np.atleast_1d(np.asarray(getattr(controller, k), dtype=float))
                if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
                    raise DataError(f"the controller's {k} polynomial must be a finite 1-D array")
            if float(np.atleast_1d(controller.R)[0]) == 0:
                raise DataError("the controller's R polynomial must have a nonzero constant term")
            own = getattr(controller, "Ts", None)
            Ts = own if own is not None else (1.0 if Ts is None else Ts)
            from engines.checks import as_float

            self.Ts = as_float("Ts", Ts, 0.0, strict_min=True)
        else:
            check_lti("controller", controller, discrete=True)
            self.Ts = dt_of(controller)
        self.controller = controller
        super().__init__(name=name, **kw)

    @property
    def is_rst(self) -> bool:
        return _is_rst(self.controller)

    @property
    def lti(self) -> LTIModel:
        """The controller as a python-control object (C = S/R for an RST controller)."""
        c = self.controller
        if not self.is_rst:
            return c
        if hasattr(c, "to_lti"):
            sys = c.to_lti(self.Ts)
            if isinstance(sys, control.LTI):
                return sys
        return tf_q(np.atleast_1d(c.S), np.atleast_1d(c.R), self.Ts)

    def _payload_state(self):
        return {"controller": self.controller, "Ts": self.Ts}

    def _encode(self, packer):
        if self.is_rst:
            return {"rst": encode_rst(self.controller, packer.put), "Ts": self.Ts}
        return {"lti": encode_lti(self.controller, packer.put), "Ts": self.Ts}

    @classmethod
    def _decode(cls, state, unp):
        p = state["payload"]
        if "rst" in p:
            ctrl = decode_rst(p["rst"], unp.get)
        else:
            ctrl = decode_lti(p["lti"], unp.get)
        return cls(ctrl, Ts=p.get("Ts"), **_common(state))

    def _draw_icon(self):
        sys = self.lti
        w = _omega_grid(sys)
        return icons.draw_model_icon(w, freqresp(sys, w), self.color)

    def _info_lines(self):
        lines = []
        if self.is_rst:
            c = self.controller
            lines.append("RST controller R u = −S y + T r (polynomials in q⁻¹)")
            for k in ("R", "S", "T"):
                lines.append(f"{k} = [{', '.join(_fmt(x, 6) for x in np.atleast_1d(getattr(c, k)))}]")
        return lines + _lti_info(self.lti)


class ModelItem(Item):
    """An identified (or imported) model on the model board.

    Parameters
    ----------
    estimate : engines.estimate.Estimate
        ``estimate.model`` is the model (python-control LTI or FrequencyResponseData).
    omega_range : (float, float), optional
        Frequency range (rad/s) in which the model is evaluated ([FQ] §3.1: set in FREQID's
        model dialog before the model goes on the board): used by its icon and by the Bode
        views (:meth:`evaluation_grid`). For a discrete-time model at most the Nyquist frequency.
    """

    kind = "model"

    def __init__(self, estimate: Estimate, name: str | None = None, omega_range: tuple[float, float] | None = None,
                 **kw: Any) -> None:
        if not isinstance(estimate, Estimate):
            raise DataError(f"estimate must be an engines.estimate.Estimate, got {type(estimate).__name__}")
        m = estimate.model
        if isinstance(m, control.FrequencyResponseData):
            pass
        else:
            check_lti("estimate.model", m)
        self.estimate = estimate
        self.omega_range = _check_range(omega_range, m)
        super().__init__(name=estimate.method if name is None else name, **kw)

    @property
    def model(self) -> LTIModel:
        return self.estimate.model

    def evaluation_grid(self, n: int = 200) -> FloatArray | None:
        """Log-spaced frequencies (rad/s) over :attr:`omega_range`, or None without a range."""
        if self.omega_range is None:
            return None
        lo, hi = self.omega_range
        return np.logspace(np.log10(lo), np.log10(hi), n)

    def set_range(self, omega_range: tuple[float, float] | None) -> None:
        """Set (or clear with None) the evaluation range; the icon is redrawn."""
        self.omega_range = _check_range(omega_range, self.model)
        self.touch()

    def _payload_state(self):
        return {"estimate": self.estimate, "omega_range": self.omega_range}

    def _encode(self, packer):
        out = encode_estimate(self.estimate, packer)
        if self.omega_range is not None:
            out["omega_range"] = list(self.omega_range)
        return out

    @classmethod
    def _decode(cls, state, unp):
        p = state["payload"]
        return cls(decode_estimate(p, unp), omega_range=p.get("omega_range"), **_common(state))

    def _draw_icon(self):
        m = self.model
        if isinstance(m, control.FrequencyResponseData):
            w = np.asarray(m.omega, float)
            H = np.asarray(m.frdata if hasattr(m, "frdata") else m.fresp)
            if self.omega_range is not None:
                keep = (w >= self.omega_range[0]) & (w <= self.omega_range[1])
                if keep.sum() >= 2:
                    w, H = w[keep], H[..., keep]
            return icons.draw_model_icon(w, H, self.color)
        # evaluation_grid() is None only without a range
        w = self.evaluation_grid() if self.omega_range is not None else _omega_grid(m)  # type: ignore[assignment]
        return icons.draw_model_icon(w, freqresp(m, w), self.color)

    def _info_lines(self):
        e = self.estimate
        lines = _lti_info(e.model)
        if self.omega_range is not None:
            lines.append(f"evaluated from {self.omega_range[0]:.4g} to {self.omega_range[1]:.4g} rad/s")
        lines.append(f"method: {e.method}")
        if e.settings:
            lines.append("settings: " + ", ".join(_setting_text(e.method, k, v) for k, v in e.settings.items()))
        if e.data_name:
            lines.append(f"data: {e.data_name}")
        lines.append(f"fit: {_fmt(e.fit)} %" if e.fit is not None else "fit: —")
        if e.loss is not None:
            lines.append(f"loss: {_fmt(e.loss)}")
        if e.parameters is not None:
            par = np.atleast_1d(e.parameters)
            std = e.std
            if std is not None and np.size(std) == par.size:
                shown = [f"{_fmt(p)} ± {_fmt(s, 2)}" for p, s in zip(par[:12], std[:12])]
            else:
                shown = [_fmt(p) for p in par[:12]]
            more = "" if par.size <= 12 else f", … ({par.size - 12} more)"
            lines.append(f"parameters: {', '.join(shown)}{more}")
        dropped = e.details.get("_not_stored") if isinstance(e.details, dict) else None
        if dropped:
            lines.append(f"not stored in session files: {', '.join(dropped)}")
        return lines


def _setting_text(method, key, value):
    """One setting as the model information shows it."""
    if str(method).startswith("orttool") and key == "initial_conditions" and isinstance(value, (list, tuple)):
        # the engine counts initial conditions from 0; the user reads them from 1 (ORTTOOL's field and plot)
        return f"initial conditions (numbered from 1) = {[int(i) + 1 for i in value]}"
    return f"{key} = {value}"


def _check_range(omega_range, model):
    """None, or (lo, hi) with 0 < lo < hi finite, hi at most Nyquist for a discrete-time model."""
    if omega_range is None:
        return None
    try:
        lo, hi = (float(x) for x in omega_range)
    except (TypeError, ValueError):
        raise DataError(f"omega_range must be two numbers (from, to) in rad/s, got {omega_range!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise DataError(f"omega_range must satisfy 0 < from < to (finite, rad/s), got ({lo!r}, {hi!r})")
    if not isinstance(model, control.FrequencyResponseData) and is_discrete(model):
        nyq = np.pi / dt_of(model)
        if hi > nyq * (1 + 1e-9):
            raise DataError(f"omega_range ends at {hi:.6g} rad/s, above the Nyquist frequency {nyq:.6g} rad/s "
                            f"of this discrete-time model (Ts = {dt_of(model):g} s)")
        hi = min(hi, nyq)
    return (lo, hi)


_CLASSES = {"data": DataItem, "frequency": FrequencyItem, "controller": ControllerItem, "model": ModelItem}


def item_from_state(state: JSONDict, unp: Unpacker) -> Item:
    """Rebuild an item from :meth:`Item.to_state` output."""
    try:
        cls = _CLASSES[state["kind"]]
    except (KeyError, TypeError):
        raise DataError(f"session file is damaged: unknown item kind {state.get('kind') if isinstance(state, dict) else state!r}") from None
    try:
        return cls._decode(state, unp)  # type: ignore[attr-defined]  # every subclass defines _decode
    except DataError as exc:
        raise DataError(f"session file: item {state.get('name', '?')!r} cannot be read: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError(f"session file is damaged: item {state.get('name', '?')!r} ({type(exc).__name__}: {exc})") from None
