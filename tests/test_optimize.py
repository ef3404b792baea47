"""Tests of engines.optimize.levenberg_marquardt: the one guarded LM of closid and freqid."""
import numpy as np
import pytest

from engines.data import DataError
from engines.optimize import levenberg_marquardt


def _rosen(a=1.0, b=10.0):
    """Rosenbrock as residuals e = [b (x1 - x0^2), a - x0]; J = -de/dx."""
    calls = {"res": 0, "jac": 0}

    def resjac(x, jac=True):
        calls["res"] += 1
        e = np.array([b * (x[1] - x[0] ** 2), a - x[0]])
        if not jac:
            return e, None
        calls["jac"] += 1
        return e, -np.array([[-2 * b * x[0], b], [-1.0, 0.0]])
    return resjac, calls


def test_rosenbrock_converges_from_the_classic_start():
    rj, calls = _rosen()
    res = levenberg_marquardt(rj, [-1.2, 1.0], 200, tol=1e-15)
    np.testing.assert_allclose(res.x, [1.0, 1.0], atol=1e-8)
    assert res.cost < 1e-16
    assert all(np.diff(res.history) < 0)          # every accepted step lowers the cost
    assert res.history[-1] == res.cost and res.nit == len(res.history)
    assert calls["jac"] == res.nit + 1            # one Jacobian per accepted step (plus the start)


def test_normal_equations_form_gives_the_same_minimum():
    rj, _ = _rosen(a=2.0)

    def rj_normal(x, jac=True):
        e, J = rj(x, jac)
        return e, ((J.T @ J, J.T @ e) if jac else None)
    res = levenberg_marquardt(rj_normal, [-1.2, 1.0], 200, tol=1e-15)
    np.testing.assert_allclose(res.x, [2.0, 4.0], atol=1e-7)


def test_guard_rejects_steps_and_is_never_evaluated_outside():
    rj, _ = _rosen()
    seen = []

    def rj_logged(x, jac=True):
        seen.append(x.copy())
        return rj(x, jac)
    # feasible set x0 <= 0.5: the minimum (1, 1) is outside; LM must stop inside, at a lower cost
    res = levenberg_marquardt(rj_logged, [-1.2, 1.0], 200, tol=1e-15, feasible=lambda x: x[0] <= 0.5)
    assert all(x[0] <= 0.5 for x in seen)
    assert res.x[0] <= 0.5 and res.cost < rj(np.array([-1.2, 1.0]))[0] @ rj(np.array([-1.2, 1.0]))[0]
    assert res.cost > 0.2                          # it did not reach the unconstrained minimum
    # a guard that rejects everything: no step, the start is returned
    res0 = levenberg_marquardt(rj, [-1.2, 1.0], 50, feasible=lambda x: False, max_tries=5)
    np.testing.assert_array_equal(res0.x, [-1.2, 1.0])
    assert res0.status == "no descent" and res0.history == []


def test_iteration_bound_floor_and_progress():
    rj, calls = _rosen()
    got = []
    res = levenberg_marquardt(rj, [-1.2, 1.0], 3, tol=0.0, progress=lambda it, V: got.append((it, V)))
    assert res.nit == 3 and len(res.history) == 3 and res.status == "max_iter"
    assert [g[0] for g in got] == [1, 2, 3] and [g[1] for g in got] == res.history
    # a floor above the start's cost: no iteration at all
    res_f = levenberg_marquardt(rj, [-1.2, 1.0], 100, floor=1e9)
    assert res_f.nit == 0 and res_f.status == "floor"
    # a linear problem is solved in one step by the Gauss-Newton limit of LM (mu -> 0)
    A = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 7.0]])
    y = np.array([1.0, -1.0, 2.0])
    lin = lambda x, jac=True: (y - A @ x, A if jac else None)  # noqa: E731
    res_l = levenberg_marquardt(lin, np.zeros(2), 50, tol=1e-14, mu0=1e-12)
    np.testing.assert_allclose(res_l.x, np.linalg.lstsq(A, y, rcond=None)[0], rtol=1e-9)


def test_bad_input():
    rj, _ = _rosen()
    with pytest.raises(DataError, match="resjac"):
        levenberg_marquardt(None, [0.0, 0.0], 10)
    with pytest.raises(DataError, match="x0"):
        levenberg_marquardt(rj, [[0.0, np.nan]], 10)
    with pytest.raises(DataError, match="max_iter"):
        levenberg_marquardt(rj, [0.0, 0.0], -1)
    with pytest.raises(DataError, match="mu_up"):
        levenberg_marquardt(rj, [0.0, 0.0], 10, mu_up=1.0)
    with pytest.raises(DataError, match="feasible"):
        levenberg_marquardt(rj, [0.0, 0.0], 10, feasible=3)


