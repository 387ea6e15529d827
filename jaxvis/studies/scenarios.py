"""Scenario generators: randomized tasks for studies (and, in ``paper``, the paper's setup).

``random(robot, camera, n, seed)`` draws tasks of the paper's kind: a box-shaped target on
the table in front of the arm, a start view from nearly overhead and a goal view from a
tilted direction with an in-plane rotation, both looking at the target's centre.

Distributions (every one an option of ``random``; angles in degrees, lengths in metres):

* target centre: horizontal distance from the base axis ``U(target_radius_m)`` =
  ``U(0.30, 0.50)``, azimuth about the base z axis ``U(-target_azimuth_deg, +)`` = ``±45``,
  height ``U(target_height_m)`` = ``U(0.00, 0.15)``; yaw about the vertical ``U(-180, 180)``;
  the target is a cube of edge ``target_size_m`` = 0.2 (its 8 vertices are the points);
* scaled to the arm: ``target_radius_m`` and ``target_height_m`` are multiplied by
  ``reach_scale``, by default (``"auto"``) the arm's reach over the CRS A465's
  (``kinematics.robot.reach_m``: 0.711 m), so the numbers above are the A465's and another arm
  gets the same task in its own workspace (UR5e x1.36, UR10e x1.92, UR3e x0.84, Panda x1.21);
  the camera distances are not scaled (they follow the lens and the target's size);
* camera distance to the target centre, drawn independently at each end,
  ``U(distance_m)`` = ``U(0.32, 0.45)`` (with a 3 mm lens on the XC-HR70 the 20 cm cube
  fills the image at 0.3 m: nearer draws are mostly rejected);
* viewing direction (from the target to the camera): at the start a tilt from the vertical
  ``U(initial_tilt_deg)`` = ``U(0, 20)`` ("overhead") at an azimuth ``U(-180, 180)``; at
  the goal a tilt ``U(goal_tilt_deg)`` = ``U(20, 60)`` (the out-of-plane rotation) at the
  start's azimuth plus ``U(±azimuth_spread_deg)`` = ``±60`` (how far the camera travels
  around the target);
* roll about the optical axis: at the start ``U(-180, 180)`` from the reference frame
  below, at the goal the start's roll plus ``U(±roll_spread_deg)`` = ``±90`` (the in-plane
  rotation);
* hand-eye ``T_ee_cam``: optical axis along the flange z axis, the camera centre
  ``hand_eye_offset_m`` = 0.05 off the J6 axis along flange x (a scalar, or a ``(lo, hi)``
  range drawn per task);
* ``q_initial``: uniformly one of the in-limit IK branches of the start pose.

A draw is accepted when the start pose has an in-limit IK branch, the goal pose has one, and
all 8 vertices are in the image with ``border_px`` (default 10 px) at both ends. With the
defaults, the CRS-A465 and a 3 mm lens about 1 draw in 4 is accepted (the goal's joint limits
reject most), so each task tries ``attempts`` (default 32) draws and keeps the first accepted
one; ``accepted`` in ``sample`` says which tasks found none (1 of 20,000 at seeds 0 and 1
with the defaults): they keep the last draw with ``q_initial`` clipped into the limits, and
planning reports them as ``NOT_VISIBLE_AT_ENDS`` or ``NO_IK``.

Reproducibility: task ``i`` depends only on ``(seed, i)`` and the dtype (its key is
``fold_in(PRNGKey(seed), i)``, threefry, identical on every backend), so chunked or sharded
generation (``start=``) gives the same tasks as one big call.

Camera reference frame for a viewing direction ``u`` (target -> camera) at tilt ``theta``
and azimuth ``psi``: ``z = -u``, ``y = d u / d theta`` (image "down" is the world's down the
slope, so the world's up appears up in the image), ``x = y x z``; then the roll about z.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis._types import Array
from jaxvis.batch.compile_cache import Program
from jaxvis.batch.pool import Pool, built_once, local_devices
from jaxvis.kinematics import robots, se3
from jaxvis.kinematics.ik import check_closed_form, ik
from jaxvis.kinematics.robot import Robot, reach_m
from jaxvis.planning.problem import Scenario
from jaxvis.vision.camera import Camera
from jaxvis.vision.target import box_vertices
from jaxvis.vision.visibility import pose_margin

#: Defaults of ``random`` / ``sample`` (see the module notes).
DEFAULTS = dict(
    target_radius_m=(0.30, 0.50),
    target_azimuth_deg=45.0,
    target_height_m=(0.0, 0.15),
    target_size_m=0.2,
    distance_m=(0.32, 0.45),
    initial_tilt_deg=(0.0, 20.0),
    goal_tilt_deg=(20.0, 60.0),
    azimuth_spread_deg=60.0,
    roll_spread_deg=90.0,
    hand_eye_offset_m=0.05,
    border_px=10.0,
    attempts=32,
    initial_branch="random",
    reach_scale="auto",
)


class Sample(NamedTuple):
    """``sample``'s result: the tasks, which were accepted, and the drawn parameters.

    ``params``: a dict of ``(n,)`` arrays a study stores as columns: ``target_radius_m``,
    ``target_height_m``, ``initial_distance_m``, ``goal_distance_m``, ``initial_tilt_deg``,
    ``goal_tilt_deg``, ``azimuth_change_deg``, ``roll_change_deg``, ``hand_eye_offset_m``,
    ``attempt`` (index of the accepted draw).
    """

    scenario: Scenario
    accepted: Array
    params: dict


def _range(name, value):
    lo, hi = (value, value) if np.ndim(value) == 0 else value
    lo, hi = float(lo), float(hi)
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
        raise ValueError(f"scenarios.random: {name} must be a finite number or a (lo, hi) range with lo <= hi, got {value!r}")
    return lo, hi


def check_options(opts: dict) -> dict:
    """The options of ``random`` with their defaults, checked (``ValueError`` naming the option)."""
    unknown = sorted(set(opts) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"scenarios.random: unknown option(s) {unknown}; known: {sorted(DEFAULTS)}")
    o = {**DEFAULTS, **opts}
    out = {}
    for k, v in o.items():
        if k == "reach_scale":
            if v != "auto" and not (isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v > 0):
                raise ValueError(f"scenarios.random: reach_scale must be 'auto' or a number > 0, got {v!r}")
            out[k] = v if v == "auto" else float(v)
        elif k == "initial_branch":
            if v not in ("random", "farthest_from_limits"):
                raise ValueError(f"scenarios.random: initial_branch must be 'random' or 'farthest_from_limits', got {v!r}")
            out[k] = v
        elif k == "attempts":
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"scenarios.random: attempts must be an int >= 1, got {v!r}")
            out[k] = int(v)
        elif k in ("target_azimuth_deg", "azimuth_spread_deg", "roll_spread_deg", "target_size_m", "border_px"):
            lo, hi = _range(k, v)
            if lo != hi or lo < 0:
                raise ValueError(f"scenarios.random: {k} must be one number >= 0, got {v!r}")
            out[k] = lo
        else:
            out[k] = _range(k, v)
    if out["distance_m"][0] <= 0 or out["target_size_m"] <= 0:
        raise ValueError("scenarios.random: distance_m and target_size_m must be > 0")
    return out


def reach_scale(robot: Robot, option="auto") -> float:
    """The factor ``sample`` applies to the target's placement (module notes; host call)."""
    if option != "auto":
        return float(option)
    return reach_m(robot) / reach_m(robots.crs_a465(dtype=robot.dtype))


