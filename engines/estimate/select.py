"""Structure and order selection (SITB ``arxstruc`` / ``selstruc``): scan a grid of orders, rank by a criterion.

``scan(data, family, criterion="mdl", validation=None, executor=None, progress=None, **orders)``
fits every candidate of a grid of orders and returns a :class:`Scan`.

How the numbers are obtained
----------------------------
* **ARX and FIR** (one output): SITB's ``arxstruc`` trick. One matrix of lagged-product sums
  (``engines.estimate._gram``) for the largest orders covers every candidate: the normal
  equations of ``ARX(na, nb, nk)`` are a sub-matrix of it. All candidates use the same equations
  ``t = max(na_max, nk_max + nb_max - 1) .. N-1`` so that their losses are comparable (the
  ``best`` estimate is then refitted by ``ARX.fit`` on its own equations, so ``best.loss`` may
  differ slightly from its row). With validation data a second matrix of sums gives each
  candidate's validation loss ``(z'z - 2 theta'r + theta'G theta) / N_v`` without filtering.
* **ARMAX, OE, BJ, N4SID** (and ARX with several outputs): each candidate is fitted by its
  structure's ``fit``; the candidates are independent and run on ``executor`` if given.

Criteria (``V`` the loss, mean squared one-step prediction error on the estimation data, ``d``
the number of parameters, ``N`` the number of equations; smaller is better):

=============  ===============================================
``"aic"``      ``log V + 2 d / N`` (Akaike)
``"aicc"``     ``log V + 2 d / N + 2 d (d + 1) / (N (N - d - 1))``
``"mdl"``      ``log V + d log(N) / N`` (Rissanen's MDL = BIC)
``"fpe"``      ``V (1 + d / N) / (1 - d / N)`` (Akaike's final prediction error)
``"validation"`` mean squared one-step prediction error on ``validation``
=============  ===============================================

With several outputs ``V`` is the mean of the per-output losses.

Executors
---------
``executor=None`` runs in-process; a ``concurrent.futures.Executor`` (e.g. a
``ProcessPoolExecutor``) gets one task per worker, each carrying the data once and an interleaved
share of the candidates; a ``dask.distributed.Client`` (or a scheduler address string) gets the
data scattered once to every worker and one task per candidate. The same function computes every
row wherever it runs, so the tables are identical (bit for bit) in-process and on the workers.
"""
from __future__ import annotations

import itertools
import math
import numbers
import os
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg

from .. import display as dsp
from ..checks import as_callable, as_choice, as_int
from ..data import DataError, TimeData
from collections.abc import Callable, Sequence
from typing import Any
from ..types import ExecutorLike, Progress, Structure
from .result import settings_label

__all__ = ["scan", "Scan", "FAMILIES", "CRITERIA", "map_chunks", "dask_client"]

#: order arguments of each family, in the order the grid is enumerated (first varies slowest)
FAMILIES = {
    "ARX": ("na", "nb", "nk"),
    "ARMAX": ("na", "nb", "nc", "nk"),
    "OE": ("nb", "nf", "nk"),
    "BJ": ("nb", "nc", "nd", "nf", "nk"),
    "FIR": ("nb", "nk"),
    "N4SID": ("nx",),
}
#: other (fixed, scalar) options a scan passes on to the structure
_OPTIONS = {"ARMAX": ("maxiter",), "OE": ("maxiter",), "BJ": ("maxiter",),
            "N4SID": ("horizon", "feedthrough", "kalman")}
#: the structures' own defaults of orders that may be left out
_DEFAULTS = {"nk": None}
CRITERIA = ("aic", "aicc", "mdl", "fpe", "validation")
#: largest number of candidates of one scan
MAX_CANDIDATES = 100_000
#: seconds to wait for a Dask scheduler given by its address
DASK_TIMEOUT = 10.0
#: the columns of every table row after the orders
COLUMNS = ("n_parameters", "loss", "criterion", "fit", "stable", "error")


