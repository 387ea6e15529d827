"""Random scenarios: determinism across chunkings, the documented distributions, acceptance."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxvis as jv
from jaxvis.paper import claims as paper
from jaxvis.planning.planner import ends_visible
from jaxvis.studies import scenarios

ROBOT = jv.robots.crs_a465(dtype=jnp.float32)
CAM = jv.cameras.xc_hr70(focal_mm=3.0, dtype=jnp.float32)
N = 48


@pytest.fixture(scope="module")
def draw():
    return scenarios.sample(ROBOT, CAM, N, seed=3)


def _np(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


@pytest.mark.slow
def test_same_seed_same_tasks_whatever_the_chunking(draw):
    again = _np(scenarios.random(ROBOT, CAM, N, seed=3))
    parts = [_np(scenarios.random(ROBOT, CAM, k, seed=3, start=s)) for s, k in ((0, 20), (20, 28))]
    joined = jax.tree_util.tree_map(lambda *x: np.concatenate(x), *parts)
    for a, b, c in zip(jax.tree_util.tree_leaves(_np(draw.scenario)), jax.tree_util.tree_leaves(again),
                       jax.tree_util.tree_leaves(joined)):
        assert np.array_equal(a, b) and np.array_equal(a, c)
    other = _np(scenarios.random(ROBOT, CAM, N, seed=4))
    assert not np.allclose(other.q_initial, again.q_initial)


@pytest.mark.slow
def test_accepted_tasks_meet_the_documented_conditions(draw):
    sc, ok, prm = _np(draw.scenario), np.asarray(draw.accepted), _np(draw.params)
    assert ok.mean() > 0.95  # measured ~0.9995 with 32 attempts
    lo, hi = np.asarray(ROBOT.qlim).T
    assert np.all((sc.q_initial >= lo) & (sc.q_initial <= hi))
    vis = np.asarray(jax.vmap(lambda s: ends_visible(ROBOT, CAM, s, 10.0))(draw.scenario))
    assert np.all(vis[ok])
    goal = jax.vmap(lambda s: jv.ik(ROBOT, s.T_base_ee_goal(ROBOT)).valid)(draw.scenario)
    assert np.all(np.asarray(goal).any(axis=1)[ok])
    # the target where the draw put it, through FK of q_initial and the hand-eye transform
    T_obj = np.asarray(jax.vmap(lambda s: s.T_base_obj(ROBOT))(draw.scenario))
    r = np.linalg.norm(T_obj[:, :2, 3], axis=1)
    np.testing.assert_allclose(r, prm["target_radius_m"], atol=2e-3)
    # ``template``: the shapes and dtypes drawn, nothing drawn, valid (the studies check their
    # settings against it before generating anything).
    shape = jv.scenarios.template(ROBOT)
    for f in ("q_initial", "T_cam_obj_initial", "T_cam_obj_goal", "T_ee_cam", "points_obj"):
        a, b = np.asarray(getattr(shape, f)), np.asarray(getattr(draw.scenario, f))
        assert a.shape == b.shape[1:] and a.dtype == b.dtype, f
    jv.validate(ROBOT, CAM, shape, jv.PlanConfig())
    np.testing.assert_allclose(T_obj[:, 2, 3], prm["target_height_m"], atol=2e-3)
    assert np.all(np.abs(np.degrees(np.arctan2(T_obj[:, 1, 3], T_obj[:, 0, 3]))) <= 45.0 + 0.5)
    assert np.allclose(T_obj[:, 2, :3], [0, 0, 1], atol=1e-3)  # upright: only yaw
    d0 = np.linalg.norm(np.linalg.inv(sc.T_cam_obj_initial)[:, :3, 3], axis=1)
    np.testing.assert_allclose(d0, prm["initial_distance_m"], atol=1e-4)
    tilt0 = np.asarray(jax.vmap(lambda s: paper.tilt_from_vertical(paper.camera_poses(ROBOT, s)[0]))(draw.scenario))
    np.testing.assert_allclose(tilt0, prm["initial_tilt_deg"], atol=0.5)
    for key, (a, b) in (("initial_distance_m", (0.32, 0.45)), ("goal_distance_m", (0.32, 0.45)),
                        ("initial_tilt_deg", (0, 20)), ("goal_tilt_deg", (20, 60)), ("roll_change_deg", (-90, 90)),
                        ("azimuth_change_deg", (-60, 60)), ("target_radius_m", (0.3, 0.5))):
        assert np.all((prm[key] >= a - 1e-5) & (prm[key] <= b + 1e-5)), key
    np.testing.assert_allclose(sc.T_ee_cam[:, 0, 3], 0.05, atol=1e-7)
    np.testing.assert_allclose(sc.points_obj[0], np.asarray(jv.target.paper_cube()), atol=1e-7)


def test_camera_pose_looks_at_the_target_with_world_up_up_in_the_image():
    p_t = jnp.array([0.4, 0.1, 0.05])
    T = np.asarray(scenarios.camera_pose(p_t, 0.35, np.radians(40.0), np.radians(30.0), 0.0))
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-6)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0, abs=1e-6)
    p_cam = np.linalg.inv(T) @ np.append(np.asarray(p_t), 1.0)
    np.testing.assert_allclose(p_cam[:3], [0, 0, 0.35], atol=1e-6)  # on the optical axis
    assert T[2, 1] < 0  # image y (down) points down in the world: world up is up in the image
    assert np.degrees(np.arccos(-T[2, 2])) == pytest.approx(40.0, abs=1e-4)


@pytest.mark.slow
def test_farthest_from_limits_start_has_more_room_than_random():
    def room(s):
        lo, hi = np.asarray(ROBOT.qlim).T
        q = np.asarray(s.q_initial)
        return np.min(np.minimum(q - lo, hi - q) / (hi - lo), axis=1)

    a = scenarios.random(ROBOT, CAM, 32, seed=5)
    b = scenarios.random(ROBOT, CAM, 32, seed=5, initial_branch="farthest_from_limits")
    assert np.all(room(b) >= room(a) - 1e-6) and np.mean(room(b)) > np.mean(room(a))


@pytest.mark.parametrize(
    "opts, match",
    [
        ({"distance": (0.3, 0.4)}, "unknown option"),
        ({"distance_m": (0.5, 0.4)}, "distance_m"),
        ({"distance_m": (float("nan"), 0.4)}, "distance_m"),
        ({"attempts": 0}, "attempts"),
        ({"initial_branch": "best"}, "initial_branch"),
        ({"roll_spread_deg": (0, 10)}, "roll_spread_deg"),
        ({"reach_scale": 0.0}, "reach_scale must be 'auto' or a number > 0"),
        ({"reach_scale": "big"}, "reach_scale"),
    ],
)
def test_bad_options_name_the_option(opts, match):
    with pytest.raises(ValueError, match=match):
        scenarios.random(ROBOT, CAM, 4, **opts)


@pytest.mark.slow
def test_camera_and_scenario_defaults_agree():
    """The default lens is the one the generator's defaults are drawn for: nearly every task accepted."""
    cam = jv.cameras.xc_hr70(dtype=jnp.float32)  # the module's camera (one compiled generator)
    assert float(cam.fx) == pytest.approx(3.0 / jv.cameras.XC_HR70_PIXEL_MM)
    with warnings.catch_warnings():
        warnings.simplefilter("error", scenarios.RarelyAcceptedWarning)
        s = jv.scenarios.sample(ROBOT, cam, 256, seed=0)
    assert np.mean(np.asarray(s.accepted)) > 0.99


