"""Certified visibility: a proof that no vertex leaves the image *between* the samples.

Sampling a path can miss an exit between two samples. For a joint-space segment whose joints
move monotonically between consecutive samples (every joint scheme here: linear, quintic,
lspb, hermite, sequential; not cartesian) this module bounds how far any vertex's image can
move inside each sample interval, and certifies the interval when every vertex's margin at
an end of it exceeds that bound. Intervals that fail are split (up to a static budget) and
checked again. The bound, for an interval with joint increments ``delta_i`` and a vertex at
``p = (x, y, z)`` in the camera frame at one end:

* camera rotation angle ``theta <= sum_i delta_i`` (``|omega| <= sum_i |qdot_i|``);
* camera-centre displacement ``dc <= sum_i delta_i (r_i + sum_{j>i} delta_j L_j)``, with
  ``r_i`` the camera's distance from joint ``i``'s axis at that end (only joints after ``i``
  change it) and ``L_j`` the length of the chain from joint ``j`` to the camera (``lever_bounds``);
* the vertex moves in the camera frame by ``E <= dc + theta |p|``, so ``z >= z - E`` and
  ``|du| <= fx E (1 + |x/z|) / (z - E)`` (``fy`` and ``y`` for ``dv``);
* the margin over the interval is at least ``m - max(du, dv)``; the bound from each end holds
  over the whole interval, so the larger of the two is used.

With lens distortion the margin is measured on the distorted image. Points of the ball
``|p' - p| <= E`` project to normalized points within ``(dx, dy) = (du / fx, dv / fy)`` of
``p``'s. A distorted margin is ``>= 0`` only inside the camera's valid radius
(``vision.camera``: its term ``fx (valid_radius - r)``), and there it is Lipschitz in the
normalized point with ``max(fx, fy) G``, where ``G >= 1`` bounds the distortion's Jacobian norm
on the disk the vertex can reach (``Camera.distortion_gain``, scanned on the host with 2 % to
spare). So until the margin first reaches 0 the vertex stays in that (convex) disk and its
margin falls by at most ``max(fx, fy) G hypot(dx, dy)``; an end margin above that certifies
the interval. (A negative ``lower_bound_px`` is then no longer a bound: past the valid radius
the folded pixels can be anywhere.)

With a scene (``Scenario.scene``) the workcell's margins are certified the same way. No point
of the arm's body (its link capsules' axes, the camera's box) is farther than ``L_j`` plus
``c = |(w/2, h/2, length)|`` (the box's farthest corner from the optical centre) from joint
``j``'s axis, so over an interval it moves at most ``D = sum_j delta_j (L_j + c)`` (an arc is
longer than its chord). Distances between sets change by at most the largest displacement of
their points, and the obstacles, the
table and the target stand still, so the clearance over the interval is at least its value at
an end minus ``D`` (``2 D`` with ``Scene.self_collision``, where both sets of a pair move); a sight line's start (the camera centre, ``SIGHT_TRIM_M`` along the line)
moves at most ``2 D``, its end not at all, so the occlusion margin falls by at most ``3 D``
(``2 D`` for the line, ``D`` for a link that may block it). The certified bound is then the
binding margin's (``scene.margins``: the pixel bound, and the scene bounds at 1 px per mm).

Every step is an inequality (triangle inequality, ``|R - I| <= angle``), so a certificate is a
proof for the exact path, up to floating-point rounding of the terms (computed in the
scenario's dtype; the tests check it against 100x denser sampling).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxvis._types import Array
from jaxvis.kinematics import se3
from jaxvis.kinematics.robot import Robot, joint_axes, link_lengths
from jaxvis.motion.profiles import dense_s
from jaxvis.planning.direct import segment
from jaxvis.planning.planner import plan_legs
from jaxvis.planning.problem import PlanConfig
from jaxvis.planning.status import Status
from jaxvis.scene import margins as cell
from jaxvis.vision.camera import MIN_DEPTH_M, Camera, distortion_gain_within, point_margin


class Certificate(NamedTuple):
    """One segment. ``certified``: no vertex can leave the image (with ``border_px``) between
    samples; ``sampled_visible``: every sample's margin ``>= 0`` (the usual check);
    ``lower_bound_px``: the certified lower bound of the margin over the whole segment (after
    refinement; ``-inf`` where the budget ran out); ``uncertified_intervals``: intervals that
    failed before refinement, out of ``samples - 1``."""

    certified: Array
    sampled_visible: Array
    lower_bound_px: Array
    sampled_min_margin_px: Array
    uncertified_intervals: Array


def lever_bounds(robot: Robot, T_ee_cam: Array) -> Array:
    """``L_j`` ``(n,)`` m: an upper bound on the camera centre's distance from joint ``j``'s
    axis in any configuration (the length of the chain of links ``j..n``, tool and hand-eye)."""
    link = link_lengths(robot)
    tail = jnp.linalg.norm(robot.T_tool[:3, 3]) + jnp.linalg.norm(jnp.asarray(T_ee_cam)[:3, 3])
    return jnp.cumsum(link[::-1])[::-1] + tail


def _state(robot: Robot, cam: Camera, T_ee_cam, X_world, q, border_px):
    """At ``q``: vertices in the camera frame ``(N, 3)``, their margins ``(N,)``, and the camera
    centre's distance from every joint axis ``(n,)``."""
    z_axes, origins, T_last = joint_axes(robot, q)
    T_base_cam = se3.rt_to_matrix(T_last) @ robot.T_tool @ T_ee_cam
    c = T_base_cam[:3, 3]
    r = jnp.linalg.norm(jnp.cross(c - origins, z_axes), axis=-1)
    p = se3.transform_points(se3.inverse(T_base_cam), X_world)
    return p, point_margin(cam, p[:, 0], p[:, 1], p[:, 2], border_px), r


