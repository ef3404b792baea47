"""The demo session shipped in ``assets/demo.idb`` (rebuilt by ``assets/make_demo.py``).

Contents (all deterministic: fixed seeds, fixed ids, fixed timestamps):

* **maglev experiment** — the simulated magnetic-suspension closed-loop experiment of [HVB]
  (``engines.scenarios.maglev_experiment(seed=1)``, ALGORITHMS §5.8–5.11): plant
  ``gamma (q^-1 + q^-2) / (1 - beta q^-1 + q^-2)`` with ``(beta, gamma) = (2.0203, 0.9217)`` and an
  unmodelled lag, controller ``R = 1 - 0.11 q^-1``, ``S = 0.1344 - 0.091 q^-1``, ``T = 0.0499``,
  square-wave reference of amplitude 1.5, ``Ts = 5 ms``, coloured noise;
* **maglev C0** — that controller;
* **PI loop** — a stable 2nd-order plant under PI control, excited by a random binary r1 and a
  slower random binary set-point r2, ``N = 2000``; **PI controller**;
* **flexible FRF** — a lightly damped 4th-order flexible system (two modes) measured in
  frequency: 300 log-spaced points with 3 % complex noise (continuous time);
* **MIMO loop** — ``engines.scenarios.mimo_experiment(seed=4)``: a 2 x 2 plant with one
  unstable pole under a diagonal PI controller, coloured noise, r1 and r2 on both channels,
  ``N = 4000`` (issue 15); **MIMO PI controller** — that controller.
* **wafer stepper 3x3** — a 3 x 3 frequency response at wafer-stepper scale
  (``engines.scenarios.wafer_stepper_frf``: eight lightly damped modes from 3 Hz to 1.15 kHz shared
  by all channels, 300 log-spaced points from 1 Hz to 2 kHz, 1 % noise), for FREQID's MIMO fit.
"""
from __future__ import annotations

import random
from typing import Any

import numpy as np
from scipy import signal

from engines.data import FreqData, TimeData
from engines.lti import loop_ss, lsim, tf_q

from .items import ControllerItem, DataItem, FrequencyItem
from .session import Session
from engines.types import LTIModel

__all__ = ["build_demo", "pi_loop", "flexible_frf", "MAGLEV"]

#: true maglev parameters and the initial controller of [HVB] §6.1 (ALGORITHMS §5.9)
MAGLEV: dict[str, Any] = {"beta": 2.0203, "gamma": 0.9217, "R": [1.0, -0.11], "S": [0.1344, -0.091], "T": [0.0499],
          "Ts": 0.005, "N": 1000, "period": 200, "amplitude": 1.5}
CREATED = "2026-12-01T00:00:00+00:00"