@pytest.mark.slow
def test_a_generator_that_rarely_accepts_says_why():
    """An 8 mm lens sees 0.19 m at 0.32 m: the 20 cm cube never fits, and the user is told so."""
    with pytest.warns(scenarios.RarelyAcceptedWarning, match=r"only 0 of 64 tasks.*does not fit the view.*shorter lens"):
        s = jv.scenarios.sample(ROBOT, jv.cameras.xc_hr70(focal_mm=8.0, dtype=jnp.float32), 64, seed=0)
    assert not np.asarray(s.accepted).any()
    # A cause other than the lens gets the general advice.
    with pytest.warns(scenarios.RarelyAcceptedWarning, match=r"rarely keep the whole target inside the image"):
        jv.scenarios.random(ROBOT, CAM, 64, seed=0, attempts=1, goal_tilt_deg=(85.0, 89.0))


@pytest.mark.slow
def test_tasks_scale_to_the_arms_reach(draw):
    """``reach_scale="auto"``: the A465 (the reference) draws exactly as with a factor of 1, a
    bigger arm places the target proportionally further out, and its tasks are accepted."""
    from jaxvis.kinematics.robot import reach_m

    assert reach_m(ROBOT) == pytest.approx(0.711, abs=2e-3)
    assert scenarios.reach_scale(ROBOT) == 1.0
    assert scenarios.reach_scale(jv.robots.ur10e(), 0.7) == 0.7
    same = scenarios.sample(ROBOT, CAM, N, seed=3, reach_scale=1.0)
    for a, b in zip(jax.tree_util.tree_leaves(_np(draw)), jax.tree_util.tree_leaves(_np(same))):
        assert np.array_equal(a, b)
    ur10 = jv.robots.ur10e(dtype=jnp.float32)
    s = scenarios.reach_scale(ur10)
    assert s == pytest.approx(reach_m(ur10) / 0.711, rel=5e-3) and 1.8 < s < 2.0
    big = scenarios.sample(ur10, CAM, 16, seed=3)
    r = np.asarray(big.params["target_radius_m"])
    assert (r >= 0.30 * s - 1e-5).all() and (r <= 0.50 * s + 1e-5).all()
    assert np.asarray(big.accepted).mean() >= 0.9
