"""Sensitivity of a plan to model error: the executed margin against a float64 numpy model,
its gradient against finite differences, and the Monte Carlo loss probability against a
closed form (a principal-point error shifts the whole image)."""

from __future__ import annotations

import dataclasses
from math import erf, sqrt

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    DIRECT_CASE,
    np_expm,
    np_fk,
    np_project_distorted,
    np_twist_matrix,
    np_workcell_margins,
    overhead_task,
)

import jaxvis as jv
from jaxvis import Plan, Status
from jaxvis.analysis import sensitivity as se
from jaxvis.batch import sensitivity as mc

CFG = jv.PlanConfig(border_px=10.0, schemes=("linear",), samples=64, max_frames=0)


def _direct_plan(robot, sc):
    """A linear direct move to the goal branch nearest the start (a Plan with the path fields)."""
    sol = jv.ik(robot, sc.T_base_ee_goal(robot))
    q, ok = np.asarray(sol.q), np.asarray(sol.valid)
    q0 = np.asarray(sc.q_initial)
    b = int(np.argmin(np.where(ok, np.linalg.norm(q - q0, axis=1), np.inf)))
    C = 2**CFG.max_depth + 1
    wp = np.concatenate([q0[None], np.repeat(q[b][None], C - 1, 0)])
    z = np.zeros(())
    return Plan(status=np.int32(Status.DIRECT), branch=np.int32(b), scheme=np.int32(0), waypoints=wp,
                n_waypoints=np.int32(0), q_goal=q[b], segment_margin=np.zeros(C - 1), min_margin=z,
                joint_travel=z, duration_s=z, servo_converged=False, servo_steps=0, servo_local_minimum=False,
                servo_joint_limit=False, servo_lost_view=False, servo_near_singular=False, servo_nan=False,
                method=np.int32(jv.Method.DIRECT), paper_status=np.int32(Status.DIRECT), roadmap_nodes=0,
                roadmap_edges=0, waypoints_before_shortcut=-1)


@pytest.fixture(scope="module")
def case():
    robot, cam, sc = overhead_task(*DIRECT_CASE)
    plan = _direct_plan(robot, sc)
    return robot, cam, sc, plan


def _np_uv(robot, cam, sc, q_path, theta):
    """Pixels (S, 8, 2) of the vertices with the models perturbed by theta (float64 numpy)."""
    th = {k: np.asarray(v, float) for k, v in theta.items()}
    T_base_obj = np_fk(robot, np.asarray(sc.q_initial)) @ np.asarray(sc.T_ee_cam) @ np.asarray(sc.T_cam_obj_initial)
    r_true = dataclasses.replace(robot, a=np.asarray(robot.a) + th["dh_a"], d=np.asarray(robot.d) + th["dh_d"])
    T_ee_cam = np.asarray(sc.T_ee_cam) @ np_expm(np_twist_matrix(th["hand_eye"]))
    T_obj = T_base_obj @ np_expm(np_twist_matrix(th["target"]))
    P = np.c_[np.asarray(sc.points_obj), np.ones(8)]
    out = []
    for q in q_path:
        p = (np.linalg.inv(np_fk(r_true, q) @ T_ee_cam) @ T_obj @ P.T)[:3].T
        assert (p[:, 2] > 0.05).all()
        u = (float(cam.fx) + th["fx"]) * p[:, 0] / p[:, 2] + float(cam.cx) + th["cx"]
        v = (float(cam.fy) + th["fy"]) * p[:, 1] / p[:, 2] + float(cam.cy) + th["cy"]
        out.append(np.stack([u, v], -1))
    return np.asarray(out)


def _np_margin(cam, uv):
    W, H = float(cam.width), float(cam.height)
    u, v = uv[..., 0], uv[..., 1]
    return float(np.min(np.minimum(np.minimum(u, W - u), np.minimum(v, H - v))))


def _random_theta(rng, n, scale):
    return {"fx": rng.normal() * 5 * scale, "fy": rng.normal() * 5 * scale, "cx": rng.normal() * 5 * scale,
            "cy": rng.normal() * 5 * scale, "hand_eye": np.r_[rng.normal(size=3) * 2e-3, rng.normal(size=3) * 1e-2] * scale,
            "target": np.r_[rng.normal(size=3) * 5e-3, rng.normal(size=3) * 2e-2] * scale,
            "dh_a": rng.normal(size=n) * 1e-3 * scale, "dh_d": rng.normal(size=n) * 1e-3 * scale}


