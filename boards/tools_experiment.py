"""The lab as session actions (issue 28): plants to experiment on, prediction, least costly, run.

Plants an experiment can run on (the ``plant`` argument):

* a key of the scenario library (:func:`engines.scenarios.lab_plants`, :data:`SCENARIO_PLANTS`):
  ``"maglev"`` (the magnetic levitation plant, :func:`engines.scenarios.maglev_plant`, Ts = 5 ms, the
  plant of the demo's Holmberg procedure; unstable), ``"astrom"`` (the Åström ARMAX system),
  ``"flexible"`` (the demo's two-mode servo at 250 Hz), ``"wafer stepper"`` (element (1,1) of the
  wafer stepper at 2.5 kHz) and ``"mimo"`` (the 2 x 2 loop: experiments run on it, the prediction
  and the least costly experiment are for SISO plants). ``controller_id="scenario"`` is the
  scenario's own stabilising controller (maglev's eta_i, the MIMO loop's PI);
* the id of a model on the model board (a discrete SISO model), taken as the true plant;
* the id of a **hidden plant** (:meth:`ExperimentTools.add_hidden_plant`): a plant for exercises whose
  model never leaves the server. It is on no board (so no icon, no item info, no export, no THETA
  and no tool can show it); the session keeps it in :attr:`hidden_plants` and in its session file
  (``"hidden_plants"``, each entry flagged ``"hidden": true``), but the file a browser downloads
  (:meth:`Session.to_bytes` with ``public=True``) withholds the model; ``add_hidden_plant`` is not
  journaled, and an experiment on a hidden plant is journaled as the data set it made (a script
  adds the data from its arrays instead of replaying the experiment). What the prediction reports
  for a hidden plant is the quality only (the relative band, the margin), never the model.

An experiment is described by JSON values (so that the journal and a script can replay it): the
``excitation`` dict (:func:`excitation_signal`), ``N``, ``seed`` and the noise.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import control
import numpy as np

from engines.data import DataError
from engines.scenarios import LAB_PLANTS, LabPlant, lab_plants

from .board import SessionHost, unique_name as _unique
from .items import ControllerItem, DataItem, ModelItem, new_id
from .journal import action, analysis

if TYPE_CHECKING:  # annotations only
    from engines.types import LTIModel

__all__ = ["ExperimentTools", "HiddenPlant", "ExperimentPrediction", "LeastCostly", "excitation_signal",
           "SCENARIO_PLANTS", "SCENARIO_CONTROLLER", "EXCITATIONS"]

#: the scenario plants: the keys of :func:`engines.scenarios.lab_plants`
SCENARIO_PLANTS = LAB_PLANTS
#: the ``controller_id`` of a scenario's own controller (:attr:`engines.scenarios.LabPlant.controller`)
SCENARIO_CONTROLLER = "scenario"
#: excitation kinds that take a band (a scenario's default band applies to them)
BAND_KINDS = ("rbs", "multisine", "chirp")
#: excitation kinds of :func:`excitation_signal`
EXCITATIONS = ("prbs", "rbs", "multisine", "chirp", "square")
#: at most this many samples per period of an excitation
MAX_PERIOD = 65_536


@dataclass(eq=False)
class HiddenPlant:
    """A plant for exercises: experiments run on it, its model never leaves the server.

    ``repr`` and ``str`` say nothing of the model (an error message or a log line that prints the
    object cannot leak it).
    """

    id: str
    name: str
    model: Any = field(repr=False)
    noise_std: float = field(default=0.0, repr=False)
    noise_model: Any = field(default=None, repr=False)

    def __repr__(self) -> str:
        return f"HiddenPlant({self.name!r}, id={self.id!r}, model withheld)"

    __str__ = __repr__

    @property
    def Ts(self) -> float:
        return float(self.model.dt)

    @property
    def noise(self) -> float | tuple[float, Any]:
        return self.noise_std if self.noise_model is None else (self.noise_std, self.noise_model)


@dataclass
class ExperimentPrediction:
    """What :meth:`ExperimentTools.predict_experiment` returns: the predicted quality of an experiment.

    Attributes
    ----------
    method, structure : str
        The identification method and model structure the prediction is for.
    N : int
    omega : ndarray
        Frequencies (rad/s) of the band.
    relative_band : ndarray
        Half width of the ``confidence`` band of ``|G|`` relative to ``|G|`` (0.1 = +-10 %).
    confidence : float
    margin : float or None
        Robust margin of the experiment's RST controller for the predicted ellipsoid (Holmberg
        method with a D-region); >= 1 is robust performance.
    hidden : bool
        The plant is hidden: ``band`` and ``std`` are None (they would show the model).
    band : BodeBands or None
        The predicted Bode band (plants that are not hidden).
    std : ndarray or None
        Predicted standard deviations of the parameters (plants that are not hidden).
    amplitude : float
        Amplitude of the reference after the limit on u.
    ellipsoid : engines.robust.Ellipsoid or None
        The predicted 99 % uncertainty ellipsoid of the parameters around their limit values, the
        one the method's own step would draw from the data (plants that are not hidden).
    names : tuple of str
        The parameters' names (empty for a hidden plant).
    """

    method: str
    structure: str
    N: int
    omega: np.ndarray
    relative_band: np.ndarray
    confidence: float
    margin: float | None
    hidden: bool
    band: Any = None
    std: np.ndarray | None = None
    amplitude: float = 0.0
    ellipsoid: Any = None
    names: tuple[str, ...] = ()

    def summary(self) -> str:
        """One line: the median relative band in the excited band, and the margin."""
        med = float(np.median(self.relative_band)) if self.relative_band.size else float("nan")
        out = (f"{self.method} {self.structure}, N = {self.N}: {self.confidence:.0%} band of |G| "
               f"±{100 * med:.3g} % (median)")
        if self.margin is not None:
            out += f", robust margin of the controller in the loop {self.margin:.3g}"
        return out


@dataclass
class LeastCostly:
    """What :meth:`ExperimentTools.least_costly_experiment` returns (the controller only for a plant that
    is not hidden: designed on the true plant, it would tell about it)."""

    N: int
    feasible: bool
    margin: float
    margin_low: float
    curve_N: np.ndarray
    curve_margin: np.ndarray
    curve_low: np.ndarray
    target_margin: float
    controller: Any = None


def excitation_signal(spec: dict[str, Any], Ts: float = 1.0) -> np.ndarray:
    """One period of the excitation ``spec`` (JSON values), amplitude exactly ``spec["amplitude"]``.

    Parameters
    ----------
    spec : dict
        ``kind``: "prbs" (``n_bits`` 7, ``clock`` 1), "rbs", "multisine", "chirp" (``period``
        samples, default 256, ``band`` (w_low, w_high) rad/s, default the whole band, w_high None: up to Nyquist; multisine
        ``phases`` default "min_crest"), "square" (``period``); ``amplitude`` (the limit on r,
        default 1); ``seed`` (random kinds, default 0).
    Ts : float
        Sampling period (s) of the plant.

    Returns
    -------
    ndarray

    Examples
    --------
    >>> x = excitation_signal({"kind": "prbs", "n_bits": 5, "amplitude": 0.5})
    >>> x.size, float(abs(x).max())
    (31, 0.5)
    """
    from engines import experiment as ex
    from engines.simulate import square_wave

    if not isinstance(spec, dict):
        raise DataError(f"excitation must be a dict with 'kind' (one of {', '.join(EXCITATIONS)}), got "
                        f"{type(spec).__name__}")
    allowed = {"kind", "amplitude", "n_bits", "clock", "period", "band", "phases", "seed", "u_limit"}
    bad = sorted(map(str, set(spec) - allowed))
    if bad:
        raise DataError(f"excitation has unknown keys {bad}; accepted: {sorted(allowed)}")
    kind = spec.get("kind", "prbs")
    if kind not in EXCITATIONS:
        raise DataError(f"excitation kind must be one of {', '.join(EXCITATIONS)}, got {kind!r}")
    amp = spec.get("amplitude", 1.0)
    seed = spec.get("seed", 0)
    nyq = np.pi / Ts
    band = tuple(spec["band"]) if spec.get("band") is not None else (0.0, nyq)
    if len(band) == 2 and band[1] is None:   # up to Nyquist
        band = (band[0], nyq)
    if kind == "prbs":
        return ex.prbs(n_bits=spec.get("n_bits", 7), clock=spec.get("clock", 1), amplitude=amp)
    period = spec.get("period", 256)
    if not isinstance(period, (int, np.integer)) or isinstance(period, bool) or not 4 <= period <= MAX_PERIOD:
        raise DataError(f"excitation period must be an integer number of samples in [4, {MAX_PERIOD}], got {period!r}")
    period = int(period)
    if kind == "rbs":
        return ex.rbs(period, band=band, amplitude=amp, Ts=Ts, seed=seed)
    if kind == "multisine":
        return ex.multisine(period, Ts=Ts, band=(max(band[0], 2 * np.pi / (period * Ts)), band[1]), amplitude=amp,
                            phases=spec.get("phases", "min_crest"), seed=seed)
    if kind == "chirp":
        return ex.chirp(period, Ts=Ts, band=band, amplitude=amp)
    return square_wave(period, period=period, amplitude=float(amp))


_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _prediction(G: Any, noise: Any, K: Any, r: np.ndarray, N: int, structure: Any, method: str | None,
                filt: np.ndarray | None, omega: Any, confidence: float, region: tuple[float, float] | None,
                details: bool) -> dict[str, Any]:
    """The engine part of a prediction, in one call that returns picklable numbers (a ``Prediction``
    holds local functions): method, Bode band, robust margin (Holmberg with a region) and, with
    ``details``, the parameters' std, the 99 % ellipsoid and the names."""
    from engines.experiment import predict
    from engines.robust import DRegion

    pred = predict(G, noise, K, r, N, structure, method=method, filter=filt)
    out: dict[str, Any] = {"method": pred.method, "band": pred.bode_band(omega, confidence), "margin": None}
    if region is not None and pred.method == "holmberg":
        out["margin"] = float(pred.margin(DRegion(*region), controller=K, confidence=0.99))
    if details:
        out.update(std=pred.std, ellipsoid=pred.ellipsoid(0.99), names=tuple(pred.names))
    return out