def _scaled_to(robot: Robot, o: dict) -> dict:
    s = reach_scale(robot, o["reach_scale"])
    out = {**o, "reach_scale": s}
    for k in ("target_radius_m", "target_height_m"):
        out[k] = (o[k][0] * s, o[k][1] * s)
    return out


def hand_eye(offset_m, dtype=jnp.float32) -> Array:
    """``T_ee_cam``: optical axis along flange z, camera centre ``offset_m`` along flange x."""
    T = jnp.eye(4, dtype=dtype)
    return T.at[0, 3].set(offset_m)


def camera_pose(p_target, distance, tilt, azimuth, roll) -> Array:
    """``T_world_cam`` looking at ``p_target`` from ``distance`` along the direction at
    ``tilt`` from the vertical and ``azimuth`` about it (rad), rolled by ``roll`` (module notes)."""
    st, ct = jnp.sin(tilt), jnp.cos(tilt)
    sp, cp = jnp.sin(azimuth), jnp.cos(azimuth)
    u = jnp.stack([st * cp, st * sp, ct])  # target -> camera
    y = jnp.stack([ct * cp, ct * sp, -st])  # d u / d tilt: unit, orthogonal to u
    z = -u
    x = jnp.cross(y, z)
    R = jnp.stack([x, y, z], axis=1) @ se3.rot_z(roll)
    return se3.make_transform(R, p_target + distance * u)


