"""Holmberg steps 8-9 ([HVB] §3, §6.5; ALGORITHMS §5.7): the engine additions
(``internal_model`` standard deviations and pole check, ``unmodeled_comparison``) and the Session
methods the robust panel calls, on the demo's simulated maglev scenario."""
from __future__ import annotations

import numpy as np
import pytest

from boards import Session
from boards.items import DataItem
from engines import robust
from engines.data import DataError
from engines.scenarios import maglev_experiment
from tests.test_robust import match as _match, roots as _roots

D = robust.DRegion(0.05, 0.7)


@pytest.fixture(scope="module")
def robust_loop():
    """Steps 1-7 on the demo's experiment (seed 1), S_fix = 1 + q^-1 as the panel's default."""
    d, info = maglev_experiment(seed=1)
    K0 = info["controller"]
    F = robust.data_filter(d, K0)
    ls = robust.filtered_ls(d, K0, F)
    des = robust.design(ls.theta, robust.ellipsoid(ls, 0.99), D, Rfix=[1, -1], Sfix=[1, 1])
    assert des.feasible
    return ls, des.controller


def test_theta_q_standard_deviations_monte_carlo(robust_loop):
    ls, K = robust_loop
    est, sd = [], []
    for seed in range(10, 30):
        d2, _ = maglev_experiment(seed=seed, controller=K)
        im = robust.internal_model(d2, K, ls.theta, deg_q=1, Rfix=[1], Sfix=[1, 1])
        est.append(im.theta_Q)
        sd.append(im.std)
        # the covariance is sigma^2 (Phi^T Phi)^-1 of the regression (13), built here independently
        e2 = im.eps2
        Phi = np.column_stack([e2[im.start:], e2[im.start - 1:-1]])
        r = im.eps1[im.start:] - Phi @ im.theta_Q
        cov = r @ r / (r.size - 2) * np.linalg.inv(Phi.T @ Phi)
        np.testing.assert_allclose(im.covariance, cov, rtol=1e-8)
    ratio = np.std(est, axis=0) / np.mean(sd, axis=0)
    # reported and Monte-Carlo spread agree within a factor of 2 (e_u is not white, so not exactly)
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio


def test_nominal_poles_unchanged_and_particular_solution(robust_loop):
    ls, K = robust_loop
    d2, _ = maglev_experiment(seed=2, controller=K)
    for deg_q in (0, 1, 3):
        im = robust.internal_model(d2, K, ls.theta, deg_q=deg_q, Rfix=[1], Sfix=[1, 1])
        assert im.particular == "controller"
        assert im.pole_shift < 1e-9
        assert _match(_roots(robust.closed_loop_poly(ls.theta, K)), im.poles_after) < 1e-9
        # S_fix = 1 + q^-1 kept: zero gain at Nyquist
        assert abs(np.polyval(im.controller.S[::-1], -1.0)) < 1e-12
    # S_fix that does not divide S: the particular solution is recomputed (and said so)
    K1 = robust.design(ls.theta, robust.ellipsoid(ls, 0.99), D, Rfix=[1, -1]).controller
    d2b, _ = maglev_experiment(seed=2, controller=K1)
    assert robust.internal_model(d2b, K1, ls.theta, deg_q=1, Rfix=[1], Sfix=[1, 1]).particular == "recomputed"


def test_unmodeled_comparison(robust_loop):
    ls, K = robust_loop
    d2, _ = maglev_experiment(seed=2, controller=K)
    im = robust.internal_model(d2, K, ls.theta, deg_q=1, Rfix=[1], Sfix=[1, 1])
    d3, _ = maglev_experiment(seed=2, controller=im.controller)
    c = robust.unmodeled_comparison(d2, d3, K, im.controller, ls.theta, skip=20)
    e0 = robust.unmodeled_response(d2, K, ls.theta)[0][20:]
    e1 = robust.unmodeled_response(d3, im.controller, ls.theta)[0][20:]
    np.testing.assert_allclose(c.e_before, e0, atol=1e-12)
    np.testing.assert_allclose(c.e_after, e1, atol=1e-12)
    assert c.std_before == pytest.approx(np.std(e0)) and c.std_after == pytest.approx(np.std(e1))
    assert c.reduction == pytest.approx(1 - np.std(e1) / np.std(e0))
    assert c.t.size == e0.size and c.t[0] == pytest.approx(20 * d2.Ts)
    # another reference (period 0.5 s) is refused: STD(e_u) is compared on the same reference only
    d4, _ = maglev_experiment(seed=2, controller=im.controller, period=0.5)
    with pytest.raises(DataError, match="same reference"):
        robust.unmodeled_comparison(d2, d4, K, im.controller, ls.theta)
    with pytest.raises(DataError, match="length"):
        robust.unmodeled_comparison(d2, maglev_experiment(seed=2, controller=K, N=500)[0], K, K, ls.theta)


