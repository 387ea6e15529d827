"""Closed-form IK: round trips, masks, singularities, joint-turn shifting, branch labels."""

from __future__ import annotations

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    np_dh_frames,
    np_fk,
    np_random_rotation,
    np_random_transform,
    np_rodrigues,
    np_rotation_angle,
    random_q,
)
from hypothesis import given
from hypothesis import strategies as st

import jaxvis as jv
from jaxvis.kinematics import ik as ik_mod
from jaxvis.kinematics import robot as rb

DEG = np.pi / 180
ROBOTS = {"crs_a465": jv.robots.crs_a465(), "puma560": jv.robots.puma560()}

_ik = jax.jit(jv.ik, static_argnames=("polish_steps",))


def _wrap(x):
    """Wrap to (-pi, pi]."""
    return x - 2 * np.pi * np.ceil((x - np.pi) / (2 * np.pi))


def _angle_dist(a, b):
    """Max over joints of the distance between angles modulo 2 pi."""
    return np.abs(_wrap(np.asarray(a) - np.asarray(b))).max(axis=-1)


def _pose_err(robot, q, T):
    """Max abs entry of np_fk(q) - T (mixes m and rotation entries; both ~ unitless here)."""
    return np.abs(np_fk(robot, q) - T).max()


def _pos_rot_err(robot, q, T):
    Tq = np_fk(robot, np.asarray(q, np.float64))
    return np.abs(Tq[:3, 3] - T[:3, 3]).max(), np_rotation_angle(Tq[:3, :3].T @ T[:3, :3])


def _q_from_unit(robot, u, margin=1e-6):
    lo, hi = np.asarray(robot.qlim).T
    return lo + margin + np.asarray(u) * (hi - lo - 2 * margin)


def _det_j(robot, q):
    return abs(np.linalg.det(np.asarray(jv.jacobian(robot, q))))


robot_names = st.sampled_from(sorted(ROBOTS))
unit6 = st.lists(st.floats(0.0, 1.0, allow_nan=False), min_size=6, max_size=6)


def _sol_np(sol):
    return (
        np.asarray(sol.q),
        np.asarray(sol.reachable),
        np.asarray(sol.within_limits),
        np.asarray(sol.valid),
    )


# --------------------------------------------------------------------------- float64 round trip


@pytest.mark.slow
@given(name=robot_names, u=unit6)
def test_ik_round_trip_float64(name, u):
    robot = ROBOTS[name]
    q = _q_from_unit(robot, u)
    T = np_fk(robot, q)
    Q, reach, inlim, valid = _sol_np(_ik(robot, T))
    lo, hi = np.asarray(robot.qlim).T

    assert Q.shape == (8, 6) and Q.dtype == np.float64
    assert reach.dtype == np.bool_ and reach.shape == (8,)
    assert np.all(np.isfinite(Q))
    assert reach.any()  # also on the reach boundary (stretched elbow)
    for b in np.nonzero(reach)[0]:
        assert _pose_err(robot, Q[b], T) < 1e-9, (b, Q[b])
    np.testing.assert_array_equal(inlim, np.all((Q >= lo) & (Q <= hi), axis=1))
    np.testing.assert_array_equal(valid, reach & inlim)

    if _det_j(robot, q) > 1e-8:  # away from singularities the input is one of the branches
        dist = _angle_dist(Q, q)
        b = int(np.argmin(dist))
        assert dist[b] < 1e-7 and reach[b]
        Qr, reach_r, _, valid_r = _sol_np(_ik(robot, T, q_ref=q))
        dist_r = np.abs(Qr - q).max(axis=1)  # no modulo: q_ref picks the turn
        b = int(np.argmin(dist_r))
        assert dist_r[b] < 1e-7 and valid_r[b]
    if _det_j(robot, q) > 1e-4:  # ... and the 8 branches are distinct
        idx = np.nonzero(reach)[0]
        assert len(idx) == 8  # a1 = 0 for both arms: one reachable branch implies all 8
        for i, j in itertools.combinations(idx, 2):
            assert _angle_dist(Q[i], Q[j]) > 1e-6, (i, j)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_ik_wrist_flip_relation(name, rng):
    """Branch pairs (2k, 2k+1) are wrist twins (q4 + pi, -q5, q6 + pi), same q1..q3."""
    robot = ROBOTS[name]
    for _ in range(5):
        q = random_q(rng, robot)
        Q = np.asarray(_ik(robot, np_fk(robot, q)).q)
        for k in range(4):
            a, b = Q[2 * k], Q[2 * k + 1]
            np.testing.assert_allclose(a[:3], b[:3], atol=1e-12)
            assert _angle_dist(a[3], b[3] + np.pi) < 1e-9
            assert _angle_dist(a[4], -b[4]) < 1e-9
            assert _angle_dist(a[5], b[5] + np.pi) < 1e-9


