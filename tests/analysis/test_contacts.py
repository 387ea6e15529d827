"""Which elements come nearest the workcell along a path (``analysis.workcell.sample_contacts``
and ``nearest_contacts``, what ``jaxvis plan`` prints as the binding constraint): the pair or
element they name and its margin against the float64 reference, at the planner's own samples."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import DIRECT_CASE, np_body_segments, np_self_margins, np_workcell_margins, overhead_task

import jaxvis as jv
from jaxvis.analysis.workcell import nearest_contacts, sample_contacts
from jaxvis.planning.direct import dense_samples, evaluate_path
from jaxvis.scene import margins as cell

pytestmark = pytest.mark.slow  # compiles the per-element workcell program over a path

T_EE_CAM = np.eye(4)
T_EE_CAM[2, 3] = 0.05
T_BASE_OBJ = np.eye(4)
T_BASE_OBJ[:3, 3] = [0.4, 0.3, 0.2]
POINTS = np.zeros((1, 3))
# A UR5e folding its elbow through 180 deg: its wrist and camera pass its base and shoulder.
Q0 = np.deg2rad([0.0, -90.0, 150.0, 0.0, 90.0, 0.0])
Q1 = np.deg2rad([0.0, -90.0, 210.0, 0.0, 90.0, 0.0])
CFG = jv.PlanConfig(samples=16, max_frames=0)


def _contacts(robot, view):
    qs, ok = dense_samples(robot, "linear", jnp.asarray(Q0), jnp.asarray(Q1), CFG)
    occ, clr, own = jax.jit(lambda v, q, e: sample_contacts(robot, v, q, e))(view, qs, ok)
    near = nearest_contacts(robot, view, occ[None], clr[None], own[None], qs=np.asarray(qs)[None])
    return np.asarray(qs), near, (occ, clr, own)


def test_a_folded_elbow_names_the_self_collision_pair_that_binds():
    robot = jv.robots.ur5e()
    scene = jv.Scene.create(target_is_obstacle=False)
    view = cell.prepare(robot, T_EE_CAM, T_BASE_OBJ, POINTS, scene)
    qs, near, (occ, clr, own) = _contacts(robot, view)
    # The samples are the planner's: their least clearance is the path's min_clearance_m.
    _, cam, _ = overhead_task(*DIRECT_CASE)
    rep = jax.jit(lambda v: evaluate_path(robot, cam, v, "linear", jnp.asarray(Q0), jnp.asarray(Q1), CFG))(view)
    least = min(float(np.min(clr)), float(np.min(own)))
    assert least == pytest.approx(float(rep.min_clearance_m), abs=1e-6)
    # The reference: every checked pair at every sample, in self_pair_bodies' order.
    checked = np.asarray(view.self_pairs)
    ref = np.stack([np_self_margins(robot, T_EE_CAM, scene, q) for q in qs])
    ref[:, ~checked] = np.inf
    i, p = np.unravel_index(np.argmin(ref), ref.shape)
    c = near["clearance"]
    assert c["kind"] == "self-collision" and c["margin_m"] < -0.05
    assert c["margin_m"] == pytest.approx(ref[i, p], abs=1e-6)
    # The pair it names attains the reference's least (capsules meeting at a joint can tie).
    assert c["sample"] == i and c["segment"] == 0 and ref[i, c["pair"]] == pytest.approx(ref[i, p], abs=1e-6)
    p = c["pair"]
    k, l = cell.self_pair_bodies(robot, view)[p]
    assert c["bodies"] == [f"link {k}", "the camera" if l == "camera" else f"link {l}"]
    assert c["what"].endswith("(self-collision)")
    # The pair's first capsule lists the second part among what it is checked against, with that margin.
    pairs, near_camera = cell.self_index(robot, cell._fk(robot, view, jnp.zeros(robot.n))[0])
    e = pairs[p][0] if p < len(pairs) else near_camera[p - len(pairs)]
    partners = cell.element_partners(robot, view, qs[i], e)
    assert (c["bodies"][1], pytest.approx(c["margin_m"], abs=1e-6)) in partners
    # A study's failure cause reads it as a self-collision, not a collision with the cell.
    m = jax.jit(lambda v, q: cell.margins_at(robot, cam, v, q, 0.0, indices=True))(view, jnp.asarray(qs[i]))
    assert bool(m.self_collision) and float(m.clearance_m) == pytest.approx(ref[i, p], abs=1e-6)
    one = jnp.ones((), m.clearance_m.dtype)
    assert int(cell.cause(m._replace(image_px=one, occlusion_m=one))) == cell.Cause.SELF_COLLISION
    # Along the path, with the image and the sight lines out of the way (a point 2 m ahead of the
    # middle sample's camera, a border far outside the image, self-occlusion off), the first
    # violation is the reference's first self-collision.
    T_cam = np.asarray(jv.fk(robot, jnp.asarray(qs[len(qs) // 2]))) @ T_EE_CAM
    ahead = (T_cam @ [0.0, 0.0, 2.0, 1.0])[:3] - T_BASE_OBJ[:3, 3]
    apart = cell.prepare(robot, T_EE_CAM, T_BASE_OBJ, ahead[None],
                         jv.Scene.create(target_is_obstacle=False, self_occlusion=False))
    qj = jnp.asarray(qs)
    pm = jax.jit(lambda v: cell.path_margins(robot, cam, v, lambda k: qj[k], CFG.samples, -1e7))(apart)
    assert int(pm.cause) == cell.Cause.SELF_COLLISION and int(pm.vertex) == -1
    assert int(pm.first_violation) == int(np.argmax(ref.min(axis=1) < 0))
    # Nothing else is near: no obstacle, and the table far below the base.
    assert float(np.min(clr)) > 0.1
    assert near["occlusion"]["point"] == 0 and near["occlusion"]["what"] == "the sight line to target point 0"


def test_an_obstacle_on_the_forearm_names_the_forearm():
    """A 1 cm sphere at the middle of the forearm's capsule at the start, self-collision off:
    the nearest contact is the forearm (link 3) against the obstacles, at the first sample,
    with the reference's clearance there."""
    robot = jv.robots.ur5e()
    ends, body, _ = np_body_segments(robot, Q0, T_EE_CAM)
    fore = [k for k in range(len(body)) if body[k] == 3]
    a, b = max((ends[k] for k in fore), key=lambda e: np.linalg.norm(e[1] - e[0]))
    scene = jv.Scene.create(spheres=[((a + b) / 2, 0.01)], target_is_obstacle=False, self_collision=False)
    view = cell.prepare(robot, T_EE_CAM, T_BASE_OBJ, POINTS, scene)
    qs, near, (_, clr, own) = _contacts(robot, view)
    assert own.shape == (CFG.samples, 0)
    c = near["clearance"]
    assert c["kind"] == "collision" and c["bodies"] == ["link 3"] and c["sample"] == 0
    assert c["what"] == "link 3 against sphere 0" and c["partner"] == "sphere 0"
    ref = np_workcell_margins(robot, T_EE_CAM, T_BASE_OBJ, POINTS, scene, qs[0])[1]
    assert c["margin_m"] == pytest.approx(ref, abs=1e-6)
    # Against each thing, least first: the sphere (the forearm's radius and 1 cm into it), then the
    # table, which Scene.create() leaves out (infinitely far below).
    assert cell.element_bodies(robot, view)[c["element"]] == 3
    partners = cell.element_partners(robot, view, qs[0], c["element"])
    assert [n for n, _ in partners] == ["sphere 0", "the table"]
    _, cam, _ = overhead_task(*DIRECT_CASE)
    m = jax.jit(lambda v, q: cell.margins_at(robot, cam, v, q, 0.0, indices=True))(view, jnp.asarray(qs[0]))
    one = jnp.ones((), m.clearance_m.dtype)
    assert not bool(m.self_collision) and int(cell.cause(m._replace(image_px=one, occlusion_m=one))) == cell.Cause.COLLISION
    assert partners[0][1] == pytest.approx(ref, abs=1e-6) and partners[1][1] == np.inf
