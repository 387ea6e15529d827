"""Virtual IBVS through the robot (paper V-B/C): the shared law, a damped least-squares
inverse of the camera Jacobian, and joint steps.

``qdot = J_cam^# v`` with ``J_cam`` the robot Jacobian of the camera origin expressed in the
camera frame and the damped least-squares inverse ``J^# = J^T (J J^T + mu^2 I)^-1`` (an
unrolled Cholesky), where ``mu^2 = (1 - (sigma_min / damping_eps)^2) damping_max^2`` when
``sigma_min < damping_eps`` and 0 otherwise (Chiaverini & Siciliano 1994; ``mu^2`` is used as
is, not squared again); then ``q <- q + dt qdot``.

Redundancy (more than 6 joints): ``qdot += (I - J^# J) z`` with ``z = -limit_gain (q - q_mid) /
half_range``, the gradient step of the squared normalized distance to the middle of the joint
limits (Liegeois 1977) projected into the null space of the image task, so the image moves as
without it (exactly where ``mu = 0``). It costs one more triangular solve with the same factor.

``sigma_min`` estimate: the smallest eigenvalue of ``M = J J^T`` by ``SIGMA_ITERS`` inverse
power iterations (each one solve with the Cholesky factor of ``M + t I`` already needed for
nothing else, so one extra factorization per step), warm-started from the previous step's
eigenvector, then ``sigma_min = sqrt(Rayleigh quotient)``. The Rayleigh quotient never
underestimates, its error is quadratic in the eigenvector error, and inverse iteration
converges fastest exactly near a singularity (ratio ``lambda_1 / lambda_2 -> 0``); the
tests compare it with ``numpy.linalg.svd`` along servo paths. ``jnp.linalg.eigvalsh`` per
step would be exact but is a LAPACK call that does not fuse into the scan body.

"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from jaxvis._types import Array
from jaxvis._xla import chol_solve, dot, fill, gram, ident, keep_all, keeper, sincos
from jaxvis.kinematics import se3
from jaxvis.kinematics.robot import Robot, axis_entries, joint_step
from jaxvis.kinematics.se3 import Rt
from jaxvis.planning.ibvs.dls import dls_weights, initial_vector
from jaxvis.planning.ibvs.law import ServoConfig, ServoResult, camera_twist, features, measure, stalled
from jaxvis.planning.ibvs.law import desired as desired_points
from jaxvis.vision.camera import Camera
from jaxvis.vision.visibility import prepare_view

if TYPE_CHECKING:
    from jaxvis.planning.problem import Scenario


def _keep_rt(keep, T: Rt) -> Rt:
    return Rt(tuple(keep(r) for r in T.R), tuple(keep(p) for p in T.p))


def _robot_view(robot: Robot, T_flange_cam: Rt, p0, q, keep=ident):
    """Camera-frame points and the ``(6, n)`` camera-frame Jacobian (list of columns) at ``q``."""
    theta = q + robot.offset
    # sin/cos kept: otherwise each kept link entry's fusion re-evaluates the polynomial
    sc = [tuple(keep(t) for t in sincos(theta[i])) for i in range(robot.n)]
    T, axes, origins = None, [], []
    for i in range(robot.n):
        T, z, o = joint_step(robot, T, i, theta[i], sc[i])
        T = _keep_rt(keep, T)
        if z == (None, None, 1.0) and o == (None, None, None):
            z = o = None  # z = e3 at the origin of frame 0 (a DH arm's joint 1)
        elif not all(isinstance(x, jax.Array) for x in z + o):
            z, o = axis_entries(z, theta[i]), axis_entries(o, theta[i])
        axes.append(z)
        origins.append(o)
    T_0_cam = _keep_rt(keep, se3.rt_compose(T, T_flange_cam))
    T_cam_0 = _keep_rt(keep, se3.rt_inverse(T_0_cam))
    Rc0 = T_cam_0.R
    pc = T_0_cam.p
    cols = []
    for z, o in zip(axes, origins):
        if z is None:  # z = e3, o = 0: z x pc = (-pc_y, pc_x, 0)
            lin = (Rc0[0] * -pc[1] + Rc0[1] * pc[0], Rc0[3] * -pc[1] + Rc0[4] * pc[0], Rc0[6] * -pc[1] + Rc0[7] * pc[0])
            ang = (Rc0[2], Rc0[5], Rc0[8])
        else:
            r = (pc[0] - o[0], pc[1] - o[1], pc[2] - o[2])
            c = (z[1] * r[2] - z[2] * r[1], z[2] * r[0] - z[0] * r[2], z[0] * r[1] - z[1] * r[0])
            lin = se3.rot_apply(Rc0, *c)
            ang = se3.rot_apply(Rc0, *z)
        cols.append(keep_all(keep, list(lin) + list(ang)))
    if p0 is None:
        return None, cols
    X, Y, Z = p0
    pts = [se3.rt_apply(T_cam_0, X[k], Y[k], Z[k]) for k in range(X.shape[0])]
    return pts, cols


def camera_jacobian(robot: Robot, T_ee_cam: Array, q: Array) -> Array:
    """``(6, n)`` Jacobian of the camera origin's twist ``[v; w]`` in the camera frame at ``q``."""
    T_flange_cam = se3.rt_compose(se3.rt_from_matrix(robot.T_tool), se3.rt_from_matrix(jnp.asarray(T_ee_cam)))
    _, cols = _robot_view(robot, T_flange_cam, None, jnp.asarray(q))
    return jnp.stack([jnp.stack(c) for c in cols], axis=1)


