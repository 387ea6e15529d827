"""The complete planner: a direct move if one is visible, else virtual IBVS and sparse waypoints.

``plan`` is one scenario, pure and jittable (under ``vmap`` every stage runs for every
scenario). ``plan_batch`` is the host edge: it validates, compiles once per shape, runs the
direct stage on everything and the servo and waypoint stage only on the scenarios that need
it (the batch is compacted between stages), in fixed-size chunks, and returns numpy.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .blocks import Pool, block_size, built_once, concat, local_devices, pad, take
from .camera import Camera
from .direct import DirectResult, _joint_path_report, _segment, evaluate_direct
from .problem import PlanConfig, Scenario, validate
from .robot import Robot, jacobian
from .servo import ServoConfig, servo
from .visibility import min_margin_at, pose_margin, prepare_view
from .waypoints import compact, split_recursively

Array = jnp.ndarray


class Status(enum.IntEnum):
    """Outcome of planning one scenario."""

    DIRECT = 0  # a direct move (one IK branch, one scheme) keeps the target in view
    WAYPOINTS = 1  # waypoints from the servo path make every segment visible
    NO_IK = 2  # no IK branch of the goal pose is reachable within the joint limits
    SERVO_FAILED = 3  # virtual IBVS did not converge, lost the target from view, or hit a NaN
    WAYPOINTS_EXHAUSTED = 4  # max_depth reached with a segment still failing
    NOT_VISIBLE_AT_ENDS = 5  # the target is not fully in view at the start or the goal
    INVALID = 6  # non-finite input


class Plan(NamedTuple):
    """One plan. ``waypoints`` ``(2**max_depth + 1, n)``: start, interior waypoints, goal, then
    the goal repeated (``n_waypoints`` interior ones are used); ``segment_margin``
    ``(2**max_depth,)`` px per segment (``inf`` past the used ones); for a direct move the
    waypoints are just start and goal. ``scheme`` indexes ``cfg.schemes`` (waypoint plans use
    ``cfg.schemes[0]``).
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


def servo_config(cfg: PlanConfig) -> ServoConfig:
    """The servo settings a ``PlanConfig`` carries."""
    return ServoConfig(
        gain=cfg.servo_gain,
        dt=cfg.servo_dt,
        damping_max=cfg.damping_max,
        damping_eps=cfg.damping_eps,
        tolerance_px=cfg.tolerance_px,
        border_px=0.0,
        steps=cfg.servo_steps,
        depth=cfg.servo_depth,
    )


def ends_visible(robot: Robot, cam: Camera, scenario: Scenario, border_px) -> Array:
    """The target fully in view (with ``border_px``) at the start and in the goal view."""
    T_base_obj = scenario.T_base_obj(robot)
    view = prepare_view(robot, scenario.T_ee_cam, T_base_obj, scenario.points_obj)
    start = min_margin_at(robot, cam, view, jnp.asarray(scenario.q_initial), border_px)
    goal = pose_margin(cam, scenario.T_cam_obj_goal, scenario.points_obj, border_px)
    return (start >= 0) & (goal >= 0)


def _finite(tree) -> Array:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]))


def _waypoint_stage(robot, cam, scenario, cfg: PlanConfig, direct: DirectResult):
    """Servo, then waypoints on its path; the path's end snaps to the nearest valid IK branch."""
    res = servo(robot, cam, scenario, servo_config(cfg))
    view = prepare_view(robot, scenario.T_ee_cam, scenario.T_base_obj(robot), scenario.points_obj)
    d_end = jnp.linalg.norm(direct.q_goal - res.q[-1], axis=-1)
    b_end = jnp.argmin(jnp.where(direct.branch_valid, d_end, jnp.inf)).astype(jnp.int32)
    q_path = res.q.at[-1].set(direct.q_goal[b_end])
    scheme = cfg.waypoint_scheme

    def segment_report(qa, qb):
        return _joint_path_report(robot, cam, view, qa, qb, _segment(robot, scheme, qa, qb, cfg), cfg)

    def segment_visible(qa, qb):
        r = segment_report(qa, qb)
        return (r.min_margin >= 0) & r.limits_ok

    jac_norm = None
    if cfg.criterion == "min_jacobian":
        jac_norm = jax.vmap(lambda q: jnp.linalg.norm(jacobian(robot, q)))(q_path)
    wp = split_recursively(q_path, segment_visible, cfg.max_depth, cfg.criterion, jac_norm)
    nodes, count = compact(wp.nodes, wp.keep)
    q_nodes = q_path[nodes]
    reps = jax.vmap(segment_report)(q_nodes[:-1], q_nodes[1:])
    used = jnp.arange(nodes.shape[0] - 1) < count - 1
    seg_margin = jnp.where(used, reps.min_margin, jnp.inf)
    duration = jnp.sum(jnp.where(used, reps.duration_s, 0.0))
    travel = jnp.sum(jnp.where(used, jnp.linalg.norm(q_nodes[1:] - q_nodes[:-1], axis=-1), 0.0))
    return res, wp, b_end, q_nodes, count, seg_margin, duration, travel


