"""Virtual IBVS: the linear-algebra kernels against numpy, convergence, image straightness,
the exponential law, DLS near a wrist singularity, the failure flags, vmap and float32."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import np_fk, np_rodrigues, np_skew

import jaxvis as jv
from jaxvis.planning import ibvs as S
from jaxvis.planning.problem import scenario_from_configurations

CAM = jv.cameras.xc_hr70(focal_mm=4.0)
Q0 = np.array([0.3, 0.5, 1.0, 0.5, 0.8, 0.1])  # well conditioned: sigma_min(J_cam) ~ 0.12
Q_WRIST = np.array([0.3, 0.5, 1.0, 0.5, 0.02, 0.1])  # q5 ~ 0: sigma_min ~ 0.005
SQUARE = np.array([[-0.05, -0.05, 0], [0.05, -0.05, 0], [0.05, 0.05, 0], [-0.05, 0.05, 0.0]])
CUBE = np.asarray(jv.target.box_vertices(np.zeros(3), 0.1))


def _trans(x, y, z):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _T_ee_cam():
    return _trans(0.03, 0.0, 0.05)


def _robot_scenario(robot, q0, dq, points=CUBE, Z=0.4):
    T_ee_cam = _T_ee_cam()
    T_base_obj = np_fk(robot, q0) @ T_ee_cam @ _trans(0, 0, Z)
    return scenario_from_configurations(robot, q0, q0 + np.asarray(dq), T_ee_cam, T_base_obj, points)


def _camera_scenario(rotvec, t, points=CUBE, Z=0.5):
    """Goal: target Z ahead on the axis; start: the camera moved by (rotvec, t) in its frame."""
    T_cam_obj_goal = _trans(0, 0, Z)
    D = np.eye(4)
    D[:3, :3] = np_rodrigues(rotvec)
    D[:3, 3] = t
    T_cam_obj_init = np.linalg.inv(D) @ T_cam_obj_goal
    return jv.Scenario(
        q_initial=jnp.zeros(6), T_cam_obj_initial=jnp.asarray(T_cam_obj_init), T_cam_obj_goal=jnp.asarray(T_cam_obj_goal),
        T_ee_cam=jnp.eye(4), points_obj=jnp.asarray(points),
    )


def _flags(r):
    return {k: bool(getattr(r, k)) for k in ("converged", "local_minimum", "joint_limit", "lost_view", "near_singular", "nan")}


STEPS = 150  # one length for every test, so each jitted function compiles once per shape/dtype
servo = jax.jit(S.servo)
servo_camera = jax.jit(S.servo_camera)


# --------------------------------------------------------------------------- kernels


def test_cholesky_solve_matches_numpy_on_random_spd(rng):
    for cond in (1.0, 1e3, 1e8):
        Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        A = Q @ np.diag(np.geomspace(1.0, 1.0 / cond, 6)) @ Q.T
        b = rng.normal(size=6)
        x = np.asarray(jax.jit(S.cholesky_solve)(A, b))
        ref = np.linalg.solve(A, b)
        assert np.abs(x - ref).max() <= 1e-15 * cond * max(1.0, np.abs(ref).max()) * 50


def test_damped_inverse_matches_numpy_and_mu2_is_not_squared_twice(crs):
    dmax, deps = 0.05, 0.05
    seen_damped = seen_free = False
    for q in (Q0, Q_WRIST, np.array([0.3, 0.5, 1.0, 0.5, 1e-4, 0.1])):
        J = np.asarray(S.camera_jacobian(crs, _T_ee_cam(), jnp.asarray(q)))
        sig = np.linalg.svd(J, compute_uv=False)[-1]
        mu2 = (1 - (sig / deps) ** 2) * dmax**2 if sig < deps else 0.0
        out = jax.jit(S.damped_inverse)(J, dmax, deps)
        assert float(out.sigma_min) == pytest.approx(sig, rel=1e-6, abs=1e-9)
        assert float(out.mu2) == pytest.approx(mu2, rel=1e-9, abs=1e-15)
        ref = J.T @ np.linalg.inv(J @ J.T + mu2 * np.eye(6))
        np.testing.assert_allclose(np.asarray(out.J_pinv), ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())
        seen_damped |= mu2 > 0
        seen_free |= mu2 == 0
    assert seen_damped and seen_free
    # At an exact singularity the damping is damping_max^2 (1e-4 here, not 1e-8).
    J = np.asarray(S.camera_jacobian(crs, _T_ee_cam(), jnp.asarray([0.3, 0.5, 1.0, 0.5, 0.0, 0.1])))
    assert float(S.damped_inverse(J, 0.01, 0.05).mu2) == pytest.approx(1e-4, rel=1e-6)


def test_camera_jacobian_is_the_flange_jacobian_moved_to_the_camera(crs, rng):
    T_ee_cam = _T_ee_cam()
    T_ee_cam[:3, :3] = np_rodrigues([0.2, -0.1, 0.3])
    for _ in range(3):
        q = rng.uniform(-1, 1, 6)
        J = np.asarray(jv.jacobian(crs, jnp.asarray(q)))
        T_b_f = np_fk(crs, q)
        T_b_c = T_b_f @ T_ee_cam
        R = T_b_c[:3, :3].T
        r = T_b_c[:3, 3] - T_b_f[:3, 3]
        X = np.block([[R, -R @ np_skew(r)], [np.zeros((3, 3)), R]])
        np.testing.assert_allclose(np.asarray(S.camera_jacobian(crs, T_ee_cam, jnp.asarray(q))), X @ J, atol=1e-13)


def test_exp_twist_rt_matches_se3_both_branches(rng):
    for scale in (1e-5, 0.05, 1.0):
        xi = rng.normal(size=6) * scale
        rt = jv.se3.rt_exp(tuple(jnp.asarray(xi[:3])), tuple(jnp.asarray(xi[3:])))
        np.testing.assert_allclose(np.asarray(jv.se3.rt_to_matrix(rt)), np.asarray(jv.se3.exp_twist(xi)), atol=1e-14)


# --------------------------------------------------------------------------- free camera


def _straightness(uv):
    """Max over points of (max perpendicular distance from the start-goal chord) / chord length."""
    uv = np.asarray(uv)
    worst = 0.0
    for k in range(uv.shape[1]):
        p = uv[:, k]
        a, b = p[0], p[-1]
        d = b - a
        L = np.linalg.norm(d)
        perp = np.abs(d[0] * (p[:, 1] - a[1]) - d[1] * (p[:, 0] - a[0])) / L
        worst = max(worst, perp.max() / L)
    return worst


@pytest.mark.slow
def test_servo_camera_converges_to_the_goal_pose_on_near_straight_image_paths():
    rot = np.deg2rad(20.0) * np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    sc = _camera_scenario(rot, [0.04, -0.03, 0.05])
    cfg = S.ServoConfig(gain=2.0, dt=0.05, steps=STEPS, tolerance_px=1e-3)
    r = servo_camera(CAM, sc, cfg)
    f = _flags(r)
    assert f == dict(converged=True, local_minimum=False, joint_limit=False, lost_view=False, near_singular=False, nan=False)
    assert 0 < int(r.steps_used) < STEPS
    T_goal = np.linalg.inv(np.asarray(sc.T_cam_obj_goal))
    T_end = np.asarray(r.T_obj_cam[-1])
    assert np.abs(T_end[:3, 3] - T_goal[:3, 3]).max() < 1e-4
    assert np.linalg.norm(jv.se3.axis_angle_from_rotation(jnp.asarray(T_goal[:3, :3].T @ T_end[:3, :3]))) < 1e-4
    np.testing.assert_allclose(np.asarray(r.T_obj_cam[0]), np.linalg.inv(np.asarray(sc.T_cam_obj_initial)), atol=1e-14)
    dev = _straightness(r.uv)
    print(f"free-camera IBVS, 20 deg + 7 cm: max image-path deviation {dev:.4f} of the chord")
    assert dev < 0.05
    # A joint-like straight-line in pose would not give this: the uv path is the IBVS one.
    assert np.abs(np.asarray(r.uv[-1]) - np.asarray(r.uv[-2])).max() == 0.0  # frozen after convergence


@pytest.mark.slow
def test_error_decreases_exponentially_at_rate_one_minus_gain_dt():
    sc = _camera_scenario(np.deg2rad(1.0) * np.array([0.0, 0.6, 0.8]), [0.002, -0.001, 0.003])
    for gain, dt in ((0.5, 0.05), (2.0, 0.05)):
        cfg = S.ServoConfig(gain=gain, dt=dt, steps=STEPS, tolerance_px=0.0)
        e = np.asarray(servo_camera(CAM, sc, cfg).error_px)
        k = np.arange(e.size)
        ratio = e / e[0]
        expected = (1 - gain * dt) ** k
        np.testing.assert_allclose(ratio[:60], expected[:60], rtol=0.02)


@pytest.mark.slow
@pytest.mark.parametrize("depth", S.DEPTH_MODES)
def test_every_depth_mode_converges_for_a_small_move(depth):
    sc = _camera_scenario(np.deg2rad(8.0) * np.array([1.0, 0.0, 0.0]), [0.01, 0.02, -0.02])
    r = servo_camera(CAM, sc, S.ServoConfig(gain=2.0, steps=STEPS, depth=depth, tolerance_px=1e-3))
    assert bool(r.converged) and not bool(r.local_minimum)


@pytest.mark.slow
def test_local_minimum_for_a_half_turn_about_the_optical_axis():
    # Classic IBVS failure (Chaumette 1998): with the current depths the least-squares twist
    # is a pure retreat along the optical axis; the points shrink to the image centre.
    sc = _camera_scenario(np.array([0.0, 0.0, np.pi]), [0.0, 0.0, 0.0], points=SQUARE)
    r = servo_camera(CAM, sc, S.ServoConfig(gain=2.0, steps=STEPS))
    f = _flags(r)
    assert f["local_minimum"] and not f["converged"] and not f["nan"]
    assert np.asarray(r.T_obj_cam)[-1, 2, 3] < -100.0  # retreated far behind the start (z = -0.5)
    desired_radius = np.hypot(0.05, 0.05) / 0.5 * float(CAM.fx)
    assert float(r.error_px[-1]) == pytest.approx(desired_radius, rel=1e-3)
    # The same square turned by only 20 degrees converges.
    sc = _camera_scenario(np.array([0.0, 0.0, np.deg2rad(20.0)]), [0.0, 0.0, 0.0], points=SQUARE)
    r = servo_camera(CAM, sc, S.ServoConfig(gain=2.0, steps=STEPS))
    assert bool(r.converged) and not bool(r.local_minimum)


def test_lost_view_flag():
    sc = _camera_scenario(np.deg2rad(10.0) * np.array([0.0, 1.0, 0.0]), [0.02, 0.0, 0.0])
    assert not bool(servo_camera(CAM, sc, S.ServoConfig(gain=2.0, steps=STEPS)).lost_view)
    r = servo_camera(CAM, sc, S.ServoConfig(gain=2.0, steps=STEPS, border_px=300.0))
    assert bool(r.lost_view)
    # A lateral goal far away with a long lens: the start or the path leaves the image.
    sc = _camera_scenario(np.zeros(3), [0.4, 0.0, 0.0])
    r = servo_camera(CAM.with_focal_scale(3.0), sc, S.ServoConfig(gain=2.0, steps=STEPS))
    assert bool(r.lost_view)


def test_nan_input_freezes_and_flags():
    sc = _camera_scenario(np.deg2rad(5.0) * np.array([0.0, 1.0, 0.0]), [0.01, 0.0, 0.0])
    pts = np.asarray(sc.points_obj).copy()
    pts[0, 0] = np.nan
    r = servo_camera(CAM, dataclasses.replace(sc, points_obj=jnp.asarray(pts)), S.ServoConfig(steps=STEPS))
    assert bool(r.nan) and not bool(r.converged) and not bool(r.local_minimum)
    assert int(r.steps_used) == 0
    np.testing.assert_allclose(np.asarray(r.T_obj_cam[-1]), np.asarray(r.T_obj_cam[0]))


# --------------------------------------------------------------------------- robot


@pytest.mark.slow
def test_robot_servo_reaches_the_goal_flange_pose(crs):
    dq = [0.05, -0.04, 0.03, 0.1, -0.05, 0.2]
    sc = _robot_scenario(crs, Q0, dq)
    r = servo(crs, CAM, sc, S.ServoConfig(gain=2.0, steps=STEPS, tolerance_px=1e-4))
    assert _flags(r) == dict(converged=True, local_minimum=False, joint_limit=False, lost_view=False, near_singular=False, nan=False)
    T_goal = np.asarray(sc.T_base_ee_goal(crs))
    T_end = np_fk(crs, np.asarray(r.q[-1]))
    assert np.abs(T_end[:3, 3] - T_goal[:3, 3]).max() < 1e-5
    assert np.abs(T_end[:3, :3] - T_goal[:3, :3]).max() < 1e-5
    np.testing.assert_allclose(np.asarray(r.q[-1]), Q0 + dq, atol=1e-4)  # same IK branch
    np.testing.assert_allclose(np.asarray(r.q[0]), Q0)
    n = int(r.steps_used)
    assert 0 < n < STEPS
    assert np.all(np.asarray(r.q[n:]) == np.asarray(r.q[n]))  # frozen after convergence
    assert np.all(np.asarray(r.damping) == 0)
    # Same image law as the free camera: the robot realizes the same camera twists.
    rc = servo_camera(CAM, sc, S.ServoConfig(gain=2.0, steps=STEPS, tolerance_px=1e-4))
    # (joint-space Euler steps vs SE(3) exponential steps differ at O(dt): within 1 % of the error)
    np.testing.assert_allclose(np.asarray(r.uv[:40]), np.asarray(rc.uv[:40]), atol=0.01 * float(r.error_px[0]))
    # ... so its image paths are near-straight too (quantified, as for the free camera)
    dev, dev_cam = _straightness(r.uv), _straightness(rc.uv)
    print(f"robot IBVS: max image-path deviation {dev:.4f} of the chord (free camera {dev_cam:.4f}), "
          f"chords {float(r.error_px[0]):.0f} px")
    assert dev < 0.05 and abs(dev - dev_cam) < 0.01


@pytest.mark.slow
def test_sigma_min_estimate_along_a_path_matches_svd(crs):
    # Start at the wrist singularity and move away: damping switches on then off.
    sc = _robot_scenario(crs, Q_WRIST, [0.02, -0.02, 0.03, 0.2, 0.3, -0.2])
    cfg = S.ServoConfig(gain=2.0, steps=STEPS, damping_eps=0.03)
    r = servo(crs, CAM, sc, cfg)
    mus = np.asarray(r.damping)
    ref = []
    for q in np.asarray(r.q[:-1]):
        sig = np.linalg.svd(np.asarray(S.camera_jacobian(crs, _T_ee_cam(), jnp.asarray(q))), compute_uv=False)[-1]
        ref.append(np.sqrt(max(0.0, 1 - (sig / 0.03) ** 2)) * 0.05)
    ref = np.asarray(ref)
    ref[int(r.steps_used):] = 0.0
    assert (mus > 0).any() and (mus[: int(r.steps_used)] == 0).any()
    np.testing.assert_allclose(mus, ref, atol=2e-4)
    assert bool(r.near_singular)


@pytest.mark.slow
def test_dls_bounds_joint_speeds_near_a_wrist_singularity(crs):
    sc = _robot_scenario(crs, Q_WRIST, [0.02, -0.02, 0.03, 0.3, -0.06, -0.2])
    out = {}
    for dmax in (0.05, 0.0):
        r = servo(crs, CAM, sc, S.ServoConfig(gain=1.0, steps=STEPS, damping_max=dmax))
        qd = np.abs(np.diff(np.asarray(r.q), axis=0)).max() / 0.05
        out[dmax] = (qd, r)
    qd_dls, r_dls = out[0.05]
    qd_pinv, r_pinv = out[0.0]
    print(f"wrist singularity (q5 = 0.02): max |qdot| DLS {qd_dls:.3g} rad/s, plain pseudo-inverse {qd_pinv:.3g} rad/s")
    assert np.isfinite(qd_dls) and qd_dls < 1.0
    assert qd_pinv > 100 * qd_dls
    assert bool(r_dls.near_singular) and not bool(r_pinv.near_singular)
    assert not bool(r_dls.joint_limit) and float(r_dls.error_px[-1]) < float(r_dls.error_px[0])


def test_joint_limit_flag(crs):
    dq = [0.05, -0.04, 0.03, 0.1, -0.05, 0.2]
    sc = _robot_scenario(crs, Q0, dq)
    cfg = S.ServoConfig(gain=2.0, steps=STEPS)
    assert not bool(servo(crs, CAM, sc, cfg).joint_limit)
    qlim = np.asarray(crs.qlim).copy()
    qlim[5] = [Q0[5] - 0.5, Q0[5] + 0.1]  # the goal needs q6 = Q0[5] + 0.2
    tight = dataclasses.replace(crs, qlim=jnp.asarray(qlim))
    r = servo(tight, CAM, sc, cfg)
    assert bool(r.joint_limit) and bool(r.converged)  # the flag reports; it does not stop the servo


@pytest.mark.slow
def test_vmap_equals_a_loop(crs):
    scs = [
        _robot_scenario(crs, Q0, [0.05, -0.04, 0.03, 0.1, -0.05, 0.2]),
        _robot_scenario(crs, Q0, [0.0, 0.02, 0.0, -0.1, 0.05, 0.0]),
        _robot_scenario(crs, Q_WRIST, [0.02, -0.02, 0.03, 0.3, -0.06, -0.2]),
    ]
    batch = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *scs)
    cfg = S.ServoConfig(gain=2.0, steps=STEPS)
    out = jax.jit(jax.vmap(S.servo, in_axes=(None, None, 0, None)))(crs, CAM, batch, cfg)
    outc = jax.jit(jax.vmap(S.servo_camera, in_axes=(None, 0, None)))(CAM, batch, cfg)
    for i, sc in enumerate(scs):
        for a, b in zip(servo(crs, CAM, sc, cfg), out):
            np.testing.assert_allclose(np.asarray(b)[i], np.asarray(a), rtol=1e-9, atol=1e-9)
        for a, b in zip(servo_camera(CAM, sc, cfg), outc):
            np.testing.assert_allclose(np.asarray(b)[i], np.asarray(a), rtol=1e-9, atol=1e-9)


@pytest.mark.slow
def test_float32_matches_float64(crs):
    sc = _robot_scenario(crs, Q0, [0.05, -0.04, 0.03, 0.1, -0.05, 0.2])
    cfg = S.ServoConfig(gain=2.0, steps=STEPS)
    r64 = servo(crs, CAM, sc, cfg)
    to32 = lambda t: jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), t)
    r32 = servo(crs.astype(jnp.float32), CAM.astype(jnp.float32), to32(sc), cfg)
    assert r32.q.dtype == jnp.float32 and r32.uv.dtype == jnp.float32 and r32.damping.dtype == jnp.float32
    assert bool(r32.converged) and _flags(r32) == _flags(r64)
    np.testing.assert_allclose(np.asarray(r32.q), np.asarray(r64.q), atol=2e-4)
    c64 = servo_camera(CAM, sc, cfg)
    c32 = servo_camera(CAM.astype(jnp.float32), to32(sc), cfg)
    assert c32.T_obj_cam.dtype == jnp.float32 and bool(c32.converged)
    np.testing.assert_allclose(np.asarray(c32.T_obj_cam[-1]), np.asarray(c64.T_obj_cam[-1]), atol=1e-4)


def test_no_recompile_when_gains_change(crs):
    sc = _robot_scenario(crs, Q0, [0.05, -0.04, 0.03, 0.1, -0.05, 0.2])
    f = servo
    cfg = S.ServoConfig(steps=STEPS)
    f(crs, CAM, sc, cfg)
    n = f._cache_size()
    f(crs, CAM, sc, dataclasses.replace(cfg, gain=1.5, dt=0.02, damping_max=0.1, damping_eps=0.02,
                                        tolerance_px=0.1, stall_px=1e-2, border_px=5.0))
    assert f._cache_size() == n


def test_config_validation():
    with pytest.raises(ValueError, match="ServoConfig.depth"):
        S.ServoConfig(depth="median")
    with pytest.raises(ValueError, match="ServoConfig.steps"):
        S.ServoConfig(steps=0)


@pytest.mark.slow
def test_redundant_arm_avoids_its_limits_in_the_null_space():
    """Panda (7 joints): the joint-limit task adds ``dt (I - J^+ J) z`` to each step, with ``z``
    the descent direction of the squared normalized distance to the limits' middle (checked
    against numpy's pseudo-inverse at the first step): it moves no camera coordinate, lowers the
    cost, and leaves the image path as it was. On a 6-joint arm the setting has nothing to act
    on, and the servo is bitwise unchanged."""
    panda = jv.robots.panda()
    q0 = np.array([2.2, -0.4, 1.8, -2.7, 0.1, 2.0, 2.4])  # several joints near their limits
    sc = _robot_scenario(panda, q0, [0.08, -0.05, 0.06, 0.1, -0.08, 0.1, 0.15])
    gain, dt = 2.0, 0.05
    off = servo(panda, CAM, sc, S.ServoConfig(gain=2.0, steps=STEPS, limit_gain=0.0))
    on = servo(panda, CAM, sc, S.ServoConfig(gain=2.0, steps=STEPS, limit_gain=gain))
    assert bool(off.converged) and bool(on.converged)
    assert float(np.abs(np.asarray(on.damping)).max()) == 0.0  # mu = 0: J^+ is the pseudo-inverse
    lo, hi = np.asarray(panda.qlim).T
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    z = -gain * (q0 - mid) / half**2
    J = np.asarray(S.camera_jacobian(panda, sc.T_ee_cam, q0))
    step = np.asarray(on.q[1]) - np.asarray(off.q[1])
    np.testing.assert_allclose(step, dt * (np.eye(7) - np.linalg.pinv(J) @ J) @ z, atol=1e-12)
    assert np.abs(J @ step).max() < 1e-12 * np.abs(step).max() + 1e-15
    assert np.dot((q0 - mid) / half**2, step) < 0  # downhill
    np.testing.assert_allclose(np.asarray(on.uv[:60]), np.asarray(off.uv[:60]), atol=0.01 * float(off.error_px[0]))

    def cost(q):
        return float(np.sum(((np.asarray(q) - mid) / half) ** 2))

    print(f"Panda servo: limit cost {cost(off.q[-1]):.4f} without the null-space task, {cost(on.q[-1]):.4f} with, "
          f"{int(on.steps_used)} steps")
    assert cost(on.q[-1]) < cost(off.q[-1])
    crs = jv.robots.crs_a465()
    sc6 = _robot_scenario(crs, Q0, [0.05, -0.04, 0.03, 0.1, -0.05, 0.2])
    a = servo(crs, CAM, sc6, S.ServoConfig(gain=2.0, steps=STEPS, limit_gain=0.0))
    b = servo(crs, CAM, sc6, S.ServoConfig(gain=2.0, steps=STEPS, limit_gain=1.0))
    assert all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(a, b))