def _quiet(exc: DataError, name: str) -> DataError:
    """The engine's refusal without its numbers (poles, coefficients): for a hidden plant."""
    text = _NUMBER.sub("…", str(exc))
    return DataError(f"the experiment on the hidden plant '{name}' is refused: {text}")


def _is_mimo(G: Any) -> bool:
    """More than one input or output (a ``(b, a)`` pair is SISO)."""
    return not isinstance(G, tuple) and (G.ninputs != 1 or G.noutputs != 1)


def _check_loop(G: Any, K: Any, scenario: LabPlant | None = None) -> None:
    """DataError unless the loop (or the plant, in open loop) is stable: the experiment would diverge.

    The message names the scenario (and its own controller, when it has one)."""
    from engines.lti import loop_ss, poles, q_coeffs, unstable_poles
    from engines.poly import is_stable_poly, padd, pmul, roots
    from engines.robust import RST

    what = "plant is unstable (open loop)" if K is None else "closed loop is unstable"
    if _is_mimo(G):
        if K is not None and (isinstance(K, RST) or not isinstance(K, control.LTI)
                              or (K.ninputs, K.noutputs) != (G.noutputs, G.ninputs)):
            raise DataError(f"the {G.noutputs}x{G.ninputs} plant needs a {G.ninputs}x{G.noutputs} LTI controller "
                            f"(or open loop), got {'an RST' if isinstance(K, RST) else 'a SISO or mis-sized'} one")
        lam = poles(G) if K is None else np.linalg.eigvals(np.asarray(loop_ss(G, K).A, float))
        bad = unstable_poles(lam)
        if bad.size == 0:
            return
        pl = np.round(lam, 4).tolist()
    else:
        b, a = G if isinstance(G, tuple) else q_coeffs(G)
        nc, dc = (np.zeros(1), np.ones(1)) if K is None else ((K.S, K.R) if isinstance(K, RST) else q_coeffs(K))
        acl = padd(pmul(np.asarray(a, float), dc), pmul(np.asarray(b, float), nc))
        if is_stable_poly(acl):
            return
        pl = np.round(roots(acl), 4).tolist()
    where = "" if scenario is None else f"scenario '{scenario.key}': "
    hint = ("" if scenario is None or scenario.controller is None else
            f"; choose a stabilising controller (headless: controller_id='{SCENARIO_CONTROLLER}', the "
            "scenario's own)")
    raise DataError(f"{where}the {what}: poles {pl}; the experiment cannot be run{hint}")


