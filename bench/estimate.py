"""Side-by-side speed and accuracy of the open-loop estimators (not a test).

The identboard ARX time includes argument checks, the NRMSE fit (a simulation of the model over
all N samples) and building the python-control model; the row "normal eq. + solve" is the
estimation proper.

    python -m bench.estimate            # ARX at N = 1e6, SIPPY ARX at N = 1e5, OE at N = 1e4, N4SID
    python -m bench.estimate --sippy-full   # also SIPPY ARX at N = 1e6 (slow, memory hungry)
    python -m bench.estimate --busy     # with one core kept busy by a background process
    python -m bench.estimate --n4sid    # the N4SID part only

Prints, for each case, wall time (best of a few interleaved runs) **as installed** (BLAS with its
own threads; N4SID limits itself to one, engines.threads) and **pinned** (one BLAS thread,
bench.timing.pinned), the ratio to identboard (as installed) and the parameter error
``||theta_hat - theta_0|| / ||theta_0||`` of each estimator on the same data. The N4SID part
also times it with the engines' limit off (``IDENTBOARD_BLAS_THREADS=off``: BLAS threads as
installed, N4SID before the limit).
"""
from __future__ import annotations

import argparse
import contextlib
import io

import numpy as np
from scipy.signal import lfilter

from engines.estimate.structures import ARMAX, ARX, N4SID, OE
from engines.estimate.arx import _arx_core
from engines.lti import q_coeffs
from bench.timing import best_of, blas_threads, busy_core, installed_and_pinned, interleaved, limit_off, pinned


def _both(fn, repeat):
    """(best time as installed, best time pinned, last result) of interleaved runs."""
    (ti,), (tp,), (out,) = installed_and_pinned([fn], repeat)
    return ti, tp, out


def _dense_arx(u, y, na, nb, nk):
    """Baseline: dense N x d regressor and numpy.linalg.lstsq."""
    N = y.size
    s = max(na, nk + nb - 1)
    Phi = np.column_stack([-y[s - k:N - k] for k in range(1, na + 1)] + [u[s - k:N - k] for k in range(nk, nk + nb)])
    return np.linalg.lstsq(Phi, y[s:], rcond=None)[0]


def _sippy(y, u, method, orders):
    from sippy_unipi import system_identification

    with contextlib.redirect_stdout(io.StringIO()):
        kw = {"ARX": "ARX_orders", "OE": "OE_orders", "ARMAX": "ARMAX_orders"}[method]
        return system_identification(y, u, method, **{kw: orders})


def _sippy_theta(model, na, nb, nk, nf=0):
    """(a, b) or (b, f) parameters of a SIPPY model from its transfer function G."""
    b, a = q_coeffs(model.G)
    a = np.pad(a, (0, 20))[1:1 + (na or nf)]
    b = np.pad(b, (0, 20))[nk:nk + nb]
    return np.r_[a, b] if na else np.r_[b, a]


def _err(th, th0):
    return float(np.linalg.norm(th - th0) / np.linalg.norm(th0))


def _system5():
    poles = np.array([0.9, 0.7 * np.exp(0.5j), 0.7 * np.exp(-0.5j), 0.5 * np.exp(1.5j), 0.5 * np.exp(-1.5j)])
    A = np.real(np.poly(poles))
    B = np.r_[0.0, 1.0, -0.5, 0.3, 0.2, -0.1]
    return A, B


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sippy-full", action="store_true", help="also run SIPPY ARX at N = 1e6")
    p.add_argument("--busy", action="store_true", help="keep one core busy (a background process)")
    p.add_argument("--n4sid", action="store_true", help="the N4SID part only")
    args = p.parse_args(argv)
    print(f"BLAS as installed: {blas_threads()}; pinned: 1{'; one core busy' if args.busy else ''}")
    with busy_core(args.busy):
        if not args.n4sid:
            polynomial(args)
        n4sid()


def _row(n, name, ti, tp, base, e):
    print(f"{n:>8} {name:<34} {1e3 * ti:>11.2f} {1e3 * tp:>11.2f} {ti / base:>13.2f} "
          f"{'' if e is None else f'{e:10.2e}'}")


