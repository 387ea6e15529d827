"""The workcell's distances against an independent collision library (``python-fcl``, optional:
skipped where it is not installed): capsule-capsule, capsule-box and capsule-sphere clearances on
random separated cases, and the arm's body capsules against posed boxes at random
configurations (``scene.margins.body_margins``), on separated pairs (where fcl reports a positive
distance). fcl's distances are GJK iterates, upper bounds that stop at its tolerance: on these
cases fcl is never below the exact value by more than rounding and above it by up to 3.5e-5 m
(ours agree with the dense float64 reference of ``test_geometry`` there), so the check is
one-sided: ``-1e-9 <= fcl - ours <= FCL_SLACK_M``, with the median within 1e-7 m."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxvis as jv
from jaxvis.scene import geometry
from jaxvis.scene import margins as cell

fcl = pytest.importorskip("fcl")

FCL_SLACK_M = 1e-4


def _agrees(ours, ref) -> float:
    assert -1e-9 <= ref - float(ours) <= FCL_SLACK_M, (float(ours), ref)
    return ref - float(ours)


def _rotation_to(v):
    """A rotation taking +z to the unit vector along ``v``."""
    z = v / np.linalg.norm(v)
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def _capsule(a, b, r):
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = float(np.linalg.norm(b - a))
    R = _rotation_to(b - a) if length > 1e-12 else np.eye(3)
    return fcl.CollisionObject(fcl.Capsule(float(r), length), fcl.Transform(R, 0.5 * (a + b)))


def _box(T, half):
    T = np.asarray(T, float)
    return fcl.CollisionObject(fcl.Box(*(2 * np.asarray(half, float))), fcl.Transform(T[:3, :3], T[:3, 3]))


def _distance(o1, o2) -> float:
    return float(fcl.distance(o1, o2, fcl.DistanceRequest(), fcl.DistanceResult()))


def _random_pose(rng, spread):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    T = np.eye(4)
    T[:3, :3] = q * np.sign(np.linalg.det(q))
    T[:3, 3] = rng.uniform(-spread, spread, 3)
    return T


def test_capsule_box_sphere_and_capsule_clearances_match_fcl():
    rng = np.random.default_rng(7)
    gaps = {"capsule": [], "box": [], "sphere": [], "box-box": []}
    cap_cap = jax.jit(geometry.capsule_capsule_margin)
    cap_box = jax.jit(geometry.capsule_box_margin)
    cap_sph = jax.jit(geometry.capsule_sphere_margin)
    box_box = jax.jit(geometry.box_box_margin)
    for _ in range(200):
        a0, a1, b0, b1 = rng.uniform(-0.5, 0.5, (4, 3))
        ra, rb = rng.uniform(0.01, 0.1, 2)
        ref = _distance(_capsule(a0, a1, ra), _capsule(b0, b1, rb))
        if ref > 1e-3:
            gaps["capsule"].append(_agrees(cap_cap(a0, a1, ra, b0, b1, rb), ref))
        T, half = _random_pose(rng, 0.3), rng.uniform(0.02, 0.2, 3)
        ref = _distance(_capsule(a0, a1, ra), _box(T, half))
        if ref > 1e-3:
            gaps["box"].append(_agrees(cap_box(a0, a1, ra, T, half), ref))
        ref = _distance(_capsule(a0, a1, ra), fcl.CollisionObject(fcl.Sphere(float(rb)), fcl.Transform(np.eye(3), b0)))
        if ref > 1e-3:
            gaps["sphere"].append(_agrees(cap_sph(a0, a1, ra, b0, rb), ref))
        Tb, half_b = _random_pose(rng, 0.4), rng.uniform(0.02, 0.2, 3)
        ref = _distance(_box(T, half), _box(Tb, half_b))
        if ref > 1e-3:
            gaps["box-box"].append(_agrees(box_box(T, half, Tb, half_b), ref))
    for kind, g in gaps.items():
        assert len(g) >= 50 and np.median(g) < 1e-7, (kind, len(g), np.median(g))  # enough cases, close


@pytest.mark.slow
def test_the_arms_body_clearance_matches_fcl():
    """At random configurations, each body capsule's clearance and the camera box's
    (``body_margins``; no table, no target box) is its least fcl distance to the scene's boxes
    and to the parts of the arm it is checked against (self-collision)."""
    rng = np.random.default_rng(3)
    robot = jv.robots.crs_a465()
    boxes = [(_random_pose(rng, 0.6), rng.uniform(0.05, 0.3, 3)) for _ in range(3)]
    scene = jv.Scene.create(boxes=boxes, target_is_obstacle=False)
    T_ee_cam = np.eye(4)
    T_ee_cam[:3, 3] = (0.0, 0.05, 0.05)
    pts = np.asarray(jv.target.paper_cube(), float)
    T_obj = np.eye(4)
    T_obj[:3, 3] = (0.6, 0.0, 0.1)
    view = cell.prepare(robot, T_ee_cam, T_obj, pts, scene)
    at = jax.jit(jax.vmap(lambda q: cell.body_margins(robot, view, q)))
    qs = rng.uniform(np.asarray(robot.qlim)[:, 0], np.asarray(robot.qlim)[:, 1], (6, robot.n))
    bm = jax.tree_util.tree_map(np.asarray, at(qs))
    T_base = np.asarray(robot.T_base, float)
    gaps = []
    w, h, length = np.asarray(scene.camera_size_m, float)
    # The self-collision pairs each element is checked against (scene.margins.self_index, those
    # the view keeps): the body elements are arm_segments' in order, then the camera box.
    segs, _ = cell._fk(robot, view, jnp.zeros(robot.n))
    pairs, near = cell.self_index(robot, segs)
    K = len(segs)
    kept = np.asarray(view.self_pairs)
    partners = [[] for _ in range(K + 1)]
    for p, (i, j) in enumerate(pairs):
        if kept[p]:
            partners[i].append(j)
            partners[j].append(i)
    for m, k in enumerate(near):
        if kept[len(pairs) + m]:
            partners[k].append(K)
            partners[K].append(k)
    assert sum(map(len, partners)) > 100
    for f in range(qs.shape[0]):
        bodies = []
        for c in range(bm.a.shape[1]):
            if c < bm.a.shape[1] - 1:
                a = T_base[:3, :3] @ bm.a[f, c] + T_base[:3, 3]
                b = T_base[:3, :3] @ bm.b[f, c] + T_base[:3, 3]
                bodies.append(_capsule(a, b, bm.radius_m[f, c]))
            else:  # the camera body: the box behind the lens
                T_cam = np.asarray(jv.fk(robot, qs[f]), float) @ T_ee_cam
                T_cam[:3, 3] -= 0.5 * length * T_cam[:3, 2]
                bodies.append(_box(T_cam, (w / 2, h / 2, length / 2)))
        for c, body in enumerate(bodies):
            ref = min([_distance(body, _box(T, hh / 2)) for T, hh in boxes]
                      + [_distance(body, bodies[o]) for o in partners[c]])
            if ref > 1e-3:
                gaps.append(_agrees(bm.clearance_m[f, c], ref))
            elif ref <= 0.0:
                assert float(bm.clearance_m[f, c]) <= 1e-6
    assert len(gaps) >= 30 and np.median(gaps) < 1e-7
