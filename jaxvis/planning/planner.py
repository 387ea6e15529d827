"""The complete planner: a direct move if one is visible, else virtual IBVS and sparse
waypoints (the paper's method), else branch-aware waypoints, else a visibility roadmap.

``plan`` is one scenario, pure and jittable (under ``vmap`` every stage runs for every
scenario): ``evaluate_direct`` (every IK branch x scheme, eq. 7), then ``waypoint_stage`` (the
servo and the waypoints on its path), then ``assemble`` (the paper's status and the plan's
fields), then, where the paper's method gave up (``RESCUABLE``), ``rescue`` with each
completion stage of ``planning.roadmap`` in turn, and ``finalize`` (``NO_PATH_FOUND`` where
none found a plan). ``jaxvis.plan_batch`` is the host edge that runs the stages on batches,
each only on what the earlier ones left.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxvis._types import Array
from jaxvis.kinematics.robot import Robot, jacobian
from jaxvis.planning.direct import DirectResult, evaluate_direct, segment, segment_report
from jaxvis.planning.ibvs.law import ServoResult
from jaxvis.planning.ibvs.robot import servo
from jaxvis.planning.problem import PlanConfig, Scenario
from jaxvis.planning.roadmap import Completion, complete
from jaxvis.planning.status import RESCUABLE, Method, Status
from jaxvis.planning.waypoints import compact, split_recursively
from jaxvis.scene import margins as cell
from jaxvis.vision.camera import Camera
from jaxvis.vision.visibility import min_margin_at, pose_margin


class Plan(NamedTuple):
    """One plan. ``waypoints`` ``(2**max_depth + 1, n)``: start, interior waypoints, goal, then
    the goal repeated (``n_waypoints`` interior ones are used); ``segment_margin``
    ``(2**max_depth,)`` px per segment (``inf`` past the used ones); for a direct move the
    waypoints are just start and goal. ``scheme`` indexes ``cfg.schemes`` (waypoint plans use
    ``cfg.schemes[0]``). ``method`` the stage that produced the plan (a ``Method``; -1: none);
    ``paper_status`` the paper's method's verdict alone (``status`` differs where a later stage
    found a plan, or none did: ``NO_PATH_FOUND``). ``roadmap_nodes`` / ``roadmap_edges`` the
    last completion graph's valid nodes and passing edges, ``waypoints_before_shortcut`` its
    path's interior waypoints before shortcutting (0 / 0 / -1 where no completion stage ran).
    A ``NO_PATH_FOUND`` plan keeps the paper's waypoints where it had some (a failing path).
    """

    status: Array
    branch: Array
    scheme: Array
    waypoints: Array
    n_waypoints: Array
    q_goal: Array
    segment_margin: Array
    min_margin: Array
    joint_travel: Array
    duration_s: Array
    servo_converged: Array
    servo_steps: Array
    servo_local_minimum: Array
    servo_joint_limit: Array
    servo_lost_view: Array
    servo_near_singular: Array
    servo_nan: Array
    method: Array
    paper_status: Array
    roadmap_nodes: Array
    roadmap_edges: Array
    waypoints_before_shortcut: Array


def plan_legs(plan: Plan, cfg: PlanConfig, segments: int | None = None):
    """A plan's first ``segments`` segments (static; default all ``2**max_depth``): their ends
    ``(q_a, q_b)`` ``(S, n)``, the mask ``(S,)`` of the used ones, and the index ``k`` of the
    scheme they run under in ``list(cfg.schemes) + [cfg.waypoint_scheme]`` (a direct plan's own,
    else the waypoint scheme). Jittable, vmappable."""
    wp = jnp.asarray(plan.waypoints)
    S = wp.shape[0] - 1 if segments is None else int(segments)
    wp = wp[: S + 1]
    used = jnp.arange(S) < plan.n_waypoints + 1
    k = jnp.where(plan.status == Status.DIRECT, jnp.maximum(plan.scheme, 0), len(cfg.schemes))
    return wp[:-1], wp[1:], used, k


def ends_visible(robot: Robot, cam: Camera, scenario: Scenario, border_px) -> Array:
    """The target fully in view (with ``border_px``) at the start and in the goal view."""
    view = cell.scenario_view(robot, scenario)
    start = min_margin_at(robot, cam, view.image, jnp.asarray(scenario.q_initial), border_px)  # the image alone
    goal = pose_margin(cam, scenario.T_cam_obj_goal, scenario.points_obj, border_px)
    return (start >= 0) & (goal >= 0)


def ends_status(robot: Robot, cam: Camera, scenario: Scenario, border_px, direct: DirectResult) -> Array:
    """``Status.NOT_VISIBLE_AT_ENDS``, ``OCCLUDED_AT_ENDS`` or ``COLLISION_AT_ENDS`` where the
    ends fail, else -1. The start is one configuration; the goal is a camera pose whose arm
    configuration depends on the IK branch, so it fails only where every valid branch does
    (occluded where each is, else in collision). Without a scene only the image is checked."""
    image = ~ends_visible(robot, cam, scenario, border_px)
    if scenario.scene is None:
        return jnp.where(image, Status.NOT_VISIBLE_AT_ENDS, -1).astype(jnp.int32)
    view = cell.scenario_view(robot, scenario)
    # The start and the goal branches in one batch: one copy of the scene's kernel to compile.
    q_ends = jnp.concatenate([jnp.asarray(scenario.q_initial)[None], direct.q_goal])
    m = jax.vmap(lambda q: cell.margins_at(robot, cam, view, q, border_px))(q_ends)
    m0, mg = jax.tree_util.tree_map(lambda x: x[0], m), jax.tree_util.tree_map(lambda x: x[1:], m)
    valid = direct.branch_valid
    ok_g = valid & (mg.occlusion_m >= 0) & (mg.clearance_m >= 0)
    goal_bad = jnp.any(valid) & ~jnp.any(ok_g)
    goal_occluded = goal_bad & jnp.all(~valid | (mg.occlusion_m < 0))
    occluded = (m0.occlusion_m < 0) | goal_occluded
    collides = (m0.clearance_m < 0) | (goal_bad & ~goal_occluded)
    return jnp.where(image, Status.NOT_VISIBLE_AT_ENDS, jnp.where(
        occluded, Status.OCCLUDED_AT_ENDS, jnp.where(collides, Status.COLLISION_AT_ENDS, -1))).astype(jnp.int32)


def _finite(tree) -> Array:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]))


def _valid_input(scenario: Scenario) -> Array:
    """Every number of the scenario finite; a scene's table may be ``-inf`` (none), not NaN."""
    ok = _finite(dataclasses.replace(scenario, scene=None))
    if scenario.scene is None:
        return ok
    table = scenario.scene.table_z
    return ok & _finite(dataclasses.replace(scenario.scene, table_z=jnp.zeros_like(table))) & ~jnp.any(jnp.isnan(table))


