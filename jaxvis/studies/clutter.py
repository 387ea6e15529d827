"""A study's workcell: the ``[scene]`` table of a study file, and the random clutter it draws
around each task's target.

::

    [scene]                            # present: every task has a workcell (absent: the image alone)
    table = "under_target"             # the table top at the target's lowest point; "none"; or a height (m)
    obstacles = 4                      # boxes drawn around each task's target (0: the table alone)
    distance_m = [0.18, 0.40]          # horizontal distance of a box's centre from the target's centre
    footprint_m = [0.04, 0.12]         # each side of a box's footprint
    height_m = [0.05, 0.35]            # a box's height (it stands on the table)
    link_radius_m = "arm"              # the arm's body (jaxvis.Scene): "arm" (the catalogue's, or a URDF's collision shapes), one radius, or one per joint
    camera_size_m = [0.06, 0.06, 0.10]
    clearance_m = 0.0
    self_occlusion = true
    target_is_obstacle = true
    self_collision = true

Distributions, per box, independent: azimuth about the target's centre ``U(-180, 180)`` deg,
distance ``U(distance_m)`` (pushed out, where nearer, until the box's footprint circle clears
the target's by 1 cm: boxes never overlap the target), footprint sides ``U(footprint_m)``
each, yaw ``U(-180, 180)`` deg, height ``U(height_m)``, standing on the table top (on the
target's lowest point where there is no table). Boxes may overlap each other (a fixture of
odd shape). Nothing is redrawn: a task whose start or goal the clutter blocks is reported
``OCCLUDED_AT_ENDS`` or ``COLLISION_AT_ENDS``.

Reproducibility: task ``i``'s clutter depends only on ``(seed, i)`` and its target (NumPy's
generator seeded with ``[seed, CLUTTER_STREAM, i]``), so chunks and processes agree.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis.batch.pool import built_once
from jaxvis.kinematics.robot import Robot
from jaxvis.planning.problem import Scenario
from jaxvis.scene.body import CAMERA_SIZE_M
from jaxvis.scene.scene import Scene

#: Mixed into every task's seed: the clutter's stream is not the scenario generator's.
CLUTTER_STREAM = 0x5CE7E
#: The most boxes per task (each is checked at every sample of every path).
MAX_OBSTACLES = 16

DEFAULTS = {
    "table": "under_target",
    "obstacles": 0,
    "distance_m": [0.18, 0.40],
    "footprint_m": [0.04, 0.12],
    "height_m": [0.05, 0.35],
    "link_radius_m": "arm",
    "camera_size_m": list(CAMERA_SIZE_M),
    "clearance_m": 0.0,
    "self_occlusion": True,
    "target_is_obstacle": True,
    "self_collision": True,
}


def check_options(o: dict) -> dict:
    """The ``[scene]`` table resolved over ``DEFAULTS``; ``ValueError`` naming the key."""
    unknown = sorted(set(o) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown key(s) {unknown}; known: {sorted(DEFAULTS)}")
    out = {**DEFAULTS, **o}
    t = out["table"]
    if not (t in ("none", "under_target") or (isinstance(t, (int, float)) and not isinstance(t, bool)
                                              and math.isfinite(t))):
        raise ValueError(f"table: 'none', 'under_target' or a finite height (m), got {t!r}")
    k = out["obstacles"]
    if not isinstance(k, int) or isinstance(k, bool) or not 0 <= k <= MAX_OBSTACLES:
        raise ValueError(f"obstacles: need an int in 0..{MAX_OBSTACLES}, got {k!r}")
    for name in ("distance_m", "footprint_m", "height_m"):
        r = out[name]
        if (not isinstance(r, (list, tuple)) or len(r) != 2
                or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in r) or not 0 < r[0] <= r[1]):
            raise ValueError(f"{name}: need [lo, hi] with 0 < lo <= hi (m), got {r!r}")
        out[name] = [float(r[0]), float(r[1])]
    for name in ("self_occlusion", "target_is_obstacle", "self_collision"):
        if not isinstance(out[name], bool):
            raise ValueError(f"{name}: need true or false, got {out[name]!r}")
    # The body's fields (pure Python: a study file is checked before JAX starts).
    r = out["link_radius_m"]
    radii = r if isinstance(r, list) else [0.0 if r == "arm" else r]
    if not radii or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x >= 0
                            for x in radii):
        raise ValueError(f"link_radius_m: need \"arm\", one radius or one per joint, finite and >= 0 m, got {r!r}")
    size = out["camera_size_m"]
    if (not isinstance(size, list) or len(size) != 3
            or not all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in size)):
        raise ValueError(f"camera_size_m: need [width, height, length], finite and >= 0 m, got {size!r}")
    c = out["clearance_m"]
    if not (isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) and c >= 0):
        raise ValueError(f"clearance_m: need a finite clearance >= 0 m, got {c!r}")
    return out


def _targets(robot: Robot, scenarios: Scenario) -> np.ndarray:
    """Every task's target points in the base frame ``(n, N, 3)`` (float64)."""
    fn = built_once(("clutter.targets",), lambda: jax.jit(jax.vmap(lambda r, s: s.T_base_obj(r), in_axes=(None, 0))))
    bare = Scenario(scenarios.q_initial, scenarios.T_cam_obj_initial, scenarios.T_cam_obj_goal, scenarios.T_ee_cam,
                    scenarios.points_obj)
    T = np.asarray(fn(robot, bare), float)
    P = np.asarray(scenarios.points_obj, float)
    return np.einsum("nij,nkj->nki", T[:, :3, :3], P) + T[:, None, :3, 3]