# --------------------------------------------------------------------------- float32


@pytest.mark.slow
@given(name=robot_names, u=unit6)
def test_ik_round_trip_float32(name, u):
    robot = ROBOTS[name]
    q = _q_from_unit(robot, u)
    T = np_fk(robot, q)
    sol = _ik(robot.astype(jnp.float32), jnp.asarray(T, jnp.float32))
    assert sol.q.dtype == jnp.float32
    Q, reach = np.asarray(sol.q, np.float64), np.asarray(sol.reachable)
    assert np.all(np.isfinite(Q))
    assert reach.any()
    for b in np.nonzero(reach)[0]:
        dp, dr = _pos_rot_err(robot, Q[b], T)
        assert dp < 1e-4 and dr < 1e-4, (b, dp, dr)


# The polished solve takes ~7 s to compile, so it is checked on the paper's arm only.
@pytest.mark.slow
@given(u=unit6)
def test_ik_polish_float32_does_not_make_it_worse(u):
    robot = ROBOTS["crs_a465"]
    r32 = robot.astype(jnp.float32)
    q = _q_from_unit(robot, u)
    T = np_fk(robot, q)
    T32 = jnp.asarray(T, jnp.float32)
    sol = _ik(r32, T32)
    sol_p = _ik(r32, T32, polish_steps=2)
    assert sol_p.q.dtype == jnp.float32
    Q, reach = np.asarray(sol.q, np.float64), np.asarray(sol.reachable)
    Qp, reach_p = np.asarray(sol_p.q, np.float64), np.asarray(sol_p.reachable)
    assert np.all(np.isfinite(Qp))
    np.testing.assert_array_equal(reach, reach_p)
    lo, hi = np.asarray(r32.qlim, np.float64).T
    np.testing.assert_array_equal(np.asarray(sol_p.within_limits), np.all((Qp >= lo) & (Qp <= hi), axis=1))
    worst = worst_p = 0.0
    for b in np.nonzero(reach)[0]:
        dp, dr = _pos_rot_err(robot, Q[b], T)
        dpp, drp = _pos_rot_err(robot, Qp[b], T)
        assert dpp < 1e-4 and drp < 1e-4, (b, dpp, drp)
        worst, worst_p = max(worst, dp, dr), max(worst_p, dpp, drp)
    # Both sit at float32 resolution (~5e-7 here); polishing must not add error beyond it.
    assert worst_p <= worst + 1e-6


@pytest.mark.slow
def test_ik_polish_float32_returns_unreachable_branches_unpolished(rng):
    r32 = ROBOTS["crs_a465"].astype(jnp.float32)
    T = np.eye(4)
    T[:3, :3] = np_random_rotation(rng)
    T[:3, 3] = [3.0, -2.0, 1.5]
    sol, sol_p = _ik(r32, jnp.asarray(T, jnp.float32)), _ik(r32, jnp.asarray(T, jnp.float32), polish_steps=2)
    assert not np.asarray(sol_p.reachable).any() and np.all(np.isfinite(np.asarray(sol_p.q)))
    # (equal up to float32 rounding: the two paths are compiled as different graphs)
    np.testing.assert_allclose(np.asarray(sol_p.q), np.asarray(sol.q), atol=1e-6, rtol=0)


def test_pose_error_matches_numpy(rng):
    """The residual the polish drives to zero: [dp; rotvec(R_target R^T)], world frame."""
    T = np_random_transform(rng)
    dp = np.array([0.01, -0.02, 0.03])
    w = np.array([0.1, -0.2, 0.05])
    T_target = T.copy()
    T_target[:3, 3] += dp
    T_target[:3, :3] = np_rodrigues(w) @ T[:3, :3]
    e = np.asarray(jax.jit(ik_mod.pose_error)(T_target, T))
    np.testing.assert_allclose(e, np.r_[dp, w], atol=1e-12)