# ------------------------------------------------------------------------------------------
# the Session methods on the demo
# ------------------------------------------------------------------------------------------
def _demo_steps():
    s = Session.demo()
    d = next(i for i in s.data if i.name == "maglev experiment")
    c0 = next(i for i in s.controllers if i.name == "maglev C0")
    k = s.design_robust(d.id, c0.id, Sfix=(1.0, 1.0), add_model=False, require_feasible=True)
    d2 = s.robust_second_experiment(k.id, d.id)
    r8 = s.robust_reestimate(d2.id, k.id)
    r9 = s.robust_internal_model(d2.id, k.id, r8.item.id, deg_q=1)
    return s, d, k, d2, r8, r9


@pytest.fixture(scope="module")
def demo():
    return _demo_steps()


def test_demo_steps_8_9_reduce_std_eu(demo):
    s, d, k, d2, r8, r9 = demo
    # step 8: simulated on the scenario's plant with the robust controller, labelled as simulated
    assert d2.origin.startswith("simulated") and "robust RST" in d2.origin
    assert d2.scenario["settings"]["controller"]["S"] == pytest.approx(list(k.controller.S))
    assert d2.scenario["settings"]["seed"] == d.scenario["settings"]["seed"] + 1
    # steps 2-4 on it: theta2 near the true (beta, gamma), the model with its covariance on the board
    assert abs(r8.ls.theta[0] - 2.0203) < 0.05
    assert r8.item.estimate.covariance.shape == (2, 2) and np.all(r8.item.estimate.std > 0)
    # step 9: the Q-controller on the board, STD(e_u) lower on the same reference and noise
    assert r9.kind == "simulated"
    q = next(i for i in s.controllers if i.name == "Q-controller")
    assert q is r9.item and "θ̂_Q" in q.description
    assert r9.comparison.std_after < r9.comparison.std_before
    # nominal closed-loop poles of theta2 unchanged, checked here independently of the engine
    th2 = r8.item.estimate.parameters
    a0 = robust.closed_loop_poly(th2, k.controller)
    a1 = robust.closed_loop_poly(th2, q.controller)
    a1 = a1[:np.flatnonzero(np.abs(a1) > 1e-12)[-1] + 1]       # Q's terms cancel up to round-off
    assert a1.size == a0.size and np.max(np.abs(a1 - a0)) < 1e-12
    assert _match(_roots(a0), _roots(a1)) < 1e-9
    assert r9.result.std.shape == (2,) and np.all(r9.result.std > 0)
    # the repeated experiment (Q-controller, same seed) is on the data board
    assert r9.data_item is not None and r9.data_item.scenario["settings"]["seed"] == d2.scenario["settings"]["seed"]
    print(f"demo STD(e_u): {r9.comparison.std_before:.4f} -> {r9.comparison.std_after:.4f} "
          f"({100 * r9.comparison.reduction:.1f} %)")


def test_demo_steps_8_9_log_and_session_file(demo):
    s = demo[0]
    joined = "\n".join(s.log)
    for key in ("robust_second_experiment", "robust_reestimate", "robust_internal_model", "deg_q=1"):
        assert key in joined
    s2 = Session.from_bytes(s.to_bytes())
    assert next(i for i in s2.data if i.name.startswith("second experiment")).scenario == demo[3].scenario
    assert next(i for i in s2.controllers if i.name == "Q-controller").controller == demo[5].item.controller


def test_measured_second_experiment_uses_the_prediction_of_13(demo):
    s, d, k, d2, r8, r9 = demo
    s = Session.from_bytes(s.to_bytes())
    # the same data without scenario, as if imported from a file
    plain = s.add(DataItem(d2.data, name="imported second experiment", origin="imported from file x.mat"))
    with pytest.raises(DataError, match="not a simulated scenario"):
        s.robust_second_experiment(k.id, plain.id)
    r = s.robust_internal_model(plain.id, k.id, r8.item.id, deg_q=1)
    assert r.kind == "predicted (13)" and r.data_item is None
    assert r.comparison.std_before == pytest.approx(r.result.std_before)
    assert r.comparison.std_after < r.comparison.std_before