def test_final_jacobian_is_optional_and_gn_tol_stops_before_a_trial():
    rj, calls = _rosen()
    full = levenberg_marquardt(rj, [-1.2, 1.0], 200, tol=1e-15)
    rj2, calls2 = _rosen()
    lean = levenberg_marquardt(rj2, [-1.2, 1.0], 200, tol=1e-15, final_jac=False)
    np.testing.assert_allclose(lean.x, full.x, rtol=0, atol=0)   # the same steps
    assert calls2["jac"] == calls["jac"] - 1                   # no Jacobian at the final point
    # at the minimum of a problem with a residual the Gauss-Newton step predicts (almost)
    # nothing: no trial is evaluated
    A = np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 2.0]])
    y = np.array([0.0, 2.0, 1.0])
    calls3 = {"res": 0}

    def linear(x, jac=True):
        calls3["res"] += 1
        return y - A @ x, A
    x_ls = np.linalg.lstsq(A, y, rcond=None)[0]
    res = levenberg_marquardt(linear, x_ls, 50, tol=1e-15, gn_tol=1e-6)
    assert res.status == "tol" and res.nit == 0 and calls3["res"] == 1
    res = levenberg_marquardt(linear, x_ls + 0.1, 50, tol=1e-15, gn_tol=1e-6)
    assert res.nit >= 1 and np.allclose(res.x, x_ls, atol=1e-4)   # within the first damped step
    # away from it the same gn_tol does not stop the descent
    rj4, _ = _rosen()
    res = levenberg_marquardt(rj4, [-1.2, 1.0], 200, tol=1e-15, gn_tol=1e-6)
    assert res.cost < 1e-10 and res.nit > 5


def _slow_linear():
    """A descent that converges linearly to a non-zero cost: e = [1 - x, 1] with a Jacobian twice
    the true one (each step covers half the remaining distance, the cost above its minimum 1
    falls by 4 per step)."""
    def resjac(x, jac=True):
        return np.array([1.0 - x[0], 1.0]), (np.array([[2.0], [0.0]]) if jac else None)
    return resjac


def test_linear_rest_predicts_the_rest_of_a_geometric_descent():
    from engines.optimize import linear_rest
    costs = [1.0 + 0.5 ** k for k in range(6)]
    assert linear_rest(costs) == pytest.approx(0.5 ** 5)          # the geometric tail sum
    assert linear_rest(costs[:3]) == np.inf                       # too few costs
    assert linear_rest([4.0, 3.0, 2.9, 2.0]) == np.inf            # no single rate
    assert linear_rest([1.0, 2.0, 1.5, 1.2]) == np.inf            # a rise
    assert linear_rest([1.0, 0.1, 0.01, 0.001], rate=0.05) == np.inf  # rate 0.1 above the bound


def test_rest_tol_stops_a_linear_descent_early_and_close():
    full = levenberg_marquardt(_slow_linear(), [0.0], 200, tol=1e-14, mu0=1e-12)
    early = levenberg_marquardt(_slow_linear(), [0.0], 200, tol=1e-14, mu0=1e-12, rest_tol=1e-3)
    assert early.status == "rest" and full.status == "tol"
    assert early.nit < full.nit / 2
    # the predicted rest was right: the cost left above the minimum (1) is within rest_tol
    assert full.cost == pytest.approx(1.0, abs=1e-12)
    assert 0 < early.cost - full.cost <= 1e-3 * early.cost


def test_shrink_rescues_a_descent_whose_damping_hardly_shortens_the_step():
    """Rosenbrock from (-1.2, 1) with almost no initial damping: the Gauss-Newton step (scaled
    length 71.7) is rejected, and ten times the damping, ten times over, leaves it as long; with
    shrink the second trial is a quarter as long and the descent reaches the minimum."""
    x0 = np.array([-1.2, 1.0])
    log = []

    def rj(x, jac=True):
        log.append(x.copy())
        e = np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])
        return e, (-np.array([[-20 * x[0], 10.0], [-1.0, 0.0]]) if jac else None)
    plain = levenberg_marquardt(rj, x0, 200, tol=1e-15, mu0=1e-12)
    assert plain.status == "no descent" and plain.nit == 1 and plain.history == []
    log.clear()
    short = levenberg_marquardt(rj, x0, 200, tol=1e-15, mu0=1e-12, shrink=0.25)
    np.testing.assert_allclose(short.x, [1.0, 1.0], atol=1e-8)
    J = np.array([[-24.0, 10.0], [-1.0, 0.0]])
    d = np.sqrt(np.sum(J * J, axis=0))                   # LM's column scales at x0
    first, second = (np.linalg.norm((x - x0) * d) for x in log[1:3])
    assert second <= 0.25 * first * (1 + 1e-9)
    with pytest.raises(DataError, match="shrink"):
        levenberg_marquardt(rj, x0, 5, shrink=1.0)
    with pytest.raises(DataError, match="rest_tol"):
        levenberg_marquardt(rj, x0, 5, rest_tol=-1.0)
