"""Visibility of the target's points from the camera on the arm: the innermost kernel.

``visibility_margin`` is evaluated billions of times in studies, so it is written with the
scalar kernels of ``se3`` (no tiny matmuls, no per-link 4x4 stacks) and everything that does
not depend on ``q`` is computed first, on unbatched values, so ``vmap`` runs it once.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxvis._types import Array
from jaxvis._xla import materialize
from jaxvis.kinematics import se3
from jaxvis.kinematics.robot import Robot, fk_links_rt
from jaxvis.vision.camera import Camera, point_margin


def prepare_view(robot: Robot, T_ee_cam: Array, T_base_obj: Array, points_obj: Array):
    """The ``q``-independent part of a view: ``(T_cam_flange, points in the link-0 frame)``.

    ``T_ee_cam`` is the camera on the flange (hand-eye), ``T_base_obj`` the target in the
    world frame, ``points_obj`` ``(N, 3)`` the target's points in its own frame.
    """
    T_flange_cam = se3.rt_compose(se3.rt_from_matrix(robot.T_tool), se3.rt_from_matrix(T_ee_cam))
    T_0_obj = se3.rt_compose(se3.rt_inverse(se3.rt_from_matrix(robot.T_base)), se3.rt_from_matrix(T_base_obj))
    points_obj = jnp.asarray(points_obj)
    p0 = se3.rt_apply(T_0_obj, points_obj[:, 0], points_obj[:, 1], points_obj[:, 2])
    return se3.rt_inverse(T_flange_cam), p0


def points_in_camera(robot: Robot, view, q: Array) -> list:
    """Target points in the camera frame at ``q``: a list of N ``(x, y, z)`` scalar triples.

    One triple per point (a Python loop over the static point count), not ``(N,)`` vectors
    (``jaxvis._xla`` rule 1: a vector would recompute the FK for every point).
    """
    T_cam_flange, p0 = view
    T_0_6 = fk_links_rt(robot, q)
    T_cam_0 = se3.rt_compose(T_cam_flange, se3.rt_inverse(T_0_6))
    X, Y, Z = p0
    return [se3.rt_apply(T_cam_0, X[k], Y[k], Z[k]) for k in range(X.shape[0])]


def point_margins(robot: Robot, cam: Camera, view, q: Array, border_px) -> list:
    """Signed margin (px) of each target point at ``q``, as a list of N scalars."""
    return [point_margin(cam, x, y, z, border_px) for x, y, z in points_in_camera(robot, view, q)]


def pose_margin(cam: Camera, T_cam_obj: Array, points_obj: Array, border_px) -> Array:
    """Minimum signed margin ``()`` px of the target points seen from the relative pose
    ``T_cam_obj`` (no robot: e.g. a goal view, or a drawn camera pose)."""
    p = se3.transform_points(jnp.asarray(T_cam_obj), jnp.asarray(points_obj))
    return jnp.min(point_margin(cam, p[:, 0], p[:, 1], p[:, 2], border_px))


def margins_at(robot: Robot, cam: Camera, view, q: Array, border_px) -> Array:
    """Signed margins ``(N,)`` px of every target point at configuration ``q``."""
    return jnp.stack(point_margins(robot, cam, view, q, border_px))


def min_margin_at(robot: Robot, cam: Camera, view, q: Array, border_px) -> Array:
    """Minimum signed margin ``()`` px over the target points at ``q`` (elementwise chain)."""
    ms = point_margins(robot, cam, view, q, border_px)
    out = ms[0]
    for m in ms[1:]:
        out = jnp.minimum(out, m)
    return out


def visibility_margin(
    robot: Robot, cam: Camera, T_ee_cam: Array, T_base_obj: Array, points_obj: Array, q: Array, border_px
) -> Array:
    """Minimum signed margin ``()`` px over the target points at one configuration ``q`` ``(n,)``.

    ``>= 0``: every point is inside the image shrunk by ``border_px``; ``< 0``: at least one
    is outside, and a point behind the camera gives about ``BEHIND_MARGIN_PX``.
    """
    view = prepare_view(robot, T_ee_cam, T_base_obj, points_obj)
    return min_margin_at(robot, cam, view, q, border_px)


# --------------------------------------------------------------------------- along paths


def first_least(values: list) -> tuple[Array, Array]:
    """``(least, index of the first that attains it)`` of a list of scalars: a select chain, no argmin."""
    best, idx = values[0], jnp.zeros((), jnp.int32)
    for k, m in enumerate(values[1:], start=1):
        take = m < best
        best = jnp.where(take, m, best)
        idx = jnp.where(take, k, idx)
    return best, idx


def worst_point(robot: Robot, cam: Camera, view, q: Array, border_px) -> tuple[Array, Array]:
    """``(min margin px, index of the point that attains it)`` at ``q``; select chain, no argmin."""
    return first_least(point_margins(robot, cam, view, q, border_px))


class PathMargins(NamedTuple):
    """Reduction of a sampled path's margins.

    ``min_margin`` px over the valid samples (``inf`` if none); ``first_violation`` index of
    the first valid sample with margin < 0 (``-1`` if none); ``vertex`` the target point
    that violates there (``-1`` if none).
    """

    min_margin: Array
    first_violation: Array
    vertex: Array


def block_size(S: int) -> int:
    """The block of ``path_margins``' first-violation search: the largest of 16, 8, 4, 2 dividing ``S``."""
    for b in (16, 8, 4, 2):
        if S % b == 0:
            return b
    return 1


def path_margins(
    robot: Robot, cam: Camera, view, q_at, S: int, border_px, valid: Array | None = None
) -> PathMargins:
    """Margins along a path of ``S`` (static) samples; ``q_at(i)`` gives sample i's ``(n,)`` q.

    ``q_at`` is usually an interpolation evaluated at ``s[i]``, so the joint values are
    computed inside the fused per-sample kernel and never stored.

    Cost is one kernel evaluation per sample plus one block of 16: the samples are reduced
    to block minima in a single fused pass (only the minimum is needed to decide
    visibility), and the first violation and its vertex are then found by re-evaluating
    only the first violating block. Computing the diagnostics as further reductions over
    all samples made XLA re-run the whole per-sample kernel for each (2-5x slower).
    """
    B = block_size(S)
    nb = S // B
    if valid is None:
        valid = jnp.ones((S,), bool)
    idx = jnp.arange(S, dtype=jnp.int32)
    m = jax.vmap(lambda i: min_margin_at(robot, cam, view, q_at(i), border_px))(idx)
    m = jnp.where(valid, materialize(m), jnp.inf)  # jaxvis._xla rule 10
    m_block = jnp.min(m.reshape(nb, B), axis=1)
    min_margin = jnp.min(m_block)
    kb = jnp.argmax(m_block < 0).astype(jnp.int32)  # first violating block (0 if none)
    found = m_block[kb] < 0
    idx_b = kb * B + jnp.arange(B, dtype=jnp.int32)
    valid_b = jax.lax.dynamic_slice(valid, (kb * B,), (B,))
    mm, vv = jax.vmap(lambda i: worst_point(robot, cam, view, q_at(i), border_px))(idx_b)
    bad = (mm < 0) & valid_b
    k_in = jnp.argmax(bad).astype(jnp.int32)
    return PathMargins(
        min_margin=min_margin,
        first_violation=jnp.where(found, kb * B + k_in, -1),
        vertex=jnp.where(found, vv[k_in], -1),
    )