def pi_loop(seed: int = 2, N: int = 2000, Ts: float = 0.01) -> tuple[TimeData, LTIModel, LTIModel]:
    """Stable 2nd-order plant under PI control with random-binary r1 and r2 excitation."""
    rng = np.random.default_rng(seed)
    plant = tf_q([0.0, 0.1, 0.05], [1.0, -1.3, 0.45], Ts)
    C = tf_q([0.8, -0.6], [1.0, -1.0], Ts)  # PI: (0.8 - 0.6 q^-1) / (1 - q^-1)
    r1 = 0.5 * np.sign(rng.standard_normal(N))
    r2 = np.repeat(np.sign(rng.standard_normal(N // 20 + 1)), 20)[:N]  # slower set-point changes
    v = signal.lfilter([1.0], [1.0, -0.8], 0.02 * rng.standard_normal(N))
    Y = lsim(loop_ss(plant, C, with_noise=True), np.column_stack([r2, r1, v]))
    return TimeData(Y[:, 1], Y[:, 0], r1=r1, r2=r2, Ts=Ts, name="PI loop"), plant, C


def flexible_frf(seed: int = 3, K: int = 300, noise: float = 0.03) -> FreqData:
    """Noisy measured FRF of a lightly damped two-mode (4th-order) flexible system."""
    rng = np.random.default_rng(seed)
    w = np.logspace(np.log10(2 * np.pi * 0.5), np.log10(2 * np.pi * 100), K)
    s = 1j * w
    w1, z1, w2, z2 = 2 * np.pi * 5, 0.02, 2 * np.pi * 23, 0.015
    G = w1 ** 2 / (s ** 2 + 2 * z1 * w1 * s + w1 ** 2) - 0.5 * w2 ** 2 / (s ** 2 + 2 * z2 * w2 * s + w2 ** 2)
    e = (rng.standard_normal(K) + 1j * rng.standard_normal(K)) / np.sqrt(2)
    return FreqData(w, G * (1 + noise * e), name="flexible FRF")


def _add_mimo(s, nid, common):
    """The 2 x 2 closed-loop experiment and its controller (issue 15)."""
    from engines.scenarios import mimo_experiment

    data, info = mimo_experiment(seed=4)
    s.add(DataItem(data.replace(name="MIMO loop"), id=nid(), color="#8c564b", **common,
                   origin="simulated by engines.scenarios.mimo_experiment(seed=4)",
                   description="2 x 2 plant (poles 1.2 and 0.6) under a diagonal PI controller; random binary "
                               "r1 on both inputs and r2 on both set-points; coloured noise."))
    s.add(ControllerItem(info["controller"], name="MIMO PI controller", id=nid(), color="#bcbd22", **common,
                         origin="controller of the MIMO loop",
                         description="diag((0.7 - 0.5 q^-1)/(1 - q^-1), (0.5 - 0.3 q^-1)/(1 - q^-1)), Ts = 0.05 s"))


def build_demo() -> Session:
    """Build the demo session (deterministic)."""
    ids = random.Random(20261201)
    nid = lambda: f"{ids.getrandbits(48):012x}"  # noqa: E731
    common: dict[str, Any] = dict(created=CREATED)
    s = Session()
    from engines.robust import RST
    from engines.scenarios import maglev_experiment

    mdata, info = maglev_experiment(seed=1)
    mdata = mdata.replace(name="maglev experiment")
    morigin = "simulated by engines.scenarios.maglev_experiment(seed=1)"
    mscenario = {"function": "maglev_experiment", "settings": info["settings"]}
    p = MAGLEV
    mc = RST(np.asarray(p["R"], float), np.asarray(p["S"], float), np.asarray(p["T"], float))
    pdata, _, pC = pi_loop()
    fdata = flexible_frf()
    from engines.scenarios import wafer_stepper_frf

    wdata = wafer_stepper_frf(seed=0)
    with s.transaction("build demo"):
        s.add(DataItem(mdata, id=nid(), color="#1f77b4", origin=morigin, scenario=mscenario, **common,
                       description="Magnetic suspension under the initial PD-like RST controller; square-wave "
                                   "reference ±1.5 (1e-4 m), Ts = 5 ms, 5 s."))
        s.add(DataItem(pdata, id=nid(), color="#17becf", **common,
                       origin="simulated: plant (0.1 q^-1 + 0.05 q^-2)/(1 - 1.3 q^-1 + 0.45 q^-2), PI controller, seed 2",
                       description="Stable 2nd-order plant under PI control; random binary r1 and r2."))
        s.add(FrequencyItem(fdata, id=nid(), color="#2ca02c", **common,
                            origin="simulated: two lightly damped modes (5 Hz, 23 Hz), 3 % noise, seed 3",
                            description="Measured frequency response of a flexible servo system (4th order)."))
        s.add(ControllerItem(mc, Ts=p["Ts"], name="maglev C0", id=nid(), color="#d62728", **common,
                             origin="initial controller of Holmberg et al. §6.1",
                             description="R = 1 - 0.11 q^-1, S = 0.1344 - 0.091 q^-1, T = 0.0499"))
        s.add(ControllerItem(pC, name="PI controller", id=nid(), color="#e377c2", **common,
                             origin="PI controller of the PI loop", description="C = (0.8 - 0.6 q^-1)/(1 - q^-1)"))
        _add_mimo(s, nid, common)
        # added last: the ids of the items above stay as they were
        s.add(FrequencyItem(wdata, id=nid(), color="#8c564b", **common,
                            origin="simulated by engines.scenarios.wafer_stepper_frf(seed=0)",
                            description="3x3 frequency response of a wafer-stepper stage: eight lightly damped "
                                        "modes shared by all channels, 1 % noise (FREQID MIMO: fit with "
                                        "na = 16 poles)."))
    s.log = [f"{CREATED}  demo session built by assets/make_demo.py",
             f"{CREATED}  working data: maglev experiment; current controller: maglev C0"]
    s.version = 0
    s.start_journal()  # the demo's items are the base of every script made from it
    return s
