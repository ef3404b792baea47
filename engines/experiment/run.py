"""Run a designed experiment on a simulated plant: the excitation through the loop simulator."""
from __future__ import annotations

from typing import Any

import control
import numpy as np
from scipy import signal

from ..checks import MAX_SAMPLES, as_float, as_int, as_real_array
from ..data import DataError, TimeData
from ..lti import check_lti, tf_q
from ..poly import is_stable_poly
from ..scenarios import R_ROOT_BOUND
from ..robust import RST
from .. import simulate as _sim
from ..types import ArrayLike, LTIModel, Seed

__all__ = ["run"]


def _as_plant(plant: Any, Ts: float | None) -> LTIModel:
    if isinstance(plant, control.LTI):
        check_lti("plant", plant, discrete=True)   # MIMO too: see _run_mimo
        return plant
    if isinstance(plant, (tuple, list)) and len(plant) == 2:
        return tf_q(plant[0], plant[1], 1.0 if Ts is None else Ts)
    raise DataError("plant must be a discrete python-control model (SISO, or p x m with an LTI controller) or a "
                    f"(b, a) pair of ascending q^-1 arrays, got {type(plant).__name__}")


def _noise_args(noise: Any, Ts: float) -> tuple[float, LTIModel | None]:
    if isinstance(noise, (int, float, np.integer, np.floating)) and not isinstance(noise, bool):
        return as_float("noise", noise, 0.0), None
    if isinstance(noise, (tuple, list)) and len(noise) == 2:
        s = as_float("noise[0] (standard deviation of e)", noise[0], 0.0)
        H = noise[1]
        if isinstance(H, (tuple, list)) and len(H) == 2:
            H = tf_q(H[0], H[1], Ts)
        if not isinstance(H, control.LTI):
            raise DataError("noise[1] must be the noise model H: a SISO discrete LTI or (c, d) q^-1 arrays")
        check_lti("noise[1] (noise model H)", H, Ts=Ts, discrete=True, siso=True)
        return s, H
    raise DataError("noise must be the standard deviation of white e or (std, H) with a stable noise model H, "
                    f"got {type(noise).__name__}")


def _signal(name: str, x: Any, N: int) -> np.ndarray:
    v = as_real_array(name, x, ndim=1, min_len=1)
    if not np.all(np.isfinite(v)):
        raise DataError(f"{name} must be finite")
    return np.resize(v, N)  # one period repeated (or a longer record cut) to N samples


def _channels(name: str, x: Any, N: int, width: int) -> np.ndarray:
    """(N, width): one period (P, width) repeated (or a longer record cut) to N samples."""
    v = as_real_array(name, x, ndim=2, min_len=1)
    if v.shape[1] != width:
        raise DataError(f"{name} must have shape (samples, {width}): one column per channel, got {v.shape}")
    return v[np.arange(N) % v.shape[0]]


def _run_mimo(G: LTIModel, std: float, H: LTIModel | None, controller: Any, excitation: Any, N: int,
              rng: np.random.Generator, name: str) -> TimeData:
    """A p x m plant: open loop (u = the excitation) or an m x p LTI controller, r1 (N, m) and r2 (N, p)."""
    p, m = G.noutputs, G.ninputs
    e = rng.standard_normal((N, p)) * std
    if controller is None:
        if isinstance(excitation, dict):
            raise DataError("open loop: give the input signal as the excitation (not r1/r2)")
        u = _channels("excitation", excitation, N, m)
        d = _sim.open_loop(G, u, noise=e, noise_model=H, name=name)
        return TimeData(d.u, d.y, r1=d.u, Ts=d.Ts, name=name)
    if isinstance(controller, RST) or not isinstance(controller, control.LTI):
        raise DataError(f"a {p}x{m} plant needs an {m}x{p} LTI controller (or None: open loop), got "
                        f"{type(controller).__name__}")
    check_lti("controller", controller, Ts=float(G.dt), discrete=True)
    if isinstance(excitation, dict):
        bad = set(excitation) - {"r1", "r2"}
        if bad or not any(v is not None for v in excitation.values()):
            raise DataError(f"excitation dict keys must be 'r1' and/or 'r2', got {sorted(map(str, excitation))}")
        r1 = None if excitation.get("r1") is None else _channels("excitation['r1']", excitation["r1"], N, m)
        r2 = None if excitation.get("r2") is None else _channels("excitation['r2']", excitation["r2"], N, p)
    else:
        r1, r2 = _channels("excitation", excitation, N, m), None
    return _sim.closed_loop(G, controller, r1=r1, r2=r2, noise=e, noise_model=H, name=name)


