"""Timings of the user scenarios of ``tests/test_scenarios_user.py`` (and of the exploration behind it).

Printed per scenario: best-of-3 wall time and the quality figure that matters for it. The FREQID
two-mode continuous-time fit (2 % relative noise, 200 points, 4 poles, absolute error) is shown next
to scikit-rf's VectorFitting with the same number of poles (ratio VF / fit_ls, RMS error of each).

Run: ``python -m bench.scenarios_user``
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
import control  # noqa: E402

from bench.timing import best_of  # noqa: E402
from engines import closid, freqid, orttool, robust, simulate  # noqa: E402
from engines.data import FreqData  # noqa: E402
from engines.estimate.structures import ARMAX, BJ, OE, ARX  # noqa: E402
from engines.scenarios import maglev_experiment  # noqa: E402


def _two_mode(noise=0.02, K=200, seed=0):
    G = control.tf([100.0], [1, 0.4, 100.0]) * control.tf([400.0], [1, 8, 400])
    w = np.logspace(-1, 2, K)
    rng = np.random.default_rng(seed)
    H = np.squeeze(G(1j * w)) * (1 + noise * (rng.standard_normal(K) + 1j * rng.standard_normal(K)))
    return w, H


def _rms(P, H):
    return float(np.sqrt(np.mean(np.abs(P - H) ** 2)))


def main():
    rows = []
    # FREQID: continuous two-mode fit against VectorFitting
    w, H = _two_mode()
    data = FreqData(w, H)
    t, est = best_of(lambda: freqid.fit_ls(data, 4, 0, weight="none"), 3)
    P = np.squeeze(est.model(1j * w))
    rows.append(("fit_ls CT two-mode 2% (4,0) none", t, f"RMS {_rms(P, H):.4f}, fit {est.fit:.2f} %"))
    t2, est2 = best_of(lambda: freqid.fit_ls(data, 4, 4, weight="none"), 3)
    P2 = np.squeeze(est2.model(1j * w))
    rows.append(("fit_ls CT two-mode 2% (4,4) none", t2, f"RMS {_rms(P2, H):.4f}"))
    try:
        import skrf  # noqa: F401
        from bench.freqid import _vf
        rms_vf, t_vf, spacing, _ = _vf(skrf, w / (2 * np.pi), H, 0, 2)
        rows.append((f"skrf VectorFitting 2 pairs ({spacing})", t_vf,
                     f"RMS {rms_vf:.4f}; time VF / fit_ls(4,4) = {t_vf / t2:.1f}"))
    except Exception as exc:  # pragma: no cover - peer missing
        rows.append(("skrf VectorFitting", float("nan"), f"not run: {exc}"))
    t, est = best_of(lambda: freqid.fit_max(FreqData(w, H), 4, 0), 3)
    rows.append(("fit_max CT two-mode 2% (4,0), 200 pts", t, f"max err {est.loss:.4f}"))
    # estimators on N = 1e5
    G = control.tf([0, 0.3, 0.2], [1, -1.2, 0.5], 1.0)
    u = simulate.prbs(100_000, seed=1)
    d = simulate.open_loop(G, u, noise=0.3, noise_model=control.tf([1, 0.5], [1, -0.8], 1.0), seed=2)
    for name, s in (("ARMAX(2,2,1,1)", ARMAX(2, 2, 1, 1)), ("OE(2,2,1)", OE(2, 2, 1)),
                    ("BJ(2,1,1,2,1)", BJ(2, 1, 1, 2, 1))):
        t, e = best_of(lambda: s.fit(d), 3)
        rows.append((f"{name} N=1e5" + (" (H not ARMAX)" if name[0] == "A" else ""), t, f"b = {np.round(e.parameters[:2] if name[0] != 'A' else e.parameters[2:4], 4)}"))
    # CLOSID on maglev
    data, info = maglev_experiment(seed=1)
    C = info["controller"].to_lti(data.Ts)
    for name, f in (("dual_youla ARX(3,3,1)", lambda: closid.dual_youla(data, C, ARX(3, 3, 1))),
                    ("coprime OE(3,3,1)", lambda: closid.coprime(data, C, OE(3, 3, 1))),
                    ("tailor_made (2,2)", lambda: closid.tailor_made(data, C, 2, 2))):
        t, e = best_of(f, 3)
        rows.append((f"maglev {name}", t, f"max |pole| {np.abs(e.model.poles()).max():.3f} (truth 1.153)"))
    # ORTTOOL iterate on a resonant system
    Gr = control.tf([0, 0.05, 0.04], [1, -1.7, 0.9], 1.0) * control.tf([0, 0.3], [1, -0.7], 1.0)
    dr = simulate.open_loop(Gr, simulate.prbs(2000, seed=1), noise=0.01, seed=2)
    t, it = best_of(lambda: orttool.iterate(dr, [0.8], 12, 4, 3), 3)
    rows.append(("orttool.iterate 4 x (12 fns -> 3)", t, f"fit {it[-1].fit:.2f} %"))
    # robust: steps 2-7 on maglev
    K = info["controller"]

    def steps():
        F = robust.data_filter(data, K, "armax", 2)
        ls = robust.filtered_ls(data, K, F, "maglev")
        return robust.design(ls.theta, robust.ellipsoid(ls, 0.99), robust.DRegion(0.05, 0.7), Rfix=[1, -1])
    t, des = best_of(steps, 3)
    rows.append(("robust steps 2-7 maglev", t, f"margin {des.margin:.3f}"))
    print(f"{'scenario':44s} {'time [s]':>9s}  result")
    for name, t, res in rows:
        print(f"{name:44s} {t:9.3f}  {res}")


if __name__ == "__main__":
    main()
