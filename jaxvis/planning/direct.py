"""Direct moves (paper section IV): every IK branch x every scheme, and eq. (7)'s choice.

For one scenario, all the goal's IK branches (8 for the closed forms, ``B`` below) and all
configured interpolation schemes are simulated, sampled densely and at the camera frame rate, and reduced to per-path margins.
The chosen move is the valid branch whose whole dense path keeps every target point inside
the image minus ``border_px``, with the least joint travel ``||q_goal - q_initial||``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxvis._types import Array
from jaxvis.kinematics.ik import ik
from jaxvis.kinematics.robot import Robot, within_limits
from jaxvis.motion.cartesian import cartesian_path
from jaxvis.motion.profiles import dense_s
from jaxvis.motion.segment import Segment
from jaxvis.motion.timing import frame_s, segment_duration
from jaxvis.planning.problem import PlanConfig, Scenario
from jaxvis.scene import margins as cell
from jaxvis.vision.camera import Camera
from jaxvis.vision.visibility import PathMargins, path_margins


class PathReport(NamedTuple):
    """One path (one scheme, one branch); every field has shape ``()`` per path.

    Margins in px; ``first_violation_*`` ``-1`` when the path stays visible and, with a scene,
    unblocked and clear (``first_violation_cause`` a ``scene.margins.Cause``: which constraint
    the first failing sample breaks); ``min_occlusion_m``, ``min_clearance_m`` the least scene
    margins over the dense samples (``inf`` without a scene); ``duration_s``
    the minimum time under the joint limits; ``n_frames`` frames simulated at ``fps``
    (``frames_truncated`` when ``max_frames`` was too small); ``limits_ok`` every dense
    sample within the joint limits; ``path_ok`` every sample feasible (Cartesian IK).
    """

    min_margin: Array
    first_violation_sample: Array
    first_violation_vertex: Array
    first_violation_time_s: Array
    first_violation_cause: Array
    min_occlusion_m: Array
    min_clearance_m: Array
    min_margin_frames: Array
    first_violation_frame: Array
    duration_s: Array
    n_frames: Array
    frames_truncated: Array
    limits_ok: Array
    path_ok: Array

    @property
    def passes(self) -> Array:
        """The whole dense path visible, unblocked, clear and within the joint limits (frames aside)."""
        return ((self.min_margin >= 0) & (self.min_occlusion_m >= 0) & (self.min_clearance_m >= 0)
                & self.limits_ok)


class DirectResult(NamedTuple):
    """All paths of one scenario and the eq. (7) selection.

    ``paths``: a ``PathReport`` whose fields are ``(n_schemes, B)``; ``q_goal`` ``(B, n)``;
    ``branch_valid`` ``(B,)`` (reachable and within limits); ``joint_travel`` ``(B,)`` rad;
    ``visible`` ``(n_schemes, B)``; ``best_branch`` ``(n_schemes,)`` (``-1``: none);
    ``scheme`` / ``branch`` the overall choice (``-1``: no direct move).
    """

    paths: PathReport
    q_goal: Array
    branch_valid: Array
    joint_travel: Array
    visible: Array
    best_branch: Array
    scheme: Array
    branch: Array


def segment(robot: Robot, scheme: str, q0: Array, q1: Array, cfg: PlanConfig) -> Segment:
    """The joint-space segment ``q0 -> q1`` as ``cfg`` runs it (its blend, the robot's limits)."""
    return Segment.create(robot, scheme, q0, q1, cfg.blend)


def _frames(robot, cam, view, q_at_s, ok_at_s, duration, cfg: PlanConfig):
    """Frame-rate sampling of a path: margins at every ``1/fps`` s and the final pose."""
    if not cfg.max_frames:  # switched off: dense samples only
        nan = jnp.full((), jnp.nan, duration.dtype)
        return PathMargins(nan, jnp.int32(-1), jnp.int32(-1)), jnp.int32(0), jnp.asarray(False), jnp.asarray(True)
    s_f, valid_f, truncated = frame_s(duration, cfg.fps, cfg.max_frames)
    # The image at the frame rate; the scene's margins are a property of the continuous path,
    # which the dense samples check.
    frames = path_margins(robot, cam, view.image, lambda i: q_at_s(s_f[i]), cfg.max_frames, cfg.border_px, valid_f)
    ok = True if ok_at_s is None else jnp.all(ok_at_s(s_f) | ~valid_f)
    return frames, jnp.sum(valid_f.astype(jnp.int32)), truncated, jnp.asarray(ok)


def _report(robot, cam, view, q_at, q_at_s, ok_dense, ok_at_s, duration, cfg: PlanConfig) -> PathReport:
    view = cell.as_view(view)
    s_dense = dense_s(cfg.samples, duration.dtype)
    dense = cell.path_margins(robot, cam, view, q_at, cfg.samples, cfg.border_px)
    # Joint limits along the path: Cartesian and Hermite paths may leave them between ends.
    limits_ok = jnp.all(jax.vmap(lambda i: within_limits(robot, q_at(i)))(jnp.arange(cfg.samples)))
    frames, n_frames, truncated, frames_ok = _frames(robot, cam, view, q_at_s, ok_at_s, duration, cfg)
    first = dense.first_violation
    return PathReport(
        min_margin=dense.min_margin,
        first_violation_sample=first,
        first_violation_vertex=dense.vertex,
        first_violation_time_s=jnp.where(first >= 0, s_dense[jnp.maximum(first, 0)] * duration, -1.0),
        first_violation_cause=dense.cause,
        min_occlusion_m=dense.min_occlusion_m,
        min_clearance_m=dense.min_clearance_m,
        min_margin_frames=frames.min_margin,
        first_violation_frame=frames.first_violation,
        duration_s=duration,
        n_frames=n_frames,
        frames_truncated=truncated,
        limits_ok=limits_ok,
        path_ok=jnp.all(ok_dense) & frames_ok,
    )


def segment_report(robot, cam, view, q0, q1, seg: Segment, cfg: PlanConfig) -> PathReport:
    """One joint-space segment: joint values are computed inside the fused margin kernel."""
    s_dense = dense_s(cfg.samples, q0.dtype)
    q_at_s = lambda si: seg.at(q0, q1, si)
    return _report(robot, cam, view, lambda i: q_at_s(s_dense[i]), q_at_s, True, None, seg.duration, cfg)


def _cartesian_report(robot, cam, view, q0, q1, cfg: PlanConfig) -> PathReport:
    """One Cartesian segment: IK per sample, so the dense path is computed once as an array."""
    s_dense = dense_s(cfg.samples, q0.dtype)
    qs, ok = cartesian_path(robot, q0, q1, s_dense)
    T, _ = segment_duration(robot, "cartesian", q0, q1, s=s_dense, q_path=qs)
    # Frames sit between dense samples: joint values there by interpolating the dense path.
    def q_at_s(si):
        x = si * (cfg.samples - 1)
        k = jnp.clip(jnp.floor(x).astype(jnp.int32), 0, cfg.samples - 2)
        w = x - k
        return (1 - w) * qs[k] + w * qs[k + 1]

    ok_at_s = lambda s_f: ok[jnp.clip(jnp.round(s_f * (cfg.samples - 1)).astype(jnp.int32), 0, cfg.samples - 1)]
    return _report(robot, cam, view, lambda i: qs[i], q_at_s, ok, ok_at_s, T, cfg)


def evaluate_path(
    robot: Robot, cam: Camera, view, scheme: str, q0: Array, q1: Array, cfg: PlanConfig
) -> PathReport:
    """Simulate one segment ``q0 -> q1`` under ``scheme`` and reduce its margins. ``view``:
    ``scene.margins.scenario_view`` (the image and the scenario's scene) or
    ``vision.prepare_view`` (the image alone).

    Dense: ``cfg.samples`` evenly spaced in normalized time. Frames: every ``1/fps`` s of the
    minimum-time execution plus the final pose (skipped when ``cfg.max_frames == 0``);
    Cartesian frames use the dense IK path interpolated between samples.
    """
    if scheme == "cartesian":
        return _cartesian_report(robot, cam, view, q0, q1, cfg)
    return segment_report(robot, cam, view, q0, q1, segment(robot, scheme, q0, q1, cfg), cfg)


def dense_samples(robot: Robot, scheme: str, q0: Array, q1: Array, cfg: PlanConfig) -> tuple[Array, Array]:
    """The configurations ``(cfg.samples, n)`` at which ``evaluate_path`` checks the segment
    ``q0 -> q1`` under ``scheme``, and which of them exist ``(cfg.samples,)`` (a Cartesian
    sample whose IK fails does not)."""
    s_dense = dense_s(cfg.samples, q0.dtype)
    if scheme == "cartesian":
        return cartesian_path(robot, q0, q1, s_dense)
    seg = segment(robot, scheme, q0, q1, cfg)
    return jax.vmap(lambda si: seg.at(q0, q1, si))(s_dense), jnp.ones(s_dense.shape, bool)


def select(visible: Array, joint_travel: Array) -> tuple[Array, Array, Array]:
    """Eq. (7): per scheme the visible branch of least travel, and the overall choice.

    Ties go to the lower branch index, then to the earlier scheme. Returns
    ``(best_branch (n_schemes,), scheme (), branch ())`` with ``-1`` for none.
    """
    cost = jnp.where(visible, joint_travel[None, :], jnp.inf)
    best = jnp.argmin(cost, axis=1).astype(jnp.int32)
    best_cost = jnp.min(cost, axis=1)
    best = jnp.where(jnp.isfinite(best_cost), best, -1)
    k = jnp.argmin(best_cost).astype(jnp.int32)
    found = jnp.isfinite(best_cost[k])
    return best, jnp.where(found, k, -1), jnp.where(found, best[k], -1)


def evaluate_direct(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig) -> DirectResult:
    """Every branch x scheme path of one scenario, and the eq. (7) choice (jittable, vmappable)."""
    T_base_obj = scenario.T_base_obj(robot)
    view = cell.scenario_view(robot, scenario, T_base_obj)
    q0 = jnp.asarray(scenario.q_initial)
    sol = ik(robot, scenario.T_base_ee_goal(robot), q_ref=q0)
    q_goal = sol.q
    joint = [sch for sch in cfg.schemes if sch != "cartesian"]
    reports = {}
    if joint:
        segs = [jax.vmap(lambda q1, sch=sch: segment(robot, sch, q0, q1, cfg))(q_goal) for sch in joint]
        segs = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *segs)  # (K * B, ...)
        q1s = jnp.tile(q_goal, (len(joint), 1))
        flat = jax.vmap(lambda q1, seg: segment_report(robot, cam, view, q0, q1, seg, cfg))(q1s, segs)
        B = q_goal.shape[0]  # the IK's branch count: 8 for the closed forms
        for k, sch in enumerate(joint):
            reports[sch] = jax.tree_util.tree_map(lambda x, k=k: x[B * k : B * (k + 1)], flat)
    if "cartesian" in cfg.schemes:
        reports["cartesian"] = jax.vmap(lambda q1: _cartesian_report(robot, cam, view, q0, q1, cfg))(q_goal)
    paths = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *[reports[sch] for sch in cfg.schemes])
    travel = jnp.linalg.norm(q_goal - q0, axis=-1)
    visible = sol.valid[None, :] & paths.passes & paths.path_ok
    best, scheme, branch = select(visible, travel)
    return DirectResult(
        paths=paths,
        q_goal=q_goal,
        branch_valid=sol.valid,
        joint_travel=travel,
        visible=visible,
        best_branch=best,
        scheme=scheme,
        branch=branch,
    )