# --------------------------------------------------------------------------- unreachable


@pytest.mark.parametrize("name", sorted(ROBOTS))
@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_ik_unreachable_far_pose(name, dtype, rng):
    robot = ROBOTS[name].astype(dtype)
    T = np.eye(4)
    T[:3, :3] = np_random_rotation(rng)
    T[:3, 3] = [3.0, -2.0, 1.5]
    sol = _ik(robot, jnp.asarray(T, dtype))
    assert not np.asarray(sol.reachable).any()
    assert not np.asarray(sol.valid).any()
    assert np.all(np.isfinite(np.asarray(sol.q)))


def test_ik_unreachable_inside_puma_shoulder_offset(puma):
    """Wrist centre on the J1 axis: closer than the shoulder offset d3, so no branch reaches."""
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.9]  # d6 = 0: this is also the wrist centre
    sol = _ik(puma, T)
    assert not np.asarray(sol.reachable).any()
    assert np.all(np.isfinite(np.asarray(sol.q)))


# --------------------------------------------------------------------------- singularities


def _check_all_reachable_reproduce(robot, T):
    Q, reach, _, _ = _sol_np(_ik(robot, T))
    assert np.all(np.isfinite(Q))
    assert reach.any()
    for b in np.nonzero(reach)[0]:
        assert _pose_err(robot, Q[b], T) < 1e-9, (b, Q[b])
    return Q, reach


@pytest.mark.parametrize("name", sorted(ROBOTS))
@pytest.mark.parametrize("q5", [0.0, 1e-9, -1e-9])
def test_ik_wrist_singularity(name, q5, rng):
    robot = ROBOTS[name]
    for _ in range(4):
        q = random_q(rng, robot)
        q[4] = q5
        _check_all_reachable_reproduce(robot, np_fk(robot, q))


def test_ik_exactly_singular_home_pose(puma):
    """Puma q = 0 gives an exactly axis-aligned R36, so sin(theta5) is exactly 0 there.

    (The CRS home pose q = 0 has a stretched elbow as well; see test_ik_stretched_elbow_reachable.)
    """
    q = np.zeros(6)
    Q, reach = _check_all_reachable_reproduce(puma, np.asarray(jv.fk(puma, q)))
    # q4 + q6 is all that is defined; the solver reports q4 = 0 (the input here) for noflip
    assert _angle_dist(Q, q).min() < 1e-9


@pytest.mark.parametrize("vertical_tool", [False, True])
def test_ik_shoulder_singularity_crs(crs, vertical_tool, rng):
    """Wrist centre on the J1 axis: joint 1 is free; every returned branch still fits the pose."""
    d6 = float(crs.d[5])
    for _ in range(4):
        R = np_random_rotation(rng)
        if vertical_tool:  # z6 = +-z0 makes the wrist centre's x, y exactly 0 in floating point
            phi = rng.uniform(-3, 3)
            c, s = np.cos(phi), np.sin(phi)
            R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
        wc = np.array([0.0, 0.0, 0.3302 + rng.uniform(0.2, 0.5)])
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = wc + d6 * R[:, 2]
        Q, reach = _check_all_reachable_reproduce(crs, T)
        # the wrist centre of every reachable branch is on the J1 axis
        for b in np.nonzero(reach)[0]:
            np.testing.assert_allclose(np_dh_frames(crs, Q[b])[4][:3, 3], wc, atol=1e-12)


# --------------------------------------------------------------------------- joint-turn shifting


def test_puma_joint6_turn_shifting_examples(puma, rng):
    lo6, hi6 = np.asarray(puma.qlim)[5]
    assert hi6 - lo6 > 2 * np.pi  # joint 6 has more than one turn of travel
    q = random_q(rng, puma)
    q[4] = 0.7  # away from the wrist singularity
    q[5] = 4.0  # 229 deg: only reachable by shifting the wrapped -131 deg by one turn
    T = np_fk(puma, q)
    Q = np.asarray(_ik(puma, T).q)
    b = int(np.argmin(_angle_dist(Q, q)))
    assert Q[b, 5] == pytest.approx(4.0 - 2 * np.pi, abs=1e-9)  # default: the wrapped value
    Qr = np.asarray(_ik(puma, T, q_ref=q).q)
    b = int(np.argmin(np.abs(Qr - q).max(axis=1)))
    assert Qr[b, 5] == pytest.approx(4.0, abs=1e-9)
    q_ref = q.copy()
    q_ref[5] = -4.0  # nearest in-limit representative of 4.0 to -4.0 is 4.0 - 2 pi
    Qr = np.asarray(_ik(puma, T, q_ref=q_ref).q)
    assert Qr[b, 5] == pytest.approx(4.0 - 2 * np.pi, abs=1e-9)