def _draw(robot: Robot, cam: Camera, key, o: dict, dtype):
    deg = np.pi / 180.0
    ks = jax.random.split(key, 13)

    def U(k, lohi):
        return jax.random.uniform(k, (), dtype, lohi[0], lohi[1])

    radius = U(ks[0], o["target_radius_m"])
    azim = U(ks[1], (-o["target_azimuth_deg"] * deg, o["target_azimuth_deg"] * deg))
    height = U(ks[2], o["target_height_m"])
    yaw = U(ks[3], (-np.pi, np.pi))
    p_t = jnp.stack([radius * jnp.cos(azim), radius * jnp.sin(azim), height])
    T_base_obj = se3.make_transform(se3.rot_z(yaw), p_t)
    d0, d1 = U(ks[4], o["distance_m"]), U(ks[5], o["distance_m"])
    tilt0 = U(ks[6], tuple(a * deg for a in o["initial_tilt_deg"]))
    tilt1 = U(ks[7], tuple(a * deg for a in o["goal_tilt_deg"]))
    psi0 = U(ks[8], (-np.pi, np.pi))
    # the goal's azimuth relative to the start's: how far the camera travels around the target
    psi1 = psi0 + U(ks[9], (-o["azimuth_spread_deg"] * deg, o["azimuth_spread_deg"] * deg))
    roll0 = U(ks[10], (-np.pi, np.pi))
    droll = U(ks[11], (-o["roll_spread_deg"] * deg, o["roll_spread_deg"] * deg))
    offset = U(ks[12], o["hand_eye_offset_m"])
    T_ee_cam = hand_eye(offset, dtype)
    T_base_cam0 = camera_pose(p_t, d0, tilt0, psi0, roll0)
    T_base_cam1 = camera_pose(p_t, d1, tilt1, psi1, roll0 + droll)
    params = dict(
        target_radius_m=radius, target_height_m=height, initial_distance_m=d0, goal_distance_m=d1,
        initial_tilt_deg=tilt0 / deg, goal_tilt_deg=tilt1 / deg, azimuth_change_deg=(psi1 - psi0) / deg,
        roll_change_deg=droll / deg, hand_eye_offset_m=offset,
    )
    return T_base_obj, T_ee_cam, T_base_cam0, T_base_cam1, params


