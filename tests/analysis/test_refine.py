"""Margin-optimal waypoints: never worse than the plan, wider where it can be, limits kept,
dropped waypoints really unneeded, all checked with an independent numpy projection."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

import jaxvis as jv
from jaxvis import Plan, RefineConfig, Refined, Status, plan_batch, refine_batch
from jaxvis.figures import image as figures
from jaxvis.planning.status import failing_waypoints

pytestmark = pytest.mark.slow  # end to end: the full suite's, not the quick tier's

# The planner settings of tests/planning/test_planner.py and tests/studies/test_runner.py: the same programs.
CFG = jv.PlanConfig(border_px=10.0, schemes=("linear",), samples=64, max_frames=0,
                    servo=jv.ServoConfig(steps=300))
RCFG = RefineConfig(rescue=True)
N = 256


def _with_unneeded_waypoint(robot, cam, scs, plans, i):
    """Plan ``i`` (a direct move) with a waypoint added halfway and pushed 0.1 rad off the line,
    in the direction (of a few tried) that narrows the margin most (numpy check below)."""
    p = jax.tree_util.tree_map(lambda x: np.array(x[i]), plans)
    sc = jax.tree_util.tree_map(lambda x: np.asarray(x)[i], scs)
    q0, q1 = p.waypoints[0], p.waypoints[1]
    rng = np.random.default_rng(0)
    tries = [0.5 * (q0 + q1) + 0.1 * d / np.linalg.norm(d) for d in rng.normal(size=(8, 6))]
    margins = [_dense_numpy_check(robot, cam, sc, np.stack([q0, m, q1]), 1, CFG.samples) for m in tries]
    k = int(np.argmin(margins))
    assert margins[k] < float(p.min_margin) - 2.0  # the waypoint only narrows the path
    p.waypoints[1:] = q1
    p.waypoints[1] = tries[k]
    return p._replace(status=np.int32(Status.WAYPOINTS), n_waypoints=np.int32(1))


@pytest.fixture(scope="module")
def refined():
    robot = jv.robots.crs_a465()
    cam = jv.cameras.xc_hr70(focal_mm=3.0)
    scs = jv.scenarios.random(robot, cam, N, seed=2)
    plans = plan_batch(robot, cam, scs, CFG, chunk=256)
    # A direct plan with a wide margin, made into a one-waypoint plan that needs no waypoint.
    wide = int(np.argmax(np.where(plans.status == Status.DIRECT, plans.min_margin, -np.inf)))
    extra = _with_unneeded_waypoint(robot, cam, scs, plans, wide)
    scs = jax.tree_util.tree_map(lambda x: np.concatenate([np.asarray(x), np.asarray(x)[wide:wide + 1]]), scs)
    plans = jax.tree_util.tree_map(lambda x, e: np.concatenate([x, np.asarray(e)[None]]), plans, extra)
    return robot, cam, scs, plans, refine_batch(robot, cam, scs, plans, CFG, RCFG, chunk=256)


def test_never_worse_and_wider_on_barely_passing_plans(refined):
    robot, cam, scs, plans, r = refined
    wp = (plans.status == Status.WAYPOINTS) & (np.arange(N + 1) < N)  # not the constructed plan
    assert wp.sum() >= 20  # a population
    # The starting point is judged exactly as the planner judged it.
    np.testing.assert_allclose(r.margin_before_px[wp], plans.min_margin[wp], atol=1e-9)
    assert (r.margin_after_px[wp] >= r.margin_before_px[wp]).all()
    assert (r.margin_after_px[wp] <= r.ceiling_px[wp] + 1e-6).all()  # the end poses bound it
    # Where there is room (the ends allow > 1 px more), the refinement takes most of it: on the
    # paper's waypoint plans 80 %; on the completion stages' (longer segments, often near a joint
    # limit) less, but never nothing.
    paper = wp & (plans.method == jv.Method.WAYPOINTS)
    room = r.ceiling_px[paper] - r.margin_before_px[paper] > 1.0
    assert room.sum() >= 5
    gained = (r.margin_after_px[paper] - r.margin_before_px[paper])[room]
    assert gained.sum() >= 0.8 * (r.ceiling_px[paper] - r.margin_before_px[paper])[room].sum()
    assert np.median(gained) > 1.0
    later = wp & (plans.method != jv.Method.WAYPOINTS)
    room_l = r.ceiling_px[later] - r.margin_before_px[later] > 1.0
    gained_l = (r.margin_after_px[later] - r.margin_before_px[later])[room_l]
    assert gained_l.sum() >= 0.3 * (r.ceiling_px[later] - r.margin_before_px[later])[room_l].sum()
    # Plans without waypoints are copied through.
    other = (plans.status != Status.WAYPOINTS) & ~failing_waypoints(plans.status, plans.paper_status)
    for f in Plan._fields:
        a, b = getattr(plans, f)[other], getattr(r.plan, f)[other]
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f


def _dense_numpy_check(robot, cam, sc, waypoints, n_wp, samples):
    """Least margin (px, from the 10 px border) along the plan, by a float64 numpy projection."""
    q, _ = figures.waypoint_path(np.asarray(waypoints)[: n_wp + 2], samples_per_segment=samples)
    uv, z = figures.image_path(robot, cam, sc, q)
    b = float(CFG.border_px)
    m = np.minimum.reduce([uv[..., 0] - b, float(cam.width) - b - uv[..., 0], uv[..., 1] - b,
                           float(cam.height) - b - uv[..., 1]])
    return np.where(z > 0, m, -np.inf).min()


def test_refined_and_rescued_plans_pass_a_ten_times_finer_independent_check(refined):
    robot, cam, scs, plans, r = refined
    lo, hi = np.asarray(robot.qlim).T
    changed = np.nonzero(r.moved)[0]
    assert changed.size >= 10 and r.rescued.sum() >= 1
    for i in changed:
        sc = jax.tree_util.tree_map(lambda x, i=i: np.asarray(x)[i], scs)
        n = int(r.plan.n_waypoints[i])
        wp = r.plan.waypoints[i][: n + 2]
        assert ((wp >= lo - 1e-12) & (wp <= hi + 1e-12)).all(), i  # joint limits hold
        np.testing.assert_array_equal(wp[0], plans.waypoints[i][0])  # same start ...
        np.testing.assert_array_equal(wp[-1], plans.waypoints[i][int(plans.n_waypoints[i]) + 1])  # ... and goal
        m = _dense_numpy_check(robot, cam, sc, r.plan.waypoints[i], n, 10 * CFG.samples)
        assert m >= 0, (i, m)
        assert m == pytest.approx(float(r.margin_after_px[i]), abs=1.0)
        assert int(r.plan.status[i]) in (Status.WAYPOINTS, Status.DIRECT)
    # Rescued: were exhausted (the paper's waypoints, which no later stage replaced), now every
    # segment passes.
    assert failing_waypoints(plans.status[r.rescued], plans.paper_status[r.rescued]).all()
    # The completion stages' plans are refined like the paper's waypoint plans.
    later = np.isin(plans.method, (jv.Method.BRANCH_WAYPOINTS, jv.Method.ROADMAP))
    assert (r.moved & later).sum() >= 3
    assert (r.margin_after_px[r.rescued] >= 0).all()


def test_an_unneeded_waypoint_is_dropped(refined):
    robot, cam, scs, plans, r = refined
    i = N  # the constructed plan
    assert int(r.dropped[i]) == 1 and int(r.plan.n_waypoints[i]) == 0
    assert Status(int(r.plan.status[i])) == Status.DIRECT
    assert r.margin_after_px[i] >= r.margin_before_px[i]
    np.testing.assert_allclose(r.plan.waypoints[i][1], plans.waypoints[i][2])
    wide = int(np.argmax(np.where(plans.status[:N] == Status.DIRECT, plans.min_margin[:N], -np.inf)))
    assert r.margin_after_px[i] == pytest.approx(float(plans.min_margin[wide]), abs=1e-6)  # the direct move again


def test_batch_is_order_and_grouping_independent(refined):
    robot, cam, scs, plans, r = refined
    # The refined plans only, in reverse order: the same bits (one program, one block shape).
    sel = np.nonzero(r.moved)[0][::-1]
    sub = lambda t: jax.tree_util.tree_map(lambda x: np.asarray(x)[sel], t)  # noqa: E731
    back = refine_batch(robot, cam, sub(scs), sub(plans), CFG, RCFG, chunk=256)
    for f in Refined._fields[1:]:
        assert np.array_equal(getattr(back, f), getattr(r, f)[sel]), f
    for f in Plan._fields:
        a, b = getattr(back.plan, f), getattr(r.plan, f)[sel]
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="RefineConfig.steps"):
        RefineConfig(steps=-1)
    with pytest.raises(ValueError, match="RefineConfig.drop"):
        RefineConfig(drop="always")
    with pytest.raises(ValueError, match="RefineConfig.samples"):
        RefineConfig(samples=1)
    with pytest.raises(ValueError, match="RefineConfig.learning_rate"):
        RefineConfig(learning_rate=0.0)
    with pytest.raises(ValueError, match="RefineConfig.temperature_px"):
        RefineConfig(temperature_px=float("nan"))
    robot = jv.robots.crs_a465()
    cam = jv.cameras.xc_hr70(focal_mm=3.0)
    scs = jv.scenarios.random(robot, cam, 2, seed=0)
    plans = jax.tree_util.tree_map(lambda x: np.zeros((3,) + np.shape(x)[1:]), Plan(*[np.zeros((2,))] * len(Plan._fields)))
    with pytest.raises(ValueError, match="2 scenarios but 3 plans"):
        refine_batch(robot, cam, scs, plans, dataclasses.replace(CFG), RCFG)