@given(u=unit6, u_ref=unit6)
def test_puma_turn_shifting_picks_nearest_in_limit_representative(u, u_ref):
    puma = ROBOTS["puma560"]
    lo, hi = np.asarray(puma.qlim).T
    q = _q_from_unit(puma, u)
    q_ref = _q_from_unit(puma, u_ref)
    T = np_fk(puma, q)
    Q, reach, inlim, _ = _sol_np(_ik(puma, T, q_ref=q_ref))
    Q0 = np.asarray(_ik(puma, T).q)
    ks = np.arange(-2, 3) * 2 * np.pi
    for b in range(8):
        for j in range(6):
            # same angle modulo 2 pi with or without q_ref
            assert _angle_dist(Q[b, j], Q0[b, j]) < 1e-9
            cands = Q[b, j] + ks
            ok = cands[(cands >= lo[j]) & (cands <= hi[j])]
            if ok.size:
                assert lo[j] <= Q[b, j] <= hi[j], (b, j)
                assert abs(Q[b, j] - q_ref[j]) <= np.abs(ok - q_ref[j]).min() + 1e-12, (b, j)
                # without q_ref: the wrapped value itself whenever that is in limits (within
                # rounding of the wrap at +-pi, where pi + 1 ulp and -pi + 1 ulp are both fine)
                w = _wrap(Q0[b, j])
                if lo[j] + 1e-12 <= w <= hi[j] - 1e-12:
                    assert abs(Q0[b, j]) <= np.pi + 1e-12, (b, j, Q0[b, j])
            else:
                assert not inlim[b]


# --------------------------------------------------------------------------- branch labels


_ALPHA_MINUS = np.array([-90, 0, 90, -90, 90, 0]) * DEG
LABEL_ROBOTS = {
    "crs_a465": ROBOTS["crs_a465"],
    "puma560": ROBOTS["puma560"],
    # alpha1 = -90 flips which elbow solution is "up": the label must follow
    "crs_alpha1_minus": jv.robots.crs_a465(alpha=_ALPHA_MINUS),
    "puma_alpha1_minus": jv.robots.puma560(alpha=_ALPHA_MINUS),
}


@pytest.mark.parametrize("name", sorted(LABEL_ROBOTS))
def test_branch_labels_format(name):
    labels = jv.branch_labels(LABEL_ROBOTS[name])
    assert len(labels) == 8 and len(set(labels)) == 8
    for b, lab in enumerate(labels):
        sh, el, wr = lab.split("/")
        assert sh == ("front" if b < 4 else "back")
        assert el in ("up", "down")
        assert wr == ("noflip" if b % 2 == 0 else "flip")
        # the wrist twins share the elbow label
        assert labels[b ^ 1].split("/")[1] == el


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(LABEL_ROBOTS))
def test_branch_labels_are_geometrically_right(name, rng):
    """Elbow (frame-2 origin) above/below the frame-1-origin -> wrist-centre line, world z."""
    robot = LABEL_ROBOTS[name]
    labels = jv.branch_labels(robot)
    checked = {"up": 0, "down": 0}
    for _ in range(40):
        q = random_q(rng, robot)
        T = np_fk(robot, q)
        wc = np_dh_frames(robot, q)[4][:3, 3]
        if np.hypot(wc[0], wc[1]) < 0.1:  # near the shoulder singularity
            continue
        Q, reach, _, _ = _sol_np(_ik(robot, T))
        for b in np.nonzero(reach)[0]:
            F = np_dh_frames(robot, Q[b])
            assert _pose_err(robot, Q[b], T) < 1e-9
            o0, o1, o2, o4 = F[0][:3, 3], F[1][:3, 3], F[2][:3, 3], F[4][:3, 3]
            x1, z1 = F[1][:3, 0], F[1][:3, 2]
            # the arm plane is vertical, normal to z1; (h, v) coordinates in it
            h_dir = np.cross([0.0, 0.0, 1.0], z1)
            h_dir /= np.linalg.norm(h_dir)
            h4, v4 = (o4 - o1) @ h_dir, (o4 - o1)[2]
            he, ve = (o2 - o1) @ h_dir, (o2 - o1)[2]
            cross = ve * h4 - v4 * he
            if abs(h4) < 0.05 or abs(cross) / np.hypot(h4, v4) < 0.01:
                continue  # wrist nearly above the shoulder, or elbow nearly on the line
            up = cross * np.sign(h4) > 0  # elbow height above the line at the elbow's h
            sh, el, wr = labels[b].split("/")
            assert el == ("up" if up else "down"), (b, labels[b], Q[b])
            # front: the wrist centre is ahead of the shoulder along joint 1's heading x1
            ahead = (o4 - o0) @ x1 > 0
            assert sh == ("front" if ahead else "back"), (b, labels[b])
            # noflip: theta5 in [0, pi]
            s5 = np.sin(Q[b, 4] + float(robot.offset[4]))
            assert (s5 >= 0) == (wr == "noflip"), (b, labels[b])
            checked[el] += 1
    assert checked["up"] > 20 and checked["down"] > 20


