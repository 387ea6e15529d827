"""The paper's experiment: the frozen scenario's claims, `jaxvis demo` end to end, view geometry."""

from __future__ import annotations

import json

import numpy as np
import pytest

import jaxvis as jv
from jaxvis.figures import image as figures
from jaxvis.paper import claims as paper
from jaxvis.paper import setup
from jaxvis.paper.demo import run as run_demo


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert run_demo(out) == 0
    return out, json.loads((out / "demo.json").read_text())


@pytest.mark.slow
def test_demo_writes_its_figures_and_json(demo):
    out, rep = demo
    for name in ("fig3_direct.png", "fig4_direct_reduced_fov.png", "fig5_ibvs.png", "fig6_waypoints.png",
                 "ibvs_joints.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name
    assert {"ik", "direct", "reduced_fov", "servo", "waypoints", "claims"} <= set(rep)
    assert {"solutions", "within_limits", "branches"} <= set(rep["ik"])
    assert {"label", "q", "within_limits", "joint_travel"} <= set(rep["ik"]["branches"][0])
    assert set(paper.ALL_SCHEMES) <= set(rep["direct"]) and set(paper.ALL_SCHEMES) <= set(rep["reduced_fov"]["direct"])
    assert {"visible_branches", "chosen_branch", "chosen_is_min_travel", "min_margin_px"} <= set(rep["direct"]["linear"])
    assert {"converged", "steps", "path_points", "damping_active"} <= set(rep["servo"])
    assert {"count", "configurations_sent", "q", "all_segments_visible", "min_margin_px", "scheme"} <= set(rep["waypoints"])
    wp = np.asarray(rep["waypoints"]["q"])
    assert wp.shape == (rep["waypoints"]["configurations_sent"], 6)
    robot, _, sc, _ = jv.scenarios.paper()
    np.testing.assert_allclose(wp[0], np.asarray(sc.q_initial), atol=1e-12)  # from the start ...
    goal = [b["q"] for b in rep["ik"]["branches"] if b["within_limits"]]
    assert min(np.abs(wp[-1] - np.asarray(g)).max() for g in goal) < 1e-9  # ... to an exact IK solution


@pytest.mark.slow
def test_the_frozen_scenario_meets_every_claim(demo):
    _, rep = demo
    failed = [c for c in rep["claims"] if not c["pass"]]
    assert not failed, failed
    # the headline numbers, independently of check()'s wording
    s = rep["setup"]
    assert s["start_tilt_deg"] <= paper.OVERHEAD_DEG
    assert s["in_plane_deg"] >= paper.SIGNIFICANT_DEG and s["out_of_plane_deg"] >= paper.SIGNIFICANT_DEG
    assert rep["ik"]["solutions"] == 8 and rep["ik"]["within_limits"] == 4
    lin = rep["direct"]["linear"]
    assert lin["visible_branches"] == 2 and lin["chosen_is_min_travel"]
    # the two visible branches are wrist-flip twins: same shoulder and elbow, one flipped
    a, b = (label.split("/") for label in lin["visible"])
    assert a[:2] == b[:2] and {a[2], b[2]} == {"flip", "noflip"}
    assert rep["reduced_fov"]["direct"]["linear"]["visible_branches"] == 0
    assert rep["reduced_fov"]["fov_reduction"] == pytest.approx(0.33, abs=0.005)
    assert rep["servo"]["converged"] and rep["servo"]["damping_active"] and rep["servo"]["path_points"] > 1000
    assert rep["waypoints"]["status"] == "WAYPOINTS" and rep["waypoints"]["count"] == 1
    assert rep["waypoints"]["configurations_sent"] == 3
    assert all(m >= 0 for m in rep["waypoints"]["segment_margins_px"])


def test_the_frozen_camera_mount_is_within_the_searched_ranges():
    """The hand-eye transform of the frozen scenario: the camera near the J6 axis (0-3 cm
    sideways, 0-6 cm along the flange axis), its optical axis tilted at most 40 deg from it
    (the ranges documented in experiments/find_paper_scenario.py)."""
    data = setup.frozen_data()
    T = np.asarray(data["T_ee_cam"])
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6)
    assert 0.0 <= T[0, 3] <= 0.03 and abs(T[1, 3]) < 1e-9 and 0.0 <= T[2, 3] <= 0.06
    tilt = np.degrees(np.arccos(np.clip(T[2, 2], -1.0, 1.0)))
    assert 0.0 <= tilt <= data["mount_tilt_max_deg"] <= 40.0
    assert data["claims_passed"] == data["claims"] == 12