def _end_bound(cam, p, m, r, delta, L):
    """Lower bound ``(N,)`` on each vertex's margin over an interval, from one of its ends."""
    theta = jnp.sum(delta)
    # sum_{j>i} delta_j L_j: exclusive suffix sums
    after = jnp.cumsum((delta * L)[::-1])[::-1] - delta * L
    dc = jnp.sum(delta * (r + after))
    E = dc + theta * jnp.linalg.norm(p, axis=-1)
    z = p[:, 2]
    zmin = z - E
    ok = zmin > MIN_DEPTH_M
    zsafe = jnp.where(ok, zmin, 1.0)
    # how far the vertex's undistorted normalized coordinates can move
    dx = E * (1 + jnp.abs(p[:, 0] / z)) / zsafe
    dy = E * (1 + jnp.abs(p[:, 1] / z)) / zsafe
    if cam.distortion == "none":
        dm = jnp.maximum(cam.fx * dx, cam.fy * dy)
    else:
        # while its margin is >= 0 the vertex stays within ``reach`` of the centre and inside
        # the valid radius, where the margin is Lipschitz with the distortion's gain (module notes)
        reach = jnp.hypot(p[:, 0], p[:, 1]) / jnp.abs(z) + jnp.hypot(dx, dy)
        dm = jnp.maximum(cam.fx, cam.fy) * distortion_gain_within(cam, reach) * jnp.hypot(dx, dy)
    return jnp.where(ok, m - dm, -jnp.inf)


def _interval_bounds(robot, cam, T_ee_cam, X_world, L, qs, border_px, view=None):
    """Lower bound ``(S-1,)`` on the margin over each interval between the rows of ``qs``, and
    the samples' margins ``(S,)`` (with a scene ``view``: the binding margins, module notes)."""
    p, m, r = jax.vmap(lambda q: _state(robot, cam, T_ee_cam, X_world, q, border_px))(qs)
    delta = jnp.abs(qs[1:] - qs[:-1])
    left = jax.vmap(lambda *a: _end_bound(cam, *a, L))(p[:-1], m[:-1], r[:-1], delta)
    right = jax.vmap(lambda *a: _end_bound(cam, *a, L))(p[1:], m[1:], r[1:], delta)
    bound, m_samples = jnp.min(jnp.maximum(left, right), axis=-1), jnp.min(m, axis=-1)
    if view is None or view.scene is None:
        return bound, m_samples
    ms = cell.map_samples(lambda q: cell.margins_at(robot, cam, view, q, border_px), qs)
    w, h, length = view.scene.camera_size_m[0], view.scene.camera_size_m[1], view.scene.camera_size_m[2]
    corner = jnp.sqrt(0.25 * w * w + 0.25 * h * h + length * length)
    D = jnp.sum(delta * (L + corner), axis=-1)  # (S-1,) m: any body point's travel
    occ = jnp.maximum(ms.occlusion_m[:-1], ms.occlusion_m[1:]) - 3 * D
    # Two parts of the arm both move (self-collision): their distance changes by up to 2 D.
    clr = jnp.maximum(ms.clearance_m[:-1], ms.clearance_m[1:]) - (D if view.self_pairs is None else 2 * D)
    bound = jnp.minimum(bound, cell.PX_PER_M * jnp.minimum(occ, clr))
    return bound, jnp.minimum(m_samples, cell.PX_PER_M * jnp.minimum(ms.occlusion_m, ms.clearance_m))