# --------------------------------------------------------------------------- supported structure


def test_arms_without_a_closed_form_go_numeric(crs):
    """An alpha pattern no closed form claims is solved numerically, never by a wrong closed form."""
    for alpha in ([90, 90, 90, -90, 90, 0], [45, 0, 90, -90, 90, 0]):
        other = jv.robots.crs_a465(alpha=np.array(alpha) * DEG)
        assert ik_mod.ik_solver(other) == "numeric"
        ik_mod.check_supported(other)
        ik_mod.check_closed_form(other)  # nothing to check: no closed form is used
        assert jv.branch_labels(other)[:2] == ("solution 0", "solution 1")
    five = jv.Robot.from_dh(d=np.zeros(5), a=np.full(5, 0.2), alpha=np.zeros(5))
    assert ik_mod.ik_solver(five) == "numeric"
    assert ik_mod.ik_solver(crs) == "spherical_wrist"


def test_check_spherical_wrist():
    ik_mod.check_spherical_wrist(ROBOTS["crs_a465"])
    ik_mod.check_spherical_wrist(ROBOTS["puma560"])
    with pytest.raises(ValueError, match=r"^robot\.a\[3\]: must be 0 for a spherical wrist"):
        ik_mod.check_spherical_wrist(jv.robots.crs_a465(a=[0, 0.3048, 0, 0.01, 0, 0]))
    with pytest.raises(ValueError, match=r"^robot\.d\[4\]: must be 0 for a spherical wrist"):
        ik_mod.check_spherical_wrist(jv.robots.crs_a465(d=[0.3302, 0, 0, 0.3302, 0.02, 0.0762]))


@pytest.mark.slow
def test_nonzero_alpha6_is_not_taken_for_a_spherical_wrist():
    """The wrist solve reads R36's third column as z5, which holds only for alpha6 = 0: an arm
    with alpha6 = 90 deg goes to the numeric solver and its solutions reach the pose."""
    robot = jv.robots.crs_a465(alpha=np.array([90, 0, 90, -90, 90, 90]) * DEG)
    assert ik_mod.ik_solver(robot) == "numeric"
    q = np.array([0.3, -0.4, 0.9, 0.2, -0.7, 0.5])
    T = np_fk(robot, q)
    sol = jv.ik(robot, T)
    assert not sol.complete and sol.n_branches == 8
    Q, ok = np.asarray(sol.q), np.asarray(sol.valid)
    assert ok.any() and _angle_dist(Q[ok], q).min() < 1e-6
    assert max(_pose_err(robot, Q[b], T) for b in np.nonzero(ok)[0]) < 1e-9


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_ik_stretched_elbow_reachable(crs, dtype):
    """Workspace boundary: CRS q3 = 0 (elbow straight) is in limits, so its pose is reachable.

    |K| (the elbow cosine) is 1 up to rounding there; it must not be reported unreachable.
    """
    r = crs.astype(dtype)
    bad = []
    for q1 in (0.0, 0.5):
        for q2 in np.round(np.linspace(-1.5, 1.5, 31), 2):
            q = np.array([q1, q2, 0.0, 0.2, 0.4, 0.1])
            T = np_fk(crs, q)
            sol = _ik(r, jnp.asarray(T, dtype))
            Q, reach = np.asarray(sol.q, np.float64), np.asarray(sol.reachable)
            if not reach.any():
                bad.append(q)
            for b in np.nonzero(reach)[0]:
                if dtype == jnp.float64:
                    assert _pose_err(crs, Q[b], T) < 1e-9
                else:
                    dp, dr = _pos_rot_err(crs, Q[b], T)
                    assert dp < 1e-4 and dr < 1e-4
    assert not bad, f"{len(bad)} of 62 stretched-elbow poses reported unreachable, e.g. q = {bad[0]}"