@pytest.mark.slow
def test_waypoint_plan_passes_a_ten_times_finer_check(demo):
    """The demo's waypoint plan, re-checked with 10x the planner's samples (numpy projection)."""
    _, rep = demo
    robot, cam, sc, cfg = jv.scenarios.paper(reduced_fov=True)
    q, _ = figures.waypoint_path(np.asarray(rep["waypoints"]["q"]), samples_per_segment=10 * cfg.samples)
    uv, z = figures.image_path(robot, cam, sc, q)
    b = float(cfg.border_px)
    assert np.all(z > 0)
    assert uv[..., 0].min() >= b and uv[..., 0].max() <= float(cam.width) - b
    assert uv[..., 1].min() >= b and uv[..., 1].max() <= float(cam.height) - b


def test_view_rotation_separates_twist_and_swing():
    T0 = np.eye(4)
    T0[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down
    T1 = T0.copy()
    T1[:3, :3] = T0[:3, :3] @ np.asarray(jv.se3.rot_z(np.radians(40.0)))
    assert [float(x) for x in paper.view_rotation(T0, T1)] == pytest.approx([40.0, 0.0], abs=1e-6)
    T2 = T0.copy()
    T2[:3, :3] = T0[:3, :3] @ np.asarray(jv.se3.rot_x(np.radians(35.0)))
    assert [float(x) for x in paper.view_rotation(T0, T2)] == pytest.approx([0.0, 35.0], abs=1e-6)
    assert float(paper.tilt_from_vertical(T0)) == pytest.approx(0.0, abs=1e-6)
    assert float(paper.tilt_from_vertical(T2)) == pytest.approx(35.0, abs=1e-6)


def test_the_frozen_transforms_are_float64_rigid():
    """Every matrix of the frozen scenario is an exact float64 rigid transform (not float32-rounded:
    those are orthonormal only to ~1e-7, and the goal pose is then no rigid transform in float64)."""
    data = setup.frozen_data()
    matrices = {k for k, v in data.items() if isinstance(v, list) and v and isinstance(v[0], list)}
    assert matrices == set(setup.TRANSFORM_FIELDS)
    for k in setup.TRANSFORM_FIELDS:
        T = np.asarray(data[k], dtype=np.float64)
        assert T.shape == (4, 4), k
        R = T[:3, :3]
        assert np.abs(R.T @ R - np.eye(3)).max() < 1e-14, k
        assert abs(np.linalg.det(R) - 1.0) < 1e-14, k
        assert T[3].tolist() == [0.0, 0.0, 0.0, 1.0], k


def test_the_frozen_goal_pose_round_trips_through_ik_in_float64():
    robot, _, sc, _ = jv.scenarios.paper(dtype=np.float64)
    T = sc.T_base_ee_goal(robot)
    assert np.asarray(T).dtype == np.float64
    R = np.asarray(T)[:3, :3]
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-14
    sol = jv.ik(robot, T, q_ref=sc.q_initial)
    reach = np.asarray(sol.reachable)
    assert reach.sum() == 8 and np.asarray(sol.valid).sum() == 4
    for b in np.nonzero(reach)[0]:
        err = np.abs(np.asarray(jv.fk(robot, sol.q[b])) - np.asarray(T)).max()
        assert err < 1e-12, (b, err)


def test_scenario_to_json_only_freezes_rigid_float64_transforms():
    """The finder's writer refuses float32-rounded rotations; ``rigid_scenario`` projects them."""
    _, _, sc, _ = jv.scenarios.paper(dtype=np.float64)
    f32 = jv.Scenario(q_initial=sc.q_initial, points_obj=sc.points_obj,
                      **{k: np.asarray(getattr(sc, k), np.float32) for k in setup.TRANSFORM_FIELDS})
    with pytest.raises(ValueError, match="not a float64 rigid transform"):
        setup.scenario_to_json(f32)
    fixed = setup.rigid_scenario(f32)
    data = json.loads(json.dumps(setup.scenario_to_json(fixed)))  # repr floats round-trip exactly
    for k in setup.TRANSFORM_FIELDS:
        T, T32 = np.asarray(data[k]), np.asarray(getattr(f32, k), np.float64)
        np.testing.assert_array_equal(T, np.asarray(getattr(fixed, k)))
        np.testing.assert_array_equal(T[:3, 3], T32[:3, 3])  # translations kept
        assert np.abs(T[:3, :3] - T32[:3, :3]).max() < 1e-6  # the nearest rotation: a tiny change
    # the frozen file is its own projection (to rounding): the fix changed nothing but the rounding
    for k in setup.TRANSFORM_FIELDS:
        assert np.abs(setup.nearest_rigid(getattr(sc, k)) - np.asarray(getattr(sc, k))).max() < 1e-14