@pytest.mark.slow
def test_executed_joints_and_margin_match_a_numpy_model(case):
    robot, cam, sc, plan = case
    q_path = se.executed_joints(robot, plan, CFG)
    wp = np.asarray(plan.waypoints)
    s = np.linspace(0, 1, CFG.samples)[:, None]
    np.testing.assert_allclose(q_path, wp[0] + s * (wp[1] - wp[0]), atol=1e-12)  # linear: progress = s
    rng = np.random.default_rng(0)
    f = jax.jit(lambda th: se.executed_margin(th, robot, cam, sc, jnp.asarray(q_path)))
    for scale in (0.0, 1.0, 3.0):
        th = _random_theta(rng, robot.n, scale)
        ref = _np_margin(cam, _np_uv(robot, cam, sc, q_path, th))
        assert float(f(jax.tree_util.tree_map(jnp.asarray, th))) == pytest.approx(ref, abs=1e-6)
    with pytest.raises(ValueError, match="no path.*NO_IK"):
        se.executed_joints(robot, plan._replace(status=np.int32(Status.NO_IK)), CFG)


@pytest.mark.slow
def test_gradient_matches_finite_differences(case):
    robot, cam, sc, plan = case
    q_path = jnp.asarray(se.executed_joints(robot, plan, CFG))
    f = lambda th: se.executed_margin(th, robot, cam, sc, q_path)
    zero = se.zero_errors(robot.n, jnp.float64)
    g = jax.jit(jax.grad(f))(zero)
    fj = jax.jit(f)
    names = sorted(zero)  # the flattening order of a dict
    leaves, tdef = jax.tree_util.tree_flatten(zero)
    gl = jax.tree_util.tree_leaves(g)
    for li, leaf in enumerate(leaves):
        for idx in np.ndindex(leaf.shape):
            h = 1e-3 if names[li] in ("fx", "fy", "cx", "cy") else 1e-6  # px; m or rad
            plus = [x.at[idx].add(h) if i == li else x for i, x in enumerate(leaves)]
            minus = [x.at[idx].add(-h) if i == li else x for i, x in enumerate(leaves)]
            fd = (float(fj(tdef.unflatten(plus))) - float(fj(tdef.unflatten(minus)))) / (2 * h)
            assert float(gl[li][idx]) == pytest.approx(fd, rel=1e-4, abs=1e-4), (li, idx)
    # A principal-point error moves the whole image: d margin / d (cx, cy) is a unit vector.
    assert abs(float(g["cx"])) + abs(float(g["cy"])) == pytest.approx(1.0)


@pytest.mark.slow
def test_monte_carlo_matches_the_closed_form_for_a_principal_point_error(case):
    robot, cam, sc, plan = case
    q_path = se.executed_joints(robot, plan, CFG)
    uv = _np_uv(robot, cam, sc, q_path, {k: np.zeros_like(np.asarray(v)) for k, v in se.zero_errors(robot.n, jnp.float64).items()})
    W, H = float(cam.width), float(cam.height)
    L, R = uv[..., 0].min(), (W - uv[..., 0]).min()
    T, B = uv[..., 1].min(), (H - uv[..., 1]).min()
    sigma = 0.6 * min(L, R, T, B)
    Phi = lambda x: 0.5 * (1 + erf(x / sqrt(2)))
    p_exact = 1 - (Phi(R / sigma) - Phi(-L / sigma)) * (Phi(B / sigma) - Phi(-T / sigma))
    none = dict(focal_px=0.0, principal_px=sigma, hand_eye_m=0.0, hand_eye_deg=0.0, target_m=0.0, target_deg=0.0,
                dh_m=0.0, distortion_k=0.0, distortion_p=0.0)
    r = mc.analyze(robot, cam, sc, plan, CFG, se.Sigmas(**none), n=10_000, seed=1)
    assert r.loss_probability == pytest.approx(p_exact, abs=4 * sqrt(p_exact * (1 - p_exact) / 10_000))
    assert r.nominal_margin_px == pytest.approx(min(L, R, T, B), abs=1e-6)
    assert r.most_sensitive == "intrinsics: principal point"
    i = r.groups.index("intrinsics: principal point")
    assert r.group_loss_probability[i] == pytest.approx(r.loss_probability, abs=0.02)
    assert r.first_order_px[i] == pytest.approx(sigma)  # |grad| = 1 px/px
    assert np.delete(r.group_loss_probability, i).max() == 0.0  # the other sigmas are zero
    zero = mc.analyze(robot, cam, sc, plan, CFG, se.Sigmas(**{**none, "principal_px": 0.0}), n=100)
    assert zero.loss_probability == 0.0 and np.allclose(zero.margins_px, zero.nominal_margin_px)
    md = mc.report_markdown(r)
    assert "matters most: intrinsics: principal point" in md and "| DH lengths |" in md
    with pytest.raises(ValueError, match=r"Sigmas\.dh_m: must be a finite number >= 0"):
        se.Sigmas(dh_m=-1.0)