class ExperimentTools(SessionHost):
    """The lab's session methods (mixed into :class:`~boards.session.Session`)."""

    # -- hidden plants -------------------------------------------------------------------------------
    @action
    def add_hidden_plant(self, model: LTIModel, noise: float | tuple[float, LTIModel] = 0.0,
                         name: str | None = None) -> str:
        """Hold ``model`` as a hidden plant for exercises; returns its id (not the model).

        Parameters
        ----------
        model : control.LTI
            Discrete SISO, strictly proper (the loop needs a delay), with its sampling period.
        noise : float or (float, LTI)
            Standard deviation of the white noise e at the output (``v = e``), or with a stable
            noise model H (``v = H e``); part of the exercise, hidden as well.
        name : str, optional
            What the students see (default "hidden plant 1", ...).

        Not journaled (the script would hold the model); an experiment on it is journaled as its
        data (:meth:`run_experiment`).
        """
        from engines.lti import check_lti, q_coeffs

        if not isinstance(model, control.LTI):
            raise DataError(f"model must be a discrete SISO python-control model, got {type(model).__name__}")
        check_lti("model", model, discrete=True, siso=True)
        if model.dt is True or not model.dt:
            raise DataError("model must have its sampling period (dt > 0), not dt=True")
        b, _a = q_coeffs(model)
        if b.size and b[0] != 0:
            raise DataError("model must be strictly proper (numerator b0 = 0): the loop needs a delay")
        if isinstance(noise, (tuple, list)) and len(noise) == 2:
            std, H = noise
            check_lti("noise[1] (noise model H)", H, Ts=float(model.dt), discrete=True, siso=True)
        else:
            std, H = noise, None
        if isinstance(std, bool) or not isinstance(std, (int, float, np.integer, np.floating)) \
                or not np.isfinite(std) or std < 0:
            raise DataError(f"noise must be a standard deviation >= 0 (or (std, H)), got {type(std).__name__}")
        used = {p.name for p in self.hidden_plants.values()}
        if name is None:
            k = 1
            while f"hidden plant {k}" in used:
                k += 1
            name = f"hidden plant {k}"
        if not isinstance(name, str) or not name.strip() or len(name) > 200 or "\n" in name:
            raise DataError("name must be one line of text of at most 200 characters")
        if name.strip() in used:
            raise DataError(f"there is a hidden plant named {name.strip()!r} already; choose another name")
        plant = HiddenPlant(new_id(), name.strip(), model, float(std), H)
        with self.transaction("add hidden plant"):
            self.hidden_plants[plant.id] = plant
            self._log(f"hidden plant '{plant.name}' ({plant.id}) added (model withheld)")
            self._changed()
        return plant.id

    def hidden_plant_names(self) -> dict[str, str]:
        """id -> name of the hidden plants (all a browser may know of them)."""
        return {k: p.name for k, p in self.hidden_plants.items()}

    def experiment_plants(self) -> dict[str, str]:
        """What an experiment can run on: key -> label (scenarios, hidden plants, board models)."""
        out = {k: f"scenario: {p.name}" for k, p in lab_plants().items()}
        out.update({k: f"hidden: {p.name}" for k, p in self.hidden_plants.items()})
        for it in self.models.items:
            if isinstance(it, ModelItem) and isinstance(it.model, control.TransferFunction | control.StateSpace) \
                    and it.model.dt and it.model.ninputs == 1 and it.model.noutputs == 1:
                out[it.id] = f"model: {it.name}"
        return out

    # -- arguments -------------------------------------------------------------------------------------
    def _plant_arg(self, plant: str, noise: Any) -> tuple[Any, Any, float, str, HiddenPlant | None]:
        """(plant for the engines, noise, Ts, label, the hidden plant or None)."""
        if not isinstance(plant, str):
            raise DataError(f"plant must be a scenario ({', '.join(map(repr, SCENARIO_PLANTS))}), a hidden plant's id "
                            f"or a model's id, got {type(plant).__name__}")
        if plant in self.hidden_plants:
            hp = self.hidden_plants[plant]
            if noise is not None:
                raise DataError(f"the noise of the hidden plant '{hp.name}' is part of the exercise; leave noise unset")
            return hp.model, hp.noise, hp.Ts, f"hidden plant '{hp.name}'", hp
        if plant in SCENARIO_PLANTS:
            lp = lab_plants()[plant]
            # the plant with its sampling period: the predicted band is then in rad/s
            return lp.plant, lp.noise if noise is None else noise, lp.Ts, f"scenario {plant}", None
        it = self._find_kind(plant, "model", "the plant")
        m = it.model
        if isinstance(m, control.FrequencyResponseData) or not m.dt:
            raise DataError(f"the plant must be a discrete parametric model; '{it.name}' is not")
        return m, 0.1 if noise is None else noise, float(m.dt), f"model '{it.name}'", None

    def _controller_obj(self, controller_id: str | None, scenario: LabPlant | None = None) -> tuple[Any, str]:
        if controller_id is None:
            return None, "open loop"
        if controller_id == SCENARIO_CONTROLLER:
            if scenario is None or scenario.controller is None:
                what = "this plant is not a scenario" if scenario is None else f"scenario '{scenario.key}' has none"
                raise DataError(f"controller_id '{SCENARIO_CONTROLLER}' is a scenario's own controller, but {what}; "
                                "give a controller's id or None (open loop)")
            return scenario.controller, f"the scenario's controller ({scenario.name})"
        c = self._find_kind(controller_id, "controller", "the controller")
        assert isinstance(c, ControllerItem)
        return (c.controller if c.is_rst else c.lti), f"controller '{c.name}'"

    def _experiment(self, plant: str, controller_id: str | None, excitation: dict[str, Any] | None,
                    noise: Any) -> dict[str, Any]:
        from engines.experiment import run

        G, nz, Ts, label, hp = self._plant_arg(plant, noise)
        lp = lab_plants()[plant] if hp is None and plant in SCENARIO_PLANTS else None
        K, clabel = self._controller_obj(controller_id, lp)
        spec = dict(excitation or {"kind": "prbs"})
        if lp is not None and lp.band is not None and spec.get("kind", "prbs") in BAND_KINDS and "band" not in spec:
            spec["band"] = list(lp.band)   # the scenario's band (recorded in the origin)
        try:
            _check_loop(G, K, lp)
            r = excitation_signal(spec, Ts)
            m = 1 if isinstance(G, tuple) else G.ninputs
            if m > 1:
                # one column per input: the period circularly shifted by 1/m of it per channel, so
                # the inputs are not collinear (a PRBS shifted is nearly uncorrelated with itself)
                P = r.size
                r = np.column_stack([np.roll(r, k * P // m) for k in range(m)])
            amp = float(np.max(np.abs(r)))
            u_lim = spec.get("u_limit")
            if u_lim is not None:
                if isinstance(u_lim, bool) or not isinstance(u_lim, (int, float)) or not u_lim > 0:
                    raise DataError(f"excitation u_limit must be a number > 0 (the limit on |u|), got {u_lim!r}")
                # the excitation's part of u in steady state (second period of a noise-free run)
                P = r.shape[0]
                d = run(G, 0.0, K, r, 2 * P, seed=0, Ts=Ts)
                peak = float(np.max(np.abs(d.u[P:])))
                if peak > u_lim:
                    r = r * (u_lim / peak)
                    amp *= u_lim / peak
        except DataError as exc:
            raise (_quiet(exc, hp.name) if hp is not None else exc) from None
        return {"G": G, "noise": nz, "Ts": Ts, "label": label, "hidden": hp, "K": K, "clabel": clabel,
                "r": r, "spec": spec, "amplitude": amp, "scenario": lp}

    @staticmethod
    def _siso_only(e: dict[str, Any]) -> None:
        """DataError for a MIMO plant: the prediction (engines.experiment.predict) is for SISO plants."""
        G, lp = e["G"], e["scenario"]
        if _is_mimo(G):
            what = f"the scenario '{lp.key}'" if lp is not None else "the plant"
            raise DataError(f"the prediction is for SISO plants; {what} is {G.noutputs}x{G.ninputs}: run the "
                            "experiment (run_experiment) and identify it from the data")

    def _procedure_filter(self, e: dict[str, Any]) -> np.ndarray:
        """A_c* of the data filter the Holmberg procedure's step 2 (the robust panel's defaults)
        would estimate on this loop (:func:`engines.experiment.pilot_filter`), once per experiment:
        a prediction with the ideal filter would be far too optimistic."""
        if "filter" not in e:
            from engines.experiment import pilot_filter

            e["filter"] = self._engine(pilot_filter, e["G"], e["noise"], e["K"], e["r"])
        return np.asarray(e["filter"], float)

    @staticmethod
    def _default_structure(e: dict[str, Any], method: str | None) -> tuple[Any, str]:
        from engines.estimate import ARX
        from engines.lti import q_coeffs
        from engines.poly import pmul, padd
        from engines.robust import RST

        K = e["K"]
        b, a = e["G"] if isinstance(e["G"], tuple) else q_coeffs(e["G"])
        b, a = np.trim_zeros(np.asarray(b, float), "b"), np.asarray(a, float)
        nk = int(np.argmax(b != 0)) if np.any(b) else 1
        nb = max(b.size - nk, 1)
        if isinstance(K, RST) and method in (None, "holmberg"):
            lp = e.get("scenario")
            if lp is not None and lp.structure is not None:   # maglev: (14) without the unmodelled lag
                return lp.structure, "holmberg"
            return (a.size - 1, nb, nk), "holmberg"
        if K is None:
            return ARX(a.size - 1, nb, nk), "open"
        m = method or "indirect"
        if m == "indirect":   # the closed-loop object b dc / (a dc + b nc)
            nc, dc = (K.S, K.R) if isinstance(K, RST) else q_coeffs(K)
            acl = padd(pmul(a, dc), pmul(b, nc))
            num = np.trim_zeros(pmul(b, dc), "b")
            return ARX(acl.size - 1, max(num.size - nk, 1), nk), m
        return ARX(a.size - 1, nb, nk), m

    def _predict(self, e: dict[str, Any], N: int, structure: Any, method: str | None, omega: Any,
                 confidence: float, region: tuple[float, float] | None = None,
                 details: bool = False) -> tuple[dict[str, Any], str]:
        """The prediction's numbers (:func:`_prediction`, one engine call) and the structure's label."""
        from engines.estimate import structure_from_dict

        self._siso_only(e)
        if structure is None:
            structure, method = self._default_structure(e, method)
        elif isinstance(structure, dict) and structure.get("structure") not in (None, "maglev", "general"):
            structure = structure_from_dict(structure)
        elif isinstance(structure, list):
            structure = tuple(structure)
        try:
            filt = self._procedure_filter(e) if method == "holmberg" else None
            pred = self._engine(_prediction, e["G"], e["noise"], e["K"], e["r"], N, structure, method, filt, omega,
                                confidence, region, details)
        except DataError as exc:
            raise (_quiet(exc, e["hidden"].name) if e["hidden"] is not None else exc) from None
        from .session import structure_label

        label = structure if isinstance(structure, str) else (
            f"(na, nb, d) = {structure}" if isinstance(structure, tuple) else structure_label(structure))
        return pred, str(label)

    # -- prediction, least costly ----------------------------------------------------------------------
    @analysis
    def predict_experiment(self, plant: str, controller_id: str | None = None,
                           excitation: dict[str, Any] | None = None, N: int = 1000, noise: Any = None,
                           structure: Any = None, method: str | None = None,
                           region: tuple[float, float] | None = None, confidence: float = 0.95,
                           omega: Any = None) -> ExperimentPrediction:
        """The predicted quality of an experiment, from spectra (:func:`engines.experiment.predict`).

        Parameters
        ----------
        plant : str
            A scenario's key (:data:`SCENARIO_PLANTS`: "maglev", "astrom", ...), a hidden plant's id
            or a model's id (see the module docstring). Not "mimo": the prediction is for SISO plants.
        controller_id : str, optional
            The controller in the loop during the experiment (a controller's id, or "scenario": the
            scenario's own); None: open loop.
        excitation : dict, optional
            See :func:`excitation_signal` (plus ``u_limit``, the limit on |u|: the reference is
            scaled down until the excitation's part of u stays within it). Default a PRBS; a
            band-limited kind without ``band`` takes the scenario's band. A p x m scenario gets the
            signal on every input, circularly shifted by 1/m of its period per channel.
        N : int
        noise : float or (float, H), optional
            The disturbance (default: the scenario's (:attr:`engines.scenarios.LabPlant.noise`), 0.1 white
            for a board model; a hidden plant has its own).
        structure, method :
            As :func:`engines.experiment.predict` (defaults from the plant's order: the indirect
            method for an LTI controller, Holmberg's for an RST, ARX in open loop).
        region : (omega_min, zeta_min), optional
            D-region for the robust margin (Holmberg method).
        confidence : float
            Level of the Bode band.
        omega : array_like, optional
            Frequencies of the band (rad/s; default 100 up to Nyquist).
        """
        e = self._experiment(plant, controller_id, excitation, noise)
        Ts = e["Ts"]
        w = np.logspace(np.log10(np.pi / Ts) - 3, np.log10(np.pi / Ts), 100) if omega is None else omega
        hidden = e["hidden"] is not None
        pred, label = self._predict(e, N, structure, method, w, confidence, region, details=not hidden)
        band, margin = pred["band"], pred["margin"]
        rel = (band.magnitude_high - band.magnitude) / np.maximum(band.magnitude, 1e-300)
        if hidden:
            return ExperimentPrediction(pred["method"], label, int(N), np.asarray(band.omega), rel,
                                        float(confidence), margin, hidden, amplitude=e["amplitude"])
        return ExperimentPrediction(pred["method"], label, int(N), np.asarray(band.omega), rel, float(confidence),
                                    margin, hidden, band=band, std=pred["std"], amplitude=e["amplitude"],
                                    ellipsoid=pred["ellipsoid"], names=pred["names"])

    @analysis
    def least_costly_experiment(self, plant: str, controller_id: str, region: tuple[float, float],
                                excitation: dict[str, Any] | None = None, noise: Any = None,
                                structure: Any = None, Rfix: Any = 1.0, target_margin: float = 1.0,
                                probability: float = 0.99, N_max: int = 20_000) -> LeastCostly:
        """The shortest experiment whose predicted robust margin reaches ``target_margin``
        (:func:`engines.experiment.shortest`; the Holmberg procedure, an RST controller in the loop).

        ``region`` is the D-region ``(omega_min, zeta_min)`` of the new design, ``Rfix`` its fixed
        factor of R (e.g. ``[1, -1]``: an integrator). The prediction uses the data filter the
        procedure's step 2 would estimate (:func:`engines.experiment.pilot_filter`); ``probability`` is that of the
        prediction's own spread, which leaves out the filter's re-estimation in each experiment:
        0.99 (the default) is what gave a margin >= 1 in at least 80 % of simulated experiments on
        the maglev loop (0.8 gave 72 %, 0.95 77 %; tests/test_experiment.py). Other arguments as
        :meth:`predict_experiment`.
        """
        from engines.experiment import shortest
        from engines.robust import RST, DRegion

        e = self._experiment(plant, controller_id, excitation, noise)
        self._siso_only(e)
        if not isinstance(e["K"], RST):
            raise DataError("the least costly experiment is for the Holmberg procedure: choose an RST controller")
        if structure is None:
            structure, _m = self._default_structure(e, "holmberg")
        elif isinstance(structure, list):
            structure = tuple(structure)
        try:
            res = self._engine(shortest, e["G"], e["noise"], e["K"], e["r"], DRegion(*region), structure=structure,
                               Rfix=Rfix,
                           target_margin=target_margin, probability=probability, N_max=N_max,
                           N_min=min(200, N_max), filter=self._procedure_filter(e))
        except DataError as exc:
            raise (_quiet(exc, e["hidden"].name) if e["hidden"] is not None else exc) from None
        return LeastCostly(res.N, res.feasible, float(res.margin), float(res.margin_low), res.curve_N,
                           res.curve_margin, res.curve_low, float(target_margin),
                           controller=None if e["hidden"] is not None else res.controller)

    # -- run --------------------------------------------------------------------------------------------
    @action
    def run_experiment(self, plant: str, controller_id: str | None = None,
                       excitation: dict[str, Any] | None = None, N: int = 1000, seed: int = 0,
                       noise: Any = None, structure: Any = None, method: str | None = None,
                       name: str | None = None) -> DataItem:
        """Run the experiment (:func:`engines.experiment.run`) and put its data on the data board.

        Arguments as :meth:`predict_experiment`; ``seed`` is the noise's. The data item's origin
        says the plant, the controller, the signal, the seed and the predicted quality (the
        prediction for ``structure``/``method``, or "not predicted" when it does not apply).
        """
        from engines.experiment import run

        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise DataError(f"seed must be an integer >= 0, got {seed!r}")
        e = self._experiment(plant, controller_id, excitation, noise)
        hp = e["hidden"]
        short = hp.name if hp is not None else (plant if e["scenario"] is not None
                                                else self._find_kind(plant, "model", "the plant").name)
        nm = name or _unique(self.data, f"experiment on {short}")
        try:
            data = self._engine(run, e["G"], e["noise"], e["K"], e["r"], N, seed=int(seed), Ts=e["Ts"], name=nm)
        except DataError as exc:
            raise (_quiet(exc, hp.name) if hp is not None else exc) from None
        try:
            w = np.logspace(np.log10(np.pi / e["Ts"]) - 3, np.log10(np.pi / e["Ts"]), 100)
            quality = self._predict(e, N, structure, method, w, 0.95)[0]
            b = quality["band"]
            rel = float(np.median((b.magnitude_high - b.magnitude) / np.maximum(b.magnitude, 1e-300)))
            predicted = f"predicted ({quality['method']}): 95 % band of |G| ±{100 * rel:.3g} % (median)"
        except DataError:
            predicted = ("quality not predicted (the prediction is for SISO plants)" if _is_mimo(e["G"]) else
                         "quality not predicted (the default structure does not apply)")
        spec = e["spec"]
        sig = ", ".join(f"{k}={v}" for k, v in spec.items() if k != "kind")
        origin = (f"experiment on the {e['label']}, {e['clabel']}; signal {spec.get('kind', 'prbs')}"
                  f"{' (' + sig + ')' if sig else ''}, amplitude {e['amplitude']:.4g}; N = {N}, seed {seed}; "
                  f"{predicted}")
        with self.transaction("run experiment"):
            item = DataItem(data, name=nm, origin=origin,
                            description="Simulated experiment (engines.experiment.run)"
                            + ("; the plant is hidden: identify it from these data" if hp else ""))
            self.add(item)
            self._log(f"run_experiment on the {e['label']} -> '{item.name}' ({item.id})")
        return item