# --------------------------------------------------------------------------- batching


@pytest.mark.slow
def test_ik_vmap_equals_loop(crs, rng):
    Ts = np.stack([np_fk(crs, random_q(rng, crs)) for _ in range(3)])
    Ts[2, :3, 3] = [2.0, 0.0, 0.0]  # one unreachable pose in the batch
    batched = jax.jit(jax.vmap(jv.ik, in_axes=(None, 0)))(crs, Ts)
    for k in range(len(Ts)):
        one = _ik(crs, Ts[k])
        np.testing.assert_allclose(np.asarray(batched.q[k]), np.asarray(one.q), atol=1e-13)
        np.testing.assert_array_equal(np.asarray(batched.reachable[k]), np.asarray(one.reachable))
        np.testing.assert_array_equal(np.asarray(batched.valid[k]), np.asarray(one.valid))


def test_ik_with_base_and_tool(rng):
    """T_base and T_tool are undone before the solve: the round trip includes them."""
    T_base = np.eye(4)
    T_base[:3, :3] = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    T_base[:3, 3] = [0.2, -0.1, 0.05]
    T_tool = np.eye(4)
    T_tool[:3, :3] = np_random_rotation(rng)
    T_tool[:3, 3] = [0.01, 0.02, 0.1]
    robot = jv.robots.puma560(T_base=T_base, T_tool=T_tool)
    for _ in range(5):
        q = random_q(rng, robot)
        T = np_fk(robot, q)
        Q, reach, _, _ = _sol_np(_ik(robot, T))
        assert reach.all()
        for b in range(8):
            assert _pose_err(robot, Q[b], T) < 1e-9
        assert _angle_dist(Q, q).min() < 1e-7


def test_within_limits_mask_agrees_with_robot_helper(puma, rng):
    q = random_q(rng, puma)
    sol = _ik(puma, np_fk(puma, q))
    np.testing.assert_array_equal(np.asarray(sol.within_limits), np.asarray(rb.within_limits(puma, sol.q)))


def test_a_non_spherical_wrist_is_refused_at_every_host_edge():
    """The closed form assumes the wrist axes meet in a point; a robot whose do not would get
    wrong IK silently, so every host edge that leads to ``ik`` refuses it, naming the field."""
    bad = jv.robots.crs_a465(a=[0, 0.3048, 0, 0.01, 0, 0])  # a4 = 1 cm: the wrist axes miss each other
    T = jv.fk(bad, jnp.zeros(6))
    with pytest.raises(ValueError, match=r"robot\.a\[3\]: must be 0 for a spherical wrist.*got 0\.01"):
        jv.ik(bad, T)
    with pytest.raises(ValueError, match=r"robot\.a\[3\]"):
        jax.vmap(lambda T: jv.ik(bad, T).q)(T[None])  # the robot is concrete under vmap too
    with pytest.raises(ValueError, match=r"robot\.a\[3\]"):
        jv.scenarios.random(bad, jv.cameras.xc_hr70(), 4)
    good, cam, sc, _ = jv.scenarios.paper()
    sc = jax.tree_util.tree_map(lambda x: x[None], sc)
    with pytest.raises(ValueError, match=r"robot\.d\[4\]"):
        jv.validate(jv.robots.crs_a465(d=[0.3302, 0, 0, 0.3302, 0.02, 0.0762]), cam, sc, jv.PlanConfig())
    jv.validate(good, cam, sc, jv.PlanConfig())
    with pytest.raises(ValueError, match=r"robot\.a\[3\]"):
        jv.plan_batch(bad, cam, sc, jv.PlanConfig())
    # Under jit the lengths are traced: no check there (the host edges above have made it).
    jax.jit(jv.ik)(good, T)


