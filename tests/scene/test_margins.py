"""The workcell in the planner: occlusion and clearance margins against the float64 NumPy
reference (``helpers.np_workcell_margins``: the world frame, ``np_dh_frames``' FK, sampled and
ternary-refined distances), constructed cases (a box that hides one vertex halfway through the
direct move, a forearm through the table, the upper arm in front of the camera), the new
statuses, gradients, and every stage's accepted path re-checked densely against the reference.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import DIRECT_CASE, P_OBJ, WAYPOINT_CASE, np_workcell_margins, overhead_task, random_q

import jaxvis as jv
from jaxvis.batch.plan import plan_batch
from jaxvis.batch.pool import BLOCK
from jaxvis.planning.direct import evaluate_path, segment
from jaxvis.scene import margins as cell

BORDER = 10.0


def _pose(t, yaw=0.0):
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = t
    return T


def _margins_fn(robot, cam):
    return jax.jit(lambda view, q: cell.margins_at(robot, cam, view, q, BORDER, indices=True))


def _world(sc, robot):
    T = np.asarray(sc.T_base_obj(robot))
    return np.asarray(sc.points_obj) @ T[:3, :3].T + T[:3, 3]


@pytest.mark.parametrize("arm", ["crs_a465", "puma560", "panda", "chain", "ur5e"])
@pytest.mark.slow
def test_margins_match_the_numpy_reference(arm):
    rng = np.random.default_rng(7)
    _, cam, sc = overhead_task(*DIRECT_CASE)
    if arm == "chain":  # the A465 as a general chain (URDF-like joints)
        from helpers import dh_to_urdf
        robot = jv.Robot.from_urdf(dh_to_urdf(jv.robots.crs_a465()))
    else:
        robot = getattr(jv.robots, arm)()
    # The arm placed off the origin and turned, so the link-0 frame is not the world's.
    robot = dataclasses.replace(robot, T_base=jnp.asarray(_pose([0.05, -0.03, 0.02], 0.3)))
    T_base_obj = np.asarray(sc.T_base_obj(jv.robots.crs_a465()))
    scene = jv.Scene.create(
        boxes=[(_pose(P_OBJ + [0.1, 0.15, 0.3], 0.4), (0.12, 0.05, 0.2)), (_pose([0.2, -0.3, 0.5]), (0.3, 0.1, 0.1))],
        spheres=[([0.3, 0.2, 0.6], 0.08)], capsules=[([0.0, 0.4, 0.2], [0.4, 0.4, 0.9], 0.05)], table_z=-0.12,
        # the UR5e with its own radii (the catalogue's, Scene's default)
        link_radius_m=None if arm == "ur5e" else np.linspace(0.06, 0.035, robot.n), clearance_m=0.01)
    view = cell.prepare(robot, sc.T_ee_cam, T_base_obj, sc.points_obj, scene)
    f = _margins_fn(robot, cam)
    got, ref = [], []
    for _ in range(10):
        q = random_q(rng, robot)
        m = f(view, jnp.asarray(q))
        got.append([float(m.occlusion_m), float(m.clearance_m)])
        ref.append(np_workcell_margins(robot, sc.T_ee_cam, T_base_obj, sc.points_obj, scene, q))
    got, ref = np.asarray(got), np.asarray(ref)
    np.testing.assert_allclose(got, ref, atol=1e-9)
    assert (got < 0).any() and (got > 0).any()  # the cases reach both signs


@pytest.mark.slow
def test_the_camera_body_is_the_box_behind_the_lens():
    """The camera straight down over the target (``overhead_task``'s start): its box's lowest
    face is the lens's plane, so 2 cm above a table top, or above a box's top face, its
    clearance is 2 cm exactly (the capsule around the box, 4.2 cm in radius, would collide)."""
    robot, _, sc = overhead_task(*DIRECT_CASE)
    T_base_obj = np.asarray(sc.T_base_obj(robot))
    q = jnp.asarray(sc.q_initial)
    T_cam = np.asarray(jv.fk(robot, q)) @ np.asarray(sc.T_ee_cam)
    np.testing.assert_allclose(T_cam[:3, 2], [0.0, 0.0, -1.0], atol=1e-9)  # looking straight down
    lens_z = T_cam[2, 3]
    top = _pose([T_cam[0, 3] + 0.01, T_cam[1, 3] - 0.02, lens_z - 0.02 - 0.05])  # a 10 cm box below the lens
    for scene in (jv.Scene.create(table_z=lens_z - 0.02, target_is_obstacle=False),
                  jv.Scene.create(boxes=[(top, (0.3, 0.3, 0.1))], target_is_obstacle=False)):
        view = cell.prepare(robot, sc.T_ee_cam, T_base_obj, sc.points_obj, scene)
        bm = jax.jit(lambda v, q: cell.body_margins(robot, v, q))(view, q)
        np.testing.assert_allclose(float(bm.clearance_m[-1]), 0.02, atol=1e-9)
        assert 0.02 - float(bm.radius_m[-1]) < 0


@pytest.mark.slow
def test_a_scene_without_radii_takes_the_arms_own():
    """``Scene.create()`` leaves the radii to the robot (the catalogue's, per link); a scene's
    own value wins; a robot without any gets ``LINK_RADIUS_M``."""
    _, _, sc = overhead_task(*DIRECT_CASE)
    T_base_obj = np.asarray(sc.T_base_obj(jv.robots.crs_a465()))
    q = jnp.zeros(6)
    ur = jv.robots.ur5e()
    bare = dataclasses.replace(ur, link_radius_m=None)
    for robot, scene, want in ((ur, jv.Scene.create(), np.asarray(ur.link_radius_m)),
                               (ur, jv.Scene.create(link_radius_m=0.03), np.full(6, 0.03)),
                               (bare, jv.Scene.create(), np.full(6, jv.scene.body.LINK_RADIUS_M))):
        view = cell.prepare(robot, sc.T_ee_cam, T_base_obj, sc.points_obj, scene)
        bm = cell.body_margins(robot, view, q)
        # the standard table's two legs per link, then the flange leg and the mount (body 6)
        bodies = [k for k in range(1, 7) for _ in range(2)] + [6, 6]
        np.testing.assert_array_equal(np.asarray(bm.radius_m[:-1]), want[np.asarray(bodies) - 1])


@pytest.mark.slow
def test_self_occlusion_by_the_upper_arm():
    """The camera turned back at the upper arm, a target point behind it: the sight line crosses
    the link's axis, so the occlusion margin is minus its radius; without self-occlusion the line
    is clear (no obstacles)."""
    robot = jv.robots.crs_a465()
    cam = jv.cameras.xc_hr70()
    q = np.deg2rad([0.0, 20.0, 100.0, 0.0, 60.0, 0.0])
    F = np.asarray(jv.kinematics.robot.fk_frames(robot, jnp.asarray(q)))
    shoulder, elbow = F[1][:3, 3] + 0.0 * F[1][:3, 2], F[2][:3, 3]  # the upper arm: a2 along x1
    mid = 0.5 * (shoulder + elbow)
    T_cam = np.asarray(jv.fk(robot, jnp.asarray(q))) @ np.eye(4)
    c = T_cam[:3, 3]
    behind = c + 2.0 * (mid - c)  # the sight line passes through the upper arm's axis
    T_base_obj = _pose(behind)
    points = np.zeros((1, 3))
    f = _margins_fn(robot, cam)
    for self_occ, expect in ((True, -0.05), (False, None)):
        scene = jv.Scene.create(link_radius_m=0.05, self_occlusion=self_occ, target_is_obstacle=False)
        view = cell.prepare(robot, np.eye(4), T_base_obj, points, scene)
        m = f(view, jnp.asarray(q))
        if expect is None:
            assert float(m.occlusion_m) > 0.1
        else:
            np.testing.assert_allclose(float(m.occlusion_m), expect, atol=1e-9)
            ref = np_workcell_margins(robot, np.eye(4), T_base_obj, points, scene, q)
            np.testing.assert_allclose(float(m.occlusion_m), ref[0], atol=1e-9)


@pytest.mark.slow
def test_a_folded_elbow_collides_with_the_arm_itself():
    """A UR5e folding its elbow through 180 deg brings the wrist and the camera into its base
    and shoulder: the clearance (no obstacles, no table) goes negative on the way and matches
    the reference at every sample; without ``self_collision`` nothing is near. The middle of the
    limits is clear, and the only pairs left out are those the capsule model fuses at the wrist
    (the wrist-1 link against the last, whose joint offset d5 is under two radii, and the camera
    body against the wrist-2 link it sits on)."""
    robot = jv.robots.ur5e()
    _, cam, _ = overhead_task(*DIRECT_CASE)
    T_ee_cam = _pose([0.0, 0.0, 0.05])
    T_base_obj, points = _pose([0.4, 0.3, 0.2]), np.zeros((1, 3))
    scene = jv.Scene.create(target_is_obstacle=False)
    view = cell.prepare(robot, T_ee_cam, T_base_obj, points, scene)
    segs, _ = cell._fk(robot, view, jnp.zeros(robot.n))
    pairs, near = cell.self_index(robot, segs)
    assert all(segs[j].body - segs[i].body >= 2 for i, j in pairs)  # adjacent links never
    labels = cell.self_pair_bodies(robot, view)
    assert labels == [(segs[i].body, segs[j].body) for i, j in pairs] + [(segs[k].body, "camera") for k in near]
    assert {labels[k] for k in np.nonzero(~np.asarray(view.self_pairs))[0]} == {(4, 6), (5, "camera")}
    q_mid = np.asarray(robot.qlim).mean(axis=1)
    np.testing.assert_array_equal(np.asarray(cell.self_margins_at(robot, view, q_mid)) > 0, np.asarray(view.self_pairs))
    f = _margins_fn(robot, cam)
    assert float(f(view, jnp.asarray(q_mid)).clearance_m) > 0
    elbow = np.deg2rad(np.linspace(150.0, 210.0, 13))
    qs = np.stack([np.deg2rad([0.0, -90.0, 0.0, 0.0, 90.0, 0.0]) + [0, 0, e, 0, 0, 0] for e in elbow])
    got = np.asarray([float(f(view, jnp.asarray(q)).clearance_m) for q in qs])
    ref = np.asarray([np_workcell_margins(robot, T_ee_cam, T_base_obj, points, scene, q)[1] for q in qs])
    np.testing.assert_allclose(got, ref, atol=1e-6)
    assert got[0] > 0 and got[-1] > 0 and got.min() < -0.05
    # The binding elements: the wrist or the camera against the base column or the shoulder.
    bm = jax.jit(lambda v, q: cell.body_margins(robot, v, q))(view, jnp.asarray(qs[6]))
    hit = np.nonzero(np.asarray(bm.clearance_m) < 0)[0]
    assert {segs[k].body if k < len(segs) else "camera" for k in hit} & {1, 2}
    assert {segs[k].body if k < len(segs) else "camera" for k in hit} & {4, 5, 6, "camera"}
    free = cell.prepare(robot, T_ee_cam, T_base_obj, points, jv.Scene.create(target_is_obstacle=False, self_collision=False))
    assert free.self_pairs is None
    assert min(float(f(free, jnp.asarray(q)).clearance_m) for q in qs) > 100.0


def test_a_forearm_through_the_table_is_rejected():
    """A joint-linear move whose forearm swings below the table top between two clear ends:
    the path fails, with the least clearance the reference finds at the same samples (the
    target is out of view here too: the image is the first cause, so the clearance is checked)."""
    robot = jv.robots.crs_a465()
    _, cam, sc = overhead_task(*DIRECT_CASE)
    cfg = jv.PlanConfig(samples=64)
    # The upper arm level, the forearm swinging through straight down and the wrist with it.
    q0 = np.deg2rad([0.0, 89.0, 70.0, 0.0, -60.0, 0.0])
    q1 = np.deg2rad([0.0, 89.0, 110.0, 0.0, 60.0, 0.0])
    s = np.linspace(0, 1, 64)
    lows = []
    T_base_obj = np.asarray(sc.T_base_obj(robot))
    probe = jv.Scene.create(table_z=-10.0, self_occlusion=False, target_is_obstacle=False, self_collision=False)
    for si in s:
        qs = q0 + si * (q1 - q0)
        lows.append(np_workcell_margins(robot, sc.T_ee_cam, T_base_obj, sc.points_obj, probe, qs)[1] - 10.0)
    lows = np.asarray(lows)  # the body's lowest point above z = 0 (m), radius included
    assert lows.min() < min(lows[0], lows[-1]) - 0.03  # the body dips between the ends
    table = 0.5 * (lows.min() + min(lows[0], lows[-1]))
    scene = jv.Scene.create(table_z=table, self_occlusion=False, target_is_obstacle=False, self_collision=False)
    view = cell.prepare(robot, sc.T_ee_cam, T_base_obj, sc.points_obj, scene)
    path = jax.jit(lambda v, a, b: evaluate_path(robot, cam, v, "linear", a, b, cfg))
    r = path(view, jnp.asarray(q0), jnp.asarray(q1))
    assert not bool(r.passes)
    seg = segment(robot, "linear", jnp.asarray(q0), jnp.asarray(q1), cfg)
    qs = jax.vmap(lambda si: seg.at(jnp.asarray(q0), jnp.asarray(q1), si))(jv.motion.profiles.dense_s(64, jnp.float64))
    ref = min(np_workcell_margins(robot, sc.T_ee_cam, T_base_obj, sc.points_obj, scene, q)[1] for q in np.asarray(qs))
    np.testing.assert_allclose(float(r.min_clearance_m), ref, atol=1e-9)
    assert ref < 0
    ends = [np_workcell_margins(robot, sc.T_ee_cam, T_base_obj, sc.points_obj, scene, q)[1] for q in (q0, q1)]
    assert min(ends) > 0  # clear at both ends, in collision between them
    # The same move with the table lowered below the dip passes.
    clear = cell.prepare(robot, sc.T_ee_cam, T_base_obj, sc.points_obj,
                         dataclasses.replace(scene, table_z=jnp.asarray(lows.min() - 0.05)))
    r = path(clear, jnp.asarray(q0), jnp.asarray(q1))
    assert float(r.min_clearance_m) > 0


@pytest.mark.slow
def test_margins_have_finite_gradients():
    robot, cam, sc = overhead_task(*DIRECT_CASE)
    scene = jv.Scene.create(boxes=[(_pose(P_OBJ + [0.0, 0.0, 0.25]), (0.05, 0.05, 0.02))],
                            spheres=[(P_OBJ + [0.1, 0.1, 0.2], 0.03)], table_z=-0.1)
    T_base_obj = sc.T_base_obj(robot)

    def f(q, sc_):
        view = cell.prepare(robot, sc.T_ee_cam, T_base_obj, sc.points_obj, sc_)
        return cell.binding(cell.margins_at(robot, cam, view, q, BORDER))

    gq, gs = jax.jit(jax.grad(f, argnums=(0, 1)))(jnp.asarray(sc.q_initial), scene)
    assert np.all(np.isfinite(gq)) and np.any(gq != 0)
    for leaf in jax.tree_util.tree_leaves(gs):
        assert np.all(np.isfinite(leaf))
    # Central differences of the clearance along q agree with the gradient (a sphere: a smooth
    # distance with one closest capsule, away from the kinks of a box's faces and edges).
    ball = jv.Scene.create(spheres=[(P_OBJ + [0.1, 0.1, 0.2], 0.03)], target_is_obstacle=False)

    def clear(q):
        view = cell.prepare(robot, sc.T_ee_cam, T_base_obj, sc.points_obj, ball)
        return cell.margins_at(robot, cam, view, q, BORDER).clearance_m

    q = jnp.asarray(sc.q_initial)
    g = jax.grad(clear)(q)
    e = 1e-6
    fd = np.array([(clear(q.at[i].add(e)) - clear(q.at[i].add(-e))) / (2 * e) for i in range(robot.n)])
    np.testing.assert_allclose(np.asarray(g), fd, atol=1e-5)


# --------------------------------------------------------------------------- the planner
# (End to end: the planner with a scene compiles for minutes, so the full suite's.)


@pytest.fixture(scope="module")
def planner():
    robot, cam, _ = overhead_task(*DIRECT_CASE)
    # The planner tests' sampling (tests/planning/test_planner.py): no frame check, 64 dense samples.
    # The default's frame check is a second copy of the scene's kernel in every stage, and it made
    # this planner's float64 compile the suite's longest (18 min on 2 cores beside another worker).
    cfg = jv.PlanConfig(samples=64, max_frames=0)

    def plan(sc):
        # ``plan_batch`` (a batch of one): it compiles the stages a task reaches, where
        # ``jit(plan)`` is every stage, the completion's included, in one program.
        scs = jax.tree_util.tree_map(lambda x: jnp.asarray(x)[None], sc)
        return jax.tree_util.tree_map(lambda x: x[0], plan_batch(robot, cam, scs, cfg, chunk=BLOCK))

    return robot, cam, cfg, plan


def _hiding_box(robot, cfg, sc, plain, size=0.03, frac=0.6):
    """A cube on vertex 0's sight line halfway through the direct move."""
    q0, q1 = jnp.asarray(sc.q_initial), jnp.asarray(plain.q_goal)
    qm = segment(robot, cfg.schemes[0], q0, q1, cfg).at(q0, q1, jnp.asarray(0.5))
    c = (np.asarray(jv.fk(robot, qm)) @ np.asarray(sc.T_ee_cam))[:3, 3]
    pts = _world(sc, robot)
    return jv.Scene.create(boxes=[(_pose(c + frac * (pts[0] - c)), (size,) * 3)], table_z=float(pts[:, 2].min()))


def _recheck(robot, sc, plan, cfg, per_segment=48):
    """The plan's executed path at ``per_segment`` samples per segment through the reference:
    the least occlusion and clearance margins (m)."""
    wp = np.asarray(plan.waypoints)[: int(plan.n_waypoints) + 2]
    scheme = cfg.schemes[int(plan.scheme)] if int(plan.status) == jv.Status.DIRECT else cfg.waypoint_scheme
    T_base_obj = np.asarray(sc.T_base_obj(robot))
    worst = [np.inf, np.inf]
    for a, b in zip(wp[:-1], wp[1:]):
        seg = segment(robot, scheme, jnp.asarray(a), jnp.asarray(b), cfg)
        for si in np.linspace(0, 1, per_segment):
            q = np.asarray(seg.at(jnp.asarray(a), jnp.asarray(b), jnp.asarray(si)))
            occ, clr = np_workcell_margins(robot, sc.T_ee_cam, T_base_obj, sc.points_obj, sc.scene, q, samples=401)
            worst = [min(worst[0], occ), min(worst[1], clr)]
    return worst


@pytest.mark.slow
def test_a_box_that_hides_a_vertex_halfway_is_gone_around(planner):
    robot, cam, cfg, plan = planner
    _, _, sc = overhead_task(*DIRECT_CASE)
    plain = plan(sc)
    assert int(plain.status) == jv.Status.DIRECT
    scene = _hiding_box(robot, cfg, sc, plain)
    sc_box = dataclasses.replace(sc, scene=scene)
    # The box leaves both ends in sight and blocks vertex 0 in the middle of the direct move.
    view = cell.scenario_view(robot, sc_box)
    f = _margins_fn(robot, cam)
    assert float(f(view, jnp.asarray(sc.q_initial)).occlusion_m) > 0
    assert float(f(view, plain.q_goal).occlusion_m) > 0
    d = jax.jit(lambda s: jv.planning.evaluate_direct(robot, cam, s, cfg))(sc_box)
    assert not bool(d.visible[0, int(plain.branch)])
    assert int(d.paths.first_violation_cause[0, int(plain.branch)]) == cell.Cause.OCCLUSION
    assert int(d.paths.first_violation_vertex[0, int(plain.branch)]) == 0
    p = plan(sc_box)
    assert int(p.status) == jv.Status.WAYPOINTS, jv.Status(int(p.status)).name
    assert int(p.method) in (jv.Method.WAYPOINTS, jv.Method.BRANCH_WAYPOINTS, jv.Method.ROADMAP)
    occ, clr = _recheck(robot, sc_box, p, cfg)
    assert occ > 0 and clr > 0


@pytest.mark.slow
@pytest.mark.parametrize("case", ["direct", "waypoints"])
def test_accepted_paths_of_each_stage_pass_the_reference(planner, case):
    """A scene that does not get in the way: the plan is the one without it, and its path
    passes the reference's dense check."""
    robot, cam, cfg, plan = planner
    _, _, sc = overhead_task(*(DIRECT_CASE if case == "direct" else WAYPOINT_CASE))
    plain = plan(sc)
    far = jv.Scene.create(boxes=[(_pose([-0.6, 0.6, 0.2]), (0.1, 0.1, 0.4))], table_z=float(_world(sc, robot)[:, 2].min()))
    p = plan(dataclasses.replace(sc, scene=far))
    assert int(p.status) == int(plain.status) and int(p.method) == int(plain.method)
    np.testing.assert_array_equal(np.asarray(p.waypoints), np.asarray(plain.waypoints))
    occ, clr = _recheck(robot, dataclasses.replace(sc, scene=far), p, cfg)
    assert occ > 0 and clr > 0
    # No table (table_z = -inf): a valid scene, not an INVALID input.
    bare = jv.Scene.create(boxes=[(_pose([-0.6, 0.6, 0.2]), (0.1, 0.1, 0.4))])
    assert int(plan(dataclasses.replace(sc, scene=bare)).status) == int(plain.status)


@pytest.mark.slow
def test_ends_blocked_or_colliding_get_their_statuses(planner):
    robot, cam, cfg, plan = planner
    _, _, sc = overhead_task(*DIRECT_CASE)
    pts = _world(sc, robot)
    c0 = (np.asarray(jv.fk(robot, jnp.asarray(sc.q_initial))) @ np.asarray(sc.T_ee_cam))[:3, 3]
    # A cube on a sight line at the start, and a table above the start camera.
    occluded = jv.Scene.create(boxes=[(_pose(c0 + 0.5 * (pts[3] - c0)), (0.03,) * 3)], table_z=float(pts[:, 2].min()))
    colliding = jv.Scene.create(boxes=[(_pose([-0.6, 0.6, 0.2]), (0.1, 0.1, 0.4))], table_z=float(c0[2]))
    assert int(plan(dataclasses.replace(sc, scene=occluded)).status) == jv.Status.OCCLUDED_AT_ENDS
    assert int(plan(dataclasses.replace(sc, scene=colliding)).status) == jv.Status.COLLISION_AT_ENDS


def test_bad_scenes_are_refused_at_the_host_edge():
    robot, cam, sc = overhead_task(*DIRECT_CASE)
    with pytest.raises(ValueError, match="link_radius_m"):
        jv.planning.problem.validate(robot, cam, dataclasses.replace(
            sc, scene=jv.Scene.create(link_radius_m=[0.05, 0.05])), jv.PlanConfig())
    with pytest.raises(ValueError, match="scenario.scene"):
        jv.planning.problem.validate(robot, cam, dataclasses.replace(sc, scene="table"), jv.PlanConfig())
    with pytest.raises(ValueError, match="clearance_m"):
        jv.Scene.create(clearance_m=-1.0)
    with pytest.raises(ValueError, match="camera_size_m"):
        jv.Scene.create(camera_size_m=(0.1, 0.1))
    with pytest.raises(ValueError, match="self_occlusion"):
        jv.Scene.create(self_occlusion=1)
    with pytest.raises(ValueError, match="self_collision"):
        jv.Scene.create(self_collision="on")
