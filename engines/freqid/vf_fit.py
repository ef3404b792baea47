"""The vector-fitting driver of FREQID's partial-fraction basis (see :mod:`engines.freqid.vf`):
several starts relocated by relaxed vector fitting (Gustavsen & Semlyen 1999; Gustavsen 2006) until
they converge, stall or drift, the winner refined by Levenberg–Marquardt on the true criterion with
the residues projected out (Golub & Pereyra 1973; Kaufman 1975), pole swaps for unfitted modes
and a polish of the residues. :func:`fit` is the entry point.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..optimize import linear_rest
from ..types import ComplexArray
from .vf import (Poles, Spec, _LM_EXACT, _LM_TOL, _N_STARTS, _sse, _start, basis_response, bounded,
                 flip, is_stable, lm, relocate, residues)

__all__: list[str] = []  # internal module: FREQID's public names live in engines.freqid

# a pole further than this factor outside the band is parked there (see _parked); at most this
# many swaps, each kept when it lowers J by more than this (relative), and tried only when the
# smoothed residual energy peaks at this many times its mean (an unfitted mode; see _swap: on
# two order-100 noisy fits with a missed mode 28 and 67, on measured networks 2-10)
_PARKED, _SWAPS, _SWAP_GAIN, _SWAP_PEAK = 3.0, 2, 1e-4, 20.0
# fits with J below this fraction of the weighted data energy (relative RMS error 1e-12) get a
# step of iterative refinement of their residues (see _polish)
_POLISH = 1e-24
# LM also runs from the second-best relocation result when its J is within this factor
_RUNNER_UP = 1.5
# relocation stops after two steps that improve J by less than this (relative); LM polishes
_VF_TOL = 1e-3
# ... on data without visible noise (J below _QUIET times the noise-floor estimate) after one
# step that improves J by less than this: the relocation converges linearly there, a relocation
# costs less than an LM step and gains more (delay_short.s1p: 8e-4, then about 1e-4 per step;
# LM 2e-6 per step), and LM then needs fewer steps (see _LM_WINDOW). (1e-4: wr1p5,line.s2p one
# relocation more for 3e-5, 7 % of its time; 3e-4: delay_short.s1p 4 % slower)
_VF_TOL_QUIET = 2e-4
# ... after this many such steps (VF's J fluctuates at the noise level while the poles still improve)
_VF_PATIENCE = 4
# a relocation step that moves a pole by more than this (relative) is a moving step; a moving
# step without progress counts this much towards the patience (see _run)
_MOVING, _MOVING_STALE = 1e-2, 0.25
# J below this fraction of the weighted data energy (relative RMS error 1e-8): rounding level
# (of Touchstone files' 9 digits, and far below any measurement's noise); LM takes at most this
# many steps from there (short.s2p, K = 10: 11 steps from 5e-17 to 7e-18 of the data energy,
# the last 8 of them for a factor 1.3; each of the first steps gains a few percent of J on the
# print rounding, and one is not always enough to match vector fitting's fit of it: short.s2p
# S21 1.011 times its RMS after one step, 0.991 after two)
_ROUNDING, _LM_ROUNDING_STEPS = 1e-16, 2
# ... and a relocation step that improves J by less than this (relative) is one without progress
_ROUNDING_TOL = 0.1
# steady pole drift keeps the relocation going (see _drifting)
_DRIFT_WINDOW, _DRIFT_STEP, _DRIFT_RATIO = 5, 1e-4, 0.7
# ... while J stays within this factor of the run's best: a pair carried across a plateau of J
# keeps J at the best (synthetic orders 40-100, 1 % noise: within 1e-3 of it at every drifting
# step); a drift that carries J away from the best and back is no crossing (the 190 GHz
# transmitter's S21 of bench/networks_extra, 15 poles: 70 relocations 12 % above the best J, and
# no better basin at their end)
_DRIFT_NEAR = 1.01
# J below this fraction of the noise-floor estimate: data without visible noise (see _run)
_QUIET = 1e-2
# linear convergence of the relocation: pole steps that shrink by at most this factor (see
# _contracting), successive decreases of J likewise, at one rate (the two ratios within this
# factor of each other), and the predicted rest of the descent below this fraction of the
# relocation's tolerance (see _limit)
_GEOM, _GEOM_SPREAD, _GEOM_REST = 0.8, 2.0, 0.1
# J above this fraction of the noise-floor estimate: a noise-limited fit (LM seeds below)
_NOISY = 0.1
# noisy data, fluctuating relocation: LM seeds (iterates within this factor of the best J, at
# most this many), two LM steps each, the best continued (see _seeds)
_POOL_RANGE, _POOL_MAX, _POOL_STEPS = 1.2, 6, 2
# ... only when the seeds' J spread over more than this factor (distinct basins)
_POOL_SPREAD = 1.05
# a further start more than this factor behind the primary one's J at the same step is dropped
# (order 100, K = 10,000: 50-5000x after one step, 4 relocations of 0.2 s each for nothing)
_ABANDON = 10.0
# relocations from each further start before it is continued (if better) or dropped, and the
# budget of every start before the winner is continued to convergence (see _relocate_all)
_VF_PRE, _VF_FIRST = 3, 20
# other starts are tried unless the primary one converged to J below this fraction of the
# weighted data energy (relative RMS error 0.1 %)
_GOOD_FIT = 1e-6
# ... or below this factor times the noise floor estimate (RMS within 1.2x the noise)
_FLOOR_FACTOR = 1.44


# ---------------------------------------------------------------------------------------------
# driver
# ---------------------------------------------------------------------------------------------
@dataclass
class VFResult:
    poles: Poles
    C: np.ndarray
    P: np.ndarray
    J: float
    history: list
    lm_history: list
    start: str
    flipped: int = 0
    swaps: int = 0


def _run(spec, poles, iterations, tol, enforce, hist, pool=None, state=None, lead=None):
    """Relocate up to ``iterations`` times; the best iterate on J (its poles), its J, whether
    the relocation converged (a fixed point, ``_VF_PATIENCE`` steps that improve the best J by
    less than the relative ``tol``, or an exact fit) rather than ran out of steps or failed, and
    whether it settled (converged other than by patience: J did not fluctuate). Every iterate
    (J, poles) is appended to ``pool`` if given. ``state`` (a dict) carries a run that stopped
    at its step limit over to a later call (``poles`` is then ignored): the continuation goes on
    where it stopped, with its patience and its pole trail. ``lead`` (the J of the primary
    start's run, step by step) abandons a further start that, from its second step on, is more
    than _ABANDON times the primary start's J at the same step (it fails; not continued).
    """
    J0 = spec.extra.get("J0", 1.0)
    best_p, best_J = poles, np.inf
    stale = 0.0
    J_prev = np.inf
    converged = settled = False
    trail: list = []   # the last _DRIFT_WINDOW + 1 pole sets (upper members)
    own: list = []     # this run's J (cycles repeat them)
    steps: list = []   # this run's pole steps (largest relative move)
    if state:
        poles, best_p, best_J, stale, J_prev, trail, own, steps = (
            state[k] for k in ("next", "best_p", "best_J", "stale", "J_prev", "trail", "own", "steps"))
    cur = _upper(poles)                         # upper members of the current poles
    for it in range(iterations + 1):
        new, J = relocate(spec, poles, keep=True)   # J of the current poles
        J = J if math.isfinite(J) else np.inf
        hist.append(J)
        if pool is not None and math.isfinite(J):
            pool.append((J, poles))
        # a step without progress counts fully while the poles stand still or cycle (J
        # repeats), a quarter while they still move (a misplaced pair is being relocated: J
        # stays flat while it jumps between real and complex, then drops), nothing while they
        # drift steadily with J near the best (_DRIFT_NEAR); at the rounding level fully (the
        # poles only wander there)
        noisy = J > _ROUNDING * J0
        cycling = any(abs(J - Jr) <= 1e-9 * J for Jr in own[-8:])
        own.append(J)
        # the next poles (flipped when stability is enforced: an unstable pole flipped back and
        # forth would look like a moving one)
        nxt = None if new is None else (flip(spec, new)[0] if enforce else new)
        up = None if nxt is None else _upper(nxt)
        steps.append(np.inf if up is None else _pole_distance(up, cur))
        drifting = up is not None and _drifting(trail, up, steps)
        moving = noisy and not cycling and steps[-1] > _MOVING
        # poles that converge to a fixed point (steps shrinking geometrically) are not carrying
        # a pair across a ridge: no allowance for moving or drifting then
        contracting = _contracting(steps)
        limit = _limit(own)
        # the quiet-data tolerance while the poles converge linearly (on noisy data the floor
        # estimate can be far above J too: high orders, sparsely sampled resonances; there the
        # poles wander and J fluctuates, and the patience rule decides)
        tq = min(tol, _VF_TOL_QUIET) if (noisy and contracting and J < _QUIET * _floor(spec)) else tol
        geometric = contracting and limit is not None and abs(J - limit) <= _GEOM_REST * tq * J

        # at the rounding level a gain below a tenth is a gain on the data's last digits
        if J < best_J * (1 - (tq if noisy else _ROUNDING_TOL)) and not geometric:
            stale = 0
        elif not (drifting and noisy and not cycling and not contracting and J <= _DRIFT_NEAR * best_J):
            stale += 1 if contracting else (_MOVING_STALE if moving else 1)
        # a new best by less than _VF_TOL_QUIET on data without visible noise (J far below the
        # noise-floor estimate): the relocation converges linearly there and LM on J finishes
        # (line.s2p S21: 5 relocations instead of 9). On noisy data the patience rule stays: J
        # fluctuates and a later step may still find a better basin.
        # The same in linear convergence (J and the poles converge geometrically, the rest of
        # the descent below tol: wr1p5,line.s2p, a real pole outside the band creeping in, 14
        # relocations instead of 6), and at the rounding level (the data's own precision: the
        # poles only wander there) after any step without progress.
        smooth = stale and (not noisy or (J < best_J and (J < _QUIET * _floor(spec) or geometric)))
        if J < best_J:
            if best_p is not poles:
                best_p.fit = None   # the residue fit is kept for the best poles only
            best_p, best_J = poles, J
        else:
            poles.fit = None
        # a fixed point (J unchanged to 1e-9) ends the relocation at once; fluctuating J (noisy
        # data, poles still moving) gets _VF_PATIENCE more steps
        fixed = abs(J - J_prev) <= 1e-9 * J
        J_prev = J
        settled = fixed or smooth or J <= 1e-28 * J0
        converged = settled or stale >= _VF_PATIENCE
        failed = new is None or new.n != poles.n or not bounded(spec, new)
        k = len(own) - 1
        if lead is not None and 1 <= k < len(lead) and J > _ABANDON * lead[k]:
            failed = True   # far behind the primary start at the same step
        if new is None or failed or converged or it == iterations:
            if state is not None:
                state.update(next=None if (failed or converged) else nxt, best_p=best_p,
                             best_J=best_J, stale=stale, J_prev=J_prev, trail=trail, own=own,
                             steps=steps)
            break
        poles, cur = nxt, up
    return best_p, best_J, converged, settled


def _contracting(steps):
    """Whether the poles converge linearly to a fixed point: the last three pole steps (of the
    run's ``steps``) each at most ``_GEOM`` times the one before.

    A misplaced pole pair carried across a plateau of J (see :func:`_drifting`) moves by steps
    that do not shrink.
    """
    if len(steps) < 3:
        return False
    a, b, c = steps[-3:]   # plain floats: called at every relocation
    return bool(math.isfinite(a + b + c) and b <= _GEOM * a and c <= _GEOM * b)


def _limit(own):
    """The J a linearly converging relocation tends to (``own``: the run's J up to the current
    one), or None: the last three changes of J of one sign, each at most ``_GEOM`` times the one
    before and their ratios within ``_GEOM_SPREAD`` of each other (the first steps from a start
    fall by orders of magnitude: no rate yet); the limit adds the geometric rest
    ``d rho / (1 - rho)`` (:func:`engines.optimize.linear_rest`, either direction).
    """
    if len(own) < 4:
        return None
    x = own[-4:]
    sign = 1.0 if x[-1] <= x[0] else -1.0
    rest = linear_rest([sign * v for v in x], _GEOM, _GEOM_SPREAD)
    return None if not math.isfinite(rest) else float(x[-1] - sign * rest)


def _floor(spec):
    """:func:`noise_floor` of the problem, computed once."""
    if "noise_floor" not in spec.extra:
        spec.extra["noise_floor"] = noise_floor(spec)
    return spec.extra["noise_floor"]


def _upper(poles):
    return np.concatenate([poles.real.astype(complex), poles.cplx])


def _pole_distance(a, b):
    """Largest distance of a pole of ``a`` to its nearest pole of ``b``, relative to that pole."""
    if a.size == 0 or b.size == 0:
        return 0.0 if a.size == b.size else np.inf
    d = np.abs(np.subtract.outer(a, b))   # (called at every relocation: few array operations)
    d /= np.maximum(np.abs(b), 1e-300)
    return float(d.min(axis=1).max())


def _drifting(trail, up, steps):
    """Whether the poles move steadily (append ``up``, the upper members of the new poles, to
    ``trail``, the recent pole sets; ``steps``: the run's pole steps, the step to ``up`` last).

    On a plateau of J vector fitting often still moves a pole pair, step by step in one direction,
    across a low ridge of J into a better basin (order 100 with 1 % noise: J stays 1.65 times
    its final value for 40 relocations, then drops; LM on J stops on the near side of the ridge).
    Steady: over the last _DRIFT_WINDOW steps each moved a pole by more than _DRIFT_STEP
    (relative) and the net displacement is at least _DRIFT_RATIO of the path (jitter and cycles
    on noisy data go back and forth).
    """
    trail.append(up)
    if len(trail) > _DRIFT_WINDOW + 1:
        del trail[0]
    if len(trail) <= _DRIFT_WINDOW:
        return False
    # the steps between the trail's pole sets are the run's last steps
    last = steps[-_DRIFT_WINDOW:]
    if min(last) <= _DRIFT_STEP or not math.isfinite(sum(last)):
        return False
    return _pole_distance(trail[-1], trail[0]) >= _DRIFT_RATIO * sum(last)


def noise_floor(spec: Spec) -> float:
    """Rough J of the measurement noise: weighted second differences along the frequency axis.

    For white noise of variance s^2 on a smooth response ``|G_{k+1} - 2 G_k + G_{k-1}|^2`` has
    mean ``6 s^2``; curvature of the response only adds to it, so on sparsely sampled resonances
    this overestimates the noise (then no further starts are tried once the fit is near it).
    """
    if spec.G.shape[0] < 5:
        return 0.0
    d2 = spec.G[2:] - 2 * spec.G[1:-1] + spec.G[:-2]
    return float(spec.G.shape[0] * np.sum(np.mean(np.abs(spec.W[1:-1] * d2) ** 2, axis=0)) / 6)


def _relocate_all(spec, n, iterations, enforce, hist):
    """Relocation from the primary start for up to ``_VF_FIRST`` steps, then from the other
    starts for a few steps each (continued to the same budget if one of them is better), until
    one converged to a good fit; the best is then continued to convergence within
    ``iterations``. (A start that converges slowly to a poor minimum, e.g. linearly spread poles
    on modes log-spread over a linear grid, is overtaken at ``_VF_FIRST``; a long relocation
    that carries a misplaced pole into place is only done for the winner.)

    Returns the candidates [(J, start name, poles)], best first, and the pool of relocation
    iterates [(J, poles)] to seed LM from when the best relocation fluctuated on noisy data
    (empty otherwise; see :func:`_seeds`).
    """
    J0 = spec.extra.get("J0", 1.0)
    name, p0 = _start(spec, n, 0)
    pool: list = []
    first = min(iterations, _VF_FIRST)
    states: dict[str, dict] = {name: {}}
    p, J, conv, settled = _run(spec, flip(spec, p0)[0] if enforce else p0, first, _VF_TOL, enforce,
                               hist, pool, states[name])
    lead = list(states[name]["own"])   # the primary start's J, step by step
    out = [(J, name, p)]
    n_pre = min(_VF_PRE, first)
    good = max(_GOOD_FIT * J0, _FLOOR_FACTOR * _floor(spec))
    for k in range(1, _N_STARTS):
        if out[0][0] <= 1e-28 * J0 or (conv and out[0][0] <= good):
            break   # the best start converged to a good fit: no stall to escape from
        name, p0 = _start(spec, n, k)
        states[name] = {}
        p, J, c, st = _run(spec, flip(spec, p0)[0] if enforce else p0, n_pre, _VF_TOL, enforce, hist,
                           pool, states[name], lead)
        if J < out[0][0] and not c and first > n_pre and states[name].get("next") is not None:
            p, J, c, st = _run(spec, None, first - n_pre, _VF_TOL, enforce, hist, pool, states[name])
        if J < out[0][0]:
            conv, settled = c, st
        out.append((J, name, p))
        out.sort(key=lambda c: c[0])
    J, name, p = out[0]
    if not conv and iterations > first and states[name].get("next") is not None:
        # the winner goes on where it stopped, to convergence
        p, J, conv, settled = _run(spec, None, iterations - first, _VF_TOL, enforce, hist, pool,
                                   states[name])
        out[0] = (J, name, p)
    if settled or out[0][0] < _NOISY * _floor(spec):
        pool = []
    return out, pool


def _seeds(pool, J_best):
    """Distinct relocation iterates within _POOL_RANGE of the best J, at most _POOL_MAX, best first.

    On noisy data the relocation ends fluctuating (or cycling) between pole sets whose J says
    little about the minimum of J their LM descent reaches: on ro,3.s1p (order 11) LM from the
    best iterate ends 7 % above vector fitting's J, from the ninth best 18 % below it; two LM
    steps from each already rank them as their full descents do.
    """
    out: list = []
    for J, p in sorted(pool, key=lambda t: t[0]):   # loop over the (few dozen) iterates
        if J > _POOL_RANGE * J_best or len(out) >= _POOL_MAX:
            break
        if not out or all(abs(J - q[0]) > 1e-9 * J for q in out):   # cycles repeat pole sets
            out.append((J, p))
    return out


def fit(spec: Spec, n: int, iterations: int = 20, refine: int = 10, tol: float = 1e-10, stable: str | None = None,
        progress: Callable | None = None) -> VFResult:
    """Vector fitting with several starts, then LM on J; ``stable`` None, "reflect" or "enforce".

    ``"reflect"``: the unconstrained fit; if it has unstable poles, they are flipped, the residues
    re-fitted and (``refine > 0``) LM continued with stable poles only; that result is compared
    with the ``"enforce"`` fit (poles flipped after every relocation) and the better on J is kept.
    A fit that left poles parked outside the band gets them moved to its largest residual
    (see _swap); a fit exact to rounding one step of iterative refinement of its residues (see
    _polish).
    """
    res = _fit(spec, n, iterations, refine, tol, stable, progress)
    if refine:
        res = _swap(spec, res, stable, refine, tol)
    return _polish(spec, res)


def _parked(spec: Spec, poles: Poles) -> tuple[np.ndarray, np.ndarray]:
    """Poles parked outside the band (continuous time): the real poles, farthest from the band
    first, when the farthest lies more than a factor _PARKED outside the data's band (where a
    pole only shapes the response's slope or constant), and the complex pairs outside it,
    farthest first. Arrays of indices into ``poles.real`` and ``poles.cplx``."""
    lo, hi = spec.band
    mid = np.sqrt(lo * hi)

    def order(x):
        a = np.abs(x)
        idx = np.argsort(-np.abs(np.log(np.maximum(a, 1e-300) / mid)))
        return idx, (a[idx] < lo / _PARKED) | (a[idx] > hi * _PARKED)
    ir, out_r = order(poles.real)
    ic, out_c = order(poles.cplx)
    return (ir if out_r.size and out_r[0] else ir[:0]), ic[out_c]


def _residual_peak(spec: Spec, P: ComplexArray, n: int) -> tuple[float, float, float]:
    """Frequency (scaled, continuous time) of the largest weighted residual energy, smoothed
    over about a quarter of the mean pole spacing, a damping ratio from its half-power width
    (at least 1e-3), and the peak's height relative to the mean of the smoothed energy."""
    e = np.sum(np.abs(spec.W * (spec.G - P)) ** 2, axis=1)
    # np.convolve's 'same' is as long as the longer input: the window must not outgrow the data
    L = min(max(3, spec.G.shape[0] // max(4 * n, 1)), e.size)
    es = np.convolve(e, np.ones(L) / L, mode="same")
    k = int(np.argmax(es))
    height = float(es[k] / max(float(es.mean()), 1e-300))
    below = np.flatnonzero(es <= es[k] / 2)
    lo = below[below < k].max(initial=0)
    hi = below[below > k].min(initial=es.size - 1)
    w = spec.xi.imag
    return float(w[k]), float(max(abs(w[hi] - w[lo]) / (2 * abs(w[k])), 1e-3)), height


def _feasible(spec: Spec, stable: bool) -> Callable[[Poles], bool]:
    """What LM steps must keep: stable and bounded poles (``stable``), or bounded ones."""
    if stable:
        return lambda q: is_stable(spec, q) and bounded(spec, q)
    return lambda q: bounded(spec, q)


def _swap(spec: Spec, res: VFResult, stable: str | None, refine: int, tol: float) -> VFResult:
    """Greedy pole swaps: while the fit keeps poles parked outside the band (a real one, taken
    with the next real one farthest out, or a complex pair; see _parked) and its error peaks at
    one frequency (``_SWAP_PEAK`` times the mean), move them, as one lightly damped pair, to the
    largest residual (see _residual_peak) and run LM from there; kept when J drops (at most
    _SWAPS times).

    Vector fitting's relocation can end with a pair split into two real poles pushed out of the
    band (order 100, mechanical band, 1 % noise: one at 3e-3 and one at 1e3 times the band's
    centre) while a resonance stays unfitted; the relocation would need 80 more steps across a
    plateau of J to bring them in (vector fitting's own did not within 100 at 10,000
    frequencies: J 1.55 times ours after the swap). Greedy placement at the largest error is
    AAA's rule for its support points (Nakatsukasa, Sete & Trefethen 2018).
    """
    J0 = spec.extra.get("J0", 1.0)
    if spec.region != "continuous" or not (res.J > _ROUNDING * J0) or not np.isfinite(res.J):
        return res
    chk = _feasible(spec, stable is not None and is_stable(spec, res.poles))
    for _ in range(_SWAPS):   # loop over (at most two) swaps, each an LM run
        ir, ic = _parked(spec, res.poles)
        if ir.size >= 2:
            real, cplx = np.delete(res.poles.real, ir[:2]), res.poles.cplx
        elif ic.size:
            real, cplx = res.poles.real, np.delete(res.poles.cplx, ic[:1])
        else:
            break
        w, z, height = _residual_peak(spec, res.P, res.poles.n)
        if height < _SWAP_PEAK:   # the error is spread: no unfitted mode to move poles to
            break
        q = Poles(np.sort(real), np.sort_complex(np.append(cplx, w * (-z + 1j))))
        if not chk(q):
            break
        q, J, h, C, P = lm(spec, q, refine, max(tol, _LM_TOL), chk)
        if not J < res.J * (1 - _SWAP_GAIN):
            break
        res = replace(res, poles=q, C=C, P=P, J=J, lm_history=list(res.lm_history) + list(h),
                      swaps=res.swaps + 1)
    return res


def _polish(spec: Spec, res: VFResult) -> VFResult:
    """One step of iterative refinement of the residues of a fit exact to rounding (J at most
    _POLISH of the data energy): the residue fit of the residual, added (kept if J drops).

    The least-squares solve leaves a residual of a few units in the last place of the residues;
    the refinement step takes the last digits (tee.s3p S11, a constant 1/3: RMS error 4.5e-16
    -> 3.4e-18, vector fitting's 3.0e-16).
    """
    J0 = spec.extra.get("J0", 1.0)
    if not (0 < res.J <= _POLISH * J0):
        return res
    dC = residues(replace(spec, G=spec.G - res.P), res.poles)[0]
    C = res.C + dC
    P = basis_response(spec, res.poles, C)
    J = _sse(spec, P)
    return replace(res, C=C, P=P, J=J) if J < res.J else res


def _fit(spec, n, iterations, refine, tol, stable, progress):
    J0 = spec.extra.get("J0", 1.0)
    guard = _feasible(spec, True)
    hist: list = []
    check = functools.partial(_feasible, spec)

    def finish_one(poles, start, use_guard, flipped=0, J=None):
        lm_hist: list = []
        if refine and (J is None or J > _LM_EXACT * J0):
            # at the rounding level of the data LM's gains are gains on the data's last digits
            steps = refine if J is None or J > _ROUNDING * J0 else min(refine, _LM_ROUNDING_STEPS)
            poles, J, lm_hist, C, P = lm(spec, poles, steps, max(tol, _LM_TOL), check(use_guard), progress)
        else:
            C, P, J = residues(spec, poles)
        return VFResult(poles, C, P, J, hist, lm_hist, start, flipped)

    def finish(relocated, use_guard, suffix="", flip_first=False, flipped=0):
        """LM from the best relocation result, and from the runner-up when several starts ran
        (the best VF fixed point is not always in the basin of the best minimum of J); when the
        relocation fluctuated on noisy data, from the best of short LM descents from several of
        its iterates (see _seeds)."""
        cands, pool = relocated
        best = None
        # the runner-up only when its relocation J is close to the best one's
        near = [c for c in cands[1:2] if c[0] <= _RUNNER_UP * cands[0][0]]
        seeds = _seeds(pool, cands[0][0]) if refine > _POOL_STEPS else []
        # iterates within a few percent of each other fluctuate about one minimum: no seeding
        if len(seeds) > 1 and seeds[-1][0] > _POOL_SPREAD * seeds[0][0]:
            chk = check(use_guard)
            trial = []
            for J, poles in seeds:   # loop over the (few) seeds: two LM steps each
                q = flip(spec, poles)[0] if flip_first else poles
                if use_guard and not guard(q):
                    continue
                trial.append(lm(spec, q, _POOL_STEPS, max(tol, _LM_TOL), chk))
            if trial:
                q, J, h = min(trial, key=lambda t: t[1])[:3]
                r = finish_one(q, cands[0][1] + " (best of LM from relocation iterates)" + suffix,
                               use_guard, flipped, J)
                r.lm_history = list(h) + list(r.lm_history)
                return r
        for J, start, poles in (cands[:1] + near) if refine else cands[:1]:
            if flip_first:
                poles, nf = flip(spec, poles)
                J = J if nf == 0 else None
            r = finish_one(poles, start + suffix, use_guard, flipped, J)
            if best is None or r.J < best.J:
                best = r
        return best

    cands = _relocate_all(spec, n, iterations, stable == "enforce", hist)
    if stable is None:
        free = finish(cands, False)
        if is_stable(spec, free.poles) or not refine:
            return free
        # an unstable optimum is often a poor local one (the relocation wandered into the right
        # half-plane): the relocation with flipped poles is one more start for the free fit
        alt = finish(_relocate_all(spec, n, iterations, True, hist), False,
                     " (flipped at every iteration)", True)
        return alt if alt.J < free.J else free
    if stable == "enforce":
        return finish(cands, True, flip_first=True)
    free = finish(cands, False)
    if is_stable(spec, free.poles):
        return free
    flipped, nflip = flip(spec, free.poles)
    res = finish_one(flipped, free.start + ", flipped", True, nflip)
    if not refine:   # mirror only (and re-fit the residues)
        return res
    res_e = finish(_relocate_all(spec, n, iterations, True, hist), True,
                   " (flipped at every iteration)", True, nflip)
    return res if res.J <= res_e.J else res_e
