"""Virtual image-based visual servoing (paper V-B/C): through the robot and free-flying.

Both servos run the proportional IBVS law of Hutchinson, Hager and Corke (1996) on the
target's points in normalized image coordinates inside one ``lax.scan`` of static length:

* features ``s = (x_1, y_1, ..., x_N, y_N)``, desired ``s*`` from ``T_cam_obj_goal``,
  error ``e = s - s*`` (the paper's eq. 8 has the opposite sign; the law below is the same);
* camera twist (camera frame, rows ``[v; w]``) ``v = -gain L^+ e`` with the ``(2N, 6)``
  interaction matrix ``L`` (``camera.interaction_matrix`` convention), solved through the
  normal equations ``(L^T L + t I) v = L^T e`` with an unrolled 6x6 Cholesky and a tiny
  Tikhonov term ``t = eps(dtype) * trace(L^T L)`` that only matters when ``L`` is singular;
* robot (``servo``): ``qdot = J_cam^# v`` with ``J_cam`` the robot Jacobian of the camera
  origin expressed in the camera frame and the damped least-squares inverse
  ``J^# = J^T (J J^T + mu^2 I)^-1`` (again an unrolled Cholesky), where
  ``mu^2 = (1 - (sigma_min / damping_eps)^2) damping_max^2`` when ``sigma_min < damping_eps``
  and 0 otherwise (Chiaverini & Siciliano 1994; note ``mu^2`` is used as is, not squared
  again); then ``q <- q + dt qdot``;
* free camera (``servo_camera``): ``T_obj_cam <- T_obj_cam @ exp_twist(dt v)`` (what the
  Machine Vision Toolbox ``IBVS`` class and ViSP's ``vpSimulatorCamera`` do).

``sigma_min`` estimate: the smallest eigenvalue of ``M = J J^T`` by ``SIGMA_ITERS`` inverse
power iterations (each one solve with the Cholesky factor of ``M + t I`` already needed for
nothing else, so one extra factorization per step), warm-started from the previous step's
eigenvector, then ``sigma_min = sqrt(Rayleigh quotient)``. The Rayleigh quotient never
underestimates, its error is quadratic in the eigenvector error, and inverse iteration
converges fastest exactly near a singularity (ratio ``lambda_1 / lambda_2 -> 0``); the
tests compare it with ``numpy.linalg.svd`` along servo paths. ``jnp.linalg.eigvalsh`` per
step would be exact but is a LAPACK call that does not fuse into the scan body.

Depths for ``L`` (``ServoConfig.depth``): ``"current"`` the true current depths (from the
simulated pose), ``"desired"`` the constant goal depths ``Z*`` with the current features,
``"mean"`` ``L = (L(s, Z) + L(s*, Z*)) / 2`` (ViSP's ``vpServo::MEAN``, Malis 2004).

Everything per step is written with scalar algebra (lists of scalars, no tiny matmuls or
stacks except the per-step outputs), so under ``vmap`` XLA fuses a step into a few loops.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import se3
from .camera import Camera, margin_px
from .dls import (  # noqa: F401  (SIGMA_ITERS, cholesky_solve, damped_inverse are public here too)
    SIGMA_ITERS,
    DampedInverse,
    _add_diag,
    _chol,
    _chol_solve,
    _dls_weights,
    _dot,
    _fill,
    _gram,
    _ident,
    _initial_vector,
    _keep_all,
    _keeper,
    _madd,
    _smallest_eig,
    _sym_apply,
    _tikhonov,
    _trace,
    _zero_like,
    cholesky_solve,
    damped_inverse,
)
from .problem import Scenario
from .robot import Robot, _compose_link, link_transform
from .se3 import Rt
from .visibility import MIN_DEPTH_M, prepare_view

Array = jnp.ndarray


DEPTH_MODES = ("current", "desired", "mean")


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["gain", "dt", "damping_max", "damping_eps", "tolerance_px", "stall_px", "border_px"],
    meta_fields=["steps", "depth"],
)
@dataclasses.dataclass(frozen=True)
class ServoConfig:
    """IBVS settings. Traced: ``gain`` (lambda, 1/s), ``dt`` (s), ``damping_max`` (largest DLS
    damping ``mu``), ``damping_eps`` (``sigma_min`` below which damping starts),
    ``tolerance_px`` (converged when the max feature error is below it, px), ``stall_px``
    (local minimum when the error decreases by less than this per step at the end, px),
    ``border_px`` (forbidden image border for the lost-view flag, px). Static: ``steps``
    (scan length), ``depth`` (``"current" | "desired" | "mean"``, see the module notes).
    """

    gain: Array = 0.5
    dt: Array = 0.05
    damping_max: Array = 0.05
    damping_eps: Array = 0.05
    tolerance_px: Array = 0.5
    stall_px: Array = 1e-3
    border_px: Array = 0.0
    steps: int = 500
    depth: str = "current"

    def __post_init__(self):
        if self.depth not in DEPTH_MODES:
            raise ValueError(f"ServoConfig.depth: unknown mode {self.depth!r}; choose from {DEPTH_MODES}")
        if not isinstance(self.steps, int) or self.steps < 1:
            raise ValueError(f"ServoConfig.steps: need an int >= 1, got {self.steps!r}")


class ServoResult(NamedTuple):
    """Robot IBVS result.

    ``q`` ``(steps+1, n)`` joint path (frozen after convergence or a NaN); ``uv``
    ``(steps+1, N, 2)`` image points; ``error_px`` ``(steps+1,)`` max over points of the
    Euclidean pixel distance to the desired point; ``damping`` ``(steps,)`` the DLS damping
    ``mu`` used at each step (``mu^2`` is added to ``J J^T``; 0 on frozen steps);
    ``converged`` final error below ``tolerance_px``; ``steps_used`` int32 number of steps
    that moved; flags: ``local_minimum`` (not converged, no NaN, and the error decreased by
    less than ``stall_px`` per step on average over the last ``STALL_WINDOW`` steps; an
    error that grows also counts: the servo is not getting anywhere), ``joint_limit`` (some ``q`` on the path
    outside ``robot.qlim``), ``lost_view`` (some point's margin to the image shrunk by
    ``border_px`` negative, or behind the camera, somewhere on the path), ``near_singular``
    (damping active at some step), ``nan`` (a non-finite value appeared; the path froze).
    """

    q: Array
    uv: Array
    error_px: Array
    damping: Array
    converged: Array
    steps_used: Array
    local_minimum: Array
    joint_limit: Array
    lost_view: Array
    near_singular: Array
    nan: Array


# --------------------------------------------------------------------------- features and law


def _features(cam: Camera, pts, keep=_ident):
    """Camera-frame points (list of (X, Y, Z)) -> normalized (x, y), depth, pixels, margins."""
    feats = []
    for X, Y, Z in pts:
        iz = 1.0 / jnp.where(Z > MIN_DEPTH_M, Z, MIN_DEPTH_M)
        x, y = keep(X * iz), keep(Y * iz)
        feats.append((x, y, Z, iz))
    return feats


def _measure(cam: Camera, feats, desired, border_px):
    """Pixels (flat list), max pixel error, min margin (px) of the current features."""
    uv, err, mmin = [], None, None
    for (x, y, Z, _), (xd, yd, _, _) in zip(feats, desired):
        u = cam.fx * x + cam.cx
        v = cam.fy * y + cam.cy
        uv += [u, v]
        du, dv = cam.fx * (x - xd), cam.fy * (y - yd)
        d = jnp.sqrt(du * du + dv * dv)
        err = d if err is None else jnp.maximum(err, d)
        m = margin_px(cam, u, v, Z, border_px, MIN_DEPTH_M)
        mmin = m if mmin is None else jnp.minimum(mmin, m)
    return uv, err, mmin


def _rows(x, y, iz):
    rx = [-iz, None, x * iz, x * y, -(1.0 + x * x), y]
    ry = [None, -iz, y * iz, 1.0 + y * y, -(x * y), -x]
    return rx, ry


def _avg(a, b):
    if a is None and b is None:
        return None
    if a is None:
        return 0.5 * b
    if b is None:
        return 0.5 * a
    return 0.5 * (a + b)


def _camera_twist(feats, desired, depth: str, gain, keep=_ident) -> list:
    """``v = -gain (L^T L + t I)^-1 L^T e`` as 6 scalars (camera frame, ``[v; w]``)."""
    rows, errs = [], []
    for (x, y, _, iz), (xd, yd, _, izd) in zip(feats, desired):
        if depth == "current":
            rx, ry = _rows(x, y, iz)
        elif depth == "desired":
            rx, ry = _rows(x, y, izd)
        else:
            ax, ay = _rows(x, y, iz)
            bx, by = _rows(xd, yd, izd)
            rx = [_avg(p, q) for p, q in zip(ax, bx)]
            ry = [_avg(p, q) for p, q in zip(ay, by)]
        rows += [rx, ry]  # cheap products of the kept x, y, 1/Z: recomputed, not stored
        errs += [x - xd, y - yd]
    like = feats[0][0]
    A = {k: keep(v) for k, v in _fill(_gram(rows, 6), like).items()}
    b = []
    for i in range(6):
        acc = None
        for r, e in zip(rows, errs):
            acc = _madd(acc, r[i], e)
        b.append(_zero_like(like) if acc is None else keep(acc))
    fac = _chol(_add_diag(A, 6, keep(_tikhonov(A, 6))), 6, keep)
    return [-gain * vi for vi in _chol_solve(fac, b, 6, keep)]


def _desired(scenario: Scenario):
    T = se3.rt_from_matrix(scenario.T_cam_obj_goal)
    P = jnp.asarray(scenario.points_obj)
    X, Y, Z = se3.rt_apply(T, P[:, 0], P[:, 1], P[:, 2])
    return [(X[k], Y[k], Z[k]) for k in range(P.shape[0])]


def _finite_all(xs):
    ok = None
    for x in xs:
        f = jnp.isfinite(x)
        ok = f if ok is None else ok & f
    return ok


# --------------------------------------------------------------------------- robot servo


def _keep_rt(keep, T: Rt) -> Rt:
    return Rt(tuple(keep(r) for r in T.R), tuple(keep(p) for p in T.p))


def _robot_view(robot: Robot, T_flange_cam: Rt, p0, q, keep=_ident):
    """Camera-frame points and the ``(6, n)`` camera-frame Jacobian (list of columns) at ``q``."""
    theta = q + robot.offset
    # sin/cos kept: otherwise each kept link entry's fusion re-evaluates the polynomial
    sc = [tuple(keep(t) for t in se3.sincos(theta[i])) for i in range(robot.n)]
    T = _keep_rt(keep, link_transform(theta[0], robot.d[0], robot.a[0], robot.alpha[0], sc[0]))
    axes, origins = [None], [None]  # joint 1: z0 = (0, 0, 1) at the origin of frame 0
    for i in range(1, robot.n):
        axes.append((T.R[2], T.R[5], T.R[8]))
        origins.append(T.p)
        T = _keep_rt(keep, _compose_link(T, theta[i], robot.d[i], robot.a[i], robot.alpha[i], sc[i]))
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
        cols.append(_keep_all(keep, list(lin) + list(ang)))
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
    desired = _features(cam, _desired(scenario))
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    N = len(desired)

    def look(q, keep=_ident):
        pts, cols = _robot_view(robot, T_flange_cam, p0, q, keep)
        feats = _features(cam, pts, keep)
        uv, err, mmin = _measure(cam, feats, desired, cfg.border_px)
        jl = jnp.any((q < lo) | (q > hi))
        return feats, cols, uv, err, mmin, jl

    def step(carry, last):
        q, done, nan_seen, evec, lost, jlim, sing, used = carry
        keep = _keeper(q[0])
        feats, cols, uv, err, mmin, jl = look(q, keep)
        done = done | (err < cfg.tolerance_px)
        v = _camera_twist(feats, desired, cfg.depth, cfg.gain, keep)
        M = {k: keep(x) for k, x in _fill(_gram(cols, 6), q[0]).items()}
        fac, mu2, _, evec_new = _dls_weights(M, evec, cfg.damping_max, cfg.damping_eps, keep=keep)
        y = _chol_solve(fac, v, 6, keep)
        qdot = jnp.stack([_dot(c, y) for c in cols])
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
    carry0 = (q0, f, f, _initial_vector(q0[0]), f, f, f, jnp.zeros((), jnp.int32))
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
        local_minimum=_stalled(err_path, cfg) & ~converged & ~nan_seen,
        joint_limit=jlim,
        lost_view=lost,
        near_singular=sing,
        nan=nan_seen,
    )


#: Steps over which the final error decrease is averaged for the local-minimum test.
STALL_WINDOW = 10


def _stalled(err_path, cfg):
    """Mean error decrease per step over the last ``STALL_WINDOW`` steps below ``stall_px``
    (an averaged test: near a local minimum the per-step change is round-off noise)."""
    w = min(STALL_WINDOW, err_path.shape[0] - 1)
    return (err_path[-1 - w] - err_path[-1]) < cfg.stall_px * w


# The free-flying camera servo lives in ``camera_servo`` (module size); part of this interface.
from .camera_servo import CameraServoResult, exp_twist_rt, servo_camera  # noqa: E402, F401