@pytest.mark.slow
@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_the_obvious_batched_call_returns_every_branch_batch_first(dtype):
    """``vmap(lambda T: ik(robot, T).q)`` (built batch-last and transposed once: jaxvis._xla
    rule 8) gives the same bits as the batch-last result, with every branch, and differentiates."""
    robot = ROBOTS["crs_a465"].astype(dtype)
    rng = np.random.default_rng(7)
    lo, hi = np.asarray(robot.qlim).T
    Ts = jax.vmap(jv.fk, in_axes=(None, 0))(robot, jnp.asarray(rng.uniform(lo, hi, (33, 6)), dtype))
    q = jax.jit(jax.vmap(lambda T: jv.ik(robot, T).q))(Ts)
    q_last = jax.jit(jax.vmap(lambda T: jv.ik(robot, T).q, out_axes=-1))(Ts)
    assert q.shape == (33, 8, 6) and q.dtype == dtype
    np.testing.assert_array_equal(np.asarray(q), np.moveaxis(np.asarray(q_last), -1, 0))
    one = jv.ik(robot, Ts[5])
    np.testing.assert_allclose(np.asarray(q[5]), np.asarray(one.q), atol=1e-5 if dtype == jnp.float32 else 1e-12)
    if dtype == jnp.float64:
        return  # float64 takes the plain stack; the gradient through the rule is float32's
    # Through the custom batching rule, derivatives still flow (the tangents stack plainly).
    g = jax.grad(lambda T: jnp.sum(jax.vmap(lambda t: jv.ik(robot, t).q)(T)[:, 0, 1]))(Ts[:3])
    g_ref = jax.vmap(jax.grad(lambda t: jv.ik(robot, t).q[0, 1]))(Ts[:3])
    np.testing.assert_allclose(np.asarray(g), np.asarray(g_ref), rtol=1e-4, atol=1e-6)


@pytest.mark.slow
def test_a_robot_closed_over_gives_the_same_solution_as_one_passed_in():
    robot = ROBOTS["crs_a465"]
    Ts = jax.vmap(jv.fk, in_axes=(None, 0))(robot, jnp.asarray(np.random.default_rng(8).uniform(-1, 1, (64, 6))))
    closed = jax.jit(jax.vmap(lambda T: jv.ik(robot, T).q))(Ts)
    passed = jax.jit(lambda r, Ts: jax.vmap(lambda T: jv.ik(r, T).q)(Ts))(robot, Ts)
    np.testing.assert_allclose(np.asarray(closed), np.asarray(passed), atol=1e-12)


# --------------------------------------------------------------------------- three parallel axes (UR)

UR = {"ur3e": jv.robots.ur3e(), "ur5e": jv.robots.ur5e(), "ur10e": jv.robots.ur10e(), "ur16e": jv.robots.ur16e()}


_ik_many = jax.jit(jax.vmap(jv.ik, in_axes=(None, 0)))


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(UR))
def test_ur_round_trip_and_completeness(name, rng):
    """Every configuration drawn in the limits is among its pose's 8 branches, and every
    reachable branch reproduces the pose (float64 numpy FK)."""
    robot = dataclasses.replace(UR[name], name="UR")  # one structure: the four arms share one executable
    qs = np.stack([random_q(rng, robot) for _ in range(300)])
    Ts = np.stack([np_fk(robot, q) for q in qs])
    sol = _ik_many(robot, jnp.asarray(Ts))
    Q, reach, inl = np.asarray(sol.q), np.asarray(sol.reachable), np.asarray(sol.within_limits)
    assert Q.shape == (300, 8, 6) and reach.any(axis=1).all()
    for k in range(300):
        assert _angle_dist(Q[k], qs[k]).min() < 1e-8, k  # the drawn configuration is a branch
        for b in np.nonzero(reach[k])[0]:
            assert _pose_err(robot, Q[k, b], Ts[k]) < 1e-9, (k, b)
        lo, hi = np.asarray(robot.qlim).T
        np.testing.assert_array_equal(inl[k], ((Q[k] >= lo) & (Q[k] <= hi)).all(-1))
    # distinct branches: the 8 solutions of a generic pose differ pairwise
    k = int(np.argmax(reach.all(axis=1)))
    assert reach[k].all()
    d = _angle_dist(Q[k][:, None], Q[k][None, :]) + np.eye(8) * 10
    assert d.min() > 1e-3