@dataclass
class Scan:
    """Result of :func:`scan`.

    Attributes
    ----------
    family, criterion : str
    order_names : tuple of str
        The order arguments varied, in the order of the table's keys.
    table : list of dict
        One row per candidate, in the grid order (``itertools.product`` of the ranges in
        ``order_names`` order). Keys: the orders, then ``n_parameters``, ``loss`` (mean squared
        one-step prediction error on the estimation data), ``criterion``, ``fit`` (NRMSE % of the
        one-step prediction, on the validation data when given, else on the estimation data),
        ``stable`` (the model's poles inside the unit circle), ``error`` (None, or why the
        candidate failed; then the numbers are None).
    best : Estimate or None
        The candidate with the smallest criterion, fitted by its structure (``settings`` name
        its orders); None if the scan was cancelled before any candidate finished.
    best_index : int or None
        Its row in ``table``.
    cancelled : bool
        True when ``progress`` asked to stop; unfinished rows have ``error = "cancelled"``.
    options : dict
        The fixed options passed to every candidate.
    meta : dict
        Free for the caller (the session keeps the ids of the data the scan came from there).
    """

    family: str
    criterion: str
    order_names: tuple
    table: list
    best: object = None
    best_index: int | None = None
    cancelled: bool = False
    options: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def structure(self, index: int) -> Structure:
        """The structure of row ``index`` (to refit a chosen candidate)."""
        index = as_int("index", index, 0, len(self.table) - 1)
        return _structure(self.family, {k: self.table[index][k] for k in self.order_names}, self.options)

    def label(self, index: int) -> str:
        """Row ``index``'s orders as ``"na=2 nb=2 nk=1"``."""
        return " ".join(f"{k}={self.table[index][k]}" for k in self.order_names)

    def _repr_html_(self) -> str:
        """The candidates for Jupyter: orders, number of parameters, loss, criterion, fit,
        stability, the chosen one marked (at most ``MAX_ROWS`` rows: the best by criterion)."""
        n = len(self.table)
        ok = [i for i, r in enumerate(self.table) if r["error"] is None]
        chosen = "—" if self.best_index is None else self.label(self.best_index)
        if self.best is not None:   # the structure's own label, ARX(2,2,1)
            chosen = f"{settings_label(getattr(self.best, 'settings', {}))}: {chosen}"
        head = dsp.kv_table([("family", self.family), ("criterion", self.criterion),
                             ("candidates", f"{n} ({n - len(ok)} failed)" if len(ok) < n else str(n)),
                             ("chosen", chosen)] + ([("cancelled", "yes")] if self.cancelled else []))
        shown = list(range(n))
        if n > dsp.MAX_ROWS:   # the best rows by criterion (the chosen one among them), failures last
            shown = sorted(shown, key=lambda i: (self.table[i]["criterion"] is None,
                                                 self.table[i]["criterion"] or 0.0))[:dsp.MAX_ROWS]
        rows = [(self.label(i), r["n_parameters"], dsp.num(r["loss"]), dsp.num(r["criterion"]),
                 dsp.num(r["fit"]), {True: "yes", False: "no", None: "—"}[r["stable"]],
                 "chosen" if i == self.best_index else (r["error"] or ""))
                for i, r in ((i, self.table[i]) for i in shown)]
        marked = shown.index(self.best_index) if self.best_index in shown else None
        grid = dsp.table(rows, ("orders", "parameters", "loss", self.criterion, "fit %", "stable", ""),
                         marked=marked, more=n - len(shown))
        return dsp.block(f"Scan ({self.family}, {self.criterion})", head, grid)

    def plot_data(self) -> dict[str, Any]:
        """Arrays for an ``arxstruc``-like plot: criterion and loss vs number of parameters.

        Returns
        -------
        dict
            ``n_parameters``, ``criterion``, ``loss`` (float arrays over the successful rows, NaN
            for none), ``index`` (their rows), ``labels`` (``"na=2 nb=2 nk=1"``), ``best`` (row of
            the best candidate or None), ``front_n`` / ``front_criterion`` / ``front_index`` (the
            best candidate for each number of parameters, ``selstruc``'s curve).
        """
        ok = [i for i, r in enumerate(self.table) if r["error"] is None]
        npar = np.array([self.table[i]["n_parameters"] for i in ok], float)
        crit = np.array([self.table[i]["criterion"] for i in ok], float)
        loss = np.array([self.table[i]["loss"] for i in ok], float)
        labels = [self.label(i) for i in ok]
        front_n, front_c, front_i = [], [], []
        for n in np.unique(npar):
            sel = np.flatnonzero(npar == n)
            j = sel[int(np.argmin(crit[sel]))]
            front_n.append(n)
            front_c.append(crit[j])
            front_i.append(ok[j])
        return {"n_parameters": npar, "criterion": crit, "loss": loss, "index": np.array(ok, int),
                "labels": labels, "best": self.best_index, "front_n": np.array(front_n),
                "front_criterion": np.array(front_c), "front_index": np.array(front_i, int),
                "criterion_name": self.criterion, "family": self.family}


