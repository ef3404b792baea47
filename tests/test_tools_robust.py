"""The Holmberg procedure's steps as session actions (boards.tools_robust): each equals the engine's
result, the state lives on the boards, and the batch step runs the same on a process pool."""
import numpy as np
import pytest

from boards import Session
from engines import robust
from engines.data import DataError


@pytest.fixture(scope="module")
def steps():
    s = Session.demo()
    d = s.data.by_name("maglev experiment")
    c = s.controllers.by_name("maglev C0")
    r24 = s.robust_estimate(d.id, c.id)
    return s, d, c, r24


def test_steps_2_to_5_equal_the_engine_and_put_the_plant_on_the_board(steps):
    s, d, c, r24 = steps
    filt = robust.data_filter(d.data, c.controller, structure="armax", order=2)
    ls = robust.filtered_ls(d.data, c.controller, filt)
    np.testing.assert_allclose(r24.ls.theta, ls.theta, rtol=1e-12)
    assert r24.item in s.models.items and r24.item.estimate.parameters is not None
    ell = s.robust_ellipsoid(r24.item.id, 0.99)
    np.testing.assert_allclose(ell.P, robust.ellipsoid(ls, 0.99).P, rtol=1e-10)
    assert any("robust_estimate data='maglev experiment'" in ln for ln in s.log)


def test_steps_5_to_7_from_the_model_equal_design_robust(steps):
    s, d, c, r24 = steps
    r7 = s.robust_design_step(r24.item.id, 0.99, 0.05, 0.7, Rfix=(1.0, -1.0), Sfix=1.0)
    k = s.design_robust(d.id, c.id, add_model=False)       # steps 2-7 in one call, same defaults
    assert r7.design.feasible and r7.design.margin > 1
    np.testing.assert_allclose(r7.design.controller.R, k.controller.R, rtol=1e-9)
    np.testing.assert_allclose(r7.design.controller.S, k.controller.S, rtol=1e-9)
    # Fig. 3b: the poles for the ellipse boundary are the engine's
    np.testing.assert_allclose(r7.boundary_poles, robust.boundary_poles(r7.ellipsoid, r7.design.controller, 120))
    n = len(s.controllers.items)
    s.add_controller(r7.design.controller, Ts=d.data.Ts, name="copied", origin="test")
    assert len(s.controllers.items) == n + 1 and s.controllers.items[-1].name == "copied"


@pytest.mark.slow   # Monte-Carlo / subprocess runs: in the full run, not in --quick
def test_sample_check_is_the_same_in_process_and_on_a_pool(steps):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    s, d, c, r24 = steps
    r7 = s.robust_design_step(r24.item.id)
    here = s.robust_sample_check(r24.item.id, r7.design.controller, n=4000, seed=3)
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as ex:
        there = s.robust_sample_check(r24.item.id, r7.design.controller, n=4000, seed=3, executor=ex)
    assert here.n == there.n == 4000 and here.n_outside == there.n_outside
    assert here.worst_depth == there.worst_depth
    # a robust design (margin > 1) leaves every sampled plant in D
    assert r7.design.margin > 1 and here.all_inside


@pytest.mark.parametrize("call", [
    lambda s, r: s.robust_ellipsoid(s.data.items[0].id),
    lambda s, r: s.robust_ellipsoid(r.item.id, 1.5),
    lambda s, r: s.robust_design_step("nope"),
    lambda s, r: s.robust_sample_check(r.item.id, s.data.items[0].id),
    lambda s, r: s.add_controller("not a controller"),
])
def test_a_failed_step_leaves_the_session_unchanged(call):
    s = Session.demo()
    r = s.robust_estimate(s.data.by_name("maglev experiment").id, s.controllers.by_name("maglev C0").id)
    before, n = s.to_bytes(), len(s.journal)
    with pytest.raises(DataError):
        call(s, r)
    assert s.to_bytes() == before and len(s.journal) == n
