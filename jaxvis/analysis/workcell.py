"""A plan re-checked in its workcell: the scene margins along its path, and why a task without
a plan fails.

The planner accepts a path by the sign of its margins; a study also wants their values (how
close the plan comes to an obstacle, how near a sight line passes the arm) and, for a task with
no plan, which constraint stood in the way. ``check_plan`` answers both for one scenario
(jittable, vmappable; ``batch.check_batch`` runs it on a batch):

* ``min_occlusion_m``, ``min_clearance_m``: the least scene margins over the dense samples of
  the plan's used segments, the same path (the same samples, scheme and blend) that
  ``Plan.min_margin`` reads: a direct move, the waypoints, or a failing path the planner kept;
* ``cause``: for a task without a plan, the constraint its *best* direct move breaks first
  (``FailureCause``): of every reachable goal branch and scheme, the path that fails least
  badly (the largest binding margin, ``scene.margins.binding``'s scale), and of that path the
  first failing sample's constraint, or ``LIMITS`` where its only fault is the joint limits
  (``SELF_COLLISION`` apart from ``COLLISION`` where the arm's own parts give the clearance).
  Where the ends fail, the end's constraint (``NOT_VISIBLE_AT_ENDS``: the image;
  ``COLLISION_AT_ENDS``: collision, self-collision at an end included).
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis._types import Array
from jaxvis.kinematics.robot import Robot
from jaxvis.planning.direct import evaluate_direct, evaluate_path, segment, segment_report
from jaxvis.planning.planner import plan_legs
from jaxvis.planning.problem import PlanConfig, Scenario
from jaxvis.planning.status import Status, failing_waypoints
from jaxvis.scene import margins as cell
from jaxvis.vision.camera import Camera


class FailureCause(enum.IntEnum):
    """Why a task has no plan (``NONE``: it has one, or no path was tried: ``NO_IK``, ``INVALID``)."""

    NONE = 0
    IMAGE = 1  # a target point leaves the image (minus the border)
    OCCLUSION = 2  # a sight line is blocked by an obstacle or the arm
    COLLISION = 3  # the arm or the camera comes closer than the clearance to an obstacle or the table
    LIMITS = 4  # the path is visible and clear but leaves the joint limits
    SELF_COLLISION = 5  # two parts of the arm (or the camera and a link) come closer than the clearance


class PlanCheck(NamedTuple):
    """``check_plan``'s result, every field ``()``: the least image (px) and scene (m) margins
    along the plan's path (``nan`` where it has none; the scene's ``inf`` without a scene) and
    the ``FailureCause`` of a task without a plan."""

    min_margin_px: Array
    min_occlusion_m: Array
    min_clearance_m: Array
    cause: Array


def _path_cause(rep) -> Array:
    """A ``PathReport``'s ``FailureCause``: its first violation's constraint, else limits."""
    return jnp.where(rep.first_violation_cause != cell.Cause.NONE, rep.first_violation_cause,
                     jnp.where(rep.limits_ok, FailureCause.NONE, FailureCause.LIMITS)).astype(jnp.int32)


def _best_direct_cause(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig) -> Array:
    """The ``FailureCause`` of the direct move that fails least badly (module notes)."""
    d = evaluate_direct(robot, cam, scenario, cfg)
    p = d.paths
    bind = jnp.minimum(p.min_margin, cell.PX_PER_M * jnp.minimum(p.min_occlusion_m, p.min_clearance_m))
    # A path within the limits beats one outside them: a limit is not a near miss.
    score = jnp.where(d.branch_valid[None, :], jnp.where(p.limits_ok, bind, bind - 1e9), -jnp.inf)
    k = jnp.argmax(score.ravel())
    return jnp.where(jnp.isfinite(score.ravel()[k]), _path_cause(jax.tree_util.tree_map(lambda x: x.ravel()[k], p)),
                     FailureCause.NONE).astype(jnp.int32)


def plan_segments(robot: Robot, cam: Camera, scenario: Scenario, plan, cfg: PlanConfig, segments: int | None = None):
    """The ``PathReport`` of each of the plan's first ``segments`` segments (static; default all
    ``2**max_depth``; a leading segment axis) and the mask of the used ones: a direct plan's
    move under its scheme, waypoint segments under ``cfg.waypoint_scheme``."""
    view = cell.scenario_view(robot, scenario)
    qa, qb, used, k = plan_legs(plan, cfg, segments)
    names = list(cfg.schemes) + [cfg.waypoint_scheme]
    joint = [n for n in names if n != "cartesian"]

    def one(qa, qb):
        # Every joint scheme's timing (cheap), the selected one's report; a Cartesian move is
        # evaluated apart (its IK per sample) where the configuration has one.
        segs = [segment(robot, name, qa, qb, cfg) for name in joint]
        pick = jnp.asarray([joint.index(n) if n != "cartesian" else 0 for n in names])[k]
        seg = jax.tree_util.tree_map(lambda *x: jnp.stack(x)[pick], *segs)
        rep = segment_report(robot, cam, view, qa, qb, seg, cfg)
        if "cartesian" in names:
            cart = evaluate_path(robot, cam, view, "cartesian", qa, qb, cfg)
            is_cart = jnp.asarray([n == "cartesian" for n in names])[k]
            rep = jax.tree_util.tree_map(lambda a, b: jnp.where(is_cart, a, b), cart, rep)
        return rep

    return jax.vmap(one)(qa, qb), used


def has_path(plan) -> Array:
    """The plans whose path ``Plan.min_margin`` reads: a plan, or a failing path it kept."""
    status = plan.status
    return (status == Status.DIRECT) | (status == Status.WAYPOINTS) | failing_waypoints(status, plan.paper_status)


def tried_and_failed(status) -> Array:
    """Tasks whose ends pass (a goal branch reachable, the ends visible and clear) but that got
    no plan: the ones a best direct move explains."""
    return (status == Status.NO_PATH_FOUND) | (status == Status.SERVO_FAILED) | (status == Status.WAYPOINTS_EXHAUSTED)


def plan_margins(robot: Robot, cam: Camera, scenario: Scenario, plan, cfg: PlanConfig, segments: int | None = None):
    """``(min_margin_px, min_occlusion_m, min_clearance_m)`` over the plan's used segments
    (``nan`` where ``has_path`` is false); ``segments`` as for ``plan_segments``."""
    reps, used = plan_segments(robot, cam, scenario, plan, cfg, segments)
    ok = has_path(plan)

    def least(x):
        return jnp.where(ok, jnp.min(jnp.where(used, x, jnp.inf)), jnp.nan)

    return least(reps.min_margin), least(reps.min_occlusion_m), least(reps.min_clearance_m)


def ends_cause(status) -> Array:
    """The ``FailureCause`` of the end statuses (``NONE`` for any other), numpy or jax."""
    return jnp.where(status == Status.NOT_VISIBLE_AT_ENDS, FailureCause.IMAGE, jnp.where(
        status == Status.OCCLUDED_AT_ENDS, FailureCause.OCCLUSION, jnp.where(
            status == Status.COLLISION_AT_ENDS, FailureCause.COLLISION, FailureCause.NONE))).astype(jnp.int32)


def failure_cause(robot: Robot, cam: Camera, scenario: Scenario, plan, cfg: PlanConfig) -> Array:
    """The ``FailureCause`` of a plan's task (module notes; ``NONE`` where it has a plan)."""
    status = plan.status
    return jnp.where(tried_and_failed(status), _best_direct_cause(robot, cam, scenario, cfg),
                     ends_cause(status)).astype(jnp.int32)