# --------------------------------------------------------------------------------------------
# arguments
# --------------------------------------------------------------------------------------------
def _order_range(name, value):
    if isinstance(value, (numbers.Integral, np.integer)) and not isinstance(value, bool):
        vals: list[Any] = [value]
    elif isinstance(value, (range, list, tuple, np.ndarray)):
        vals = list(np.asarray(value).ravel()) if isinstance(value, np.ndarray) else list(value)
    else:
        raise DataError(f"{name} must be an integer or a range / sequence of integers, got {value!r}")
    if not vals:
        raise DataError(f"{name} is an empty range; give at least one order (e.g. {name}=range(1, 5))")
    out = sorted({as_int(f"{name}", v, 0) for v in vals})
    return out


def _structure(family, orders, options):
    from . import structures as E

    if family == "ARX":
        return E.ARX(orders["na"], orders["nb"], orders.get("nk", 1))
    if family == "FIR":
        return E.FIR(orders["nb"], orders.get("nk", 0))
    if family == "ARMAX":
        return E.ARMAX(orders["na"], orders["nb"], orders["nc"], orders.get("nk", 1), **options)
    if family == "OE":
        return E.OE(orders["nb"], orders["nf"], orders.get("nk", 1), **options)
    if family == "BJ":
        return E.BJ(orders["nb"], orders["nc"], orders["nd"], orders["nf"], orders.get("nk", 1), **options)
    return E.N4SID(orders["nx"], **options)


def _check_data(name, d, allow_none=False):
    if d is None and allow_none:
        return None
    if not isinstance(d, TimeData):
        raise DataError(f"{name} must be an engines.data.TimeData, got {type(d).__name__}")
    return d


def _n_parameters(structure, m, p):
    if hasattr(structure, "n_parameters"):
        return structure.n_parameters(m, p)
    n = structure.n_params
    if m > 1 and hasattr(structure, "nb") and not isinstance(structure.nb, tuple):
        n += (m - 1) * structure.nb  # the same nb for every input
    return n * p if p > 1 else n


def _max_lag(structure):
    lags = [getattr(structure, a, 0) for a in ("na", "nc", "nd", "nf")]
    nb, nk = getattr(structure, "nb", 0), getattr(structure, "nk", 0)
    if isinstance(nb, int) and isinstance(nk, int) and nb:
        lags.append(nk + nb - 1)
    return max(lags)


def _check_size(family, structure, data, what):
    m, p, N = data.nu, data.ny, data.N
    if family == "N4SID":
        f = structure._horizon(p)
        need = 2 * f * (m + p) + 2 * f - 1
        if structure.nx != "auto" and structure.nx > (f - 1) * p:
            raise DataError(f"orders above what the data allow: nx = {structure.nx} needs a horizon of at least "
                            f"{math.ceil(structure.nx / p) + 1} (got {f}); lower nx or give horizon=")
        if N < need:
            raise DataError(f"orders above what the data allow: N4SID with horizon {f} needs {need} samples in "
                            f"{what}, got {N}")
        return
    d, lag = _n_parameters(structure, m, 1), _max_lag(structure)
    if N - lag <= d:
        raise DataError(f"orders above what the data allow: {structure} has {d} parameters and needs more than "
                        f"{d + lag} samples in {what}, got {N}; lower the largest orders")


# --------------------------------------------------------------------------------------------
# criteria and rows
# --------------------------------------------------------------------------------------------
def _criterion(name, V, d, N, Vval):
    if name == "validation":
        return Vval
    if name == "fpe":
        return V * (1 + d / N) / (1 - d / N) if d < N else math.inf
    logV = math.log(max(V, 1e-300))
    if name == "aic":
        return logV + 2 * d / N
    if name == "aicc":
        return logV + 2 * d / N + (2 * d * (d + 1) / (N * (N - d - 1)) if N - d - 1 > 0 else math.inf)
    return logV + d * math.log(N) / N


def _fit_pct(sse, z):
    den = float(np.sum((z - z.mean(axis=0)) ** 2))
    if den == 0:
        return 0.0
    return float(100.0 * (1.0 - math.sqrt(max(sse, 0.0) / den)))


def _row(orders, npar, loss=None, crit=None, fit=None, stable=None, error=None):
    return {**orders, "n_parameters": int(npar), "loss": loss, "criterion": crit, "fit": fit,
            "stable": stable, "error": error}


# failures of one candidate that a scan reports in its row (anything else is a bug and raises)
_CANDIDATE_ERRORS = (DataError, linalg.LinAlgError, ArithmeticError, np.linalg.LinAlgError)