class WaypointStage(NamedTuple):
    """What the servo and waypoint stage leaves for the plan: the servo's result, whether every
    segment passes (``all_ok``), the goal branch the servo path ends on, the compacted waypoint
    configurations ``nodes`` ``(2**max_depth + 1, n)`` (``count`` used, start and goal
    included), and per used segment the margin (``inf`` past them), the total duration and
    joint travel."""

    servo: ServoResult
    all_ok: Array
    branch: Array
    nodes: Array
    count: Array
    segment_margin: Array
    duration_s: Array
    joint_travel: Array

    @staticmethod
    def not_run(scenario: Scenario, cfg: PlanConfig) -> WaypointStage:
        """The stage where it is not run (``plan_batch`` skips it when a direct move exists or no
        servo can help): a servo that never converged, so ``assemble`` reads the direct stage.
        (Its unused arrays cost nothing under ``jit``: nothing reads them.)"""
        q0 = jnp.asarray(scenario.q_initial)
        C, S, N = 2**cfg.max_depth + 1, cfg.servo.steps, jnp.shape(scenario.points_obj)[0]
        f = jnp.asarray(False)
        zero = jnp.zeros((), q0.dtype)
        res = ServoResult(jnp.zeros((S + 1, q0.shape[0]), q0.dtype), jnp.zeros((S + 1, N, 2), q0.dtype),
                          jnp.zeros((S + 1,), q0.dtype), jnp.zeros((S,), q0.dtype), f, jnp.int32(0), f, f, f, f, f)
        return WaypointStage(res, f, jnp.int32(0), jnp.broadcast_to(q0, (C, q0.shape[0])), jnp.int32(2),
                             jnp.full((C - 1,), jnp.inf, q0.dtype), zero, zero)


