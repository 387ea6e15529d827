"""Direct moves: path margins along every branch x scheme and the eq. (7) selection."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import np_fk

import jaxvis as jv
from jaxvis.planning.direct import select
from jaxvis.planning.problem import scenario_from_configurations, validate

W, H = 1024.0, 768.0


def _cam():
    return jv.cameras.xc_hr70(focal_mm=3.0)


def _np_min_margin(robot, cam, sc, q0, q1, samples, border):
    """Independent float64 reference: joint-linear path, numpy FK, pinhole, min margin."""
    fx, fy, cx, cy = (float(getattr(cam, k)) for k in ("fx", "fy", "cx", "cy"))
    T_ee_cam = np.asarray(sc.T_ee_cam)
    T_base_obj = np_fk(robot, np.asarray(sc.q_initial)) @ T_ee_cam @ np.asarray(sc.T_cam_obj_initial)
    P = np.c_[np.asarray(sc.points_obj), np.ones(len(sc.points_obj))]
    worst = np.inf
    for s in np.linspace(0, 1, samples):
        q = (1 - s) * q0 + s * q1
        T_cam_obj = np.linalg.inv(np_fk(robot, q) @ T_ee_cam) @ T_base_obj
        p = (T_cam_obj @ P.T)[:3]
        u = fx * p[0] / p[2] + cx
        v = fy * p[1] / p[2] + cy
        m = np.minimum(np.minimum(u - border, W - border - u), np.minimum(v - border, H - border - v))
        m = np.where(p[2] > 1e-2, m, -1e5 + (p[2] - 1e-2) * fx)  # documented behind-camera value
        worst = min(worst, m.min())
    return worst


def _rotation_scenario(robot, psi_end=1.2, rho_px=450.0):
    """Camera on the J6 axis turning about its optical axis: a point at image radius rho."""
    cam = _cam()
    q0 = np.array([0.3, -0.2, 0.4, 0.5, 0.8, 0.1])
    q1 = q0 + np.array([0, 0, 0, 0, 0, psi_end])
    Z = 0.3
    X = rho_px / float(cam.fx) * Z
    T_base_obj = np_fk(robot, q0) @ np.array([[1, 0, 0, X], [0, 1, 0, 0], [0, 0, 1, Z], [0, 0, 0, 1.0]])
    sc = scenario_from_configurations(robot, q0, q1, np.eye(4), T_base_obj, np.zeros((1, 3)))
    return cam, sc, q0, q1


def _branch_of(q_goal, q):
    d = np.abs(np.angle(np.exp(1j * (np.asarray(q_goal) - q)))).max(axis=1)
    b = int(np.argmin(d))
    assert d[b] < 1e-8
    return b


@pytest.mark.slow
def test_exit_time_of_a_rotation_about_the_optical_axis_is_found_at_the_right_frame(crs):
    cam, sc, q0, q1 = _rotation_scenario(crs)
    border, fps, samples = 10.0, 30.0, 256
    cfg = jv.PlanConfig(border_px=border, fps=fps, schemes=("linear",), samples=samples, max_frames=64)
    res = jax.jit(jv.evaluate_direct)(crs, cam, sc, cfg)
    b = _branch_of(res.q_goal, q1)
    p = jax.tree_util.tree_map(lambda x: np.asarray(x)[0, b], res.paths)
    # The point circles the principal point at radius rho: it leaves through the top or
    # bottom edge when rho |sin psi| = H/2 - border.
    psi_star = np.arcsin((H / 2 - border) / 450.0)
    qd6 = float(crs.qd_max[5])
    T = 1.2 / qd6
    assert p.duration_s == pytest.approx(T, rel=1e-12)
    t_star = psi_star / qd6
    assert p.first_violation_frame == int(np.ceil(t_star * fps))
    i_first = int(np.floor(psi_star / 1.2 * (samples - 1))) + 1
    assert p.first_violation_sample == i_first
    assert p.first_violation_vertex == 0
    assert p.first_violation_time_s == pytest.approx(i_first / (samples - 1) * T, rel=1e-9)
    end_margin = min(W / 2 - border - 450 * abs(np.cos(1.2)), H / 2 - border - 450 * np.sin(1.2))
    assert p.min_margin == pytest.approx(end_margin, abs=1e-6)
    # Frames: k/fps before the end, plus the end itself.
    assert p.n_frames == int(np.ceil(T * fps - 1e-12)) + 1
    assert not p.frames_truncated
    assert not bool(np.asarray(res.visible)[0, b])


@pytest.mark.slow
def test_a_small_move_is_visible_and_the_least_travel_visible_branch_is_chosen(crs):
    cam = _cam()
    q0 = np.array([0.3, -0.2, 0.4, 0.5, 0.8, 0.1])
    q1 = q0 + np.array([0.05, -0.04, 0.03, 0.1, -0.05, 0.2])
    T_base_obj = np_fk(crs, q0) @ np.array([[1, 0, 0, 0.0], [0, 1, 0, 0], [0, 0, 1, 0.45], [0, 0, 0, 1.0]])
    cube = np.asarray(jv.target.box_vertices(np.zeros(3), 0.1))
    sc = scenario_from_configurations(crs, q0, q1, np.eye(4), T_base_obj, cube)
    cfg = jv.PlanConfig(border_px=10.0, schemes=("linear",), samples=64, max_frames=0)
    res = jax.jit(jv.evaluate_direct)(crs, cam, sc, cfg)
    # Independent reference for every valid branch's path margin and the choice.
    ref = np.full(8, -np.inf)
    for b in range(8):
        if bool(res.branch_valid[b]):
            ref[b] = _np_min_margin(crs, cam, sc, q0, np.asarray(res.q_goal[b]), 64, 10.0)
            assert float(res.paths.min_margin[0, b]) == pytest.approx(ref[b], abs=1e-6)
    travel = np.linalg.norm(np.asarray(res.q_goal) - q0, axis=1)
    np.testing.assert_allclose(np.asarray(res.joint_travel), travel, rtol=1e-12)
    cost = np.where(ref >= 0, travel, np.inf)
    assert np.isfinite(cost).any(), "the constructed small move should be visible on its own branch"
    assert int(res.branch) == int(np.argmin(cost))
    assert int(res.branch) == _branch_of(res.q_goal, q1)
    assert int(res.scheme) == 0


def test_select_breaks_ties_deterministically_and_reports_none():
    visible = jnp.array([[False, True, True, False], [True, False, False, False]])
    travel = jnp.array([3.0, 2.0, 2.0, 1.0])
    best, scheme, branch = select(visible, travel)
    assert best.tolist() == [1, 0]
    assert (int(scheme), int(branch)) == (0, 1)
    # A tie across schemes goes to the earlier scheme.
    visible = jnp.array([[False, False, True, False], [False, True, False, False]])
    best, scheme, branch = select(visible, jnp.array([1.0, 2.0, 2.0, 1.0]))
    assert (int(scheme), int(branch)) == (0, 2)
    best, scheme, branch = select(jnp.zeros((2, 4), bool), travel)
    assert best.tolist() == [-1, -1] and int(scheme) == -1 and int(branch) == -1


@pytest.mark.slow
def test_all_schemes_evaluate_and_vmap_equals_a_loop(crs):
    cam, sc0, q0, q1 = _rotation_scenario(crs, psi_end=0.6, rho_px=300.0)
    cfg = jv.PlanConfig(
        schemes=("linear", "quintic", "lspb", "sequential", "hermite", "cartesian"), samples=32, max_frames=32
    )
    f = jax.jit(jv.evaluate_direct)
    scs = [sc0, dataclasses.replace(sc0, q_initial=sc0.q_initial + 0.01), dataclasses.replace(sc0, T_cam_obj_goal=sc0.T_cam_obj_initial)]
    batch = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *scs)
    out = jax.jit(jax.vmap(jv.evaluate_direct, in_axes=(None, None, 0, None)))(crs, cam, batch, cfg)
    for i, sc in enumerate(scs):
        one = f(crs, cam, sc, cfg)
        for a, b in zip(jax.tree_util.tree_leaves(one), jax.tree_util.tree_leaves(out)):
            np.testing.assert_allclose(np.asarray(b)[i], np.asarray(a), rtol=1e-9, atol=1e-9)
    one = f(crs, cam, sc0, cfg)
    b = _branch_of(one.q_goal, q1)
    # A pure J6 move: every joint-space scheme follows the same geometric path (a rotation
    # about the optical axis by 0.6 rad keeps radius 300 px inside), so all see it visible.
    assert np.asarray(one.visible)[:5, b].all()
    # Cartesian from this start: flange position fixed, rotation on the geodesic: visible too.
    assert bool(one.visible[5, b])
    # Durations differ by scheme as their timing laws say.
    d = np.asarray(one.paths.duration_s)[:, b]
    qd6, qdd6 = float(crs.qd_max[5]), float(crs.qdd_max[5])
    assert d[0] == pytest.approx(0.6 / qd6)
    assert d[1] == pytest.approx(max(15 / 8 * 0.6 / qd6, np.sqrt(10 / np.sqrt(3) * 0.6 / qdd6)))
    assert d[3] == pytest.approx(0.6 / qd6)  # sequential: one joint moves


@pytest.mark.slow
def test_no_recompile_when_numbers_change(crs):
    cam, sc, q0, q1 = _rotation_scenario(crs)
    cfg = jv.PlanConfig(schemes=("linear", "lspb"), samples=16, max_frames=16)
    f = jax.jit(jv.evaluate_direct)
    f(crs, cam, sc, cfg)
    n = f._cache_size()
    slower = dataclasses.replace(crs, qd_max=crs.qd_max * 0.5, qlim=crs.qlim * 0.9, d=crs.d * 1.01)
    f(slower, cam.with_focal_scale(1.5), sc, dataclasses.replace(cfg, border_px=25.0, fps=60.0, blend=0.2))
    f(crs, cam, sc, dataclasses.replace(cfg, border_px=3.0))
    assert f._cache_size() == n


@pytest.mark.slow
def test_float32_matches_float64(crs):
    cam, sc, q0, q1 = _rotation_scenario(crs)
    cfg = jv.PlanConfig(schemes=("linear", "quintic"), samples=64, max_frames=32)
    r64 = jax.jit(jv.evaluate_direct)(crs, cam, sc, cfg)
    to32 = lambda x: jnp.asarray(x, jnp.float32) if jnp.issubdtype(jnp.asarray(x).dtype, jnp.floating) else x
    sc32 = jax.tree_util.tree_map(to32, sc)
    r32 = jax.jit(jv.evaluate_direct)(crs.astype(jnp.float32), cam.astype(jnp.float32), sc32, cfg)
    assert r32.paths.min_margin.dtype == jnp.float32
    valid = np.asarray(r64.branch_valid)
    np.testing.assert_allclose(
        np.asarray(r32.paths.min_margin)[:, valid], np.asarray(r64.paths.min_margin)[:, valid], atol=0.05
    )
    assert int(r32.branch) == int(r64.branch)


def test_validate_names_the_field(crs):
    cam, sc, q0, q1 = _rotation_scenario(crs)
    cfg = jv.PlanConfig()
    validate(crs, cam, sc, cfg)
    bad_R = np.asarray(sc.T_ee_cam).copy()
    bad_R[0, 0] = 2.0
    with pytest.raises(ValueError, match="scenario.T_ee_cam.*orthonormal"):
        validate(crs, cam, dataclasses.replace(sc, T_ee_cam=bad_R), cfg)
    with pytest.raises(ValueError, match="scenario.q_initial: joint 2 = 3 rad"):
        validate(crs, cam, dataclasses.replace(sc, q_initial=np.array([0, 3.0, 0, 0, 0, 0])), cfg)
    # in a batch: the offending scenario's index and value, not the first rows' values
    qs = np.tile(np.asarray(sc.q_initial), (4, 1))
    qs[2, 4] = -2.5
    batch = jax.tree_util.tree_map(lambda x: np.stack([np.asarray(x)] * 4), sc)
    with pytest.raises(ValueError, match=r"scenario.q_initial\[2\]: joint 5 = -2.5 rad .*1 scenario"):
        validate(crs, cam, dataclasses.replace(batch, q_initial=qs), cfg)
    with pytest.raises(ValueError, match="scenario.points_obj.*NaN"):
        validate(crs, cam, dataclasses.replace(sc, points_obj=np.full((1, 3), np.nan)), cfg)
    with pytest.raises(ValueError, match="cfg.border_px"):
        validate(crs, cam, sc, jv.PlanConfig(border_px=500.0))
    with pytest.raises(ValueError, match="cfg.fps"):
        validate(crs, cam, sc, jv.PlanConfig(fps=0.0))
    with pytest.raises(ValueError, match="PlanConfig.schemes: unknown scheme 'spline'"):
        jv.PlanConfig(schemes=("spline",))
