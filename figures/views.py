"""The desk's views from engine objects: what a notebook, a script, a report and the desk call.

Each function takes what the engines return or take — :class:`engines.estimate.Estimate`,
python-control models, :class:`engines.data.TimeData` / :class:`~engines.data.FreqData`, RST
controllers — or the board items that hold them, computes what the view needs with the engines
(bands, residual tests, comparisons) and draws it with the builders of :mod:`figures.models`,
:mod:`figures.closid`, :mod:`figures.selection` ...: the desk's evaluation panel draws with
:func:`view`, so a figure here is the figure on the desk.

A model argument is one object or a list; each is an ``Estimate`` (labelled by its method), a
python-control model, a board item (its name and colour), or a ``(label, colour, object)`` tuple.
A multivariable model gives the matrix views (one subplot per element).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
import plotly.graph_objects as go

from engines.data import DataError

from . import closid, data as data_views, freqid, models as model_views, orttool, selection
from .common import PALETTE, curves, frequency_grid, need

if TYPE_CHECKING:  # names for the annotations only
    from engines.types import ArrayLike, LTIModel

    from .types import Curves

__all__ = ["EVALUATION_VIEWS", "view", "bode", "pole_zero", "closed_loop_transfers", "closed_loop_poles",
           "io_simulation", "correlation_test", "step_responses", "residual_test", "compare", "time_series",
           "spectra", "freqid_fit", "scan", "coefficients", "hankel"]

#: the desk's evaluation views (the side panel's check boxes): key -> label
EVALUATION_VIEWS = {
    "cl_transfers": "closed-loop transfers",
    "cl_poles": "closed-loop poles",
    "io_sim": "i/o simulation",
    "corr": "correlation test",
    "steps": "step responses",
    "bode": "Bode",
    "pz": "pole-zero",
    "resid": "residual test",
    "compare": "compare (simulation fits)",
    "time": "data: time series",
    "spectra": "data: spectra",
}


# -- arguments ------------------------------------------------------------------------------------
def _estimate_of(obj: Any) -> Any:
    """The ``Estimate`` behind a model argument (an Estimate, or a board item holding one), or None."""
    if hasattr(obj, "method") and hasattr(obj, "model") and hasattr(obj, "covariance"):
        return obj
    est = getattr(obj, "estimate", None)
    return est if est is not None and hasattr(est, "method") else None


def _seq(arg: Any) -> list[Any]:
    """One argument or a list of them -> a list (a ``(label, colour, object)`` tuple is one)."""
    if arg is None:
        return []
    one = isinstance(arg, tuple) and len(arg) == 3 and isinstance(arg[0], str)
    return list(arg) if isinstance(arg, (list, tuple)) and not one else [arg]


def _palette(k: int) -> str:
    return PALETTE[k % len(PALETTE)]


def _entries(models: Curves) -> list[tuple[str, str, Any, Any]]:
    """``(label, colour, model, estimate or None)`` of each model argument; an ``Estimate`` given
    directly is labelled by its method (" 2", " 3" ... for repeats)."""
    out = []
    seen: dict[str, int] = {}
    for k, m in enumerate(_seq(models)):
        label, color, obj = (m if isinstance(m, tuple) and len(m) == 3 else
                             (getattr(m, "name", None), getattr(m, "color", None), m))
        est = _estimate_of(obj)
        if est is not None and est is obj:
            model = est.model
            if label is None:
                seen[est.method] = seen.get(est.method, 0) + 1
                label = est.method if seen[est.method] == 1 else f"{est.method} {seen[est.method]}"
        else:
            model = curves([m])[0][2]
            label = f"model {k + 1}" if label is None else label
        out.append((str(label), color or _palette(k), model, est))
    return out


def _curves(models: Curves) -> list[tuple[str, str | None, Any]]:
    return [(lab, color, model) for lab, color, model, _ in _entries(models)]


def _grids(models: Curves) -> dict[str, Any]:
    """A board item's own evaluation grid (FREQID's evaluation range, ``ModelItem.evaluation_grid``)."""
    out = {}
    for m in _seq(models):
        grid = getattr(m, "evaluation_grid", None)
        if callable(grid) and getattr(m, "omega_range", None) is not None:
            out[str(m.name)] = grid()
    return out


def _data(obj: Any, what: str = "data") -> Any:
    """The data set of a data argument (TimeData / FreqData, or a board item holding one)."""
    d = getattr(obj, "data", obj)
    if d is None or not hasattr(d, "Ts"):
        raise DataError(f"{what} must be an engines.data.TimeData (or FreqData) or a data item, got "
                        f"{type(obj).__name__}")
    return d


def _data_curves(data_sets: Any) -> list[tuple[str, str | None, Any]]:
    out = []
    for k, d in enumerate(_seq(data_sets)):
        if isinstance(d, tuple):
            out.append(d)
        else:
            name = getattr(d, "name", None) or f"data {k + 1}"
            out.append((str(name), getattr(d, "color", None), _data(d)))
    return out


def loop(controller: Any, Ts: float | None = None) -> tuple[Any, Any]:
    """``(C, rst)`` of a controller argument: ``C`` the feedback controller as a python-control model
    (``S/R`` for an RST controller), ``rst`` the RST controller for the 2-DOF views or None.

    Accepts a python-control model, an :class:`engines.robust.RST` (``Ts`` from the models), or a
    controller item (``boards.items.ControllerItem``); None gives ``(None, None)``.

    Parameters
    ----------
    controller : LTI, RST, controller item or None
    Ts : float, optional
        Sampling period of ``S/R`` for an RST controller (default 1).

    Returns
    -------
    (LTI or None, RST or None)
        Not a figure: the loop the closed-loop views draw.

    Examples
    --------
    >>> import figures
    >>> from engines.scenarios import maglev_controller
    >>> C, rst = figures.loop(maglev_controller(), Ts=0.005)
    >>> C.dt, rst.T.tolist()                   # C = S/R at Ts = 5 ms, the RST kept for the 2-DOF views
    (0.005, [0.0499])
    """
    if controller is None:
        return None, None
    if hasattr(controller, "lti") and hasattr(controller, "is_rst"):   # a controller item
        return controller.lti, controller.controller if controller.is_rst else None
    if hasattr(controller, "to_lti") and hasattr(controller, "R"):    # an RST controller
        return controller.to_lti(1.0 if Ts is None else float(Ts)), controller
    return controller, None


def _model_Ts(cs: Sequence[tuple[str, str | None, Any]]) -> float | None:
    for _, _, m in cs:
        dt = getattr(m, "dt", None)
        if dt not in (None, True, 0) and not isinstance(dt, bool):
            return float(dt)
    return None


def _need_loop(cs: Sequence[Any], C: Any) -> None:
    need(cs, "select at least one model")
    if C is None:
        raise DataError("controller: the closed-loop views need a controller (a python-control model, an "
                        "RST controller or a controller item), got None")


# -- the views ------------------------------------------------------------------------------------
def bode(models: Curves = (), omega: ArrayLike | None = None, data: Any = (), bands: bool = False,
         confidence: float = 0.95, bounds: Mapping[str, Any] | None = None, title: str | None = None,
         omegas: Mapping[str, ArrayLike] | None = None) -> go.Figure:
    """Bode diagram of models (lines) and frequency data (markers), with confidence bands.

    Parameters
    ----------
    models : Estimate, LTI, board item or (label, colour, object), or a list of them
    omega : array_like, optional
        Frequencies in rad/s (default: the data's band joined with the models', up to Nyquist).
    data : FreqData or frequency item, or a list, optional
        Measured frequency responses (FREQID's data), drawn as markers.
    bands : bool
        Draw the ``confidence`` band of the magnitude of each estimate with a covariance
        (``engines.estimate.uncertainty.bode_bands``); models without one are drawn plain.
    bounds : dict label -> (lower, upper), optional
        Bands given directly (on ``omega``).
    omegas : dict label -> array_like, optional
        A model's own grid; board items with an evaluation range (FREQID) use theirs.

    Returns
    -------
    plotly.graph_objects.Figure
        Multivariable models or data give the p x m matrix of elements (``figures.freqid.bode_matrix``).

    Examples
    --------
    >>> import figures
    >>> from engines.estimate import ARX
    >>> from engines.scenarios import maglev_experiment
    >>> est = ARX(2, 2, 1).fit(maglev_experiment(seed=0)[0])
    >>> fig = figures.bode(est, bands=True)
    >>> [t.name for t in fig.data][:2]
    ['ARX bounds', 'ARX']
    """
    cs = _entries(models)
    fd = _data_curves(data)
    objs = [c[2] for c in cs] + [d[2] for d in fd]
    if freqid.is_mimo(objs):
        return freqid.bode_matrix([c[:3] for c in cs], data=fd, omega=omega)
    need(cs or fd, "select at least one model or frequency-data set for the Bode view")
    omega = frequency_grid(objs) if omega is None else np.asarray(omega, float)
    bounds = dict(bounds or {})
    if bands:
        from engines.estimate.uncertainty import bode_bands

        for label, _, _, est in cs:
            if est is None or label in bounds:
                continue
            try:
                b = bode_bands(est, omega=omega, confidence=confidence)
            except DataError:
                continue   # no covariance (imported, or a method without one): drawn plain
            if b.magnitude.ndim == 1:
                bounds[label] = (b.magnitude_low, b.magnitude_high)
    grids = {**_grids(models), **dict(omegas or {})}
    if title is None:
        title = f"Bode diagram with {100 * confidence:g} % confidence bands" if bounds else \
            ("Bode diagram (models and frequency data)" if fd else "Bode diagram")
    return model_views.bode([c[:3] for c in cs], omega=omega, data=fd, bounds=bounds or None, title=title,
                            omegas=grids or None)


def pole_zero(models: Curves, ellipses: bool = False, confidence: float = 0.95, title: str | None = None,
              basis_poles: ArrayLike | None = None) -> go.Figure:
    """Poles (×) and zeros (○) of each model, with the unit circle; ``ellipses=True`` adds the
    ``confidence`` ellipses of the poles of each estimate with a covariance
    (``engines.estimate.uncertainty.pole_ellipses``). Multivariable models: per element.

    Examples
    --------
    >>> import figures
    >>> from engines.estimate import ARX
    >>> from engines.scenarios import maglev_experiment
    >>> fig = figures.pole_zero(ARX(2, 2, 1).fit(maglev_experiment(seed=0)[0]), ellipses=True)
    >>> [t.name for t in fig.data if "regions" in (t.name or "")][:1]
    ['ARX 95 % regions']
    """
    cs = _entries(models)
    need(cs, "select at least one model for the pole-zero view")
    if freqid.is_mimo([c[2] for c in cs]):
        return freqid.pole_zero_matrix([c[:3] for c in cs])
    fig = model_views.pole_zero([c[:3] for c in cs], basis_poles=basis_poles,
                                **({"title": title} if title else {}))
    if not ellipses:
        return fig
    from engines.estimate.uncertainty import pole_ellipses

    found = []
    for label, color, _, est in cs:
        if est is None:
            continue
        try:
            found.append((label, color, pole_ellipses(est, confidence=confidence)))
        except DataError:
            continue
    return selection.add_pole_ellipses(fig, found)


def closed_loop_transfers(models: Curves, controller: Any, omega: ArrayLike | None = None,
                          rst: Any = None) -> go.Figure:
    """The four closed-loop transfers (gang of four; with an RST controller its 2-DOF loop) of each
    model with ``controller`` (a python-control model, an RST controller or a controller item;
    ``rst`` gives the RST controller of a ``controller`` given as its ``S/R``).

    Examples
    --------
    >>> import figures
    >>> from engines.lti import tf_q
    >>> from engines.scenarios import maglev_controller, maglev_plant
    >>> G0 = tf_q(*maglev_plant(), 0.005)           # the true plant B0/A0, Ts = 5 ms
    >>> fig = figures.closed_loop_transfers(("true plant", None, G0), maglev_controller())
    >>> len(fig.data) >= 4
    True
    """
    cs = _curves(models)
    C, rst0 = loop(controller, _model_Ts(cs))
    _need_loop(cs, C)
    return closid.closed_loop_transfers(cs, C, omega=omega, rst=rst0 if rst is None else rst)


def closed_loop_poles(models: Curves, controller: Any) -> go.Figure:
    """Poles of the closed loop of each model with ``controller``, with the unit circle.

    Parameters
    ----------
    models : Estimate, LTI, board item or (label, colour, object), or a list of them
    controller : LTI, RST or controller item
        The feedback controller (see :func:`loop`).

    Returns
    -------
    plotly.graph_objects.Figure
        One marker trace per model, named with its label and whether the loop is stable.

    Examples
    --------
    >>> import figures
    >>> from engines import evaluate
    >>> from engines.lti import tf_q
    >>> G, C = tf_q([0, 0.5, 0.2], [1, -1.2, 0.5]), tf_q([0.4], [1.0])
    >>> fig = figures.closed_loop_poles(("G", None, G), C)
    >>> [t.name for t in fig.data]
    ['unit circle', 'G (stable)']
    >>> np.allclose(sorted(fig.data[1].x), sorted(evaluate.closed_loop_poles(G, C).real))
    True
    """
    cs = _curves(models)
    C, _ = loop(controller, _model_Ts(cs))
    _need_loop(cs, C)
    return closid.closed_loop_poles(cs, C)


def io_simulation(models: Curves, controller: Any, data: Any) -> go.Figure:
    """The measured closed-loop u and y against those simulated with each model in the loop of
    ``controller``, driven by the data's excitation (CLOSID view 3).

    Parameters
    ----------
    models : Estimate, LTI, board item or (label, colour, object), or a list of them
    controller : LTI, RST or controller item
    data : TimeData or data item
        Closed-loop data with its reference r1 and/or r2.

    Returns
    -------
    plotly.graph_objects.Figure
        Output y (top) and input u (bottom); a model whose loop is unstable gets a legend entry
        saying why it is not drawn.

    Examples
    --------
    >>> import figures
    >>> from engines.lti import tf_q
    >>> from engines.simulate import closed_loop, prbs
    >>> G, C = tf_q([0, 0.5, 0.2], [1, -1.2, 0.5]), tf_q([0.4], [1.0])
    >>> d = closed_loop(G, C, r1=prbs(300, seed=5), noise=0.01, seed=6)
    >>> [t.name for t in figures.io_simulation(("G", None, G), C, d).data]
    ['measured', 'measured', 'G', 'G']
    """
    cs = _curves(models)
    C, _ = loop(controller, _model_Ts(cs))
    _need_loop(cs, C)
    return closid.io_simulation(cs, C, _data(data))


def correlation_test(models: Curves, controller: Any, data: Any, maxlag: int = 25) -> go.Figure:
    """Cross-correlation of the excitation with the closed-loop simulation error of each model
    (CLOSID view 4), with its confidence band.

    Parameters
    ----------
    models : Estimate, LTI, board item or (label, colour, object), or a list of them
    controller : LTI, RST or controller item
    data : TimeData or data item
        Closed-loop data with its reference r1 and/or r2.
    maxlag : int
        Largest lag drawn (samples).

    Returns
    -------
    plotly.graph_objects.Figure
        R(ε_y, r) (top) and R(ε_u, r) (bottom) of each model, with the 99 % band.

    Examples
    --------
    >>> import figures
    >>> from engines.lti import tf_q
    >>> from engines.simulate import closed_loop, prbs
    >>> G, C = tf_q([0, 0.5, 0.2], [1, -1.2, 0.5]), tf_q([0.4], [1.0])
    >>> d = closed_loop(G, C, r1=prbs(300, seed=5), noise=0.01, seed=6)
    >>> fig = figures.correlation_test(("G", None, G), C, d, maxlag=10)
    >>> [t.name for t in fig.data][:2], list(fig.data[0].x) == list(range(-10, 11))
    (['G', '99 % band'], True)
    """
    cs = _curves(models)
    C, _ = loop(controller, _model_Ts(cs))
    _need_loop(cs, C)
    return closid.correlation_test(cs, C, _data(data), maxlag=maxlag)


def step_responses(models: Curves, controller: Any, n: int | None = None, rst: Any = None) -> go.Figure:
    """Closed-loop step responses of each model with ``controller`` (RST: the 2-DOF responses r → y,
    r → u; ``rst`` as in :func:`closed_loop_transfers`).

    Parameters
    ----------
    models : Estimate, LTI, board item or (label, colour, object), or a list of them
    controller : LTI, RST or controller item
    n : int, optional
        Number of samples (default: the engine's, from the slowest pole).
    rst : RST, optional
        The RST controller of a ``controller`` given as its ``S/R``.

    Returns
    -------
    plotly.graph_objects.Figure
        The four blocks of the gang of four (2 x 2; a third row for an RST controller), each trace's
        ``meta`` naming its block.

    Examples
    --------
    >>> import figures
    >>> from engines.lti import tf_q
    >>> G, C = tf_q([0, 0.5, 0.2], [1, -1.2, 0.5]), tf_q([0.4], [1.0])
    >>> fig = figures.step_responses(("G", None, G), C, n=40)
    >>> [t.meta for t in fig.data]
    ['T: r2 → y', 'G S: r1 → y', 'C S: r2 → u', 'S: r1 → u']
    >>> len(fig.data[0].x)
    40
    """
    cs = _curves(models)
    C, rst0 = loop(controller, _model_Ts(cs))
    _need_loop(cs, C)
    return closid.step_responses(cs, C, n=n, rst=rst0 if rst is None else rst)


def residual_test(models: Curves, data: Any, lags: int = 25, confidence: float = 0.99) -> go.Figure:
    """SITB's ``resid``: autocorrelation of each estimate's residuals on ``data`` and their
    cross-correlation with the input, with the ``confidence`` bands
    (``engines.estimate.validation.residual_test``).

    Examples
    --------
    >>> import figures
    >>> from engines.estimate import ARX
    >>> from engines.scenarios import maglev_experiment
    >>> d = maglev_experiment(seed=0)[0]
    >>> fig = figures.residual_test(ARX(2, 2, 1).fit(d), d)
    >>> fig.data[0].name                     # closed-loop data: ARX's residuals are not white
    'ARX (not white)'
    """
    from engines.estimate.validation import residual_test as test

    cs = _entries(models)
    need(cs, "select a model and a data set for the residual test")
    d = _data(data)
    results = []
    for label, color, _, est in cs:
        if est is None:
            raise DataError(f"models: '{label}' has no estimate (an imported model has no residuals); "
                            "pass an engines Estimate or an identified model item")
        results.append((label, color, test(est, d, lags=lags, confidence=confidence)))
    return selection.residual_tests(results)


def compare(models: Curves, data: Any, title: str | None = None) -> go.Figure:
    """SITB's ``compare``: the measured output and each model's simulated output on ``data``,
    with the fits in the legend (``engines.estimate.validation.compare``).

    Parameters
    ----------
    models : Estimate, LTI, board item or (label, colour, object), or a list of them
        Their labels must differ.
    data : TimeData or data item
    title : str, optional
        Default: names the data set.

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> from engines.estimate import ARX
    >>> from engines.estimate.validation import compare as cmp
    >>> from engines.lti import tf_q
    >>> from engines.simulate import open_loop, prbs
    >>> d = open_loop(tf_q([0, 0.5, 0.2], [1, -1.2, 0.5]), prbs(300, seed=1), noise=0.05, seed=2)
    >>> est = ARX(2, 2, 1).fit(d)
    >>> fig = figures.compare(est, d)
    >>> [t.name for t in fig.data]
    ['measured', 'ARX: fit 95.7 %']
    >>> np.allclose(fig.data[1].y, np.ravel(cmp({"ARX": est}, d).simulated["ARX"]))
    True
    """
    from engines.estimate.validation import compare as cmp

    cs = _entries(models)
    need(cs, "select models and a data set to compare")
    named = {label: (est if est is not None else model) for label, _, model, est in cs}
    if len(named) != len(cs):
        raise DataError("models: the models to compare must have different labels")
    name = getattr(data, "name", None)
    result = cmp(named, _data(data))
    if title is None:
        title = f"Compare on '{name}': measured and simulated outputs" if name else \
            "Compare: measured and simulated outputs"
    return selection.comparison(result, title=title)


def time_series(data: Any, max_points: int = 20000) -> go.Figure:
    """The signals of one or more time-data sets (TimeData or data items), one subplot per signal.

    Parameters
    ----------
    data : TimeData, data item or (label, colour, TimeData), or a list of them
    max_points : int
        Longer signals are decimated to about this many points.

    Returns
    -------
    plotly.graph_objects.Figure
        One trace per set and signal, named by the set.

    Examples
    --------
    >>> import figures
    >>> from engines.lti import tf_q
    >>> from engines.simulate import open_loop, prbs
    >>> d = open_loop(tf_q([0, 0.5, 0.2], [1, -1.2, 0.5]), prbs(300, seed=1), noise=0.05, seed=2, name="run 1")
    >>> fig = figures.time_series(d)
    >>> [t.name for t in fig.data], np.allclose(fig.data[1].y, np.ravel(d.y))       # u, then y
    (['run 1', 'run 1'], True)
    """
    return data_views.time_series(_data_curves(data), max_points=max_points)


def spectra(data: Any, nperseg: int = 256) -> go.Figure:
    """Welch power spectra of the signals of one or more time-data sets.

    Parameters
    ----------
    data : TimeData, data item or (label, colour, TimeData), or a list of them
    nperseg : int
        Welch segment length.

    Returns
    -------
    plotly.graph_objects.Figure
        One subplot per signal, the sets overlaid.

    Examples
    --------
    >>> import figures
    >>> from engines.lti import tf_q
    >>> from engines.simulate import open_loop, prbs
    >>> d = open_loop(tf_q([0, 0.5, 0.2], [1, -1.2, 0.5]), prbs(300, seed=1), noise=0.05, seed=2)
    >>> fig = figures.spectra([("a", None, d), ("b", None, d)], nperseg=64)
    >>> from engines import evaluate
    >>> w, P = evaluate.signal_spectra(d, nperseg=64)["u"]
    >>> [t.name for t in fig.data], np.allclose(fig.data[0].y, P[:, 0])      # u and y of each set
    (['a', 'a', 'b', 'b'], True)
    """
    return data_views.spectra(_data_curves(data), nperseg=nperseg)


def freqid_fit(models: Curves, data: Any, title: str = "FREQID fit: models and frequency data") -> go.Figure:
    """FREQID's fit window: each model against the measured frequency response (per element for
    multivariable data); board items use their evaluation range.

    Parameters
    ----------
    models : Estimate, LTI, board item or (label, colour, object), or a list of them
    data : FreqData or frequency item, or a list of them
    title : str

    Returns
    -------
    plotly.graph_objects.Figure
        :func:`bode` with ``data``: the data as markers, the models as lines.

    Examples
    --------
    >>> import figures
    >>> from engines.data import FreqData
    >>> from engines.lti import tf_q
    >>> G = tf_q([0, 0.5, 0.2], [1, -1.2, 0.5])
    >>> w = np.linspace(0.05, 3.0, 30)
    >>> fd = FreqData(w, G(np.exp(1j * w)), Ts=1.0, name="measured")
    >>> fig = figures.freqid_fit(("G", None, G), fd)
    >>> [t.name for t in fig.data]
    ['measured', 'measured', 'G', 'G']
    >>> np.allclose(fig.data[0].y, np.abs(fd.H3[0, 0]))
    True
    """
    return bode(models, data=data, title=title)


def scan(result: Any, title: str | None = None) -> go.Figure:
    """The order scan's criterion vs number of parameters (SITB ``arxstruc`` / ``selstruc``) of an
    ``engines.estimate.select.Scan`` (or its ``plot_data()``).

    Parameters
    ----------
    result : Scan or dict
        A scan or its ``plot_data()``.
    title : str, optional

    Returns
    -------
    plotly.graph_objects.Figure
        The candidates, the best per number of parameters and the chosen structure.

    Examples
    --------
    >>> import figures
    >>> from engines.estimate.select import scan
    >>> from engines.lti import tf_q
    >>> from engines.simulate import open_loop, prbs
    >>> d = open_loop(tf_q([0, 0.5, 0.2], [1, -1.2, 0.5]), prbs(300, seed=1), noise=0.05, seed=2)
    >>> fig = figures.scan(scan(d, "arx", na=[1, 2], nb=[1, 2], nk=[1]))
    >>> [t.name for t in fig.data]
    ['candidates', 'best per number of parameters', 'chosen: row 3 (na=2 nb=2 nk=1)']
    >>> len(fig.data[0].x)                  # 2 x 2 candidates
    4
    """
    pd = result.plot_data() if hasattr(result, "plot_data") else result
    return selection.scan(pd, title=title)


def coefficients(estimate: Any, n_sigma: float = 2.0) -> go.Figure:
    """ORTTOOL's coefficients α_k of an orthonormal-basis estimate with their ±``n_sigma`` bars.

    Parameters
    ----------
    estimate : Estimate or model item
        An estimate of ``engines.orttool.fit``.
    n_sigma : float
        Half length of the error bars in standard deviations.

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> from engines import orttool
    >>> from engines.lti import tf_q
    >>> from engines.simulate import open_loop, prbs
    >>> d = open_loop(tf_q([0, 0.5, 0.2], [1, -1.2, 0.5]), prbs(300, seed=1), noise=0.05, seed=2)
    >>> est = orttool.fit(d, poles=[0.7], n=4)
    >>> bars = figures.coefficients(est, n_sigma=3).data[0]
    >>> np.allclose(bars.y, est.parameters), np.allclose(bars.error_y.array, 3 * est.std)
    (True, True)
    """
    est = _estimate_of(estimate)
    if est is None:
        raise DataError(f"estimate must be an engines Estimate (of orttool.fit) or a model item holding one, "
                        f"got {type(estimate).__name__}")
    return orttool.coefficients(est, n_sigma=n_sigma)


def hankel(model_or_hsv: Any, order: int | None = None) -> go.Figure:
    """Hankel singular values of a model (``engines.reduce.hankel_singular_values``), or given
    directly, with the chosen reduction ``order`` marked.

    Parameters
    ----------
    model_or_hsv : LTI, Estimate, model item or array_like
        A model (its singular values are computed) or the singular values themselves.
    order : int, optional
        The reduction order, marked by a line.

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> from engines import orttool
    >>> from engines.lti import tf_q
    >>> from engines.reduce import hankel_singular_values
    >>> from engines.simulate import open_loop, prbs
    >>> d = open_loop(tf_q([0, 0.5, 0.2], [1, -1.2, 0.5]), prbs(300, seed=1), noise=0.05, seed=2)
    >>> est = orttool.fit(d, poles=[0.7], n=4)
    >>> fig = figures.hankel(est, order=2)
    >>> np.allclose(fig.data[0].y, hankel_singular_values(est.model)), fig.layout.annotations[0].text
    (True, 'order 2')
    """
    obj = getattr(model_or_hsv, "model", model_or_hsv)
    if hasattr(obj, "dt") or hasattr(obj, "A"):
        from engines.reduce import hankel_singular_values

        hsv = hankel_singular_values(obj)
    else:
        hsv = np.asarray(model_or_hsv, float)
    return orttool.hankel(hsv, order=order)


def view(key: str, models: Curves = (), controller: Any = None, data: Any = None, data_sets: Any = (),
         frequency_data: Any = (), bands: bool = False) -> go.Figure:
    """The desk's evaluation view ``key`` (:data:`EVALUATION_VIEWS`), as the evaluation panel draws it.

    Parameters
    ----------
    key : str
        One of :data:`EVALUATION_VIEWS`.
    models : the models to overlay (see the module's docstring)
    controller : LTI, RST or controller item, optional
        The loop's controller (the closed-loop views need one).
    data : TimeData or data item, optional
        The data of the i/o simulation, correlation test, residual test and compare.
    data_sets : TimeData / data items, optional
        The data views' sets (default: ``data``).
    frequency_data : FreqData / frequency items, optional
        Measured frequency responses drawn in the Bode view.
    bands : bool
        Confidence bands in the Bode view and pole ellipses in the pole-zero view.

    Examples
    --------
    >>> import figures
    >>> from boards import Session
    >>> s = Session.demo()
    >>> m = s.identify_closid("two_stage", structure={"structure": "ARX", "na": 2, "nb": 2, "nk": 1})
    >>> figs = {k: figures.view(k, m, s.find(s.slots["current_controller"]), s.find(s.slots["working_data"]))
    ...         for k in figures.EVALUATION_VIEWS}
    >>> sorted(figs) == sorted(figures.EVALUATION_VIEWS)
    True
    """
    if key not in EVALUATION_VIEWS:
        raise DataError(f"key must be one of {', '.join(EVALUATION_VIEWS)}, got {key!r}")

    def need_data(what: str) -> Any:
        if data is None:
            raise DataError(f"data: the {what} needs a data set (choose one in the data field at the top)")
        return data

    if key == "cl_transfers":
        return closed_loop_transfers(models, controller)
    if key == "cl_poles":
        return closed_loop_poles(models, controller)
    if key == "steps":
        return step_responses(models, controller)
    if key == "io_sim":
        return io_simulation(models, controller, need_data("i/o simulation"))
    if key == "corr":
        return correlation_test(models, controller, need_data("correlation test"))
    if key == "bode":
        return bode(models, data=frequency_data, bands=bands)
    if key == "pz":
        return pole_zero(models, ellipses=bands)
    if key == "resid":
        return residual_test(models, need_data("residual test"))
    if key == "compare":
        return compare(models, need_data("compare view"))
    sets = data_sets if _seq(data_sets) else data
    if sets is None:
        raise DataError("data_sets: the data views need a data set (select one on the data board)")
    return time_series(sets) if key == "time" else spectra(sets)