def check_plan(robot: Robot, cam: Camera, scenario: Scenario, plan, cfg: PlanConfig, segments: int | None = None) -> PlanCheck:
    """``PlanCheck`` of one plan (module notes); ``segments`` as for ``plan_segments``."""
    return PlanCheck(*plan_margins(robot, cam, scenario, plan, cfg, segments),
                     failure_cause(robot, cam, scenario, plan, cfg))


def sample_contacts(robot: Robot, view: cell.View, qs: Array, exists: Array) -> tuple[Array, Array, Array]:
    """The workcell's margins per element at the samples ``qs`` ``(S, n)`` (``exists`` ``(S,)``:
    ``inf`` where a sample does not, as ``direct.dense_samples`` gives them; jittable): each
    sight line's occlusion margin ``(S, N)``, each body element's clearance to the obstacles, the
    table and the target ``(S, C)`` (``scene.margins.element_bodies``' order; self-collision
    apart), and each checked self-collision pair's margin ``(S, P)`` (``self_pair_bodies``' order;
    ``inf`` for a pair left out, ``(S, 0)`` without ``Scene.self_collision``). Their least values
    are the path's ``min_occlusion_m`` and ``min_clearance_m``."""
    apart = view._replace(self_pairs=None)
    bm = jax.vmap(lambda q: cell.body_margins(robot, apart, q))(qs)
    mask = lambda x: jnp.where(exists[:, None], x, jnp.inf)  # noqa: E731
    if view.self_pairs is None:
        own = jnp.zeros((qs.shape[0], 0), qs.dtype)
    else:
        own = jnp.where(view.self_pairs, jax.vmap(lambda q: cell.self_margins_at(robot, view, q))(qs), jnp.inf)
    return mask(bm.occlusion_m), mask(bm.clearance_m), mask(own)