def _one(robot: Robot, cam: Camera, key, o: dict, dtype):
    """One accepted-or-last draw for one task key (``attempts`` draws, first accepted)."""
    points = box_vertices(jnp.zeros(3, dtype), o["target_size_m"])

    def attempt(k):
        k_draw, k_branch = jax.random.split(k)
        T_base_obj, T_ee_cam, T0, T1, params = _draw(robot, cam, k_draw, o, dtype)
        T_ee_inv = se3.inverse(T_ee_cam)
        sol0 = ik(robot, T0 @ T_ee_inv)
        sol1 = ik(robot, T1 @ T_ee_inv)
        v0, v1 = sol0.valid, sol1.valid
        lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
        if o["initial_branch"] == "random":  # uniformly one of the in-limit branches
            score = jnp.where(v0, jax.random.uniform(k_branch, v0.shape, dtype), -1.0)
        else:  # the in-limit branch whose nearest joint limit is farthest (normalized by range)
            room = jnp.min(jnp.minimum(sol0.q - lo, hi - sol0.q) / (hi - lo), axis=-1)
            score = jnp.where(v0, room, -1.0)
        q0 = jnp.clip(sol0.q[jnp.argmax(score)], lo, hi)  # clip: only changes a rejected draw
        T_cam_obj0 = se3.inverse(T0) @ T_base_obj
        T_cam_obj1 = se3.inverse(T1) @ T_base_obj
        seen = (pose_margin(cam, T_cam_obj0, points, o["border_px"]) >= 0) & (
            pose_margin(cam, T_cam_obj1, points, o["border_px"]) >= 0)
        ok = jnp.any(v0) & jnp.any(v1) & seen
        sc = Scenario(q_initial=q0, T_cam_obj_initial=T_cam_obj0, T_cam_obj_goal=T_cam_obj1, T_ee_cam=T_ee_cam,
                      points_obj=points)
        return sc, ok, params

    keys = jax.vmap(lambda a: jax.random.fold_in(key, a))(jnp.arange(o["attempts"]))
    scs, oks, params = jax.vmap(attempt)(keys)
    first = jnp.where(jnp.any(oks), jnp.argmax(oks), o["attempts"] - 1)
    pick = jax.tree_util.tree_map(lambda x: x[first], (scs, params))
    return pick[0], jnp.any(oks), {**pick[1], "attempt": first.astype(jnp.int32)}


#: Tasks per generation call: every call has this shape (the last padded), so task ``i`` is
#: bitwise the same whatever ``n`` and ``start`` (differently shaped programs round differently).
GEN_BLOCK = 256


#: ``sample`` warns (``RarelyAcceptedWarning``) when fewer tasks than this fraction found an
#: accepted draw within ``attempts``: the rest end ``NOT_VISIBLE_AT_ENDS`` (or ``NO_IK``).
MIN_ACCEPTED = 0.5


class RarelyAcceptedWarning(UserWarning):
    """Most drawn tasks were never accepted: the options and the camera rarely agree."""


def _warn_if_rarely_accepted(camera: Camera, ok: np.ndarray, o: dict) -> None:
    if ok.size == 0 or ok.mean() >= MIN_ACCEPTED:
        return
    import warnings

    fx, fy = float(camera.fx), float(camera.fy)
    W, H, b = float(camera.width), float(camera.height), o["border_px"]
    d = o["distance_m"][0]
    w_m, h_m = d * (W - 2 * b) / fx, d * (H - 2 * b) / fy  # what the image minus the border spans at d
    size = o["target_size_m"]
    if size >= min(w_m, h_m):
        cause = (f"the {size:g} m target does not fit the view: at the nearest drawn distance ({d:g} m) the image "
                 f"minus the {b:g} px border spans {w_m:.3f} x {h_m:.3f} m (fx = {fx:.0f} px). Use a shorter lens "
                 f"(e.g. jv.cameras.xc_hr70(focal_mm=3.0)), larger distance_m, or a smaller target_size_m")
    else:
        cause = ("both end views rarely keep the whole target inside the image within the arm's reach: widen "
                 "distance_m, lower goal_tilt_deg or roll_spread_deg, or raise attempts")
    warnings.warn(f"scenarios.random: only {int(ok.sum())} of {ok.size} tasks found an accepted draw in "
                  f"{o['attempts']} attempts (the others will end NOT_VISIBLE_AT_ENDS or NO_IK): {cause}",
                  RarelyAcceptedWarning, stacklevel=3)