def run(plant: LTIModel | tuple[ArrayLike, ArrayLike], noise: float | tuple[float, Any],
        controller: RST | LTIModel | None, excitation: ArrayLike | dict[str, ArrayLike], N: int,
        seed: Seed = 0, Ts: float | None = None, name: str | None = None) -> TimeData:
    """Simulate the experiment: ``y = G u + H e``, ``u = r1 + C (r2 - y)`` (or open loop).

    Parameters
    ----------
    plant : control.LTI or (b, a)
        True plant (discrete SISO; ``(b, a)`` ascending q^-1 with sampling period ``Ts``). A
        p x m plant (e.g. :func:`engines.scenarios.mimo_plant`) runs in open loop or with an
        m x p LTI controller; its excitation has one column per channel.
    noise : float or (float, H)
        Standard deviation of the white ``e``, optionally with a stable noise model ``H`` (SISO;
        for a p x m plant, independent ``e`` on every output, each through ``H``).
    controller : None, RST or control.LTI
        None: open loop, ``u`` = the excitation (recorded as ``r1`` too). LTI: ``C`` in the loop,
        the excitation is ``r1`` (or a dict ``{"r1": ..., "r2": ...}``). RST: Holmberg's
        reference ``r`` with ``r1 = (T/R) r`` recorded (``r2 = (T/S) r`` if R is unstable).
    excitation : array_like or dict
        One period (repeated to ``N`` samples) or the whole record; ``(samples, m)`` for r1 / u
        and ``(samples, p)`` for r2 of a p x m plant.
    N : int
    seed : None, int or numpy.random.Generator
        Seed of the noise.
    Ts : float, optional
        Sampling period for a ``(b, a)`` plant (default 1; an LTI plant's own otherwise).
    name : str, optional

    Returns
    -------
    TimeData

    Examples
    --------
    >>> from engines.experiment import prbs
    >>> d = run(tf_q([0, 0.5], [1, -0.8]), 0.1, tf_q([0.5], [1.0]), prbs(n_bits=6), 200, seed=1)
    >>> d.N, d.r1.shape, d.r2 is None
    (200, (200,), True)
    >>> from engines.scenarios import mimo_controller, mimo_plant
    >>> d = run(mimo_plant(), 0.01, mimo_controller(), np.sign(np.random.default_rng(0).standard_normal((64, 2))), 300)
    >>> d.u.shape, d.y.shape, d.r1.shape
    ((300, 2), (300, 2), (300, 2))
    """
    N = as_int("N", N, 2, MAX_SAMPLES)
    if Ts is not None:
        Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    G = _as_plant(plant, Ts)
    Ts_ = 1.0 if G.dt is True else float(G.dt)
    std, H = _noise_args(noise, Ts_)
    if name is None:
        name = f"experiment seed {seed}" if isinstance(seed, (int, np.integer)) else "experiment"
    rng = _sim.as_rng(seed)
    if G.ninputs != 1 or G.noutputs != 1:
        return _run_mimo(G, std, H, controller, excitation, N, rng, name)
    e = rng.standard_normal(N) * std
    if controller is None:
        if isinstance(excitation, dict):
            raise DataError("open loop: give the input signal as the excitation (not r1/r2)")
        u = _signal("excitation", excitation, N)
        d = _sim.open_loop(G, u, noise=e, noise_model=H, name=name)
        return TimeData(d.u, d.y, r1=d.u, Ts=Ts_, name=name)
    if isinstance(controller, RST):
        if isinstance(excitation, dict):
            raise DataError("with an RST controller the excitation is Holmberg's reference r (one array)")
        r = _signal("excitation", excitation, N)
        C = controller.to_lti(Ts_)
        # R may have roots ON the unit circle (an integrator), as in engines.scenarios
        if np.all(np.abs(np.roots(controller.R)) <= R_ROOT_BOUND) if controller.R.size > 1 else True:
            return _sim.closed_loop(G, C, r1=signal.lfilter(controller.T, controller.R, r), noise=e,
                                    noise_model=H, name=name)
        if controller.S.size > 0 and controller.S[0] != 0 and is_stable_poly(controller.S):
            return _sim.closed_loop(G, C, r2=signal.lfilter(controller.T, controller.S, r), noise=e,
                                    noise_model=H, name=name)
        raise DataError("the RST controller has R and S both unstable: r cannot be expressed as r1 or r2")
    if not isinstance(controller, control.LTI):
        raise DataError(f"controller must be None, an RST or a discrete SISO LTI, got {type(controller).__name__}")
    check_lti("controller", controller, Ts=Ts_, discrete=True, siso=True)
    if isinstance(excitation, dict):
        bad = set(excitation) - {"r1", "r2"}
        if bad or not any(v is not None for v in excitation.values()):
            raise DataError(f"excitation dict keys must be 'r1' and/or 'r2', got {sorted(map(str, excitation))}")
        r1 = None if excitation.get("r1") is None else _signal("excitation['r1']", excitation["r1"], N)
        r2 = None if excitation.get("r2") is None else _signal("excitation['r2']", excitation["r2"], N)
    else:
        r1, r2 = _signal("excitation", excitation, N), None
    return _sim.closed_loop(G, controller, r1=r1, r2=r2, noise=e, noise_model=H, name=name)
