"""The arm's body: capsules, one or two per link along the kinematic chain and the camera's
mount, and the camera body as a box, in the link-0 frame at a configuration ``q``.

A link of a DH table runs through the two offsets that reach the next joint (``d`` along the
joint's axis, ``a`` along the common normal, in the table's order), so a link with both is an
"L" of two capsules; a chain link (``Robot.from_chain``/URDF) is the segment from one joint's
point to the next. Each segment carries the index of the body it is fixed to: body ``k`` is the
one joint ``k`` moves (1-based; the base column of a standard table is body 1, the flange and
the camera mount body ``n``). The offsets ``d``, ``a`` are traced leaves, so a zero offset is a
zero-length capsule (a sphere) rather than a segment left out: one executable serves any table.

Everything is scalar triples (``jaxvis._xla`` rule 1): the segments come out of the same pass
over the joints that the visibility kernel's FK makes.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxvis._xla import ident, sincos
from jaxvis.kinematics import se3
from jaxvis.kinematics.robot import LINK_RADIUS_M, Robot, axis_entries, joint_step

#: Default camera body (m), a box: width (x), height (y) and length behind the optical centre
#: (-z) of an industrial machine-vision camera with its lens.
CAMERA_SIZE_M = (0.06, 0.06, 0.10)


class Segment(NamedTuple):
    """A body segment: ends ``a``, ``b`` (scalar triples, link-0 frame, m) and the static index
    ``body`` of the link it is fixed to (1..n; ``n + 1`` for the camera body)."""

    a: tuple
    b: tuple
    body: int


def link_radii(robot: Robot, override=None):
    """Each body's capsule radius ``(n,)`` m: ``override`` (a ``Scene``'s ``link_radius_m``, one
    value or one per joint) where given, else the robot's own, else ``LINK_RADIUS_M``."""
    r = override if override is not None else robot.link_radius_m
    like = jnp.asarray(robot.qlim).dtype
    return jnp.broadcast_to(jnp.asarray(LINK_RADIUS_M if r is None else r, like), (robot.n,))


def _add(u, v, k=1.0):
    return tuple(u[i] + k * v[i] for i in range(3))


def _kept(T: se3.Rt, keep) -> se3.Rt:
    return se3.Rt(tuple(map(keep, T.R)), tuple(map(keep, T.p)))


def arm_segments(robot: Robot, q, T_flange_cam: se3.Rt, keep=ident) -> tuple[list, se3.Rt]:
    """The arm's segments at ``q`` ``(n,)`` rad and the camera pose ``T_0_cam`` (link-0 frame).

    The list runs base to camera: per joint its link's segments, then flange -> camera centre
    (the mount, body ``n``); the camera body itself (``camera_axis``) is not in it.
    ``T_flange_cam``: the hand-eye transform, the camera in the tool frame (after ``T_tool``).
    ``keep`` (``jaxvis._xla.keeper``) materializes each joint's frame as the chain goes: a
    caller that keeps the segments needs it, since each kept value is a loop of its own that
    would otherwise recompute the chain up to it (rule 3).
    """
    theta = q + robot.offset
    like = theta[0]
    T = None
    prev = (0.0 * like, 0.0 * like, 0.0 * like)
    segs = []
    for i in range(robot.n):
        sc = tuple(map(keep, sincos(theta[i])))
        T_next, z, o = joint_step(robot, T, i, theta[i], sc)
        T_next = _kept(T_next, keep)
        z, o = axis_entries(z, like), axis_entries(o, like)
        end = T_next.p
        if robot.convention == "standard":  # Rz(theta) Tz(d) Tx(a): d along the axis, then a
            corner = _add(o, z, robot.d[i])
            segs += [Segment(o, corner, i + 1), Segment(corner, end, i + 1)]
        elif robot.convention == "modified":  # Tx(a_{i-1}) (fixed to the previous link), Tz(d_i)
            segs += [Segment(prev, o, max(i, 1)), Segment(o, end, i + 1)]
        else:  # a chain: the fixed offset to the joint, on the previous link
            segs.append(Segment(prev, o, max(i, 1)))
        prev, T = end, T_next
    T_0_flange = _kept(se3.rt_compose(T, se3.rt_from_matrix(robot.T_tool)), keep)
    segs.append(Segment(prev, T_0_flange.p, robot.n))  # the last frame -> the flange (the tool)
    T_0_cam = _kept(se3.rt_compose(T_0_flange, T_flange_cam), keep)
    segs.append(Segment(T_0_flange.p, T_0_cam.p, robot.n))
    return segs, T_0_cam


def camera_axis(T_0_cam: se3.Rt, length_m) -> tuple[tuple, tuple]:
    """The camera body's axis: from the optical centre back ``length_m`` along -z."""
    back = (T_0_cam.R[2], T_0_cam.R[5], T_0_cam.R[8])
    return T_0_cam.p, _add(T_0_cam.p, back, -length_m)


def camera_box(T_0_cam: se3.Rt, size_m) -> tuple[tuple, tuple, tuple]:
    """The camera body as ``geometry.box_frame3``'s box ``(R, centre, half-extents)``: the
    camera's axes, ``size_m = (width, height, length)`` (m) across x, y and behind the optical
    centre along -z (the lens's front is the centre: the sight lines start there)."""
    w, h, length = size_m[0], size_m[1], size_m[2]
    return T_0_cam.R, camera_axis(T_0_cam, 0.5 * length)[1], (0.5 * w, 0.5 * h, 0.5 * length)