def test_step9_refuses_fixed_factors_that_do_not_divide(demo):
    s, d, k, d2, r8, r9 = demo
    s = Session.from_bytes(s.to_bytes())
    n = len(s.controllers)
    with pytest.raises(DataError, match="S_fix = .* does not divide S"):
        s.robust_internal_model(d2.id, k.id, r8.item.id, deg_q=1, Sfix=(1.0, -0.5))
    with pytest.raises(DataError, match="R_fix = .* does not divide R"):
        s.robust_internal_model(d2.id, k.id, r8.item.id, deg_q=1, Rfix=(1.0, -0.5))
    assert len(s.controllers) == n


def test_fuzz_steps_8_9_session_methods(demo):
    """Hostile arguments: DataError only, and a refused step leaves the session unchanged."""
    from hypothesis import given, settings, strategies as st

    from tests.fuzzing import FUZZ, guard

    s0, d, k, d2, r8, r9 = demo
    blob = s0.to_bytes()
    ids = [d.id, k.id, d2.id, r8.item.id, "nope", None, 3]
    polys = [1.0, (1.0, 1.0), (1.0, -1.0), (0.0,), (), "x", (np.nan,), (1.0, 1e300), None]

    @settings(max_examples=40, **FUZZ)
    @given(st.sampled_from(ids), st.sampled_from(ids), st.sampled_from(ids),
           st.sampled_from([0, 1, -1, 2.5, 10**9, "1", None]), st.sampled_from(polys), st.sampled_from(polys),
           st.sampled_from([None, 0, -3, 2**40, "x"]))
    def run(data_id, ctrl_id, model_id, deg_q, Rfix, Sfix, seed):
        s = Session.from_bytes(blob)
        before = s.to_bytes()
        for fn in (lambda: s.robust_internal_model(data_id, ctrl_id, model_id, deg_q=deg_q, Rfix=Rfix, Sfix=Sfix),
                   lambda: s.robust_second_experiment(ctrl_id, data_id, seed=seed),
                   lambda: s.robust_reestimate(data_id, ctrl_id, filter_order=deg_q)):
            out = guard(fn)
            if isinstance(out, DataError):
                assert s.to_bytes() == before, "a refused step changed the session"
            before = s.to_bytes()

    run()


def test_unmodeled_responses_view_draws_the_engine_numbers(demo):
    from figures.robust import unmodeled_responses

    c = demo[5].comparison
    fig = unmodeled_responses(c, before="robust RST", after="Q-controller")
    assert [tr.name for tr in fig.data] == [f"robust RST: STD(e_u) = {c.std_before:.4g}",
                                            f"Q-controller: STD(e_u) = {c.std_after:.4g}"]
    np.testing.assert_array_equal(fig.data[0].y, c.e_before)
    np.testing.assert_array_equal(fig.data[1].x, c.t)
    assert f"{100 * c.reduction:.1f} % lower" in fig.layout.title.text


def test_step9_says_when_theta2_failed_the_step8_check(demo):
    """Issue 30 item 8: step 8 said "not close ... repeat step 2"; step 9 on that model runs (the
    user asked for it) and says so: in its result, the controller's description and the log."""
    s, d, k, d2, r8, r9 = demo
    assert not r8.validation.close   # the demo's θ̂2 (seed 2) fails the comparison: the case
    assert "failed step 8's pole comparison" in r9.caveat and "repeat step 2" in r9.caveat
    assert r9.caveat in r9.item.description
    assert any("failed step 8" in line for line in s.log)
    # a θ̂2 that passed its check: no caveat
    s = Session.from_bytes(s.to_bytes())
    m = s.find(r8.item.id)
    m.estimate.details["validation_close"] = True
    r = s.robust_internal_model(d2.id, k.id, m.id, deg_q=1, name="Q on a checked model")
    assert r.caveat == "" and "caution" not in r.item.description


def test_the_papers_eu_reductions_are_stated_per_deg_q():
    # [HVB] §6.5: dim θ_Q = deg Q + 1; 1.7 % at dim 1, 18.66 % at dim 2 (issue 30 item 9)
    from pathlib import Path

    from engines.robust import HVB_EU_REDUCTION, paper_reduction_text

    assert HVB_EU_REDUCTION == {0: 1.7, 1: 18.66}
    assert "1.7 % at deg Q = 0 (dim θ_Q = 1)" in paper_reduction_text(0)
    assert "no deg Q = 3" in paper_reduction_text(3)
    doc = (Path(__file__).resolve().parents[1] / "docs" / "app.md").read_text(encoding="utf-8")
    assert "19 % on its maglev with dim θ_Q = 2" not in doc and "18.66 % with dim θ_Q = 2" in doc