def _pack(d):
    """TimeData -> plain tuple (TimeData is immutable by __setattr__ and does not pickle)."""
    return None if d is None else (d.u, d.y, d.Ts, d.name)


def _unpack(t):
    return None if t is None else TimeData(t[0], t[1], Ts=t[2], name=t[3])


def _run_candidates(family, criterion, options, packed, packed_val, cands):
    """Rows (and estimates) of a list of candidates ``(index, orders)``; runs anywhere (picklable)."""
    from ..lti import is_stable
    from .validation import prediction_errors

    data, val = _unpack(packed), _unpack(packed_val)
    out = []
    for idx, orders in cands:
        st = _structure(family, orders, options)
        npar = _n_parameters(st, data.nu, data.ny)
        try:
            est = st.fit(data)
            if family == "N4SID" and st.nx == "auto":  # count the parameters of the order chosen
                npar = _structure(family, {"nx": est.settings["nx"]}, options).n_parameters(data.nu, data.ny)
            V = float(est.loss)
            N = data.N
            Vval = None
            ref = data
            if val is not None:
                ev = prediction_errors(est, val)
                Vval = float(np.mean(ev ** 2))
                ref, sse = val, float(np.sum(ev ** 2))
            else:
                sse = V * N
            if not math.isfinite(V) or (Vval is not None and not math.isfinite(Vval)):
                raise DataError("the loss is not finite")
            row = _row(orders, npar, V, _criterion(criterion, V, npar, N, Vval),
                       _fit_pct(sse, ref.y), bool(is_stable(est.model)))
            out.append((idx, row, est))
        except _CANDIDATE_ERRORS as exc:
            out.append((idx, _row(orders, npar, error=f"{type(exc).__name__}: {exc}"), None))
    return out


# ---- ARX / FIR: one matrix of lagged sums ---------------------------------------------------
def _arx_sums(data, na_max, nb_max, nk_min, nk_max, start):
    from .lagged import _gram

    z = data.y.reshape(-1)
    xs = [data.u] if data.u.ndim == 1 else [data.u[:, j] for j in range(data.u.shape[1])]
    blocks = [(z, 0, na_max + 1)]
    width = nk_max - nk_min + nb_max
    if nb_max > 0:
        blocks += [(x, nk_min, width) for x in xs]
    N = z.shape[0]
    M = _gram(blocks, start, N)
    zs = z[start:]
    den = float(np.sum((zs - zs.mean()) ** 2))
    return M, N - start, den, len(xs), width


def _arx_candidates(criterion, sums, sums_val, na_max, nk_min, cands):
    """Rows of ARX candidates from the matrices of sums (runs anywhere, picklable)."""
    from .arx import _ls_solve
    from ..poly import is_stable_poly

    M, neq, den, m, width = sums
    out = []
    for idx, orders in cands:
        na, nb, nk = orders["na"], orders["nb"], orders.get("nk", 1)
        npar = na + m * nb
        reg: Any = list(range(1, na + 1))  # indices, then their array
        for j in range(m):
            o = na_max + 1 + j * width + (nk - nk_min)
            reg += list(range(o, o + nb))
        reg = np.array(reg, int)
        sign = np.r_[-np.ones(na), np.ones(m * nb)]
        try:
            if npar == 0:
                raise DataError("no parameters (na = nb = 0)")
            G = M[np.ix_(reg, reg)] * np.outer(sign, sign)
            r = M[reg, 0] * sign
            theta = _ls_solve(G, r[:, None], f"ARX({na}, {nb}, {nk})")[0][:, 0]
            ssr = max(float(M[0, 0] - theta @ r), 0.0)
            V = ssr / neq
            Vval, sse, dref = None, ssr, den
            if sums_val is not None:
                Mv, neqv, denv = sums_val[:3]
                Gv = Mv[np.ix_(reg, reg)] * np.outer(sign, sign)
                rv = Mv[reg, 0] * sign
                sse = max(float(Mv[0, 0] - 2 * theta @ rv + theta @ Gv @ theta), 0.0)
                Vval, dref = sse / neqv, denv
            fit = float(100.0 * (1.0 - math.sqrt(sse / dref))) if dref > 0 else 0.0
            row = _row(orders, npar, V, _criterion(criterion, V, npar, neq, Vval), fit,
                       bool(is_stable_poly(np.r_[1.0, theta[:na]])))
        except _CANDIDATE_ERRORS as exc:
            row = _row(orders, npar, error=f"{type(exc).__name__}: {exc}")
        out.append((idx, row, None))
    return out