def nearest_contacts(robot: Robot, view: cell.View, occlusion_m, clearance_m, self_m, qs=None) -> dict:
    """Host: where a path comes nearest the workcell, from ``sample_contacts``' three arrays
    stacked over the path's segments (a leading axis of K). ``{"occlusion": ..., "clearance":
    ...}``, each with ``margin_m``, ``segment`` and ``sample`` (the dense sample, 0 at the
    segment's start) and ``what`` in words: the target point whose sight line passes nearest
    something; the body element nearest an obstacle, the table or the target (``kind``
    ``"collision"``), or the two parts of the self-collision pair nearest each other
    (``"self-collision"``), with ``bodies`` the arm's parts (and ``element``, ``scene.margins.element_bodies``'
    index, or ``pair``, ``self_pair_bodies``'). ``qs`` ``(K, S, n)``: the samples'
    configurations, to name which obstacle (``scene.margins.element_partners``; without them,
    "the obstacles, the table or the target"). ``None`` for a margin with no finite value."""
    occ, clr, own = (np.asarray(x, np.float64) for x in (occlusion_m, clearance_m, self_m))
    out = {"occlusion": None, "clearance": None}
    if occ.size and np.isfinite(occ).any():
        k, i, point = np.unravel_index(np.argmin(occ), occ.shape)
        out["occlusion"] = {"margin_m": float(occ[k, i, point]), "segment": int(k), "sample": int(i),
                            "point": int(point), "what": f"the sight line to target point {int(point)}"}
    bodies = cell.element_bodies(robot, view)
    best = None
    if clr.size and np.isfinite(clr).any():
        k, i, e = np.unravel_index(np.argmin(clr), clr.shape)
        others = ("the obstacles, the table or the target" if view.scene.target_is_obstacle
                  else "the obstacles or the table")
        if qs is not None:  # the arm's own parts are self-collision, apart
            arm = {cell.body_name(b) for b in bodies}
            partners = cell.element_partners(robot, view, np.asarray(qs)[k, i], int(e))
            others = next((n for n, _ in partners if n not in arm), others)
        best = {"margin_m": float(clr[k, i, e]), "segment": int(k), "sample": int(i), "kind": "collision",
                "element": int(e), "bodies": [cell.body_name(bodies[e])], "partner": others,
                "what": f"{cell.body_name(bodies[e])} against {others}"}
    if own.size and np.isfinite(own).any() and (best is None or own.min() < best["margin_m"]):
        k, i, p = np.unravel_index(np.argmin(own), own.shape)
        pair = [cell.body_name(b) for b in cell.self_pair_bodies(robot, view)[p]]
        best = {"margin_m": float(own[k, i, p]), "segment": int(k), "sample": int(i), "kind": "self-collision",
                "pair": int(p), "bodies": pair, "partner": pair[1], "what": f"{pair[0]} against {pair[1]} (self-collision)"}
    out["clearance"] = best
    return out
