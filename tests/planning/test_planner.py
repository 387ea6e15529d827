"""The complete planner: statuses, waypoint plans checked densely, plan_batch equals plan."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import DIRECT_CASE, WAYPOINT_CASE, overhead_task

import jaxvis as jv
from jaxvis import Plan, Status, plan, plan_batch
from jaxvis.planning.direct import evaluate_path
from jaxvis.vision.visibility import prepare_view

CFG = jv.PlanConfig(border_px=10.0, schemes=("linear",), samples=64, max_frames=0,
                    servo=jv.ServoConfig(steps=300))


@pytest.fixture(scope="module")
def jplan():
    return jax.jit(plan)


@pytest.mark.slow
def test_waypoint_plan_passes_a_dense_check_ten_times_finer(jplan):
    robot, cam, sc = overhead_task(*WAYPOINT_CASE)
    p = jplan(robot, cam, sc, CFG)
    assert Status(int(p.status)) == Status.WAYPOINTS
    assert 1 <= int(p.n_waypoints) <= 2**CFG.max_depth - 1
    assert bool(p.servo_converged)
    # No direct move works under this config (that is why it needed waypoints).
    d = jv.evaluate_direct(robot, cam, sc, CFG)
    assert int(d.branch) == -1
    # Every segment, re-checked with 10x more samples, keeps the cube in view.
    n_seg = int(p.n_waypoints) + 1
    fine = dataclasses.replace(CFG, samples=CFG.samples * 10)
    view = prepare_view(robot, jnp.asarray(sc.T_ee_cam), sc.T_base_obj(robot), jnp.asarray(sc.points_obj))
    wp = np.asarray(p.waypoints)
    for k in range(n_seg):
        r = evaluate_path(robot, cam, view, "linear", jnp.asarray(wp[k]), jnp.asarray(wp[k + 1]), fine)
        assert float(r.min_margin) >= 0, f"segment {k} leaves the view under the 10x finer check"
        assert float(r.min_margin) == pytest.approx(float(p.segment_margin[k]), abs=1.0)
    # The last waypoint is an exact IK solution of the goal pose.
    T_goal = np.asarray(sc.T_base_ee_goal(robot))
    np.testing.assert_allclose(np.asarray(jv.fk(robot, wp[n_seg])), T_goal, atol=1e-9)
    np.testing.assert_allclose(wp[0], np.asarray(sc.q_initial))


@pytest.mark.slow
def test_direct_case_is_direct_with_start_and_goal_only(jplan):
    robot, cam, sc = overhead_task(*DIRECT_CASE)
    p = jplan(robot, cam, sc, CFG)
    assert Status(int(p.status)) == Status.DIRECT
    assert int(p.n_waypoints) == 0
    assert float(p.min_margin) >= 0
    np.testing.assert_allclose(np.asarray(p.waypoints[1]), np.asarray(p.q_goal))


@pytest.mark.slow
def test_failure_statuses(jplan):
    robot, cam, sc = overhead_task(*WAYPOINT_CASE)
    # The goal view does not contain the whole cube.
    near = dataclasses.replace(sc, T_cam_obj_goal=np.asarray(sc.T_cam_obj_goal) @ np.diag([1, 1, 1, 1.0]))
    near.T_cam_obj_goal[2, 3] = 0.12
    assert Status(int(jplan(robot, cam, near, CFG).status)) == Status.NOT_VISIBLE_AT_ENDS
    # A goal 2 m away along the optical axis is out of reach (the cube stays in view, smaller).
    far = dataclasses.replace(sc, T_cam_obj_goal=np.asarray(sc.T_cam_obj_goal).copy())
    far.T_cam_obj_goal[2, 3] += 2.0
    assert Status(int(jplan(robot, cam, far, CFG).status)) == Status.NO_IK
    # The paper's method alone (no completion stages), with no splitting allowed: a servo too
    # slow to converge in its steps has failed; one that converges leaves a waypoint search
    # exhausted at once. (The gain is traced: these share one program.)
    flat = dataclasses.replace(CFG, max_depth=0, roadmap=jv.RoadmapConfig(branch_waypoints=False, roadmap=False))
    slow = jv.ServoConfig(steps=CFG.servo.steps, gain=0.01)
    p = jplan(robot, cam, sc, dataclasses.replace(flat, servo=slow))
    assert Status(int(p.status)) == Status.SERVO_FAILED and int(p.method) == jv.Method.NONE
    assert not bool(p.servo_converged) and int(p.servo_steps) == CFG.servo.steps
    assert Status(int(jplan(robot, cam, sc, flat).status)) == Status.WAYPOINTS_EXHAUSTED
    # With them, the paper's verdict stays readable, and a later stage plans despite the servo.
    # (NO_PATH_FOUND, with the paper's verdict beside it and no method: tests/planning/
    # test_roadmap.py, on a task built to have no visible path; plan == plan_batch: below.)
    p = jplan(robot, cam, sc, dataclasses.replace(CFG, servo=slow))
    assert Status(int(p.paper_status)) == Status.SERVO_FAILED
    assert Status(int(p.status)) == Status.WAYPOINTS
    assert int(p.method) in (jv.Method.BRANCH_WAYPOINTS, jv.Method.ROADMAP)
    # Non-finite input, inside batched code, is a status, not an exception.
    bad = dataclasses.replace(sc, q_initial=np.full(6, np.nan))
    assert Status(int(jplan(robot, cam, bad, CFG).status)) == Status.INVALID


@pytest.mark.slow
def test_plan_batch_equals_a_loop_of_plan_and_validates(jplan):
    # direct and servo-stage cases in one batch (queueing across blocks: tests/studies/test_runner.py)
    cases = [WAYPOINT_CASE, DIRECT_CASE, ([-0.131, -0.297, 0.289], -0.394), ([0.0, 0.0, 0.3], 0.2), WAYPOINT_CASE]
    setups = [overhead_task(*c) for c in cases]
    robot, cam = setups[0][0], setups[0][1]
    scs = [s[2] for s in setups]
    batch = jax.tree_util.tree_map(lambda *x: np.stack(x), *scs)
    plans = plan_batch(robot, cam, batch, CFG, chunk=256)  # one padded block, as studies use (COMPUTE_BLOCK)
    assert isinstance(plans.status, np.ndarray) and plans.status.shape == (5,)
    for i, sc in enumerate(scs):
        one = jplan(robot, cam, sc, CFG)
        assert int(plans.status[i]) == int(one.status)
        assert int(plans.n_waypoints[i]) == int(one.n_waypoints)
        np.testing.assert_allclose(plans.waypoints[i], np.asarray(one.waypoints), atol=1e-8)
        np.testing.assert_allclose(plans.min_margin[i], float(one.min_margin), atol=1e-6)
    assert {int(s) for s in plans.status} >= {Status.DIRECT, Status.WAYPOINTS}
    # Bitwise the same in another order and grouping (every call has one shape; devices and
    # processes: tests/studies/test_runner.py).
    back = plan_batch(robot, cam, jax.tree_util.tree_map(lambda x: x[::-1], batch), CFG, chunk=256)
    for f in Plan._fields:
        a, b = getattr(plans, f), getattr(back, f)[::-1]
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f
    bad = jax.tree_util.tree_map(np.copy, batch)
    bad.T_ee_cam[2, 0, 0] = 3.0
    with pytest.raises(ValueError, match=r"scenario.T_ee_cam\[2\]"):
        plan_batch(robot, cam, bad, CFG)