def certify_segment(robot: Robot, cam: Camera, T_ee_cam: Array, T_base_obj: Array, points_obj: Array,
                    q0: Array, q1: Array, scheme: str, cfg: PlanConfig, budget: int = 64,
                    split: int = 4, scene=None) -> Certificate:
    """Certify one joint-space segment ``q0 -> q1`` sampled at ``cfg.samples`` points (with a
    ``scene``, its occlusion and clearance too: the margins are then the binding ones).

    Up to ``budget`` (static) failing intervals, the worst first, are split into ``split``
    (static) sub-intervals each and certified again; the segment is certified when every
    interval is. Jittable, vmappable; ``scheme`` is static (a joint-space scheme).
    """
    if scheme == "cartesian":
        raise ValueError("certify: the cartesian scheme is not monotone in joint space; certify joint schemes only")
    X_world = se3.transform_points(jnp.asarray(T_base_obj), jnp.asarray(points_obj))
    view = None if scene is None else cell.prepare(robot, T_ee_cam, T_base_obj, points_obj, scene)
    return _certify(robot, cam, T_ee_cam, X_world, q0, q1, segment(robot, scheme, q0, q1, cfg), cfg, budget, split,
                    view)


def _certify(robot, cam, T_ee_cam, X_world, q0, q1, seg, cfg: PlanConfig, budget: int, split: int,
             view=None) -> Certificate:
    L = lever_bounds(robot, T_ee_cam)
    q_at_s = lambda s: seg.at(q0, q1, s)
    s = dense_s(cfg.samples, q0.dtype)
    qs = jax.vmap(q_at_s)(s)
    bound, m_samples = _interval_bounds(robot, cam, T_ee_cam, X_world, L, qs, cfg.border_px, view)
    failing = bound < 0
    n_fail = jnp.sum(failing.astype(jnp.int32))
    budget = min(budget, cfg.samples - 1)
    worst = jnp.argsort(bound)[:budget]  # the failing ones come first
    t = jnp.linspace(0.0, 1.0, split + 1, dtype=q0.dtype)

    def refine(k):
        sub = s[k] + t * (s[k + 1] - s[k])
        b, _ = _interval_bounds(robot, cam, T_ee_cam, X_world, L, jax.vmap(q_at_s)(sub), cfg.border_px, view)
        return jnp.min(b)

    refined = jax.vmap(refine)(worst)
    bound = bound.at[worst].max(refined)
    lower = jnp.where(n_fail <= budget, jnp.min(bound), -jnp.inf)
    return Certificate(
        certified=lower >= 0,
        sampled_visible=jnp.min(m_samples) >= 0,
        lower_bound_px=lower,
        sampled_min_margin_px=jnp.min(m_samples),
        uncertified_intervals=n_fail,
    )


def certify_plan(robot: Robot, cam: Camera, scenario, plan, cfg: PlanConfig, budget: int = 64, split: int = 4,
                 segments: int | None = None):
    """Certificates for the segments of a plan (``Plan`` from ``plan``; jittable, vmappable).

    Returns ``(Certificate with a leading segment axis, plan_certified)``: the first
    ``segments`` (static; default all ``2**max_depth``; 1 is enough for direct plans) segments,
    those past the used ones reading certified. Segments use the plan's scheme (waypoint plans
    ``cfg.schemes[0]``, a Cartesian first scheme counting as linear, as the planner does); a
    direct Cartesian move cannot be certified and reads uncertified.
    """
    X_world = se3.transform_points(scenario.T_base_obj(robot), jnp.asarray(scenario.points_obj))
    view = cell.scenario_view(robot, scenario)
    qa, qb, used, k = plan_legs(plan, cfg, segments)
    is_direct = plan.status == Status.DIRECT
    cartesian = jnp.asarray([s == "cartesian" for s in cfg.schemes] + [False])[k]
    names = [s if s != "cartesian" else "linear" for s in cfg.schemes] + [cfg.waypoint_scheme]

    def one(qa, qb):
        # Every scheme's timing (cheap: no kinematics), the plan's selected, one certification.
        segs = [segment(robot, name, qa, qb, cfg) for name in names]
        seg = jax.tree_util.tree_map(lambda *x: jnp.stack(x)[k], *segs)
        c = _certify(robot, cam, scenario.T_ee_cam, X_world, qa, qb, seg, cfg, budget, split, view)
        return c._replace(certified=c.certified & ~cartesian)

    c = jax.vmap(one)(qa, qb)
    c = c._replace(certified=jnp.where(used, c.certified, True), sampled_visible=jnp.where(used, c.sampled_visible, True))
    has_path = is_direct | (plan.status == Status.WAYPOINTS)
    return c, has_path & jnp.all(c.certified) & (plan.n_waypoints + 1 <= used.shape[0])