def sample(robot: Robot, camera: Camera, n: int, seed: int = 0, start: int = 0, devices=None, **options) -> Sample:
    """Tasks ``start .. start+n-1`` of the random stream ``seed``; see the module notes.

    Returns ``Sample(scenario, accepted, params)`` with a leading axis ``n`` (jax arrays in
    the robot's dtype), generated in blocks of ``GEN_BLOCK`` spread over ``devices`` (default:
    all local devices). Unknown or malformed options raise ``ValueError`` naming them.
    """
    o = check_options(options)
    if not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"scenarios.random: n must be an int >= 0, got {n!r}")
    if not isinstance(start, (int, np.integer)) or start < 0 or start + n > 2**32:
        raise ValueError(f"scenarios.random: start must be an int in [0, 2**32 - n], got {start!r}")
    if not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**32:
        raise ValueError(f"scenarios.random: seed must be an int in [0, 2**32), got {seed!r}")
    check_closed_form(robot)
    o = _scaled_to(robot, o)
    dtype = robot.dtype

    def build():
        def batch(robot, camera, ids, seed):  # the argument order of pool.Pool's calls
            base = jax.random.PRNGKey(seed)
            return jax.vmap(lambda i: _one(robot, camera, jax.random.fold_in(base, i), o, dtype))(ids)

        return Program(f"scenarios.sample({sorted(o.items())}, {dtype})", batch)

    fn = built_once(("scenarios", jax.tree_util.tree_structure((robot, camera)), tuple(sorted(o.items())),
                     str(dtype)), build)
    # Blocks go round-robin to the local devices (one program, run on each).
    pool = Pool(local_devices(devices, "scenarios.random"), robot, camera, np.uint32(seed))
    try:
        futures = []
        for lo in range(start, start + max(n, 1), GEN_BLOCK):
            ids = np.arange(lo, lo + GEN_BLOCK, dtype=np.uint64).astype(np.uint32)  # wraps past 2**32 - 1: padding only
            futures.append(pool.submit(pool.next(), lambda call, ids: call(fn, ids), ids))
        parts = [jax.tree_util.tree_map(np.asarray, f.result()) for f in futures]
    finally:
        pool.close()
    # device_put, not jnp.asarray: that compiles a small conversion for every new n
    sc, ok, params = jax.tree_util.tree_map(lambda *x: jax.device_put(np.concatenate(x)[:n]), *parts)
    _warn_if_rarely_accepted(camera, np.asarray(ok), o)
    return Sample(sc, ok, params)


def template(robot: Robot, **options) -> Scenario:
    """One scenario of the shape and dtype ``sample`` draws, without drawing (host numpy): the
    joints at the middle of their limits, identity poses, the target's vertices. Enough for
    ``planning.validate`` to check a camera and a ``PlanConfig`` before any task is generated
    (a generation block costs seconds on an arm served by the numeric IK)."""
    o = check_options(options)
    dt = robot.dtype
    eye = np.eye(4, dtype=dt)
    points = np.asarray(box_vertices(np.zeros(3), o["target_size_m"]), dt)
    return Scenario(q_initial=np.asarray(robot.qlim, dt).mean(axis=1), T_cam_obj_initial=eye, T_cam_obj_goal=eye.copy(),
                    T_ee_cam=eye.copy(), points_obj=points)


def random(robot: Robot, camera: Camera, n: int, seed: int = 0, start: int = 0, devices=None,
           **options) -> Scenario:
    """``n`` random tasks (a ``Scenario`` with a leading axis ``n``), deterministic from ``seed``.

    Options and distributions: see the module notes (``DEFAULTS``). ``start`` picks the first
    task index, so ``random(..., n=10, start=10)`` continues ``random(..., n=10)``.
    """
    return sample(robot, camera, n, seed, start, devices, **options).scenario


# --------------------------------------------------------------------------- the paper's setup


def paper(reduced_fov: bool = False, dtype=None):
    """The reconstructed setup of the paper's experiment: ``(robot, camera, scenario, config)``
    (``jaxvis.paper.setup.load``: the frozen scenario and its provenance)."""
    from jaxvis.paper.setup import load

    return load(reduced_fov, dtype)
