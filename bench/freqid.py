"""Side-by-side benchmark: engines.freqid.fit_ls against scikit-rf's VectorFitting.

Continuous-time rational fits with the same number of poles, absolute (unweighted) error for both
(VectorFitting minimises the absolute error; fit_ls is called with ``weight="none"``), both models
biproper (VectorFitting's constant term; ``nb = na`` here). Three cases, one run:

1. a synthetic resonant response (4 lightly damped pairs + 2 real poles, 1,000 points, 4 decades);
2. a response that scikit-rf ships: ``ring slot.s2p`` S21 and S11 (201 points, 75–110 GHz),
   6 poles (2 real + 2 complex pairs), as in PEERS.md;
3. a SISO fit of 10,000 points, order 20 (10 resonant pairs over 3 decades).

Printed per case: best-of-5 wall time of each, the time ratio VF / fit_ls, the RMS error of each
(RMS over frequencies of |G - P|) and whether the fitted model is stable. fit_ls is shown plain
(its unconstrained least-squares optimum) and with ``stable="reflect"`` (VectorFitting enforces
stable poles by flipping them, so this is the like-for-like comparison).

Run: ``python -m bench.freqid``
"""
from __future__ import annotations

import os

# single-threaded BLAS for both contenders (set before numpy loads): on a shared 2-core machine
# multi-threaded BLAS calls stall under contention and make timings meaningless
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import warnings  # noqa: E402

import numpy as np  # noqa: E402

from engines.data import FreqData  # noqa: E402
from engines.freqid import fit_ls  # noqa: E402
from bench.timing import best_of  # noqa: E402




def _rms(P, H):
    return float(np.sqrt(np.mean(np.abs(P - H) ** 2)))


def _vf(skrf, f, H, n_real, n_cmplx):
    """VectorFitting on a one-port network; best of 'lin' and 'log' initial pole spacing."""
    from skrf.vectorFitting import VectorFitting

    net = skrf.Network(frequency=skrf.Frequency.from_f(f, unit="hz"), s=H.reshape(-1, 1, 1))
    results = []
    for spacing in ("lin", "log"):
        def run():
            vf = VectorFitting(net)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                vf.vector_fit(n_poles_real=n_real, n_poles_cmplx=n_cmplx, init_pole_spacing=spacing)
            return vf
        t, vf = best_of(run, 5)
        P = vf.get_model_response(0, 0, f)
        stable = bool(np.all(vf.poles.real < 0))
        results.append((_rms(P, H), t, spacing, stable))
    return min(results)


def _ours(w, H, n, stable=None):
    data = FreqData(w, H)
    t, est = best_of(lambda: fit_ls(data, n, n, weight="none", stable=stable), 5)
    P = np.asarray(est.model(1j * w))
    return _rms(P, H), t, est.details["stability"]["stable"]


def _case(name, skrf, f, H, n_real, n_cmplx):
    w = 2 * np.pi * f
    n = n_real + 2 * n_cmplx
    rv, tv, spacing, sv = _vf(skrf, f, H, n_real, n_cmplx)
    r0, t0, s0 = _ours(w, H, n)
    r1, t1, s1 = _ours(w, H, n, stable="reflect")
    print(f"\n{name}  (K = {f.size}, {n} poles)")
    print(f"  {'method':<28}{'time [ms]':>11}{'VF/ours':>9}{'RMS error':>12}{'RMS / VF':>10}  stable")
    print(f"  {'VectorFitting (' + spacing + ')':<28}{1e3 * tv:>11.1f}{1.0:>9.2f}{rv:>12.3g}{1.0:>10.2f}  {sv}")
    print(f"  {'fit_ls':<28}{1e3 * t0:>11.1f}{tv / t0:>9.2f}{r0:>12.3g}{r0 / rv:>10.3f}  {s0}")
    print(f"  {'fit_ls stable=reflect':<28}{1e3 * t1:>11.1f}{tv / t1:>9.2f}{r1:>12.3g}{r1 / rv:>10.3f}  {s1}")


def _resonant(f, pairs, reals, zeta, gain=1.0):
    """Sum of second-order resonances and first-order terms (partial fractions, biproper)."""
    s = 2j * np.pi * f
    H = np.full(f.shape, 0.05 * gain, complex)
    for k, wn in enumerate(pairs):
        H += gain * (1 + 0.3 * k) * wn ** 2 / (s ** 2 + 2 * zeta * wn * s + wn ** 2)
    for k, p in enumerate(reals):
        H += gain * 0.5 * p / (s + p)
    return H


def main():
    import skrf

    print("fit_ls (engines.freqid) vs scikit-rf VectorFitting", skrf.__version__)

    # 1. synthetic resonant response
    f = np.logspace(-1, 3, 1000)
    wn = 2 * np.pi * np.array([0.5, 3.0, 20.0, 150.0])
    H = _resonant(f, wn, 2 * np.pi * np.array([0.2, 400.0]), zeta=0.02)
    _case("synthetic resonant response", skrf, f, H, 2, 4)

    # 2. scikit-rf's ring slot (shipped with the wheel)
    path = os.path.join(os.path.dirname(skrf.__file__), "data", "ring slot.s2p")
    net = skrf.Network(path)
    for port in ("s21", "s11"):
        sub = getattr(net, port)
        _case(f"ring slot.s2p {port.upper()}", skrf, sub.f, sub.s[:, 0, 0], 2, 2)

    # 3. 10,000 points, order 20
    f = np.logspace(0, 3, 10_000)
    wn = 2 * np.pi * np.logspace(0.1, 2.9, 10)
    H = _resonant(f, wn, [], zeta=0.03)
    _case("SISO, 10,000 points, order 20", skrf, f, H, 0, 10)


if __name__ == "__main__":
    main()