def waypoint_stage(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig,
                   direct: DirectResult) -> WaypointStage:
    """Servo, then waypoints on its path; the path's end snaps to the nearest valid IK branch."""
    res = servo(robot, cam, scenario, cfg.servo)
    view = cell.scenario_view(robot, scenario)
    d_end = jnp.linalg.norm(direct.q_goal - res.q[-1], axis=-1)
    b_end = jnp.argmin(jnp.where(direct.branch_valid, d_end, jnp.inf)).astype(jnp.int32)
    q_path = res.q.at[-1].set(direct.q_goal[b_end])
    scheme = cfg.waypoint_scheme

    def report(qa, qb):
        return segment_report(robot, cam, view, qa, qb, segment(robot, scheme, qa, qb, cfg), cfg)

    def segment_visible(qa, qb):
        return report(qa, qb).passes

    jac_norm = None
    if cfg.criterion == "min_jacobian":
        jac_norm = jax.vmap(lambda q: jnp.linalg.norm(jacobian(robot, q)))(q_path)
    # The last level's check is the final segments' reports, taken once (after compacting,
    # the used segments are the distinct node pairs split_recursively would check).
    wp = split_recursively(q_path, segment_visible, cfg.max_depth, cfg.criterion, jac_norm, final_check=False)
    nodes, count = compact(wp.nodes, wp.keep)
    q_nodes = q_path[nodes]
    reps = jax.vmap(report)(q_nodes[:-1], q_nodes[1:])
    used = jnp.arange(nodes.shape[0] - 1) < count - 1
    all_ok = jnp.all(reps.passes | ~used)
    seg_margin = jnp.where(used, reps.min_margin, jnp.inf)
    duration = jnp.sum(jnp.where(used, reps.duration_s, 0.0))
    travel = jnp.sum(jnp.where(used, jnp.linalg.norm(q_nodes[1:] - q_nodes[:-1], axis=-1), 0.0))
    return WaypointStage(res, all_ok, b_end, q_nodes, count, seg_margin, duration, travel)


def plan(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig) -> Plan:
    """Plan one scenario (jittable; under ``vmap`` every stage runs for every scenario)."""
    direct = evaluate_direct(robot, cam, scenario, cfg)
    stage = waypoint_stage(robot, cam, scenario, cfg, direct)
    p = assemble(robot, cam, scenario, cfg, direct, stage)
    return finalize(rescue_all(robot, cam, scenario, cfg, direct, p, stage.servo.q, stage.servo.steps_used), cfg)


#: The completion stages in the order they run (``roadmap.complete``); each is switched by the
#: ``RoadmapConfig`` field of its method's name (``branch_waypoints``, ``roadmap``).
COMPLETION_STAGES = (Method.BRANCH_WAYPOINTS, Method.ROADMAP)


def completion_stages(cfg: PlanConfig) -> list:
    """The methods of the completion stages ``cfg`` switches on, in order."""
    return [m for m in COMPLETION_STAGES if getattr(cfg.roadmap, m.name.lower())]


def rescue_all(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig, direct: DirectResult, p: Plan,
               servo_q: Array, steps_used: Array) -> Plan:
    """``p`` rescued by each completion stage ``cfg`` switches on, in order (one program)."""
    comps = complete(robot, cam, scenario, cfg, direct, servo_q, steps_used)
    for method, comp in zip(completion_stages(cfg), comps):
        p = rescue(p, comp, direct, method)
    return p


def rescue(p: Plan, comp: Completion, direct: DirectResult, method: int) -> Plan:
    """``p`` with the completion stage's plan where the paper's method gave up and ``comp`` found
    one (and its graph's size wherever it was tried)."""
    tried = (p.status == RESCUABLE[0]) | (p.status == RESCUABLE[1])
    take = tried & comp.found
    pick = lambda new, old: jnp.where(take, new, old)
    return p._replace(
        status=pick(jnp.int32(Status.WAYPOINTS), p.status),
        method=pick(jnp.int32(method), p.method),
        branch=pick(comp.branch, p.branch),
        scheme=pick(jnp.int32(0), p.scheme),
        waypoints=pick(comp.nodes, p.waypoints),
        n_waypoints=pick(comp.count - 2, p.n_waypoints),
        q_goal=pick(direct.q_goal[comp.branch], p.q_goal),
        segment_margin=pick(comp.segment_margin, p.segment_margin),
        min_margin=pick(jnp.min(comp.segment_margin), p.min_margin),
        joint_travel=pick(comp.joint_travel, p.joint_travel),
        duration_s=pick(comp.duration_s, p.duration_s),
        roadmap_nodes=jnp.where(tried, comp.graph_nodes, p.roadmap_nodes),
        roadmap_edges=jnp.where(tried, comp.graph_edges, p.roadmap_edges),
        waypoints_before_shortcut=jnp.where(tried, comp.path_waypoints, p.waypoints_before_shortcut),
    )