# --------------------------------------------------------------------------------------------
# executors
# --------------------------------------------------------------------------------------------
def _is_dask_client(ex):
    return type(ex).__module__.startswith("distributed") and hasattr(ex, "scatter") and hasattr(ex, "submit")


def dask_client(address: str, timeout: float | None = None) -> Any:
    """Connect to a Dask scheduler at ``address`` (DataError if dask is missing or nobody answers
    within ``timeout`` seconds, default ``DASK_TIMEOUT``)."""
    timeout = DASK_TIMEOUT if timeout is None else timeout
    try:
        from distributed import Client
    except ImportError:
        raise DataError("a Dask scheduler address needs the optional dependency dask.distributed "
                        "(pip install 'identboard[dask]')") from None
    if not isinstance(address, str) or not address:
        raise DataError(f"a Dask scheduler address must be a string like 'tcp://host:8786', got {address!r}")
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise DataError(f"no Dask scheduler answers at {address!r} ({type(exc).__name__}: {exc}); "
                        "start one (dask scheduler) or leave the address out") from None


def _n_workers(ex):
    n = getattr(ex, "_max_workers", None)
    return max(1, int(n)) if isinstance(n, int) else max(1, os.cpu_count() or 1)


def _execute(fn, args_of, cands, executor, report, total, cheap=False):
    """Run ``fn(*args, chunk)`` over chunks of candidates; yields lists of results as they finish.

    ``args_of(kind)`` gives the shared arguments (for Dask: futures of the scattered data).
    ``report(done)`` returns False to cancel. ``cheap``: candidates of microseconds (the ARX sums),
    sent to Dask in a few chunks per worker rather than one task each.
    """
    if executor is None:
        step = max(1, total // 100)
        for c0 in range(0, len(cands), step):
            res = fn(*args_of(None), cands[c0:c0 + step])
            yield res
            if report(len(res)) is False:
                return
        return
    if _is_dask_client(executor):
        from distributed import as_completed

        shared = args_of(executor)
        size = 1
        if cheap:
            k = max(1, len(executor.scheduler_info().get("workers", {})))
            size = max(1, math.ceil(len(cands) / (4 * k)))
        chunks = [cands[i:i + size] for i in range(0, len(cands), size)]
        yield from _collect([executor.submit(fn, *shared, ch, pure=False) for ch in chunks], as_completed, report)
        return
    from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
    from concurrent.futures import as_completed

    k = max(1, min(_n_workers(executor), len(cands)))
    chunks = [cands[i::k] for i in range(k)]  # interleaved: every worker gets small and large orders
    shared = args_of(None)
    # one chunk per worker (the data travel once to each), but progress per candidate: the workers
    # count into a tally the scan reads while it waits (a chunk's end alone made it 0 -> 50 % -> done)
    tally: _LocalTally | _SharedTally | None = (
        _LocalTally(k) if isinstance(executor, ThreadPoolExecutor)
        else _SharedTally(k) if isinstance(executor, ProcessPoolExecutor) else None)
    if tally is None:   # another executor: progress at each chunk's end
        yield from _collect([executor.submit(fn, *shared, ch) for ch in chunks], as_completed, report)
        return
    futs = [executor.submit(_run_counted, fn, tally, j + 1, *shared, ch) for j, ch in enumerate(chunks)]
    yield from _collect_counted(futs, tally, report)


class _LocalTally:
    """Per-chunk candidate counters (slots 1..k) and a stop flag (slot 0), for threads."""

    def __init__(self, k: int) -> None:
        self.counts = np.zeros(k + 1, np.int64)

    def attach(self) -> np.ndarray | None:
        return self.counts

    def detach(self) -> None:
        pass

    def total(self) -> int:
        return int(self.counts[1:].sum())

    def stop(self) -> None:
        self.counts[0] = 1

    def close(self) -> None:
        pass


class _SharedTally(_LocalTally):
    """The same counters in shared memory, for the worker processes of a local process pool
    (pickled by name; a worker attaches, counts, detaches)."""

    def __init__(self, k: int) -> None:
        from multiprocessing import shared_memory

        self.k, self._owner = k, True
        self._shm: Any = shared_memory.SharedMemory(create=True, size=8 * (k + 1))
        self.name = self._shm.name
        self.counts = np.ndarray((k + 1,), np.int64, buffer=self._shm.buf)
        self.counts[:] = 0

    def __getstate__(self) -> dict[str, Any]:
        return {"name": self.name, "k": self.k}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.name, self.k, self._owner, self._shm = state["name"], state["k"], False, None

    def attach(self) -> np.ndarray | None:
        from multiprocessing import shared_memory

        try:   # (python < 3.13 registers the block with the parent's resource tracker again: a no-op)
            self._shm = shared_memory.SharedMemory(name=self.name)
        except FileNotFoundError:   # the scan is over (cancelled) before this chunk started
            return None
        return np.ndarray((self.k + 1,), np.int64, buffer=self._shm.buf)

    def detach(self) -> None:
        if self._shm is not None:
            self._shm.close()
            self._shm = None

    def close(self) -> None:
        if self._owner and self._shm is not None:
            del self.counts   # the view must go before the block closes
            self._shm.close()
            self._shm.unlink()
            self._shm = None


def _run_counted(fn, tally, slot, *args):
    """``fn(*shared, chunk)`` one candidate at a time, counting each in ``tally[slot]``; stops at
    the next candidate once the scan set the stop flag (cancelled). Runs in a worker."""
    *shared, chunk = args
    counts = tally.attach()
    if counts is None:
        return []
    out = []
    try:
        for c in chunk:
            if counts[0]:
                break
            out.extend(fn(*shared, [c]))
            counts[slot] += 1
    finally:
        del counts
        tally.detach()
    return out


def _collect_counted(futs, tally, report, poll=0.2):
    """Results of counted chunks as they finish, with ``report`` called per candidate counted in
    ``tally`` meanwhile; on cancel the workers stop at their next candidate."""
    from concurrent.futures import FIRST_COMPLETED, wait

    reported, pending = 0, set(futs)
    try:
        while pending:
            done, pending = wait(pending, timeout=poll, return_when=FIRST_COMPLETED)
            for f in done:
                yield f.result()
            n = tally.total()
            if n > reported:
                k, reported = n - reported, n
                if report(k) is False:
                    tally.stop()
                    return
    finally:
        for f in futs:
            f.cancel()
        if pending:
            tally.stop()
        tally.close()


def _collect(futs, as_completed, report):
    """Results of futures as they finish; the rest are cancelled when ``report`` says stop."""
    try:
        for fut in as_completed(futs):
            res = fut.result()
            yield res
            if report(len(res)) is False:
                return
    finally:
        for f in futs:
            f.cancel()


def map_chunks(fn: Callable[..., list[Any]], rows: Sequence[Any], executor: ExecutorLike, *args: Any) -> list[Any]:
    """``[fn(chunk, *args) for chunk in row chunks of rows]`` on an executor, in order.

    One chunk per worker (interleaving is not needed: the rows cost the same). ``executor`` is a
    ``concurrent.futures.Executor``, a ``dask.distributed.Client`` or a scheduler address.
    """
    client, own = executor, False
    if isinstance(executor, str):
        client, own = dask_client(executor), True
    elif not (isinstance(executor, Executor) or _is_dask_client(executor)):
        raise DataError(f"executor must be a concurrent.futures.Executor, a dask.distributed.Client or a "
                        f"scheduler address, got {type(executor).__name__}")
    try:
        if _is_dask_client(client):
            k = max(1, len(client.scheduler_info().get("workers", {})) or 1)
            chunks = np.array_split(rows, k)
            futs = [client.submit(fn, c, *args, pure=False) for c in chunks]
            return client.gather(futs)
        chunks = np.array_split(rows, _n_workers(client))
        return [f.result() for f in [client.submit(fn, c, *args) for c in chunks]]
    finally:
        if own:
            client.close()


def _scatter_args(shared, scatter_idx):
    """``args_of`` for _execute: the data arguments scattered once (broadcast) on a Dask client."""
    def args_of(client):
        if client is None:
            return shared
        out = list(shared)
        for i in scatter_idx:
            if out[i] is not None:
                out[i] = client.scatter(out[i], broadcast=True, hash=False)
        return tuple(out)
    return args_of


# --------------------------------------------------------------------------------------------
# the scan
# --------------------------------------------------------------------------------------------
def scan(data: TimeData, family: str, criterion: str = "mdl", validation: TimeData | None = None,
         executor: ExecutorLike = None, progress: Progress = None, **orders: Any) -> Scan:
    """Fit every candidate of a grid of orders and rank them by a criterion (SITB ``arxstruc``/``selstruc``).

    Parameters
    ----------
    data : TimeData
        Estimation data.
    family : {"ARX", "ARMAX", "OE", "BJ", "FIR", "N4SID"}
    criterion : {"aic", "aicc", "mdl", "fpe", "validation"}
        See the module docstring; ``"validation"`` needs ``validation``.
    validation : TimeData, optional
        Validation data: the ``fit`` column and the ``"validation"`` criterion are computed on them.
    executor : None, concurrent.futures.Executor, dask.distributed.Client or str
        Where the candidates run (a string is a Dask scheduler address).
    progress : callable, optional
        ``progress(fraction, message)``; returning ``False`` cancels the scan (finished rows kept).
    **orders
        One integer or range per order argument of the family (``FAMILIES``): ARX ``na, nb, nk``;
        ARMAX ``na, nb, nc, nk``; OE ``nb, nf, nk``; BJ ``nb, nc, nd, nf, nk``; FIR ``nb, nk``;
        N4SID ``nx``. ``nk`` may be left out (the structure's default). Fixed options of the
        structure (``maxiter``; N4SID ``horizon``, ``feedthrough``, ``kalman``) are passed on.

    Returns
    -------
    Scan

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> from engines.data import TimeData
    >>> rng = np.random.default_rng(0)
    >>> u, e = rng.standard_normal(2000), 0.1 * rng.standard_normal(2000)
    >>> y = lfilter([0, 1.0, 0.5], [1, -1.5, 0.7], u) + lfilter([1], [1, -1.5, 0.7], e)
    >>> s = scan(TimeData(u, y), "ARX", na=range(1, 5), nb=range(1, 5), nk=1)
    >>> s.best.settings["na"], s.best.settings["nb"]
    (2, 2)
    >>> len(s.table), sorted(s.table[0])[:3]
    (16, ['criterion', 'error', 'fit'])
    """
    data = _check_data("data", data)
    validation = _check_data("validation", validation, allow_none=True)
    family = as_choice("family", family, tuple(FAMILIES))
    criterion = as_choice("criterion", criterion, CRITERIA)
    report_cb = as_callable("progress", progress)
    _check_validation(data, validation, criterion)
    options, varied, cands = _grid(family, orders)
    total = len(cands)
    structs, refused = _structures(family, cands, options, data, validation)
    client, own_client = _client(executor)
    fast = family in ("ARX", "FIR") and data.ny == 1
    rows: list[Any] = [None] * total  # a dict per candidate, in grid order
    for i, msg in refused.items():
        rows[i] = {**cands[i][1], "n_parameters": None, "loss": None, "criterion": None, "fit": None,
                   "stable": None, "error": msg}
    cands = [c for c in cands if c[0] not in refused]
    ests = {}
    done = [len(refused)]

    def report(k):
        done[0] += k
        if report_cb is not None:
            return report_cb(done[0] / total, f"{family} scan: {done[0]} of {total} candidates")
        return None

    fn, args_of, cands = _work(family, criterion, options, cands, data, validation, fast)
    keep = set(varied) | set(COLUMNS)

    def strip(r):  # a row names the varied orders only (FIR rows have no na)
        return {k: v for k, v in r.items() if k in keep}
    cancelled = False
    try:
        for res in _execute(fn, args_of, cands, client, report, total, cheap=fast):
            for idx, row, est in res:
                rows[idx] = strip(row)
                if est is not None:
                    ests[idx] = est
        cancelled = any(r is None for r in rows)
    finally:
        if own_client:
            client.close()
    for i, o in cands:
        if rows[i] is None:
            rows[i] = strip(_row(o, _n_parameters(structs[i], data.nu, data.ny), error="cancelled"))
    ok = [i for i, r in enumerate(rows) if r["error"] is None and r["criterion"] is not None
          and math.isfinite(r["criterion"])]
    if not ok:
        if cancelled:
            return Scan(family, criterion, tuple(varied), rows, None, None, True, options)
        first = next((r["error"] for r in rows if r["error"]), "no finite criterion")
        raise DataError(f"every candidate of the {family} scan failed; the first: {first}")
    best_i = min(ok, key=lambda i: (rows[i]["criterion"], i))
    best = ests.get(best_i)
    if best is None:
        best = structs[best_i].fit(data)
    sc = Scan(family, criterion, tuple(varied), rows, best, best_i, cancelled, options)
    if report_cb is not None and not cancelled:
        report_cb(1.0, f"{family} scan: best {' '.join(f'{k}={rows[best_i][k]}' for k in varied)}")
    return sc


def _check_validation(data, validation, criterion):
    """scan()'s checks of the validation data against the criterion and the estimation data."""
    if criterion == "validation" and validation is None:
        raise DataError("criterion='validation' needs validation data (validation=TimeData)")
    if validation is not None and (validation.nu != data.nu or validation.ny != data.ny):
        raise DataError(f"validation has {validation.ny} output(s) and {validation.nu} input(s) but data have "
                        f"{data.ny} and {data.nu}; they must match")
    if validation is not None and validation.Ts != data.Ts:
        raise DataError(f"validation has Ts = {validation.Ts} but data have Ts = {data.Ts}; they must match")


def _grid(family, orders):
    """scan()'s grid: the structure options, the varied order names and the candidates
    ``(index, {order: value})`` in grid order (DataError for unknown, missing or too many)."""
    names = FAMILIES[family]
    unknown = sorted(set(orders) - set(names) - set(_OPTIONS.get(family, ())))
    if unknown:
        raise DataError(f"{family} scans take the orders {', '.join(names)}"
                        f"{' and the options ' + ', '.join(_OPTIONS[family]) if family in _OPTIONS else ''}"
                        f"; unknown: {', '.join(unknown)}")
    options = {k: orders[k] for k in _OPTIONS.get(family, ()) if k in orders}
    varied = [n for n in names if n in orders or n not in _DEFAULTS]
    missing = [n for n in varied if n not in orders]
    if missing:
        raise DataError(f"{family} scans need a range for {', '.join(missing)} (e.g. {missing[0]}=range(1, 5))")
    ranges = [_order_range(n, orders[n]) for n in varied]
    total = math.prod(len(r) for r in ranges)
    if total > MAX_CANDIDATES:
        raise DataError(f"the grid has {total} candidates; at most {MAX_CANDIDATES} are accepted (narrow the ranges)")
    cands = [(i, dict(zip(varied, combo))) for i, combo in enumerate(itertools.product(*ranges))]
    return options, varied, cands


def _structures(family, cands, options, data, validation):
    """Every candidate's structure, built (and its orders checked) before any work, and the
    messages of those refused by index; the structures must fit the data."""
    total = len(cands)
    # every structure is built (and its orders checked) before any work; the largest must fit the data
    # (a candidate its structure refuses, e.g. ARX(0, 0), fails in its row; options are checked here)
    structs, refused = [], {}
    for i, o in cands:
        try:
            structs.append(_structure(family, o, options))
        except DataError as exc:
            structs.append(None)
            refused[i] = f"DataError: {exc}"
    if len(refused) == total and total:
        raise DataError(f"no candidate of the {family} scan is a valid structure: {refused[0]}")
    for st in structs:
        if st is None:
            continue
        for d, what in ((data, "data"), (validation, "validation")):
            if d is not None and (what == "data" or family != "N4SID"):
                _check_size(family, st, d, what)
    return structs, refused


def _client(executor):
    """scan()'s executor: a Dask client for a scheduler address (``own``: closed after the scan)."""
    client, own_client = executor, False
    if isinstance(executor, str):
        client, own_client = dask_client(executor), True
    elif executor is not None and not (isinstance(executor, Executor) or _is_dask_client(executor)):
        raise DataError(f"executor must be None, a concurrent.futures.Executor, a dask.distributed.Client or a "
                        f"scheduler address, got {type(executor).__name__}")
    return client, own_client


def _work(family, criterion, options, cands, data, validation, fast):
    """What runs the candidates: the function, its arguments per chunk of candidates and the
    candidates (single-output ARX / FIR: lagged sums of the largest orders shared by all; else
    every candidate fitted on the packed data)."""
    if fast:
        full = [{"na": 0, **o} if family == "FIR" else o for _, o in cands]
        for (_, o), f in zip(cands, full):
            f.setdefault("nk", 0 if family == "FIR" else 1)
        cands = [(i, f) for (i, _), f in zip(cands, full)]
        na_max = max(o["na"] for o in full)
        nb_max = max(o["nb"] for o in full)
        nk_min, nk_max = min(o["nk"] for o in full), max(o["nk"] for o in full)
        start = max([na_max] + ([nk_max + nb_max - 1] if nb_max else []))
        sums = _arx_sums(data, na_max, nb_max, nk_min, nk_max, start)
        sums_val = None
        if validation is not None:
            sums_val = _arx_sums(validation, na_max, nb_max, nk_min, nk_max, start)
        fn: Callable[..., Any] = _arx_candidates
        shared = (criterion, sums, sums_val, na_max, nk_min)
        args_of = _scatter_args(shared, (1, 2))
    else:
        fn = _run_candidates
        shared = (family, criterion, options, _pack(data), _pack(validation))
        args_of = _scatter_args(shared, (3, 4))
    return fn, args_of, cands