def polynomial(args):
    """ARX, OE and ARMAX against a dense solve and SIPPY."""
    rng = np.random.default_rng(0)
    A, B = _system5()
    th0 = np.r_[A[1:], B[1:]]
    print("ARX(5, 5, 1), true system in the model set, white input, equation noise std 0.1")
    print(f"{'N':>8} {'estimator':<34} {'time [ms]':>11} {'pinned [ms]':>11} {'x identboard':>13} {'param err':>10}")
    for N in (10**6, 10**5):
        u = rng.standard_normal(N)
        y = lfilter(B, A, u) + lfilter([1.0], A, 0.1 * rng.standard_normal(N))
        rows = []
        t_read, tp_read, _ = _both(lambda: float(np.dot(u, u) + np.dot(y, y)), 5)
        t_ours, tp_ours, est = _both(lambda: ARX(5, 5, 1).fit(u, y), 7)
        t_core, tp_core, _ = _both(lambda: _arx_core(y, [u], 5, [5], [1]), 7)
        rows.append((N, "read the data once (2 dot products)", t_read, tp_read, None))
        rows.append((N, "identboard ARX (lagged sums)", t_ours, tp_ours, _err(est.parameters, th0)))
        rows.append((N, "  of which normal eq. + solve", t_core, tp_core, None))
        t_d, tp_d, th_d = _both(lambda: _dense_arx(u, y, 5, 5, 1), 2)
        rows.append((N, "dense regressor + numpy lstsq", t_d, tp_d, _err(th_d, th0)))
        if N == 10**5 or args.sippy_full:
            # the first call alone (SIPPY's imports and caches): as installed only
            t_s, m = best_of(lambda: _sippy(y, u, "ARX", [5, 5, 0]), 1)
            rows.append((N, "SIPPY ARX (first call)", t_s, float("nan"), _err(_sippy_theta(m, 5, 5, 1), th0)))
            t_s, tp_s, m = _both(lambda: _sippy(y, u, "ARX", [5, 5, 0]), 2)
            rows.append((N, "SIPPY ARX", t_s, tp_s, _err(_sippy_theta(m, 5, 5, 1), th0)))
        for n, name, ti, tp, e in rows:
            _row(n, name, ti, tp, t_ours, e)

    print()
    print("OE(2, 2, 1), output noise std 0.5, N = 10^4")
    N = 10**4
    Bo, Fo = np.r_[0.0, 1.0, 0.5], np.r_[1.0, -1.5, 0.7]
    th0 = np.r_[Bo[1:], Fo[1:]]
    u = rng.standard_normal(N)
    y = lfilter(Bo, Fo, u) + 0.5 * rng.standard_normal(N)
    t_ours, tp_ours, est = _both(lambda: OE(2, 2, 1).fit(u, y), 5)
    t_s, tp_s, m = _both(lambda: _sippy(y, u, "OE", [2, 2, 0]), 1)
    print(f"{'estimator':<34} {'time [ms]':>11} {'pinned [ms]':>11} {'x identboard':>13} {'param err':>10} "
          f"{'err / std':>10}")
    print(f"{'identboard OE (LM on lagged sums)':<34} {1e3 * t_ours:>11.2f} {1e3 * tp_ours:>11.2f} {1.0:>13.2f} "
          f"{_err(est.parameters, th0):10.2e} {np.max(np.abs(est.parameters - th0) / est.std):10.2f}")
    th_s = _sippy_theta(m, 0, 2, 1, nf=2)
    print(f"{'SIPPY OE (OPT)':<34} {1e3 * t_s:>11.2f} {1e3 * tp_s:>11.2f} {t_s / t_ours:>13.2f} "
          f"{_err(th_s, th0):10.2e} {np.max(np.abs(th_s - th0) / est.std):10.2f}")

    print()
    print("ARMAX(2, 2, 1, 1), N = 10^4")
    th0 = np.r_[Fo[1:], Bo[1:], -0.5]
    y = lfilter(Bo, Fo, u) + lfilter([1.0, -0.5], Fo, 0.5 * rng.standard_normal(N))
    t_ours, tp_ours, est = _both(lambda: ARMAX(2, 2, 1, 1).fit(u, y), 5)
    t_s, tp_s, m = _both(lambda: _sippy(y, u, "ARMAX", [2, 2, 1, 0]), 1)
    bs, as_ = q_coeffs(m.G)
    cs = np.asarray(q_coeffs(m.H)[0], float)
    th_s = np.r_[np.pad(as_, (0, 5))[1:3], np.pad(bs, (0, 5))[1:3], np.pad(cs, (0, 5))[1:2]]
    print(f"{'identboard ARMAX':<34} {1e3 * t_ours:>11.2f} {1e3 * tp_ours:>11.2f} {1.0:>13.2f} "
          f"{_err(est.parameters, th0):10.2e}")
    print(f"{'SIPPY ARMAX (ILLS)':<34} {1e3 * t_s:>11.2f} {1e3 * tp_s:>11.2f} {t_s / t_ours:>13.2f} "
          f"{_err(th_s, th0):10.2e}")
    print()


def n4sid():
    """N4SID as installed (its own limit on), with the limit off, and pinned."""
    rng = np.random.default_rng(1)
    Bo, Fo = np.r_[0.0, 1.0, 0.5], np.r_[1.0, -1.5, 0.7]
    th0 = np.r_[Fo[1:]]
    print("N4SID(2) on OE(2, 2, 1) data, output noise std 0.3: interleaved, best time; error of the "
          "denominator coefficients")
    print(f"{'N':>8} {'installed [ms]':>15} {'limit off [ms]':>15} {'pinned [ms]':>12} {'inst./pinned':>13} "
          f"{'off/pinned':>11} {'den err':>9}")
    for N, repeat in ((10**4, 5), (10**5, 3), (10**6, 2)):
        u = rng.standard_normal(N)
        y = lfilter(Bo, Fo, u) + 0.3 * rng.standard_normal(N)

        def run():
            return N4SID(2).fit(u, y)

        fns = [run, limit_off(run), pinned(run)]
        est = fns[0]()
        (ti, to, tp), _ = interleaved(fns, repeat, settle=0.2)
        den = np.real(np.poly(np.linalg.eigvals(est.model.A)))[1:]
        print(f"{N:>8} {1e3 * ti:>15.1f} {1e3 * to:>15.1f} {1e3 * tp:>12.1f} {ti / tp:>13.2f} {to / tp:>11.2f} "
              f"{_err(den, th0):9.2e}", flush=True)


if __name__ == "__main__":
    main()
