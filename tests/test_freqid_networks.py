"""fit_ls on the four public measured networks of shared/data/networks (issue 27 item 7): an
attenuator, a step attenuator, a PCB stripline, a cable; read with scikit-rf (a test dependency).
Copies are in tests/data/networks (the stripline's first 1,000 points), so the test runs on any
clone; bench/freqid.py fits the whole files.

Each bound is the relative RMS error ``||G - P|| / ||G||`` measured when the case was added
(``weight="none"``, ``stable="enforce"``, as bench/freqid.py), times 1.5; a fit of a few poles
fewer, a misplaced pole pair or a broken relocation is several times above it (the orders
below are where the error stops falling fast: 4 poles give 0.030 / 0.013 / - / 0.025, the
stripline at 12 poles 0.58).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import skrf

from engines.data import FreqData
from engines.freqid.ls import fit_ls
from engines.lti import freqresp

# (file, element (i, j), frequency points used, poles, relative RMS measured)
CASES = [
    ("Mini-circuits_VAT-10+.s2p", (1, 0), slice(None), 8, 0.02801),    # 10 dB attenuator
    ("attenuator-0643_RI.s2p", (1, 0), slice(None), 8, 0.0006864),     # 6 dB attenuator
    # the 119 mm stripline is ~60 wavelengths long at 70 GHz (VectorFitting takes 59 poles and a
    # minute); its first 1,000 points (10 MHz - 10 GHz) at 20 poles keep the test fast
    ("pcb_stripline_119mm_first1000.s2p", (1, 0), slice(0, 1000), 20, 0.009978),
    ("sucoflex290mm.s1p", (0, 0), slice(None), 8, 0.004994),           # cable, reflection
]


@pytest.mark.parametrize("name, ij, band, n, measured", CASES, ids=[c[0].split(".")[0] for c in CASES])
def test_fit_ls_on_measured_network(name, ij, band, n, measured):
    folder = Path(__file__).resolve().parent / "data" / "networks"
    net = skrf.Network(str(folder / name))
    f = net.f[band]
    G = net.s[band, ij[0], ij[1]]
    w = 2 * np.pi * f
    est = fit_ls(FreqData(w, G), n, n, weight="none", stable="enforce")
    P = freqresp(est.model, w)[0, 0]
    rel = float(np.linalg.norm(P - G) / np.linalg.norm(G))
    assert est.details["stability"]["stable"]
    assert rel <= 1.5 * measured, f"relative RMS {rel:.4g} above 1.5 x {measured:.4g}"


def test_fit_ls_on_the_190ghz_transmitter_stops_a_drift_away_from_the_best():
    """The 190 GHz transmitter's S21 of bench/networks_extra (scikit-rf's VectorFitting example,
    801 points) at VectorFitting's 15 poles (issue 27 item 7: 2.2 times its time): the relocation
    of the winning start drifted 70 steps at 1.11-1.13 times its best J (114 relocations in
    all, the same fit as after 43). Bound on the relative RMS: measured 0.004898, times 1.5."""
    path = Path(__file__).resolve().parents[1] / "bench" / "networks_extra" / "190ghz_tx_measured_S21.s1p"
    net = skrf.Network(str(path))
    w, G = 2 * np.pi * net.f, net.s[:, 0, 0]
    est = fit_ls(FreqData(w, G), 15, 15, weight="none", stable="enforce")
    rel = float(np.linalg.norm(freqresp(est.model, w)[0, 0] - G) / np.linalg.norm(G))
    assert est.details["stability"]["stable"]
    assert rel <= 1.5 * 0.004898, f"relative RMS {rel:.4g}"
    assert len(est.details["history"]) <= 60   # relocations (114 before the drift rule)