def scenes(robot: Robot, scenarios: Scenario, ids, seed: int, options: dict) -> Scene:
    """The workcell of every task (a ``Scene`` with a leading axis ``n``, the robot's dtype):
    ``options`` a checked ``[scene]`` table, ``ids`` the tasks' indices in the study's stream."""
    o = check_options(options)
    pts = _targets(robot, scenarios)
    n, K = pts.shape[0], o["obstacles"]
    ids = np.asarray(ids, np.int64).reshape(-1)
    centre = 0.5 * (pts.min(axis=1) + pts.max(axis=1))
    lowest = pts[:, :, 2].min(axis=1)
    if o["table"] == "under_target":
        table = lowest
    elif o["table"] == "none":
        table = np.full(n, -np.inf)
    else:
        table = np.full(n, float(o["table"]))
    floor = np.where(np.isfinite(table), table, lowest)
    reach = np.linalg.norm(pts[:, :, :2] - centre[:, None, :2], axis=-1).max(axis=1)  # the target's footprint radius
    poses = np.tile(np.eye(4), (n, K, 1, 1))
    half = np.zeros((n, K, 3))
    for t in range(n):
        g = np.random.default_rng([int(seed), CLUTTER_STREAM, int(ids[t])])
        psi = g.uniform(-np.pi, np.pi, K)
        dist = g.uniform(*o["distance_m"], K)
        sides = g.uniform(*o["footprint_m"], (K, 2))
        yaw = g.uniform(-np.pi, np.pi, K)
        height = g.uniform(*o["height_m"], K)
        dist = np.maximum(dist, reach[t] + 0.5 * np.hypot(sides[:, 0], sides[:, 1]) + 0.01)
        c, s = np.cos(yaw), np.sin(yaw)
        poses[t, :, 0, 0], poses[t, :, 0, 1], poses[t, :, 1, 0], poses[t, :, 1, 1] = c, -s, s, c
        poses[t, :, 0, 3] = centre[t, 0] + dist * np.cos(psi)
        poses[t, :, 1, 3] = centre[t, 1] + dist * np.sin(psi)
        poses[t, :, 2, 3] = floor[t] + 0.5 * height
        half[t] = np.stack([0.5 * sides[:, 0], 0.5 * sides[:, 1], 0.5 * height], axis=1)
    dt = robot.dtype
    arr = lambda x: jnp.asarray(np.asarray(x, dt))  # noqa: E731
    radius = None if o["link_radius_m"] == "arm" else o["link_radius_m"]
    body = Scene.create(link_radius_m=radius, camera_size_m=o["camera_size_m"], clearance_m=o["clearance_m"])
    rep = lambda x: None if x is None else arr(np.broadcast_to(np.asarray(x), (n,) + np.shape(x)))  # noqa: E731
    return Scene(box_poses=arr(poses), box_half_extents=arr(half), sphere_centres=arr(np.zeros((n, 0, 3))),
                 sphere_radii=arr(np.zeros((n, 0))), capsule_ends=arr(np.zeros((n, 0, 2, 3))),
                 capsule_radii=arr(np.zeros((n, 0))), table_z=arr(table), link_radius_m=rep(body.link_radius_m),
                 camera_size_m=rep(body.camera_size_m), clearance_m=rep(body.clearance_m),
                 self_occlusion=o["self_occlusion"], target_is_obstacle=o["target_is_obstacle"],
                 self_collision=o["self_collision"])


def with_clutter(robot: Robot, scenarios: Scenario, ids, seed: int, options: dict | None) -> Scenario:
    """``scenarios`` with their workcells (``options`` ``None``: as they are)."""
    if options is None:
        return scenarios
    return dataclasses.replace(scenarios, scene=scenes(robot, scenarios, ids, seed, options))