def finalize(p: Plan, cfg: PlanConfig) -> Plan:
    """With a completion stage on, what none of the stages solved ends ``NO_PATH_FOUND``."""
    if not cfg.roadmap.any_stage:
        return p
    tried = (p.status == RESCUABLE[0]) | (p.status == RESCUABLE[1])
    return p._replace(status=jnp.where(tried, jnp.int32(Status.NO_PATH_FOUND), p.status))


def assemble(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig, direct: DirectResult,
             stage: WaypointStage) -> Plan:
    """The plan from the direct stage and the waypoint stage: the status decides which is read."""
    C = 2**cfg.max_depth + 1
    q0 = jnp.asarray(scenario.q_initial)
    has_direct = direct.branch >= 0
    k, b = jnp.maximum(direct.scheme, 0), jnp.maximum(direct.branch, 0)
    # The servo's own path may leave the joint limits: only the waypoints taken from it are
    # executed, and every segment between them is checked against the limits (a box, so a
    # joint-linear segment between in-limit waypoints stays inside). ``servo_joint_limit``
    # reports it; a servo that loses the target or does not converge gives no usable path.
    res = stage.servo
    servo_ok = res.converged & ~res.lost_view & ~res.nan
    ends = ends_status(robot, cam, scenario, cfg.border_px, direct)
    status = jnp.where(
        ~_valid_input(scenario),
        Status.INVALID,
        jnp.where(
            ends >= 0,
            ends,
            jnp.where(
                has_direct,
                Status.DIRECT,
                jnp.where(
                    ~jnp.any(direct.branch_valid),
                    Status.NO_IK,
                    jnp.where(~servo_ok, Status.SERVO_FAILED,
                              jnp.where(stage.all_ok, Status.WAYPOINTS, Status.WAYPOINTS_EXHAUSTED)),
                ),
            ),
        ),
    ).astype(jnp.int32)
    # Servo and waypoint fields only where that stage decides the outcome; elsewhere the plan
    # reads as the direct stage left it (so plan and plan_batch, which skips the servo where
    # it cannot help, agree field by field).
    staged = (status == Status.SERVO_FAILED) | (status == Status.WAYPOINTS) | (status == Status.WAYPOINTS_EXHAUSTED)
    direct_wp = jnp.concatenate([q0[None], jnp.broadcast_to(direct.q_goal[b], (C - 1, q0.shape[0]))])
    direct_margin = jnp.full((C - 1,), jnp.inf, q0.dtype).at[0].set(direct.paths.min_margin[k, b])
    return Plan(
        status=status,
        branch=jnp.where(staged, stage.branch, direct.branch),
        scheme=jnp.where(staged, 0, direct.scheme),
        waypoints=jnp.where(staged, stage.nodes, direct_wp),
        n_waypoints=jnp.where(staged, stage.count - 2, 0),
        q_goal=jnp.where(staged, direct.q_goal[stage.branch], direct.q_goal[b]),
        segment_margin=jnp.where(staged, stage.segment_margin, direct_margin),
        min_margin=jnp.min(jnp.where(staged, stage.segment_margin, direct_margin)),
        joint_travel=jnp.where(staged, stage.joint_travel, direct.joint_travel[b]),
        duration_s=jnp.where(staged, stage.duration_s, direct.paths.duration_s[k, b]),
        servo_converged=staged & res.converged,
        servo_steps=jnp.where(staged, res.steps_used, 0),
        servo_local_minimum=staged & res.local_minimum,
        servo_joint_limit=staged & res.joint_limit,
        servo_lost_view=staged & res.lost_view,
        servo_near_singular=staged & res.near_singular,
        servo_nan=staged & res.nan,
        method=jnp.where(status == Status.DIRECT, Method.DIRECT,
                         jnp.where(status == Status.WAYPOINTS, Method.WAYPOINTS, Method.NONE)).astype(jnp.int32),
        paper_status=status,
        roadmap_nodes=jnp.int32(0),
        roadmap_edges=jnp.int32(0),
        waypoints_before_shortcut=jnp.int32(-1),
    )
