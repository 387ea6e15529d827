"""A plan as the controller executes it, frame by frame: every quantity a viewer draws.

``execute`` runs a plan's segments under their scheme and minimum-time timing, samples the
motion at a fixed step (the camera's frame period times a playback speed, or coarser where
a frame budget demands), and returns per frame the joint values, every joint frame, the
flange and camera poses, the target's pixels (through the camera's lens model), depths and
margins. One call evaluates the whole trajectory (``vmap`` over frames): figures and
animations never loop over FK in Python. It is not a hot path; it favours plain arrays a
host can read over the scalar kernels of the planner (``jaxvis._xla`` rules 1 and 2 matter
at 10^8 samples, not at a few hundred frames).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxvis._types import Array
from jaxvis._xla import safe_div
from jaxvis.kinematics import se3
from jaxvis.kinematics.robot import Robot, fk, fk_frames
from jaxvis.motion.cartesian import cartesian_segments
from jaxvis.motion.timing import frame_times, segment_duration
from jaxvis.planning.direct import segment
from jaxvis.planning.planner import Plan
from jaxvis.planning.problem import PlanConfig, Scenario
from jaxvis.planning.status import Status, failing_waypoints
from jaxvis.vision.camera import Camera, pixel_margin


class Execution(NamedTuple):
    """A plan's executed motion at ``F`` frames (``F`` static; frames past ``valid`` repeat the
    final pose). Frames: ``t_s`` ``(F,)`` s from the start, ``valid`` ``(F,)``, ``segment``
    ``(F,)`` the segment each frame lies on, ``q`` ``(F, n)`` rad, ``joint_frames`` ``(F, n+1,
    4, 4)`` (``fk_frames``: the base and frames 1..n), ``T_base_flange`` and ``T_base_cam``
    ``(F, 4, 4)``, ``uv`` ``(F, N, 2)`` px (distorted, as the image shows it), ``depth`` ``(F,
    N)`` m, ``margin`` ``(F, N)`` px (signed, ``pixel_margin``: the lens's valid radius
    included). The same at the waypoints (start, the interior ones, goal, then the goal
    repeated): ``joint_frames_waypoints`` ``(K, n+1, 4, 4)``, ``T_base_flange_waypoints``,
    ``T_base_cam_waypoints`` ``(K, 4, 4)``, ``uv_waypoints`` ``(K, N, 2)``. ``durations_s`` ``(K - 1,)`` each segment's
    minimum time (0 past the used ones), ``step_s`` the time between frames, ``T_base_obj``
    ``(4, 4)`` and ``points_base`` ``(N, 3)`` the target in the world frame."""

    t_s: Array
    valid: Array
    segment: Array
    q: Array
    joint_frames: Array
    T_base_flange: Array
    T_base_cam: Array
    uv: Array
    depth: Array
    margin: Array
    joint_frames_waypoints: Array
    T_base_flange_waypoints: Array
    T_base_cam_waypoints: Array
    uv_waypoints: Array
    durations_s: Array
    step_s: Array
    T_base_obj: Array
    points_base: Array


def plan_scheme(plan: Plan, cfg: PlanConfig) -> str:
    """Host: the scheme a plan's segments run (a direct move's own; waypoint plans
    ``cfg.waypoint_scheme``)."""
    return cfg.schemes[int(plan.scheme)] if int(plan.status) == Status.DIRECT else cfg.waypoint_scheme


def has_path(plan: Plan) -> bool:
    """Host: whether the plan carries a path to execute (a plan, or the paper method's failing
    waypoints); ``NO_IK``, ``NOT_VISIBLE_AT_ENDS``, ``INVALID`` and ``SERVO_FAILED`` do not."""
    status, paper = int(plan.status), int(plan.paper_status)
    return status in (Status.DIRECT, Status.WAYPOINTS) or bool(failing_waypoints(status, paper))


def execute(robot: Robot, cam: Camera, scenario: Scenario, plan: Plan, cfg: PlanConfig, scheme: str,
            frames: int, speed=1.0, fps=None) -> Execution:
    """The executed motion of ``plan`` (one plan, with a path: see ``has_path``) at ``frames``
    (static) frames; ``scheme`` (static): ``plan_scheme(plan, cfg)``.

    Frames fall every ``step_s = max(speed / fps, duration / (frames - 1))`` seconds of the
    motion (``fps`` traced, default ``cfg.fps``; ``speed`` the playback factor), then one at the
    final pose: the camera's frames played ``speed`` times faster, coarsened only where more
    than ``frames`` would be needed. ``speed = inf`` spreads the frames evenly over the motion.
    """
    if frames < 2:
        raise ValueError(f"frames: need at least 2, got {frames}")
    wp = jnp.asarray(plan.waypoints)
    dt = wp.dtype
    K = wp.shape[0]
    used = jnp.arange(K - 1) < plan.n_waypoints + 1
    if scheme == "cartesian":
        durations = jax.vmap(lambda a, b: segment_duration(robot, "cartesian", a, b)[0])(wp[:-1], wp[1:])
        segs = None
    else:
        segs = jax.vmap(lambda a, b: segment(robot, scheme, a, b, cfg))(wp[:-1], wp[1:])
        durations = segs.duration
    durations = jnp.where(used, durations, 0.0).astype(dt)
    total = jnp.sum(durations)
    fps = jnp.asarray(cfg.fps if fps is None else fps, dt)
    speed = jnp.asarray(speed, dt)
    step = jnp.maximum(jnp.where(jnp.isfinite(speed), speed / fps, 0.0), total / (frames - 1))
    step = jnp.where(step > 0, step, 1.0)  # a zero-length motion: every frame is the final pose
    t, valid, _ = frame_times(total, 1.0 / step, frames)

    # Segment k holds [c_k, c_k + d_k); the final pose sits on the last used segment's end.
    ends = jnp.cumsum(durations)
    k = jnp.minimum(jnp.sum(t[:, None] >= ends[None, :], axis=1), plan.n_waypoints).astype(jnp.int32)
    starts = ends - durations
    s = jnp.clip(safe_div(t - starts[k], durations[k]), 0.0, 1.0)
    s = jnp.where(durations[k] > 0, s, 1.0)
    if segs is None:
        q, _ = cartesian_segments(robot, wp[:-1], wp[1:], s, seg=k)
    else:
        q = jax.vmap(lambda kk, si: jax.tree_util.tree_map(lambda x: x[kk], segs).at(wp[kk], wp[kk + 1], si))(k, s)

    T_base_obj = scenario.T_base_obj(robot)
    points_base = se3.transform_points(T_base_obj, jnp.asarray(scenario.points_obj))
    T_ee_cam = jnp.asarray(scenario.T_ee_cam)

    def view(qi):
        T_flange = fk(robot, qi)
        T_cam = T_flange @ T_ee_cam
        p = se3.transform_points(se3.inverse(T_cam), points_base)
        u, v, m = pixel_margin(cam, p[:, 0], p[:, 1], p[:, 2], cfg.border_px)
        return T_flange, T_cam, jnp.stack([u, v], -1), p[:, 2], m

    T_flange, T_cam, uv, depth, margin = jax.vmap(view)(q)
    T_flange_wp, T_cam_wp, uv_wp, _, _ = jax.vmap(view)(wp)
    frames_of = jax.vmap(lambda qi: fk_frames(robot, qi))
    return Execution(
        t_s=t, valid=valid, segment=k, q=q, joint_frames=frames_of(q),
        T_base_flange=T_flange, T_base_cam=T_cam, uv=uv, depth=depth, margin=margin,
        joint_frames_waypoints=frames_of(wp), T_base_flange_waypoints=T_flange_wp, T_base_cam_waypoints=T_cam_wp, uv_waypoints=uv_wp, durations_s=durations, step_s=step,
        T_base_obj=T_base_obj, points_base=points_base,
    )
