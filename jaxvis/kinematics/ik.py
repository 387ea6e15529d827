"""Inverse kinematics, every branch at once: closed forms for 6R arms with a spherical wrist
(below), for Universal Robots' three parallel axes (``_ik_three_parallel``) and for 7-joint arms
of the Panda's structure at a grid of joint-7 values (``ik_free_q7``); a numeric multi-start
solver for every other serial arm (``NumericIK``). ``ik_solver`` says which an arm gets.

Spherical wrist (the CRS A465, the Puma): standard DH with ``alpha = (+-90, 0, +-90, +-90,
+-90, 0)`` degrees and ``a4 = a5 = a6 = d5 = 0`` (the wrist axes meet in a point); a
shoulder offset ``d2 + d3`` and a forearm offset ``a3`` are allowed (the Puma has both).

Branch order, index ``b = 4 * shoulder + 2 * elbow + wrist``:

* shoulder 0 "front": the wrist centre is ahead of the shoulder along joint 1's heading
  (``r > 0`` below); 1 "back": joint 1 turned about half a turn, the arm reaching back.
* elbow 0 / 1: the two solutions of the planar shoulder-elbow triangle; whether that is
  "up" or "down" depends on the shoulder branch, see ``branch_labels``.
* wrist 0 "noflip": ``theta5`` in ``[0, pi]``; 1 "flip": ``theta5`` in ``[-pi, 0]``, i.e.
  ``(q4 + pi, -q5, q6 + pi)``.

Every branch is always returned with finite numbers: a branch that cannot reach the pose
gets clamped square roots / arccosines and ``reachable = False``, never NaN.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis._types import Array
from jaxvis._xla import (
    add_diag,
    atan2,
    chol,
    chol_solve,
    dot,
    fill,
    fold_add,
    fold_mul,
    gram,
    keeper,
    safe_sqrt,
    sincos,
    trace,
    wrap_angle,
)
from jaxvis.kinematics import se3
from jaxvis.kinematics.ik_seeds import SeedTable, build_seed_table, halton_starts, table_starts
from jaxvis.kinematics.robot import Robot, _trig, axis_entries, fk, jacobian, joint_axes, joint_step
from jaxvis.kinematics.se3 import Rt

# Branch signs for b = 4*shoulder + 2*elbow + wrist, +1 for index 0 (as looped in ``ik``).
_SHOULDER = np.array([1, 1, 1, 1, -1, -1, -1, -1], dtype=float)
_ELBOW = np.array([1, 1, -1, -1, 1, 1, -1, -1], dtype=float)
_WRIST = np.array([1, -1, 1, -1, 1, -1, 1, -1], dtype=float)


_TWO_PI = 2 * np.pi


def _expand(vals, n=8):
    """Unique per-level values -> ``n`` branches: for the closed forms' 8, 2 entries per shoulder
    (b // 4), 4 per (shoulder, elbow) (b // 2), or 8; the numeric solver's ``n`` are all distinct."""
    k = n // len(vals)
    return [vals[b // k] for b in range(n)]


def _stack_q(cols):
    """n tuples of 8 arrays ``(...)`` -> ``(..., 8, n)``."""
    return jnp.stack([jnp.stack(c, axis=-1) for c in cols], axis=-1)


@jax.custom_batching.custom_vmap
def _stack_q_batched(cols):
    return _stack_q(cols)


@_stack_q_batched.def_vmap
def _stack_q_vmap(axis_size, in_batched, cols):
    # jaxvis._xla rule 8. Vmapped, ``_stack_q`` is one batch-first (N, 8, 6) XLA CPU loop that also
    # computes every operand one element at a time (scalar code). Stacked batch-last, (6, 8, N), it
    # is the fusion of vmap(out_axes=-1): vectorized runs per operand, the same bits. The transpose
    # to (N, 8, 6) must stay a separate loop: XLA fuses a producer into its only user (and drops
    # optimization_barrier on CPU) but does not duplicate it into two, here the two batch halves.
    # float64: the scalar loop is about as fast and the extra pass costs more; left as it was.
    if not any(jax.tree_util.tree_leaves(in_batched)):
        return _stack_q(cols), False
    cols = jax.tree_util.tree_map(lambda x, b: x if b else jnp.broadcast_to(x, (axis_size, *x.shape)), cols,
                                  in_batched[0])
    if cols[0][0].dtype.itemsize > 4:
        return jax.vmap(_stack_q)(cols), True
    y = jnp.stack([jnp.stack(c) for c in cols])  # (n, 8, N, ...)
    h = axis_size // 2
    halves = (slice(None, h), slice(h, None))
    return jnp.concatenate([jnp.moveaxis(y[:, :, i], (0, 1), (-1, -2)) for i in halves]), True


@jax.custom_jvp
def _stack_q_fast(cols):
    """``_stack_q``, batch-last under ``vmap``; custom_vmap has no reverse mode, so tangents stack plainly."""
    return _stack_q_batched(cols)


@_stack_q_fast.defjvp
def _stack_q_fast_jvp(primals, tangents):
    return _stack_q_batched(*primals), _stack_q(*tangents)


class IKSolution(NamedTuple):
    """All 8 branches of one pose, stored without duplicates (see the properties for (..., 8) arrays).

    ``branch_joints[j]``: joint ``j``'s values, one array per distinct value: 2 (per shoulder) for
    joint 1, 4 (per shoulder/elbow) for joints 2-3, 8 for joints 4-6 (8 for all after polishing).
    ``branch_reachable``: 2 (per shoulder) or 8 arrays; ``branch_within_limits``: 8 arrays.
    Why: XLA CPU emits one loop per output and recomputes the chain behind each output; separate
    (...)-shaped outputs vectorize and a duplicate would cost a copy. Stack after ``jit``.
    """

    branch_joints: tuple
    branch_reachable: tuple
    branch_within_limits: tuple

    #: Every solution of the pose is among the branches (a closed form). ``NumericIKSolution``
    #: says False: a multi-start search may miss one.
    complete = True

    @property
    def n_branches(self) -> int:
        """Branch count (static): 8 for the closed forms, ``NumericIK.branches`` otherwise."""
        return len(self.branch_within_limits)

    @property
    def joints(self) -> tuple:
        """n arrays ``(..., B)``, joint-major (``B = n_branches``)."""
        return tuple(jnp.stack(_expand(v, self.n_branches), axis=-1) for v in self.branch_joints)

    @property
    def q(self) -> Array:
        """Joint values ``(..., B, n)`` rad."""
        return _stack_q_fast(tuple(tuple(_expand(v, self.n_branches)) for v in self.branch_joints))

    @property
    def reachable(self) -> Array:
        return jnp.stack(_expand(self.branch_reachable, self.n_branches), axis=-1)

    @property
    def within_limits(self) -> Array:
        return jnp.stack(self.branch_within_limits, axis=-1)

    @property
    def valid(self) -> Array:
        reach = _expand(self.branch_reachable, self.n_branches)
        return jnp.stack([r & w for r, w in zip(reach, self.branch_within_limits)], axis=-1)


class NumericIKSolution(IKSolution):
    """An ``IKSolution`` from the numeric solver: ``reachable[b]`` says branch b holds a
    distinct solution found in the joint limits; ``complete`` is False (it may miss some)."""

    __slots__ = ()
    complete = False


def _into_limits(q, lo, hi):
    """``shift_into_limits(q, lo, hi, q)`` for a wrapped ``q``: q, else q - 2 pi, else q + 2 pi."""
    cm = q + (-_TWO_PI)
    cp = q + _TWO_PI
    i0 = (q >= lo) & (q <= hi)
    im = (cm >= lo) & (cm <= hi)
    ip = (cp >= lo) & (cp <= hi)
    return jnp.where(i0, q, jnp.where(im, cm, jnp.where(ip, cp, q)))


def ik(robot: Robot, T_base_flange: Array, q_ref: Array | None = None, polish_steps: int = 0) -> IKSolution:
    """All IK branches of a flange pose ``(4, 4)`` (world frame, like ``fk``): the 8 of a closed
    form where the arm has one (``ik_solver``); for the Panda's structure the 8 at each of
    ``FREE_Q7_VALUES`` values of joint 7 spread through its limits, ``q_ref``'s first where
    given (``free_q7_grid``, ``ik_free_q7``: 64 branches); else ``NumericIK.branches`` from
    the numeric multi-start solver (a ``NumericIKSolution``, ``complete = False``; see
    ``_ik_numeric``).

    ``q_ref`` ``(n,)``: where a joint may be shifted by whole turns and still lie in its
    limits, the value nearest ``q_ref`` is returned (default: the wrapped value if it is in
    limits, else the first in-limit shift). ``polish_steps`` (static): damped Newton steps
    on each reachable branch; the closed form is already at the dtype's resolution (float32
    round trips ~3e-7), so this matters only where the pose comes from a perturbed model.

    Trigonometric functions of th1..th5 come from the geometry algebraically; the only
    transcendental calls are the atan2s that produce joint values. Each distinct value is
    computed once: th1 per shoulder branch, th2/th3 per (shoulder, elbow), the wrist per
    branch; the wrist flip is the second root of the same equations.
    """
    check_supported(robot)
    T = jnp.asarray(T_base_flange)
    if not isinstance(robot.qlim, jax.core.Tracer):
        check_closed_form(robot)  # concrete lengths (a host call): check them here too
        # A robot closed over as a constant: XLA would fold its numbers into the solve, which
        # then fuses worse (unstacked solution 5.5 -> 7.8 M poses/s with the barrier) and folds
        # ``keep``'s runtime one away. The barrier keeps them runtime values, as when traced.
        robot = jax.lax.optimization_barrier(robot)
    solver = ik_solver(robot)
    if solver == "numeric":
        return _ik_numeric(robot, T, q_ref, polish_steps, _numeric_cfg(robot))
    if solver == "free_q7":
        return ik_free_q7(robot, T, free_q7_grid(robot, q_ref=q_ref), q_ref, polish_steps)
    solve = _ik_three_parallel if solver == "three_parallel" else _ik_spherical
    return solve(robot, T, q_ref, polish_steps)


def _flange_in_link0(robot: Robot, T: Array) -> Rt:
    """``T_base^-1 T T_tool^-1``: the last link frame in the link-0 frame, as scalars."""
    return se3.rt_compose(
        se3.rt_inverse(se3.rt_from_matrix(robot.T_base)),
        se3.rt_compose(se3.rt_from_matrix(T), se3.rt_inverse(se3.rt_from_matrix(robot.T_tool))),
    )


def _joint_fn(robot: Robot, q_ref, keep):
    """``joint(th, j)``: a solved angle as joint j's value (offset removed, wrapped, shifted into
    the limits or nearest ``q_ref``), kept (an output and read by within_limits)."""
    lo, hi, off = robot.qlim[:, 0], robot.qlim[:, 1], robot.offset

    def joint(th, j):
        qj = wrap_angle(th - off[j])
        if q_ref is None:
            qj = _into_limits(qj, lo[j], hi[j])
        else:
            qj = shift_into_limits(qj, lo[j], hi[j], jnp.asarray(q_ref, qj.dtype)[j])
        return keep(qj)

    return joint


def _solution(robot: Robot, T: Array, BJ: tuple, reach: list, polish_steps: int) -> IKSolution:
    """The ``IKSolution`` of per-level joint values ``BJ`` and reach flags (2, 4 or 8 arrays)."""
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    if polish_steps:
        q0 = jnp.stack([jnp.stack(_expand(v), axis=-1) for v in BJ], axis=-1)
        rb = jnp.stack(_expand(reach), axis=-1)
        return _polished(robot, T, q0, rb, polish_steps, IKSolution)
    return IKSolution(BJ, tuple(reach), _in_limits(BJ, lo, hi))


def _polished(robot: Robot, T: Array, q0: Array, rb: Array, steps: int, cls) -> IKSolution:
    """``cls`` of the branches ``q0`` ``(B, n)`` after ``steps`` damped Newton steps on the
    reachable ones (``rb`` ``(B,)``), one array per branch and joint."""
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    q = jnp.where(rb[:, None], _polish(robot, T, q0, steps), q0)
    inl = jnp.all((q >= lo) & (q <= hi), axis=-1)
    nb = q.shape[0]
    return cls(tuple(tuple(q[b, j] for b in range(nb)) for j in range(robot.n)),
               tuple(rb[b] for b in range(nb)), tuple(inl[b] for b in range(nb)))


def _in_limits(BJ: tuple, lo, hi) -> tuple:
    """The 8 branches' within-limits masks of per-level joint values ``BJ`` (1, 2, 4 or 8 a joint)."""
    inlim = []
    for b in range(8):
        m = True
        for j, v in enumerate(BJ):
            qj = v[b // (8 // len(v))]
            m = m & (qj >= lo[j]) & (qj <= hi[j])
        inlim.append(m)
    return tuple(inlim)


def _ik_spherical(robot: Robot, T: Array, q_ref, polish_steps: int) -> IKSolution:
    """The spherical-wrist closed form (module notes), branch ``b = 4 shoulder + 2 elbow + wrist``."""
    dt = T.dtype
    al = robot.alpha
    sa1, sa3, sa4, sa5 = (_trig(al[i])[1] for i in (0, 2, 3, 4))
    c6a, s6a = _trig(al[5])
    d, a = robot.d, robot.a
    keep = keeper(d[0])  # jaxvis._xla rule 3: values that feed many outputs, materialized once

    R, p06 = _flange_in_link0(robot, T)
    # Wrist centre: back off d6 along z5 = R06 @ (0, s_alpha6, c_alpha6).
    z5 = [fold_add(fold_mul(R[3 * i + 1], s6a), fold_mul(R[3 * i + 2], c6a)) for i in range(3)]
    px, py, pz = (keep(p06[i] - d[5] * z5[i]) for i in range(3))
    x6 = tuple(keep(R[3 * i]) for i in range(3))  # R06 column 0
    z6 = tuple(keep(R[3 * i + 2]) for i in range(3))  # R06 column 2
    joint = _joint_fn(robot, q_ref, keep)

    D = d[1] + d[2]  # shoulder offset
    rho2 = px * px + py * py
    r2 = rho2 - D * D
    reach_sh = r2 >= 0
    sq = safe_sqrt(r2)
    bb = -sa1 * D
    pos = rho2 > 0
    inv_rho2 = 1.0 / jnp.where(pos, rho2, 1.0)
    L3 = jnp.sqrt(a[2] ** 2 + d[3] ** 2)
    cphi, sphi = a[2] / L3, d[3] * sa3 / L3
    y1 = (pz - d[0]) * sa1
    J1, J2, J3, J4, J5, J6, reach = [], [], [], [], [], [], []
    for S in (1.0, -1.0):
        # Joint 1: (px, py) = Rz(th1) (r, -s1 D).
        r = sq if S > 0 else -sq
        c1 = keep(jnp.where(pos, (r * px + bb * py) * inv_rho2, 1.0))
        s1 = keep(jnp.where(pos, (r * py - bb * px) * inv_rho2, 0.0))
        J1.append(joint(atan2(s1, c1), 0))
        # Joints 2, 3: planar two-link problem in frame 1.
        x1 = r - a[0]
        K = (x1 * x1 + y1 * y1 - a[1] ** 2 - L3**2) / (2 * a[1] * L3)
        # A stretched elbow gives |K| = 1 up to rounding: accept a few ulps beyond 1.
        reach.append(reach_sh & (jnp.abs(K) <= 1 + 64 * jnp.finfo(dt).eps))
        Kc = keep(jnp.clip(K, -1.0, 1.0))
        sgp = keep(jnp.sqrt(jnp.maximum(1 - Kc * Kc, 0.0)))
        ax = a[1] + L3 * Kc
        rho1 = ax * ax + (L3 * sgp) ** 2
        inv_rho1 = 1.0 / jnp.where(rho1 > 0, rho1, 1.0)
        # R36 = R03^T R06 with R03 = Rz(th1) Rx(al1) Rz(th2 + th3) Rx(al3) (alpha2 = 0); only
        # columns 2 and 0 are needed. First factor (Rz(th1) Rx(al1))^T, per shoulder:
        uz = (c1 * z6[0] + s1 * z6[1], sa1 * z6[2], sa1 * (s1 * z6[0] - c1 * z6[1]))
        ux = (c1 * x6[0] + s1 * x6[1], sa1 * x6[2], sa1 * (s1 * x6[0] - c1 * x6[1]))
        r23 = keep(sa3 * uz[2])  # kept: th4 and th6 must see one rounding of it (near q5 = 0)
        R10 = sa3 * ux[2]
        for E in (1.0, -1.0):
            sg = sgp if E > 0 else -sgp
            ay = L3 * sg
            c2 = (ax * x1 + ay * y1) * inv_rho1
            s2 = (ax * y1 - ay * x1) * inv_rho1
            c3 = cphi * Kc - sphi * sg
            s3 = sphi * Kc + cphi * sg
            J2.append(joint(atan2(s2, c2), 1))
            J3.append(joint(atan2(s3, c3), 2))
            c23 = keep(c2 * c3 - s2 * s3)
            s23 = keep(s2 * c3 + c2 * s3)
            r13 = keep(c23 * uz[0] + s23 * uz[1])
            r33 = sa3 * (s23 * uz[0] - c23 * uz[1])
            R00 = c23 * ux[0] + s23 * ux[1]
            R20 = sa3 * (s23 * ux[0] - c23 * ux[1])
            c5 = -r33 * (sa4 * sa5)
            for wi, W in enumerate((1.0, -1.0)):
                # Operand order differs per wrist branch so CSE keeps one sqrt per consumer.
                n52 = r13 * r13 + r23 * r23 if wi == 0 else r23 * r23 + r13 * r13
                regular = n52 > 1e-24  # |sin th5| > 1e-12
                sn5 = W * jnp.sqrt(n52)
                y4, x4 = (sa5 * W) * r23, (sa5 * W) * r13
                th4 = jnp.where(regular, atan2(y4, x4), 0.0)
                # th6 from R56 = R35^T R36 with (c4, s4) = (x4, y4) / |s5|; atan2 is scale-free, so
                # scale by |s5| (sn5 |s5| = W n5^2). Singular: th4 = 0, c4 = 1, s4 = 0.
                c6 = jnp.where(regular, c5 * (x4 * R00 + y4 * R10) + (sa4 * W) * n52 * R20, c5 * R00)
                s6 = (sa4 * sa5) * jnp.where(regular, y4 * R00 - x4 * R10, -R10)
                J4.append(joint(th4, 3))
                J5.append(joint(atan2(sn5, c5), 4))
                J6.append(joint(atan2(s6, c6), 5))
    BJ = (tuple(J1), tuple(J2), tuple(J3), tuple(J4), tuple(J5), tuple(J6))
    return _solution(robot, T, BJ, reach, polish_steps)


def _ik_three_parallel(robot: Robot, T: Array, q_ref, polish_steps: int) -> IKSolution:
    """The closed form of arms with three parallel axes (Universal Robots; Hawkins 2013), branch
    ``b = 4 shoulder + 2 wrist + elbow``, each the sign of one square root (module notes).

    Joint 1 from the wrist-2 centre ``p05`` (the flange backed off ``d6`` along z6), which must lie
    outside the cylinder of radius ``|d4|`` about the base axis; joint 5 from the flange's height
    over the plane of joints 2-4; joint 6 from the flange axes; then the planar two-link problem
    of joints 2 and 3 and joint 4 as the rest of their sum. Wrist singularity (``sin q5 = 0``:
    axes 2, 3, 4 and 6 parallel, a one-parameter family of solutions): joint 6 is chosen so that
    the elbow sits at mid-reach (``cos q3 = 0`` where the family allows it), so a reachable pose
    is reported reachable, and joints 2-4 take up the rest; the pose is met exactly.
    """
    dt = T.dtype
    sa1, sa5 = _trig(robot.alpha[0])[1], _trig(robot.alpha[4])[1]
    d, a = robot.d, robot.a
    keep = keeper(d[0])
    joint = _joint_fn(robot, q_ref, keep)
    eps = 64 * jnp.finfo(dt).eps
    R, p06 = _flange_in_link0(robot, T)
    x6, y6, z6 = ((R[0], R[3], R[6]), (R[1], R[4], R[7]), (R[2], R[5], R[8]))
    p5 = [keep(p06[i] - d[5] * z6[i]) for i in range(3)]
    rho2 = p5[0] * p5[0] + p5[1] * p5[1]
    pos = rho2 > 0
    inv_rho2 = 1.0 / jnp.where(pos, rho2, 1.0)
    r2 = rho2 - d[3] * d[3]
    reach_sh = r2 >= -eps * rho2
    sq = safe_sqrt(r2)
    J1, J2, J3, J4, J5, J6, reach = [], [], [], [], [], [], []
    for S in (1.0, -1.0):
        # th1 = atan2(p5y, p5x) + S acos(d4 / rho) + pi/2, its cosine and sine algebraically
        r = sq if S > 0 else -sq
        c1 = keep(jnp.where(pos, -(p5[1] * d[3] + r * p5[0]) * inv_rho2, 1.0))
        s1 = keep(jnp.where(pos, (p5[0] * d[3] - r * p5[1]) * inv_rho2, 0.0))
        J1.append(joint(atan2(s1, c1), 0))
        # Joint 5: the flange's height over the plane of joints 2-4 decides whether the pose is
        # reachable; its value comes from the rotation (z6 against the parallel axes z1 = (s1, -c1,
        # 0)), with |s5| the norm of joint 6's two arguments, exact near the singularity where
        # sqrt(1 - c5^2) would lose half the digits.
        c5_pos = (p06[0] * s1 - p06[1] * c1 - d[3]) * (1.0 / d[5])
        reach_w = reach_sh & (jnp.abs(c5_pos) <= 1 + eps)
        y6s = keep(-R[1] * s1 + R[4] * c1)  # |s5| sin th6
        x6s = keep(R[0] * s1 - R[3] * c1)  # |s5| cos th6
        c5 = keep(z6[0] * s1 - z6[1] * c1)
        n5 = keep(jnp.sqrt(x6s * x6s + y6s * y6s))
        # Singular wrist: pick the member of the solution family whose wrist-1 centre
        # p4 = p5 + d5 w (w a unit vector in the arm's plane) puts the elbow at mid-reach (K = 0),
        # reachable whenever any member is; then q6 follows from frame 5's y axis, -sa5 w.
        P = (c1 * p5[0] + s1 * p5[1], sa1 * (p5[2] - d[0]))  # p5 in frame 1 (the arm's plane)
        rho5 = jnp.sqrt(P[0] * P[0] + P[1] * P[1])
        inv5 = 1.0 / jnp.where(rho5 > 0, rho5, 1.0)
        cg = jnp.clip((a[1] ** 2 + a[2] ** 2 - rho5 * rho5 - d[4] ** 2) * inv5 * (0.5 / d[4]), -1.0, 1.0)
        sg = jnp.sqrt(jnp.maximum(1 - cg * cg, 0.0))
        wx = (cg * P[0] - sg * P[1]) * inv5
        wy = (sg * P[0] + cg * P[1]) * inv5
        y5s = (-sa5 * wx * c1, -sa5 * wx * s1, -sa5 * wy * sa1)
        s6_sing = sum(y5s[i] * x6[i] for i in range(3))  # y5 = s6 x6 + c6 y6
        c6_sing = sum(y5s[i] * y6[i] for i in range(3))
        regular = n5 > 1e-12
        inv_n5 = 1.0 / jnp.where(regular, n5, 1.0)
        # The wrist flip (W = -1) negates sin th5 and, off the singularity, (sin, cos) th6: its
        # angles are -th5 and th6 + pi (atan2 is odd in y), so each atan2 runs once.
        s6p = keep(jnp.where(regular, y6s * inv_n5, s6_sing))
        c6p = keep(jnp.where(regular, x6s * inv_n5, c6_sing))
        th5p, th6p = atan2(n5, c5), atan2(s6p, c6p)
        for W in (1.0, -1.0):
            sn5 = n5 if W > 0 else -n5
            # (sin, cos) of th6 algebraically (atan2 only for the joint value)
            s6 = s6p if W > 0 else jnp.where(regular, -s6p, s6p)
            c6 = c6p if W > 0 else jnp.where(regular, -c6p, c6p)
            J5.append(joint(th5p if W > 0 else -th5p, 4))
            J6.append(joint(th6p if W > 0 else jnp.where(regular, th6p + np.pi, th6p), 5))
            # frame 5's axes (R05 = R06 Rz(-th6)), then frame 4's: z4 = sa5 y5, x4 = c5 x5 + sa5 s5 z5
            x5 = [c6 * x6[i] - s6 * y6[i] for i in range(3)]
            y5 = [s6 * x6[i] + c6 * y6[i] for i in range(3)]
            p4 = [p5[i] - d[4] * (sa5 * y5[i]) for i in range(3)]
            x4 = [c5 * x5[i] + (sa5 * sn5) * z6[i] for i in range(3)]
            # into frame 1: Rx(-alpha1) Rz(-th1) (v - d1 e3)
            px1 = keep(c1 * p4[0] + s1 * p4[1])
            py1 = keep(sa1 * (p4[2] - d[0]))
            rho1 = px1 * px1 + py1 * py1
            K = (rho1 - a[1] ** 2 - a[2] ** 2) / (2 * a[1] * a[2])
            reach.append(reach_w & (jnp.abs(K) <= 1 + eps))
            c3 = keep(jnp.clip(K, -1.0, 1.0))
            n3 = keep(jnp.sqrt(jnp.maximum(1 - c3 * c3, 0.0)))
            th234 = keep(atan2(sa1 * x4[2], c1 * x4[0] + s1 * x4[1]))
            th3p = keep(atan2(n3, c3))
            for E in (1.0, -1.0):
                s3 = n3 if E > 0 else -n3
                th3 = th3p if E > 0 else -th3p  # atan2 is odd in y
                # th2 = atan2(py1, px1) - atan2(a3 s3, a2 + a3 c3) as one rotation (atan2 is scale-free)
                ax, ay = a[1] + a[2] * c3, a[2] * s3
                th2 = keep(atan2(ax * py1 - ay * px1, ax * px1 + ay * py1))  # read by q2 and q4
                J2.append(joint(th2, 1))
                J3.append(joint(th3, 2))
                J4.append(joint(th234 - th2 - th3, 3))
    BJ = (tuple(J1), tuple(J2), tuple(J3), tuple(J4), tuple(J5), tuple(J6))
    return _solution(robot, T, BJ, reach, polish_steps)


# --------------------------------------------------------------------------- 7 joints, joint 7 swept

#: Values of joint 7 ``ik`` sweeps for the free-q7 closed form (``ik_free_q7``): 8 K = 64
#: branches. Of poses of configurations drawn uniformly in the Panda's limits, the grid
#: solves (a branch reaching the pose in the limits) 79.2 % at K = 4, 93.1 % at 8, 98.8 % at
#: 16 and 99.7 % at 32 (float64, 5000 poses): the rest have in-limit solutions only for q7
#: between grid values. ``ik_free_q7`` takes any grid.
FREE_Q7_VALUES = 8


def free_q7_grid(robot: Robot, count: int = FREE_Q7_VALUES, q_ref: Array | None = None) -> Array:
    """``count`` values of joint 7 ``(count,)``: the centres of ``count`` equal cells of its
    limits; with ``q_ref`` ``(7,)``, its q7 (clipped to the limits) first, then the centres of
    ``count - 1`` cells (so a caller tracking ``q_ref`` gets the solutions at its own q7)."""
    lo, hi = robot.qlim[6, 0], robot.qlim[6, 1]
    dt = jnp.asarray(robot.qlim).dtype
    cells = count if q_ref is None else count - 1
    grid = lo + jnp.asarray((np.arange(cells) + 0.5) / max(cells, 1), dt) * (hi - lo)
    if q_ref is None:
        return grid
    first = jnp.clip(jnp.asarray(q_ref, dt)[6], lo, hi)
    return jnp.concatenate([first[None], grid])


class FreeQ7IKSolution(IKSolution):
    """``ik_free_q7``'s solution: each stored value is an array ``(..., K)`` over the K values
    of joint 7, and branch ``b = 8 k + 4 elbow + 2 wrist + shoulder`` (``n_branches = 8 K``).

    ``branch_joints[j]``: 1 array for joint 7, 2 (per elbow) for joint 4, 4 (per elbow/wrist)
    for joints 5 and 6, 8 for joints 1-3; ``branch_reachable``: 4, ``branch_within_limits``: 8.
    One vectorized solve over the K values, not K unrolled copies: the program is a K-th of the
    size (it compiles in seconds) and its loops run over ``(..., K)``.

    ``complete`` is False: every solution at each given q7 is among the branches, but a
    redundant arm's solutions form curves, which the grid samples.
    """

    __slots__ = ()
    complete = False

    @property
    def n_branches(self) -> int:
        return 8 * self.branch_within_limits[0].shape[-1]

    def _flat(self, vals) -> Array:
        """Per-level ``(..., K)`` arrays -> ``(..., 8 K)``, branch ``8 k + i``."""
        x = jnp.stack(_expand(vals), axis=-1)
        return x.reshape(*x.shape[:-2], -1)

    @property
    def joints(self) -> tuple:
        return tuple(self._flat(v) for v in self.branch_joints)

    @property
    def q(self) -> Array:
        return jnp.stack(self.joints, axis=-1)

    @property
    def reachable(self) -> Array:
        return self._flat(self.branch_reachable)

    @property
    def within_limits(self) -> Array:
        return self._flat(self.branch_within_limits)

    @property
    def valid(self) -> Array:
        reach = _expand(self.branch_reachable)
        return self._flat([r & w for r, w in zip(reach, self.branch_within_limits)])


def _wrist_to_world(v, c5, s5, s5a, c6, s6, axes6):
    """A vector ``(x, 0, z)`` of frame 5 at q5 = 0 through Rz(-q5), Rx(-alpha5), Rz(-q6) into
    frame 6, then the world (frame 6's axes): 3 scalars. Not kept: a load is dearer here than
    the few products (ik_panda at 10^5 poses)."""
    x, z = v
    x, y = c5 * x, -s5 * x
    y, z = s5a * z, -s5a * y
    x, y = c6 * x + s6 * y, -s6 * x + c6 * y
    x6, y6, z6 = axes6
    return tuple(x * x6[i] + y * y6[i] + z * z6[i] for i in range(3))


def ik_free_q7(robot: Robot, T_base_flange: Array, q7_values: Array, q_ref: Array | None = None,
               polish_steps: int = 0) -> FreeQ7IKSolution | IKSolution:
    """Every IK solution of a 7-joint arm of the Panda's structure with joint 7 held at each of
    ``q7_values`` ``(K,)`` (K static): ``8 K`` branches, ``b = 8 k + 4 elbow + 2 wrist + shoulder``.

    Structure (``ik_solver`` = ``"free_q7"``; ``check_closed_form`` checks the lengths): modified
    DH, ``alpha_0 = 0`` and every other alpha +-90 deg, axes 1-3 meeting in the shoulder point
    (``a_0 = a_1 = a_2 = d_2 = 0``), joint 4 offset from it (``a_3``, ``d_3``) and from the point
    where axes 5 and 6 meet (``a_4``, ``d_5``; ``d_4 = a_5 = d_6 = 0``); ``a_6``, ``d_7`` free.
    With q7 fixed the flange gives frame 6, so the wrist point W and axis 6 are known, and:

    * joint 4: ``|W - shoulder|^2 = A + B cos q4 + C sin q4``, two roots (``elbow``);
    * joint 6: the shoulder's offset along axis 5, a function of q4, fixes ``sin(q6 + psi)``
      for the shoulder seen in frame 6, two roots (``wrist``);
    * joint 5: the rotation about axis 5 that carries the shoulder seen in frame 5 onto its
      place in frame 4;
    * joints 1-3: the direction of axis 3, ``(sin q2 cos q1, sin q2 sin q1, cos q2)`` up to the
      alphas' signs, two roots (``shoulder``: the second is ``(q1 + pi, -q2, q3 + pi)``; on the
      base axis q1 = 0), then q3 from axis x3.

    Each is algebraic (cosines and sines carried, not angles); atan2 only for joint values. The
    elbow's second root is kept, though the Panda's limits on q4 admit both only near a
    stretched arm: without it a pose there would miss in-limit solutions. A branch that cannot
    reach is finite with ``reachable = False``. A redundant arm's solutions form self-motion
    curves; this solve returns every one of their points at the given q7 (``complete`` is
    False: the curves between are not). ``polish_steps`` returns a plain ``IKSolution`` layout
    of ``8 K`` branches (still ``complete = False``).
    """
    T = jnp.asarray(T_base_flange)
    dt = T.dtype
    al = robot.alpha
    s1a, s2a, s3a, s4a, s5a, s6a = (_trig(al[i])[1] for i in range(1, 7))
    d, a = robot.d, robot.a
    keep = keeper(d[0])
    joint = _joint_fn(robot, q_ref, keep)
    eps = 64 * jnp.finfo(dt).eps
    R, p7 = _flange_in_link0(robot, T)
    X7, Y7, Z7 = (R[0], R[3], R[6]), (R[1], R[4], R[7]), (R[2], R[5], R[8])
    d3, a3, a4, d5, a6, d7 = d[2], a[3], a[4], d[4], a[6], d[6]
    # |W - shoulder|^2 = A + B c4 + C s4 (frames 3 -> 5 at q5 = 0)
    A = a3 * a3 + d3 * d3 + a4 * a4 + d5 * d5
    B = 2 * (a3 * a4 - (s3a * s4a) * d3 * d5)
    C = 2 * (s3a * a4 * d3 + s4a * a3 * d5)
    inv_R = 1.0 / jnp.sqrt(B * B + C * C)
    q7 = keep(jnp.asarray(q7_values, dt))  # (K,), as given (joint 7 of its branches); the rest is (..., K)
    s7, c7 = sincos(q7 + robot.offset[6])
    c7, s7 = keep(c7), keep(s7)
    # Frame 6 = frame 7 Rz(-th7) Rx(-alpha6): its axes from frame 7's, then the wrist point.
    x6 = tuple(keep(c7 * X7[i] - s7 * Y7[i]) for i in range(3))
    y6 = tuple(-s6a * Z7[i] for i in range(3))
    z6 = tuple(keep(s6a * (s7 * X7[i] + c7 * Y7[i])) for i in range(3))
    W = [p7[i] - a6 * x6[i] - d7 * Z7[i] for i in range(3)]
    D = (-W[0], -W[1], d[0] - W[2])  # the shoulder (0, 0, d1) seen from W
    v6 = tuple(keep(dot(e, D)) for e in (x6, y6, z6))  # ... in frame 6
    K = (dot(D, D) - A) * inv_R
    reach_4 = jnp.abs(K) <= 1 + eps
    Kc = keep(jnp.clip(K, -1.0, 1.0))
    sk = keep(jnp.sqrt(jnp.maximum(1 - Kc * Kc, 0.0)))
    rho6 = keep(jnp.sqrt(v6[0] * v6[0] + v6[1] * v6[1]))
    inv6 = 1.0 / jnp.where(rho6 > 0, rho6, 1.0)
    u6 = (keep(v6[0] * inv6), keep(v6[1] * inv6))
    v5y = -s5a * v6[2]  # the shoulder in frame 5 (y): Rx(alpha5) Rz(q6) v6, the same for all q6
    J = [[] for _ in range(7)]
    J[6].append(q7)
    reach = []
    for E in (1.0, -1.0):
        ske = sk if E > 0 else -sk
        c4 = keep((B * Kc - C * ske) * inv_R)
        s4 = keep((C * Kc + B * ske) * inv_R)
        J[3].append(joint(atan2(s4, c4), 3))
        # The shoulder in frame 5 at q5 = 0: (gx, 0, gz).
        gx = keep(-(s3a * d3 * s4 + a3 * c4 + a4))
        gz = s4a * (s3a * d3 * c4 - a3 * s4) - d5
        kw = s5a * gz * inv6
        reach_6 = reach_4 & (jnp.abs(kw) <= 1 + eps) & (rho6 > 0)
        kc = keep(jnp.clip(kw, -1.0, 1.0))
        rw = keep(jnp.sqrt(jnp.maximum(1 - kc * kc, 0.0)))
        for Wr in (1.0, -1.0):
            r = rw if Wr > 0 else -rw
            reach.append(reach_6)
            s6 = keep(kc * u6[0] - r * u6[1])
            c6 = keep(kc * u6[1] + r * u6[0])
            J[5].append(joint(atan2(s6, c6), 5))
            # q5 turns the shoulder's (x, y) in frame 5 onto (gx, 0).
            v5x = keep(c6 * v6[0] - s6 * v6[1])
            J[4].append(joint(atan2(-v5y * gx, v5x * gx), 4))
            n5 = v5x * v5x + v5y * v5y
            inv5 = jax.lax.rsqrt(jnp.where(n5 > 0, n5, 1.0))
            sg = jnp.where(gx < 0, -inv5, inv5)
            c5, s5 = keep(v5x * sg), keep(-v5y * sg)
            # Axes z3, x3: (s3a s4, s3a c4, 0) and (c4, -s4, 0) in frame 4, through Rx(-alpha4).
            wrist = (c5, s5, s5a, c6, s6, (x6, y6, z6))
            z3 = _wrist_to_world((s3a * s4, -s4a * s3a * c4), *wrist)
            x3 = _wrist_to_world((c4, s4a * s4), *wrist)
            rho3 = jnp.sqrt(z3[0] * z3[0] + z3[1] * z3[1])
            axial = ~(rho3 > 0)  # axis 3 on the base axis: q1 is free, take 0
            inv3 = 1.0 / jnp.where(axial, 1.0, rho3)
            c2 = -(s1a * s2a) * z3[2]
            c1 = keep(jnp.where(axial, 1.0, s2a * z3[0] * inv3))
            s1 = keep(jnp.where(axial, 0.0, s2a * z3[1] * inv3))
            th1 = keep(atan2(s1, c1))
            th2 = keep(atan2(rho3, c2))
            x2 = (c1 * c2, s1 * c2, s1a * rho3)
            c3 = dot(x2, x3)
            s3 = s2a * (s1a * s1 * x3[0] - s1a * c1 * x3[1])
            th3 = keep(atan2(s3, c3))
            # The second shoulder: (c1, s1, s2) negated, so x2 and z2 are, and (c3, s3) with them.
            for Sh in (1.0, -1.0):
                J[0].append(joint(th1 if Sh > 0 else th1 + np.pi, 0))
                J[1].append(joint(th2 if Sh > 0 else -th2, 1))
                J[2].append(joint(th3 if Sh > 0 else th3 + np.pi, 2))
    BJ = tuple(tuple(j) for j in J)
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    sol = FreeQ7IKSolution(BJ, tuple(reach), _in_limits(BJ, lo, hi))
    if not polish_steps:
        return sol
    return _polished(robot, T, sol.q, sol.reachable, polish_steps, _SampledIKSolution)


class _SampledIKSolution(IKSolution):
    """A polished ``ik_free_q7`` solution, one array per branch: sampled q7, ``complete`` False."""

    __slots__ = ()
    complete = False


# --------------------------------------------------------------------------- numeric multi-start IK


@dataclasses.dataclass(frozen=True)
class NumericIK:
    """Settings of the numeric IK (static: they set shapes and loop counts).

    ``seeds``: quasi-random starts per pose, a Halton sequence over the joint limits (the same
    for every pose; with ``q_ref`` given, ``q_ref`` replaces the first). ``seed_table``: a
    ``SeedTable`` (``NumericIK.for_robot``) whose starts for the pose, near its branches, run
    before those (``kinematics.ik_seeds``); ``None``: the quasi-random starts alone.
    ``branches``: distinct solutions kept, the ``IKSolution``'s branch count (a general 6R arm
    has up to 16, a redundant arm a continuum, from which the first ``branches`` distinct ones
    found are kept). ``iters``: Levenberg-Marquardt steps per start at most. ``tol``: accepted
    residual, metres of flange position plus radians of rotation (the float32 solve ends ~1e-6
    from the pose). ``distinct_rad``: two solutions closer than this in every joint (mod 2 pi)
    are one. ``damping`` (m^2) and ``lm_factor``: the Levenberg-Marquardt damping ``lm_factor
    |e|^2 + damping`` (Sugihara's rule, the squared residual plus a floor; a factor of 1 took
    about twice the steps from the same starts). ``chain_steps``: the starts run one after
    another in one chain of ``starts * chain_steps`` steps, each until it settles on a solution
    (``SETTLED_ULPS``) or has taken ``iters`` steps, then the next takes over (most converge in
    5-15 steps); starts the chain does not reach count as unconverged. ``None``: every start
    runs all its ``iters`` steps, apart.

    ik_numeric_ur5e (2 x 10^4 float32 poses, recall of the closed form's branches): the
    defaults (40 starts, 16 steps each) find 99.05 %; ``for_robot``'s table (24 table starts
    and 8 quasi-random, 8 steps each: 256 steps a pose against 640) 99.10 %, at 2.0-2.1x the
    poses a second (timed in turns in one process, 2 devices). Untabled, 16 ``iters`` found
    98.5 % and 64 starts instead of 40 barely more; tabled, 7 steps a start found 98.97 %:
    the misses are slow convergence near singular branches (a quarter of them end within
    0.01 rad of the branch), not unseeded ones.
    """

    seeds: int = 40
    branches: int = 8
    iters: int = 32
    tol: float = 1e-4
    distinct_rad: float = 1e-2
    damping: float = 1e-6
    lm_factor: float = 0.05
    chain_steps: int | None = 16
    seed_table: SeedTable | None = None

    @classmethod
    def for_robot(cls, robot: Robot, *, bins=(8, 8, 8, 8), slots: int = 24, samples: int = 1_000_000,
                  spread_rad=(1.0, 0.5), table_seed: int = 0, **settings) -> NumericIK:
        """Settings with a start table for ``robot`` (``build_seed_table``; host call, a few
        seconds): every pose starts from ``slots`` table starts near its branches, then
        ``seeds`` quasi-random ones. Defaults ``seeds=8, iters=24, chain_steps=8`` (32 starts,
        8 steps each on average), which ``settings`` override. On the UR5e it finds 99.1 % of the
        closed form's branches in 256 steps a pose against 640 untabled (ik_numeric_ur5e)."""
        table = build_seed_table(robot, bins=bins, slots=slots, samples=samples, spread_rad=spread_rad, seed=table_seed)
        return cls(seed_table=table, **{"seeds": 8, "iters": 24, "chain_steps": 8, **settings})

    def __post_init__(self):
        for name in ("seeds", "branches", "iters"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"NumericIK.{name}: must be a positive integer, got {v!r}")
        if self.chain_steps is not None and (not isinstance(self.chain_steps, int) or self.chain_steps < 1):
            raise ValueError(f"NumericIK.chain_steps: must be a positive integer or None, got {self.chain_steps!r}")
        for name in ("tol", "distinct_rad", "damping", "lm_factor"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"NumericIK.{name}: must be a positive number, got {v!r}")
        if self.seed_table is not None and not isinstance(self.seed_table, SeedTable):
            raise ValueError(f"NumericIK.seed_table: must be a SeedTable (NumericIK.for_robot) or None, "
                             f"got {type(self.seed_table).__name__}")


def _rotation_error(Rt_target: tuple, R: tuple) -> tuple:
    """Rotation vector of ``R_target R^T`` (world frame, rad) as 3 scalars, and its angle.

    ``v = vee(E - E^T) / 2 = sin(angle) axis``; scaled by ``angle / sin(angle)``. Where ``sin``
    vanishes near a half turn the direction is lost and the step is left to the damping.
    """
    E = se3.rot_mul(Rt_target, se3.rot_t(R))
    v = ((E[7] - E[5]) * 0.5, (E[2] - E[6]) * 0.5, (E[3] - E[1]) * 0.5)
    sn = jnp.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    c = (E[0] + E[4] + E[8] - 1.0) * 0.5
    ang = atan2(sn, c)
    tiny = sn < 1e-7
    scale = jnp.where(tiny, 1.0, ang * (1.0 / jnp.where(tiny, 1.0, sn)))
    return tuple(x * scale for x in v), ang


def _lm_residual(robot: Robot, target: Rt, q: tuple, keep):
    """Flange pose error ``e`` (6 scalars, ``[p; rotvec]``) and Jacobian columns at ``q`` (n scalars)."""
    theta = [q[j] + robot.offset[j] for j in range(robot.n)]
    sc = [tuple(keep(t) for t in sincos(th)) for th in theta]  # kept: read by every later link
    T = se3.rt_from_matrix(robot.T_base)
    axes, origins = [], []
    for i in range(robot.n):
        T, z, o = joint_step(robot, T, i, theta[i], sc[i])
        T = Rt(tuple(keep(r) for r in T.R), tuple(keep(x) for x in T.p))
        axes.append(axis_entries(z, theta[i]))
        origins.append(axis_entries(o, theta[i]))
    Te = se3.rt_compose(T, se3.rt_from_matrix(robot.T_tool))
    pe = tuple(keep(x) for x in Te.p)
    ew, ang = _rotation_error(target.R, Te.R)
    e = [keep(target.p[i] - pe[i]) for i in range(3)] + [keep(x) for x in ew]
    cols = []
    for z, o in zip(axes, origins):
        r = (pe[0] - o[0], pe[1] - o[1], pe[2] - o[2])
        v = (z[1] * r[2] - z[2] * r[1], z[2] * r[0] - z[0] * r[2], z[0] * r[1] - z[1] * r[0])
        cols.append([keep(x) for x in (*v, *z)])
    return e, cols, ang


def _lm_step(robot: Robot, target: Rt, q: tuple, cfg: NumericIK):
    """One Levenberg-Marquardt step from ``q`` (n scalars): ``dq = J^T (J J^T + (|e|^2 +
    damping) I)^-1 e`` by the unrolled Cholesky (``jaxvis._xla`` rule 6), wrapped by whole turns
    into the limits where it fits, else clipped to them (only in-limit solutions are wanted and a
    redundant arm slides along its self-motion into them). Returns ``(e, rotation error (rad),
    the stepped joints)``, ``e`` the residual at ``q``."""
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    keep = keeper(q[0])
    e, cols, ang = _lm_residual(robot, target, q, keep)
    M = fill(gram(cols, 6), q[0])
    lam = keep(cfg.lm_factor * dot(e, e) + cfg.damping + jnp.finfo(q[0].dtype).eps * trace(M, 6))
    fac = chol(add_diag(M, 6, lam), 6, keep)
    y = chol_solve(fac, e, 6, keep)
    out = []
    for j in range(robot.n):
        qj = _into_limits(wrap_angle(q[j] + dot(cols[j], y)), lo[j], hi[j])
        out.append(jnp.clip(qj, lo[j], hi[j]))
    return e, ang, tuple(out)


def _lm_solve(robot: Robot, target: Rt, q0: tuple, cfg: NumericIK):
    """``cfg.iters`` Levenberg-Marquardt steps (``_lm_step``) from ``q0`` (n scalars), kept in
    the joint limits. Returns ``(q, position error (m), rotation error (rad))``."""
    q = jax.lax.fori_loop(0, cfg.iters, lambda _, q: _lm_step(robot, target, q, cfg)[2], tuple(q0))
    e, _, ang = _lm_residual(robot, target, q, keeper(q[0]))
    return q, jnp.sqrt(dot(e[:3], e[:3])), ang


#: A start is done at the step that finds its residual under ``NumericIK.tol`` and moves no
#: joint by more than this many ulps of 1 rad, and ends at that step's point: one step past the
#: residual test, so at the dtype's floor (1.2e-4 rad in float32, 2.3e-13 in float64, from
#: which one more step of a converging start is at rounding). The residual alone is not enough:
#: near a singular pose it falls under ``tol`` while the joints still creep along a nearly flat
#: direction towards the solution, by more than 1e-3 rad a step. (The test it replaces, 64 ulps
#: on the step before, is under float32's rounding of the step near singular poses, so those
#: starts ran all their ``iters``: ik_numeric_ur5e found 99.10 % at 18 steps a start, this test
#: 99.05 % at 16, 98.90 % at 13.)
SETTLED_ULPS = 1024


def _lm_chain(robot: Robot, target: Rt, seeds: Array, cfg: NumericIK):
    """The starts ``seeds`` ``(S, n)`` one after another in one chain of ``S * cfg.chain_steps``
    Levenberg-Marquardt steps: a start runs until it has settled on a solution (``SETTLED_ULPS``)
    or has taken ``cfg.iters`` steps, and the next start takes over. Most starts converge in a
    few steps, so the chain reaches every start in far fewer steps than ``seeds * iters``;
    starts it does not reach are unconverged (``inf``). Returns each start's end point and
    residual ``(S, n), (S,)`` like the starts run apart (``lax.map`` over ``_lm_solve``): a
    settled start's point is one step past the residual's (so at the floor), an unsettled
    one's is its last point, with its residual."""
    S, n = seeds.shape
    dt = seeds.dtype
    inf = jnp.asarray(jnp.inf, dt)
    settled = SETTLED_ULPS * jnp.finfo(dt).eps

    def body(_, state):
        q, k, steps, Q, R = state
        e, ang, stepped = _lm_step(robot, target, q, cfg)
        keep = keeper(q[0])  # read by the next start's select and the stored point: once (rule 3)
        stepped = tuple(keep(x) for x in stepped)
        err = keep(jnp.sqrt(dot(e[:3], e[:3])) + ang)
        dq = functools.reduce(jnp.maximum, [jnp.abs(stepped[j] - q[j]) for j in range(n)])
        conv = (err < cfg.tol) & (dq < settled)
        done = (k < S) & ((steps == cfg.iters) | conv)
        slot = jnp.where(done, k, S)  # past the end: dropped
        Q = Q.at[slot].set(jnp.stack([jnp.where(conv, stepped[j], q[j]) for j in range(n)]), mode="drop")
        R = R.at[slot].set(jnp.where(jnp.isfinite(err), err, inf), mode="drop")
        nxt = seeds[jnp.minimum(k + 1, S - 1)]
        out = tuple(jnp.where(done, nxt[j], stepped[j]) for j in range(n))
        k = k + done.astype(jnp.int32)
        return (out, k, jnp.where(done, 0, steps + 1), Q, R)

    state = (tuple(seeds[0, j] for j in range(n)), jnp.int32(0), jnp.int32(0),
             jnp.zeros((S, n), dt), jnp.full((S,), jnp.inf, dt))
    *_, Q, R = jax.lax.fori_loop(0, S * cfg.chain_steps, body, state)
    return Q, R


def _ik_numeric(robot: Robot, T: Array, q_ref, polish_steps: int, cfg: NumericIK) -> NumericIKSolution:
    """Multi-start Levenberg-Marquardt from ``cfg.seeds`` fixed starts (after the pose's table
    starts where ``cfg.seed_table`` is set), deduplicated into up to ``cfg.branches`` distinct
    solutions (start order: ``q_ref``'s solution first when it converges).

    Every branch is finite: one without a solution holds the best start's end point and
    ``reachable = False``. Solutions lie in the limits by construction (``_lm_solve``), so
    ``within_limits`` is True wherever ``reachable`` is.
    """
    n, B = robot.n, cfg.branches
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    target = se3.rt_from_matrix(T)
    seeds = halton_starts(robot.qlim, cfg.seeds, T.dtype)  # (seeds, n)
    if q_ref is not None:
        seeds = seeds.at[0].set(jnp.clip(jnp.asarray(q_ref, T.dtype), lo, hi))
    if cfg.seed_table is not None:  # the pose's table starts, after q_ref's and before the rest
        if cfg.seed_table.n != n:
            raise ValueError(f"NumericIK.seed_table: built for {cfg.seed_table.n} joints, the robot has {n}")
        tab = jnp.clip(_into_limits(table_starts(cfg.seed_table, target), lo, hi), lo, hi)
        seeds = jnp.concatenate([seeds[:1], tab, seeds[1:]] if q_ref is not None else [tab, seeds], 0)
    S = seeds.shape[0]

    def one(q0):
        q, ep, er = _lm_solve(robot, target, tuple(q0[j] for j in range(n)), cfg)
        return jnp.stack(q), ep + er

    # One start at a time over the caller's whole batch (apart, or chained): the ~150 values each step keeps
    # (jaxvis._xla rule 3) are then buffers of the batch, not of batch x starts, and stay in
    # cache. ik_numeric_ur5e at 2 * 10^4 / 10^5 poses: 6.1 -> 8.4 / 5.2 -> 7.0 k poses/s
    # (at 2000 poses, 8.1 -> 6.2: small batches would rather vmap; studies' are large).
    if cfg.chain_steps is None:
        Q, res = jax.lax.map(one, seeds)  # (S, n), (S,)
    else:
        Q, res = _lm_chain(robot, target, seeds, cfg)
    ok = (res < cfg.tol) & jnp.all(jnp.isfinite(Q), axis=-1)
    # Distinct: no earlier converged start within distinct_rad in every joint (mod 2 pi).
    near = jnp.all(jnp.abs(wrap_angle(Q[:, None, :] - Q[None, :, :])) < cfg.distinct_rad, axis=-1)
    earlier = jnp.asarray(np.tril(np.ones((S, S), bool), -1))
    first = ok & ~jnp.any(near & earlier & ok[None, :], axis=-1)
    rank = jnp.cumsum(first) - 1
    pick = first[None, :] & (rank[None, :] == jnp.arange(B)[:, None])  # (B, S)
    found = jnp.any(pick, axis=-1)
    best = Q[jnp.argmin(jnp.where(jnp.isfinite(res), res, jnp.inf))]
    q = jnp.where(found[:, None], Q[jnp.argmax(pick, axis=-1)], best)  # a gather: no (B, S, n) sum
    if q_ref is not None:
        q = shift_into_limits(q, lo, hi, jnp.asarray(q_ref, q.dtype))
    if polish_steps:
        q = jnp.where(found[:, None], _polish(robot, T, q, polish_steps), q)
    inl = jnp.all((q >= lo) & (q <= hi), axis=-1)
    return NumericIKSolution(tuple(tuple(q[b, j] for b in range(B)) for j in range(n)),
                             tuple(found[b] for b in range(B)), tuple(inl[b] for b in range(B)))


def prefer_closed_form(robot: Robot) -> Robot:
    """``robot`` as a DH table that a closed form solves, if one does (host call): a URDF chain
    of a spherical-wrist or Universal Robots arm (``Robot.as_dh``, trying the free signs of the
    common normals of intersecting axes), or of a 7-joint arm of the Panda's structure (the same,
    as modified DH), checked for the closed form's lengths too; otherwise ``robot`` unchanged
    (the numeric IK). The FK is the same either way (to the snap
    of ``as_dh``). A robot with ``numeric_ik`` set is left as it is."""
    if robot.numeric_ik is not None or (robot.convention != "chain" and ik_solver(robot) != "numeric"):
        return robot
    if (robot.n, ik_family(robot)) not in ((6, "spherical_wrist"), (6, "three_parallel"), (7, "redundant")):
        return robot
    for mask in range(2 ** robot.n):  # each joint's normal sign (only intersecting axes' matter)
        dh = robot.as_dh(flip=tuple(i for i in range(robot.n) if mask >> i & 1))
        if robot.n == 7:
            dh = _as_modified(dh)
        if ik_solver(dh) != "numeric":
            try:
                check_closed_form(dh)
            except ValueError:
                continue
            return dh
    return robot


def _as_modified(dh: Robot) -> Robot:
    """A standard DH table as the modified one with the same FK (host call). ``Tx(a) Rx(alpha)``
    commute, so ``prod Rz Tz Tx(a_i) Rx(alpha_i)`` regroups as ``prod Rx(alpha_{i-1}) Tx(a_{i-1})
    Rz Tz``: row i takes row i-1's alpha and a (row 1: 0), the last ``Tx(a_n) Rx(alpha_n)`` goes
    into ``T_tool``."""
    a = np.asarray(dh.a, float)
    alpha = np.asarray(dh.alpha, float)
    c, s = math.cos(alpha[-1]), math.sin(alpha[-1])
    tail = np.array([[1.0, 0, 0, a[-1]], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])
    mdh = Robot.from_dh(np.asarray(dh.d, float), np.r_[0.0, a[:-1]], np.r_[0.0, alpha[:-1]],
                        offset=np.asarray(dh.offset, float), qlim=np.asarray(dh.qlim, float),
                        qd_max=np.asarray(dh.qd_max, float), qdd_max=np.asarray(dh.qdd_max, float),
                        T_base=np.asarray(dh.T_base, float), T_tool=tail @ np.asarray(dh.T_tool, float),
                        name=dh.name, dtype=dh.dtype, convention="modified")
    return dataclasses.replace(mdh, numeric_ik=dh.numeric_ik)


def _numeric_cfg(robot: Robot) -> NumericIK:
    return robot.numeric_ik or NumericIK()


def ik_solver(robot: Robot) -> str:
    """The solver ``ik`` uses for ``robot`` (static, from the structure alone): ``"spherical_wrist"``
    or ``"three_parallel"`` (closed forms, every branch), ``"free_q7"`` (the Panda's structure:
    the closed form at ``FREE_Q7_VALUES`` values of joint 7, every branch at each, ``ik_free_q7``)
    or ``"numeric"`` (``NumericIK``: an arm with no closed form here, or ``robot.numeric_ik`` set)."""
    if robot.numeric_ik is not None:
        return "numeric"
    if _spherical_structure(robot):
        return "spherical_wrist"
    if _three_parallel_structure(robot):
        return "three_parallel"
    if _free_q7_structure(robot):
        return "free_q7"
    return "numeric"


def ik_family(robot: Robot, tol: float = 1e-6) -> str:
    """The structure of ``robot``'s chain that decides its IK (host call, from the geometry at a
    generic configuration, never from the arm's name or convention):

    * ``"spherical_wrist"``: 6 joints, the last three axes meet in one point (CRS A465, Puma);
    * ``"three_parallel"``: 6 joints, axes 2, 3 and 4 parallel (Universal Robots);
    * ``"redundant"``: 7 or more joints (Panda);
    * ``"general"``: anything else.

    Closed-form IK (``ik``) exists today for spherical wrists in standard DH; ``ik`` names the
    family of any other arm in its error.
    """
    q = np.linspace(0.3, 1.1, robot.n) * np.where(np.arange(robot.n) % 2, -1.0, 1.0)
    z, o, _ = joint_axes(robot, q)
    z, o = np.asarray(z, float), np.asarray(o, float)
    scale = max(1.0, float(np.abs(o).max()))
    if robot.n > 6:
        return "redundant"
    if robot.n != 6:
        return "general"

    def parallel(i, j):
        return np.linalg.norm(np.cross(z[i], z[j])) < tol

    def meet(i, j):  # distance between the two axis lines
        c = np.cross(z[i], z[j])
        nc = np.linalg.norm(c)
        d = o[j] - o[i]
        return (np.linalg.norm(np.cross(d, z[i])) if nc < tol else abs(d @ c) / nc) < tol * scale

    def point(i, j):  # the point where two crossing axes meet
        A = np.stack([z[i], -z[j]], axis=1)
        t = np.linalg.lstsq(A, o[j] - o[i], rcond=None)[0]
        return o[i] + t[0] * z[i]

    if all(meet(i, j) and not parallel(i, j) for i, j in ((3, 4), (4, 5), (3, 5))):
        if np.linalg.norm(point(3, 4) - point(4, 5)) < tol * scale:
            return "spherical_wrist"
    if parallel(1, 2) and parallel(2, 3):
        return "three_parallel"
    return "general"


def _spherical_structure(robot: Robot) -> bool:
    """Static: standard DH, alpha = (+-90, 0, +-90, +-90, +-90, 0) deg (the spherical-wrist solve)."""
    al = robot.alpha
    if robot.convention != "standard" or len(al) != 6:
        return False
    # alpha2 = alpha6 = 0: the elbow is planar and z6 = z5 (the wrist solve reads R36's columns).
    return (all(abs(abs(_trig(al[i])[1]) - 1) < 1e-9 for i in (0, 2, 3, 4))
            and all(_trig(al[i]) == (1.0, 0.0) for i in (1, 5)))


#: Universal Robots' DH alphas (deg), the three-parallel-axes solve's static structure.
UR_ALPHA_DEG = (90.0, 0.0, 0.0, 90.0, -90.0, 0.0)


def _three_parallel_structure(robot: Robot) -> bool:
    """Static: standard DH with Universal Robots' alpha = (90, 0, 0, 90, -90, 0) deg."""
    al = robot.alpha
    return (robot.convention == "standard" and len(al) == 6
            and all(_trig(x) == _trig(math.radians(y)) for x, y in zip(al, UR_ALPHA_DEG)))


def _free_q7_structure(robot: Robot) -> bool:
    """Static: modified DH, 7 joints, alpha_0 = 0 and alpha_1..6 = +-90 deg (``ik_free_q7``)."""
    al = robot.alpha
    return (robot.convention == "modified" and len(al) == 7 and _trig(al[0]) == (1.0, 0.0)
            and all(_trig(x)[0] == 0.0 for x in al[1:]))


def check_supported(robot: Robot) -> None:
    """Raise ``ValueError`` if ``ik`` cannot solve ``robot`` at all: today every serial revolute
    arm of 1 or more joints is solved, in closed form or numerically (``ik_solver``)."""
    if robot.n < 1:
        raise ValueError(f"robot {robot.name!r}: has no joints, nothing to solve")


def check_spherical_wrist(robot: Robot, tol: float = 1e-9) -> None:
    """Host-edge check that ``a4 = a5 = a6 = d5 = 0`` (the wrist axes meet in a point), with the
    structure ``check_supported`` asks for. A robot failing it would get wrong closed-form IK
    silently, so every host edge that leads to ``ik`` calls this (``planning.validate``,
    ``scenarios.sample``, and ``ik`` itself when the lengths are concrete, via ``check_closed_form``)."""
    if not _spherical_structure(robot):
        raise ValueError(f"robot {robot.name!r}: not a spherical-wrist structure (alpha = "
                         f"{[round(math.degrees(x), 3) for x in robot.alpha]} deg)")
    a = np.asarray(robot.a)
    d = np.asarray(robot.d)
    for name, val in (("a[3]", a[3]), ("a[4]", a[4]), ("a[5]", a[5]), ("d[4]", d[4])):
        if abs(val) > tol:
            raise ValueError(
                f"robot.{name}: must be 0 for a spherical wrist (the closed-form IK needs the last three "
                f"axes to meet in a point), got {val:.6g} m; {_NUMERIC_HINT}"
            )


_NUMERIC_HINT = ("solve this arm numerically with dataclasses.replace(robot, "
                 "numeric_ik=jaxvis.NumericIK.for_robot(robot)), a start table built in a few seconds, or "
                 "jaxvis.NumericIK() without one (the closed form's structure is read from alpha alone, its "
                 "lengths are checked here)")


def check_closed_form(robot: Robot, tol: float = 1e-9) -> None:
    """Host-edge check that the closed form ``ik`` picks from the static structure fits
    ``robot``'s lengths too: a spherical wrist (``check_spherical_wrist``), or Universal Robots'
    three parallel axes with ``a1 = a4 = a5 = a6 = d2 = d3 = 0``. A numerically solved arm passes.
    Raises ``ValueError`` naming the field otherwise (a wrong closed form would be silent)."""
    check_supported(robot)
    solver = ik_solver(robot)
    if solver == "numeric":
        return None
    if solver == "spherical_wrist":
        return check_spherical_wrist(robot, tol)
    a, d = np.asarray(robot.a), np.asarray(robot.d)
    if solver == "free_q7":
        for name, val in (("a[0]", a[0]), ("a[1]", a[1]), ("a[2]", a[2]), ("d[1]", d[1]), ("d[3]", d[3]),
                          ("a[5]", a[5]), ("d[5]", d[5])):
            if abs(val) > tol:
                raise ValueError(
                    f"robot.{name}: must be 0 for the free-q7 closed form (the Panda's structure: axes 1-3 "
                    f"meet in a point, axes 5 and 6 in another), got {val:.6g} m; {_NUMERIC_HINT}")
        # |W - shoulder| must vary with q4: B = C = 0 leaves joint 4 undetermined
        s3, s4 = _trig(robot.alpha[3])[1], _trig(robot.alpha[4])[1]
        B = a[3] * a[4] - s3 * s4 * d[2] * d[4]
        C = s3 * a[4] * d[2] + s4 * a[3] * d[4]
        if math.hypot(B, C) <= tol:
            raise ValueError(f"robot.d[2], d[4], a[3], a[4]: the free-q7 closed form needs the elbow (joint 4) "
                             f"to change the shoulder-wrist distance, these give none; {_NUMERIC_HINT}")
        return None
    for name, val in (("a[0]", a[0]), ("a[3]", a[3]), ("a[4]", a[4]), ("a[5]", a[5]), ("d[1]", d[1]), ("d[2]", d[2])):
        if abs(val) > tol:
            raise ValueError(
                f"robot.{name}: must be 0 for the three-parallel-axes closed form (Universal Robots' "
                f"structure), got {val:.6g} m; {_NUMERIC_HINT}"
            )
    for name, val in (("a[1]", a[1]), ("a[2]", a[2]), ("d[5]", d[5])):
        if abs(val) <= tol:
            raise ValueError(f"robot.{name}: must be nonzero for the three-parallel-axes closed form, got 0; "
                             f"{_NUMERIC_HINT}")


def branch_labels(robot: Robot) -> tuple[str, ...]:
    """Configuration label of each branch, e.g. ``"front/up/noflip"``.

    "up" means the elbow (frame 2 origin) lies above the shoulder-to-wrist line when the
    base is upright; it follows from the static signs of ``alpha1`` and the branch signs.
    The numeric solver's branches are distinct solutions in the order found, ``"solution k"``:
    branch k of one pose has no relation to branch k of another.
    """
    check_supported(robot)
    solver = ik_solver(robot)
    if solver == "numeric":
        return tuple(f"solution {b}" for b in range(_numeric_cfg(robot).branches))
    if solver == "free_q7":
        # b = 8 k + 4 elbow + 2 wrist + shoulder (ik_free_q7), k the index of joint 7's grid value
        return tuple(f"q7[{b // 8}]/elbow{'+-'[(b // 4) % 2]}/wrist{'+-'[(b // 2) % 2]}/shoulder{'+-'[b % 2]}"
                     for b in range(8 * FREE_Q7_VALUES))
    if solver == "three_parallel":
        # b = 4 shoulder + 2 wrist + elbow; each the sign taken for one square root (ik's notes)
        return tuple(f"shoulder{'+-'[b // 4]}/wrist{'+-'[(b // 2) % 2]}/elbow{'+-'[b % 2]}" for b in range(8))
    s_a1 = _trig(robot.alpha[0])[1]
    labels = []
    for b in range(8):
        sh = "front" if _SHOULDER[b] > 0 else "back"
        up = _ELBOW[b] * _SHOULDER[b] * s_a1 < 0
        labels.append(f"{sh}/{'up' if up else 'down'}/{'noflip' if _WRIST[b] > 0 else 'flip'}")
    return tuple(labels)


def shift_into_limits(q, lo, hi, q_ref):
    """Shift an angle by -1, 0 or +1 turn: into ``[lo, hi]`` first, then nearest ``q_ref``."""
    best = q
    best_score = jnp.where((q >= lo) & (q <= hi), 0.0, 1e3) + jnp.abs(q - q_ref)
    for k in (-1.0, 1.0):
        c = q + k * 2 * jnp.pi
        score = jnp.where((c >= lo) & (c <= hi), 0.0, 1e3) + jnp.abs(c - q_ref)
        take = score < best_score
        best = jnp.where(take, c, best)
        best_score = jnp.where(take, score, best_score)
    return best


def pose_error(T_target: Array, T: Array) -> Array:
    """``[p_target - p; rotvec(R_target R^T)]`` ``(6,)``, world frame (m, rad)."""
    dR = T_target[:3, :3] @ T[:3, :3].T
    return jnp.concatenate([T_target[:3, 3] - T[:3, 3], se3.axis_angle_from_rotation(dR)])


def _polish(robot: Robot, T_target: Array, q: Array, steps: int, damping: float = 1e-6) -> Array:
    """Damped Newton refinement of each branch ``q`` ``(8, 6)`` towards ``T_target``."""

    def one(qb):
        def body(qk, _):
            e = pose_error(T_target, fk(robot, qk))
            J = jacobian(robot, qk)
            A = J @ J.T + damping * jnp.eye(6, dtype=J.dtype)
            return qk + J.T @ jnp.linalg.solve(A, e), None

        return jax.lax.scan(body, qb, None, length=steps)[0]

    return jax.vmap(one)(q)