def test_ur_branch_labels_follow_the_signs():
    robot = UR["ur5e"]
    labels = jv.branch_labels(robot)
    assert len(set(labels)) == 8 and labels[0] == "shoulder+/wrist+/elbow+" and labels[7] == "shoulder-/wrist-/elbow-"
    q = np.array([0.4, -1.0, 1.2, -0.6, 0.9, 0.3])
    sol = jv.ik(robot, np_fk(robot, q))
    Q = np.asarray(sol.q)
    # wrist+ branches have sin(q5) > 0, elbow+ ones sin(q3) > 0 (the positive square roots)
    for b, lab in enumerate(labels):
        assert (np.sin(Q[b, 4]) > 0) == ("wrist+" in lab)
        assert (np.sin(Q[b, 2]) > 0) == ("elbow+" in lab)


def test_ur_wrist_singularity_policy(rng):
    """q5 = 0 makes axes 2, 3, 4 and 6 parallel: a one-parameter family of solutions. The policy
    picks the member with the elbow at mid-reach; the drawn configuration's shoulder branch is
    reachable, and every reachable branch meets the pose."""
    robot = UR["ur5e"]
    for _ in range(20):
        q = random_q(rng, robot)
        q[4] = 0.0
        T = np_fk(robot, q)
        sol = jv.ik(robot, T)
        Q, reach = np.asarray(sol.q), np.asarray(sol.reachable)
        assert reach.any() and np.isfinite(Q).all()
        for b in np.nonzero(reach)[0]:
            assert _pose_err(robot, Q[b], T) < 1e-9
        singular = reach & (np.abs(np.sin(Q[:, 4])) < 1e-9)
        mine = np.abs(_wrap(Q[:, 0] - q[0])) < 1e-9  # the drawn configuration's shoulder branches
        assert (singular & mine).any()
        # at mid-reach where the family allows: |cos q3| no larger than for the drawn member
        assert np.abs(np.cos(Q[singular & mine, 2])).min() <= abs(np.cos(q[2])) + 1e-9


def test_ur_float32_and_unreachable_poses_are_finite(rng):
    robot = UR["ur5e"].astype(jnp.float32)
    q = np.array([0.3, -1.2, 1.0, -0.5, 1.1, 0.2])
    T = np_fk(UR["ur5e"], q)
    sol = jax.jit(jv.ik)(robot, jnp.asarray(T, jnp.float32))
    Q = np.asarray(sol.q, np.float64)
    assert _angle_dist(Q, q).min() < 2e-5
    for b in np.nonzero(np.asarray(sol.reachable))[0]:
        assert _pose_err(UR["ur5e"], Q[b], T) < 2e-5
    far = T.copy()
    far[:3, 3] = [3.0, 0.0, 0.5]  # beyond the reach
    sol = jv.ik(UR["ur5e"], far)
    assert not np.asarray(sol.reachable).any() and np.isfinite(np.asarray(sol.q)).all()
    inside = T.copy()
    inside[:3, 3] = [0.0, 0.0, 0.4]  # the wrist inside the d4 cylinder about the base axis
    assert not np.asarray(jv.ik(UR["ur5e"], inside).reachable).any()


def test_ur_structure_checks():
    ik_mod.check_closed_form(UR["ur5e"])
    with pytest.raises(ValueError, match=r"robot\.d\[1\]: must be 0 for the three-parallel-axes closed form"):
        ik_mod.check_closed_form(jv.robots.ur5e(d=[0.1625, 0.01, 0, 0.1333, 0.0997, 0.0996]))
    with pytest.raises(ValueError, match=r"robot\.d\[1\]: must be 0.*numeric_ik=jaxvis\.NumericIK\.for_robot\(robot\)"):
        jv.ik(jv.robots.ur5e(d=[0.1625, 0.01, 0, 0.1333, 0.0997, 0.0996]), np.eye(4))
    with pytest.raises(ValueError, match="not a spherical-wrist structure"):
        ik_mod.check_spherical_wrist(UR["ur5e"])
    # a planner host edge accepts the UR arm now
    assert jv.ik_family(UR["ur5e"]) == "three_parallel"