def servo(robot: Robot, cam: Camera, scenario: Scenario, cfg: ServoConfig = ServoConfig()) -> ServoResult:
    """Virtual IBVS of the target points through the robot (one scenario; ``vmap`` for batches).

    Starts at ``scenario.q_initial`` with the target fixed at ``scenario.T_base_obj(robot)``
    and drives the image to the one seen from ``T_cam_obj_goal``; see the module notes for
    the law, the DLS inverse and the flags.
    """
    q0 = jnp.asarray(scenario.q_initial)
    dtype = q0.dtype
    T_cam_flange, p0 = prepare_view(robot, scenario.T_ee_cam, scenario.T_base_obj(robot), scenario.points_obj)
    T_flange_cam = se3.rt_inverse(T_cam_flange)
    desired = features(cam, desired_points(scenario))
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    mid, inv_half2 = 0.5 * (lo + hi), 4.0 / (hi - lo) ** 2
    N = len(desired)

    def look(q, keep=ident):
        pts, cols = _robot_view(robot, T_flange_cam, p0, q, keep)
        feats = features(cam, pts, keep)
        uv, err, mmin = measure(cam, feats, desired, cfg.border_px)
        jl = jnp.any((q < lo) | (q > hi))
        return feats, cols, uv, err, mmin, jl

    def step(carry, last):
        q, done, nan_seen, evec, lost, jlim, sing, used = carry
        keep = keeper(q[0])
        feats, cols, uv, err, mmin, jl = look(q, keep)
        done = done | (err < cfg.tolerance_px)
        v = camera_twist(feats, desired, cfg.depth, cfg.gain, keep)
        M = {k: keep(x) for k, x in fill(gram(cols, 6), q[0]).items()}
        fac, mu2, _, evec_new = dls_weights(M, evec, cfg.damping_max, cfg.damping_eps, keep=keep)
        y = chol_solve(fac, v, 6, keep)
        qdot = [dot(c, y) for c in cols]
        if robot.n > 6:  # redundancy: joint-limit avoidance in the image task's null space
            z = [keep(-cfg.limit_gain * (q[j] - mid[j]) * inv_half2[j]) for j in range(robot.n)]
            Jz = [sum(cols[j][r] * z[j] for j in range(robot.n)) for r in range(6)]
            y2 = chol_solve(fac, Jz, 6, keep)
            qdot = [qd + zj - dot(c, y2) for qd, zj, c in zip(qdot, z, cols)]
        qdot = jnp.stack(qdot)
        q_next = q + cfg.dt * qdot
        bad = ~(jnp.all(jnp.isfinite(q_next)) & jnp.isfinite(err))
        nan_seen = nan_seen | (bad & ~done & ~last) | (last & ~jnp.isfinite(err))
        stop = done | nan_seen | last
        moving = ~stop
        q_new = jnp.where(stop, q, q_next)
        evec = [jnp.where(stop, a, b) for a, b in zip(evec, evec_new)]
        lost = lost | (mmin < 0)
        jlim = jlim | jl
        sing = sing | (moving & (mu2 > 0))
        used = used + moving.astype(jnp.int32)
        mu = jnp.where(moving, jnp.sqrt(mu2), 0.0).astype(dtype)
        out = (q, jnp.stack(uv).reshape(N, 2), err, mu)
        return (q_new, done, nan_seen, evec, lost, jlim, sing, used), out

    # ``steps + 1`` iterations, the last one only looks (records the final state, moves not):
    # cheaper than looking again after the scan and concatenating the (large) recorded paths.
    f = jnp.zeros((), bool)
    carry0 = (q0, f, f, initial_vector(q0[0]), f, f, f, jnp.zeros((), jnp.int32))
    last = jnp.arange(cfg.steps + 1) == cfg.steps
    (qf, done, nan_seen, _, lost, jlim, sing, used), (q_path, uv_path, err_path, mus) = jax.lax.scan(
        step, carry0, last
    )
    converged = (err_path[-1] < cfg.tolerance_px) & ~nan_seen
    return ServoResult(
        q=q_path,
        uv=uv_path,
        error_px=err_path,
        damping=mus[:-1],
        converged=converged,
        steps_used=used,
        local_minimum=stalled(err_path, cfg) & ~converged & ~nan_seen,
        joint_limit=jlim,
        lost_view=lost,
        near_singular=sing,
        nan=nan_seen,
    )