@pytest.mark.slow
def test_lens_distortion_group_against_the_numpy_model_and_finite_differences(case):
    """A pinhole camera is analysed as plumb_bob with zeros: the same nominal margin; a
    coefficient error moves the pixels as the float64 reference says; its gradient matches
    finite differences; the Monte Carlo reports the group."""
    robot, cam, sc, plan = case
    q_path = se.executed_joints(robot, plan, CFG)
    cam_d = se.analysed_camera(cam)
    assert cam_d.distortion == "plumb_bob"
    zero = se.zero_errors(robot.n, jnp.float64)
    f = jax.jit(lambda th, c: se.executed_margin(th, robot, c, sc, jnp.asarray(q_path)))
    assert float(f(zero, cam_d)) == pytest.approx(float(f(zero, cam)), abs=1e-9)
    th = {**zero, "distortion": jnp.asarray([-0.05, 0.01, 1e-3, -1e-3, 0.002])}
    th_np = {k: np.zeros_like(np.asarray(v)) for k, v in zero.items()}
    uv0 = _np_uv(robot, cam, sc, q_path, th_np)  # pinhole pixels -> camera-frame rays at depth 1
    K = np.array([[float(cam.fx), 0, float(cam.cx)], [0, float(cam.fy), float(cam.cy)], [0, 0, 1]])
    rays = np.c_[(uv0.reshape(-1, 2) - K[:2, 2]) / [K[0, 0], K[1, 1]], np.ones(uv0.size // 2)]
    uv = np_project_distorted("plumb_bob", np.asarray(th["distortion"]), K, rays)
    assert float(f(th, cam_d)) == pytest.approx(_np_margin(cam, uv), abs=1e-6)
    g = jax.jit(jax.grad(lambda t: se.executed_margin(t, robot, cam_d, sc, jnp.asarray(q_path))))(zero)["distortion"]
    for i in range(5):
        h = 1e-6
        e = jnp.zeros(5).at[i].set(h)
        fd = (float(f({**zero, "distortion": e}, cam_d)) - float(f({**zero, "distortion": -e}, cam_d))) / (2 * h)
        assert float(g[i]) == pytest.approx(fd, rel=1e-4, abs=1e-4), i
    assert np.abs(np.asarray(g)).max() > 1.0  # the corner vertices move: a real sensitivity
    only = dict(focal_px=0.0, principal_px=0.0, hand_eye_m=0.0, hand_eye_deg=0.0, target_m=0.0, target_deg=0.0,
                dh_m=0.0, distortion_k=0.05, distortion_p=0.0)
    r = mc.analyze(robot, cam, sc, plan, CFG, se.Sigmas(**only), n=2000, seed=2)
    i = r.groups.index("lens distortion")
    assert r.first_order_px[i] > 0 and np.delete(r.first_order_px, i).max() == 0.0
    assert "| lens distortion | k 0.05, p 0 |" in mc.report_markdown(r)


@pytest.mark.slow
def test_an_obstacle_error_moves_a_box_into_a_sight_line(case):
    """With a scene, the executed margin is the binding one, and the ``obstacles`` twist moves
    every obstacle: a box 8 cm beside vertex 0's sight line at the path's middle clears it; the
    same box moved by the error onto the line blocks it. Both against the float64 numpy
    reference (``helpers.np_workcell_margins`` on the moved box, the image by ``_np_uv``)."""
    robot, cam, sc, plan = case
    q_path = se.executed_joints(robot, plan, CFG)[::8]  # 8 configurations: the reference samples densely
    T_base_obj = np.asarray(sc.T_base_obj(robot), float)
    points = np.asarray(sc.points_obj, float)
    q_mid = q_path[len(q_path) // 2]
    c = (np_fk(robot, q_mid) @ np.asarray(sc.T_ee_cam, float))[:3, 3]
    p0 = T_base_obj[:3, :3] @ points[0] + T_base_obj[:3, 3]
    line = (p0 - c) / np.linalg.norm(p0 - c)
    side = np.cross(line, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    T_box = np.eye(4)
    T_box[:3, 3] = 0.5 * (c + p0) + 0.08 * side
    scene = jv.Scene.create(boxes=[(T_box, 0.04)])
    sc_cell = dataclasses.replace(sc, scene=scene)
    f = jax.jit(lambda th: se.executed_margin(th, robot, cam, sc_cell, jnp.asarray(q_path)))
    zero = se.zero_errors(robot.n, jnp.float64)
    for shift in (0.0, -0.08):
        d = np.r_[shift * side, 0.0, 0.0, 0.0]  # translation first
        moved = jv.Scene.create(boxes=[(np_expm(np_twist_matrix(d)) @ T_box, 0.04)])
        zero_th = {k: np.asarray(v, float) for k, v in zero.items()}
        image = [_np_margin(cam, _np_uv(robot, cam, sc, q[None], zero_th)) for q in q_path]
        work = [np_workcell_margins(robot, sc.T_ee_cam, T_base_obj, points, moved, q) for q in q_path]
        ref = min(min(px, 1000.0 * min(occ, clr)) for px, (occ, clr) in zip(image, work))
        got = float(f({**zero, "obstacles": jnp.asarray(d)}))
        assert got == pytest.approx(ref, abs=1e-2)  # px: 10 um at 1 px per mm
        assert (got > 0) if shift == 0.0 else (got < 0)