def plan(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig) -> Plan:
    """Plan one scenario (jittable; under ``vmap`` every stage runs for every scenario)."""
    direct = evaluate_direct(robot, cam, scenario, cfg)
    res, wp, b_end, q_nodes, count, seg_margin, wp_duration, wp_travel = _waypoint_stage(
        robot, cam, scenario, cfg, direct
    )
    return _assemble(robot, cam, scenario, cfg, direct, res, wp, b_end, q_nodes, count, seg_margin,
                     wp_duration, wp_travel)


def _assemble(robot, cam, scenario, cfg, direct, res, wp, b_end, q_nodes, count, seg_margin, wp_duration, wp_travel):
    C = 2**cfg.max_depth + 1
    q0 = jnp.asarray(scenario.q_initial)
    has_direct = direct.branch >= 0
    k, b = jnp.maximum(direct.scheme, 0), jnp.maximum(direct.branch, 0)
    # The servo's own path may leave the joint limits: only the waypoints taken from it are
    # executed, and every segment between them is checked against the limits (a box, so a
    # joint-linear segment between in-limit waypoints stays inside). ``servo_joint_limit``
    # reports it; a servo that loses the target or does not converge gives no usable path.
    servo_ok = res.converged & ~res.lost_view & ~res.nan
    status = jnp.where(
        ~_finite(scenario),
        Status.INVALID,
        jnp.where(
            ~ends_visible(robot, cam, scenario, cfg.border_px),
            Status.NOT_VISIBLE_AT_ENDS,
            jnp.where(
                has_direct,
                Status.DIRECT,
                jnp.where(
                    ~jnp.any(direct.branch_valid),
                    Status.NO_IK,
                    jnp.where(~servo_ok, Status.SERVO_FAILED,
                              jnp.where(wp.all_ok, Status.WAYPOINTS, Status.WAYPOINTS_EXHAUSTED)),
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
        branch=jnp.where(staged, b_end, direct.branch),
        scheme=jnp.where(staged, 0, direct.scheme),
        waypoints=jnp.where(staged, q_nodes, direct_wp),
        n_waypoints=jnp.where(staged, count - 2, 0),
        q_goal=jnp.where(staged, direct.q_goal[b_end], direct.q_goal[b]),
        segment_margin=jnp.where(staged, seg_margin, direct_margin),
        min_margin=jnp.min(jnp.where(staged, seg_margin, direct_margin)),
        joint_travel=jnp.where(staged, wp_travel, direct.joint_travel[b]),
        duration_s=jnp.where(staged, wp_duration, direct.paths.duration_s[k, b]),
        servo_converged=staged & res.converged,
        servo_steps=jnp.where(staged, res.steps_used, 0),
        servo_local_minimum=staged & res.local_minimum,
        servo_joint_limit=staged & res.joint_limit,
        servo_lost_view=staged & res.lost_view,
        servo_near_singular=staged & res.near_singular,
        servo_nan=staged & res.nan,
    )


# --------------------------------------------------------------------------- host edge


def _stage_fns(robot, cam, cfg):
    # The tree structure carries the static fields (shapes, schemes); traced numbers are
    # jit arguments, so sweeping them reuses these functions and their executables.
    return built_once(("plan", jax.tree_util.tree_structure((robot, cam, cfg))), _build_stage_fns)


def _build_stage_fns():
    direct_fn = jax.jit(jax.vmap(evaluate_direct, in_axes=(None, None, 0, None)))

    def full(robot, cam, sc, cfg, direct):
        stage = _waypoint_stage(robot, cam, sc, cfg, direct)
        return _assemble(robot, cam, sc, cfg, direct, *stage)

    def direct_only(robot, cam, sc, cfg, direct):
        # The servo is not run: a plan from the direct stage (or a failure status).
        n = sc.q_initial.shape[0]
        f = jnp.asarray(False)
        dummy = _NoServo(f, f, f, f, f, f, jnp.int32(0))
        C = 2**cfg.max_depth + 1
        wp = _NoWaypoints(f)
        nodes = jnp.broadcast_to(sc.q_initial, (C, n))
        return _assemble(robot, cam, sc, cfg, direct, dummy, wp, jnp.int32(0), nodes, jnp.int32(2),
                         jnp.full((C - 1,), jnp.inf, sc.q_initial.dtype), jnp.zeros((), sc.q_initial.dtype),
                         jnp.zeros((), sc.q_initial.dtype))

    full_fn = jax.jit(jax.vmap(full, in_axes=(None, None, 0, None, 0)))
    direct_plan_fn = jax.jit(jax.vmap(direct_only, in_axes=(None, None, 0, None, 0)))
    return direct_fn, full_fn, direct_plan_fn


class _NoWaypoints(NamedTuple):
    all_ok: Array


class _NoServo(NamedTuple):
    """Stands in for a servo result where the servo stage is not run (it never "converged")."""

    converged: Array
    joint_limit: Array
    lost_view: Array
    nan: Array
    local_minimum: Array
    near_singular: Array
    steps_used: Array


def plan_batch(robot: Robot, cam: Camera, scenarios: Scenario, cfg: PlanConfig, chunk: int = 256,
               devices=None) -> Plan:
    """Plan a batch (leading axis on every ``Scenario`` field); returns a ``Plan`` of numpy arrays.

    Validates first (``ValueError`` naming the field). The direct stage runs on every
    scenario in blocks of ``chunk`` (rounded up to a multiple of ``BLOCK``); the scenarios it
    leaves without a plan (ends visible, a valid IK branch, no visible direct move) queue up,
    and the servo and waypoint stage runs on full blocks of the queue (the last one padded), so
    it costs in proportion to the scenarios that need it. Blocks go round-robin to ``devices``
    (default: all local devices), which work in parallel. Every scenario is planned
    independently and every call has the same shape, so for a given ``chunk`` the results are
    bitwise identical whatever the batch, the order, or the device count (tests/test_planner.py).
    """
    validate(robot, cam, scenarios, cfg)
    chunk = block_size(chunk, "plan_batch")
    dt = jnp.asarray(robot.d).dtype
    sc_np = jax.tree_util.tree_map(lambda x: np.asarray(x, dtype=dt), scenarios)
    B = sc_np.q_initial.shape[0]
    direct_fn, full_fn, direct_plan_fn = _stage_fns(robot, cam, cfg)
    pool = Pool(local_devices(devices, "plan_batch"), robot, cam, cfg)

    def _direct_stage(call, sc):
        direct = call(direct_fn, sc)
        return direct, call(direct_plan_fn, sc, direct)
    out, queue, pending = [], [], []  # queue: (indices, scenarios, direct results) for the servo

    def run_servo(final):
        idx = np.concatenate([e[0] for e in queue])
        sub, dsub = concat([e[1] for e in queue]), concat([e[2] for e in queue])
        n_run = idx.size if final else idx.size // chunk * chunk
        for lo in range(0, n_run, chunk):
            sl = np.arange(lo, min(lo + chunk, n_run))
            args = (pad(take(sub, sl), chunk), pad(take(dsub, sl), chunk))
            pending.append((idx[sl], pool.submit(pool.next(), lambda call, s, d: call(full_fn, s, d), *args)))
        rest = np.arange(n_run, idx.size)
        queue[:] = [(idx[rest], take(sub, rest), take(dsub, rest))] if rest.size else []

    try:
        n_dev = len(pool.devs)
        for lo_round in range(0, B, chunk * n_dev):
            calls = []  # dispatch a block per device, then wait for them
            for lo in range(lo_round, min(lo_round + chunk * n_dev, B), chunk):
                n_real = min(chunk, B - lo)
                sc = pad(take(sc_np, np.arange(lo, lo + n_real)), chunk)
                calls.append((lo, n_real, sc, pool.submit(pool.next(), _direct_stage, sc)))
            for lo, n_real, sc, future in calls:
                direct, plans = future.result()
                plans = jax.tree_util.tree_map(np.array, plans)  # writable
                # Without the servo stage every scenario that needs it reads SERVO_FAILED.
                need = np.nonzero(plans.status[:n_real] == Status.SERVO_FAILED)[0]
                if need.size:
                    queue.append((lo + need, take(sc, need), take(jax.tree_util.tree_map(np.asarray, direct), need)))
                out.append(jax.tree_util.tree_map(lambda x, n=n_real: x[:n], plans))
            if sum(e[0].size for e in queue) >= chunk:
                run_servo(final=False)
        if queue:
            run_servo(final=True)
        plans = concat(out)
        for idx, full in pending:
            for f, v in zip(Plan._fields, full.result()):
                getattr(plans, f)[idx] = np.asarray(v)[: idx.size]
    finally:
        pool.close()  # also on Ctrl-C: the device threads finish their call and stop
    return plans
