"""The problem statement: a ``Scenario`` (what to move where) and a ``PlanConfig`` (how).

``Scenario`` follows the paper's section III: the arm starts at ``q_initial`` seeing the
target at ``T_cam_obj_initial`` and must reach the camera pose ``T_cam_obj_goal`` relative to
the (stationary) target; ``T_ee_cam`` is the hand-eye transform.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis._types import Array
from jaxvis.kinematics import se3
from jaxvis.kinematics.ik import check_closed_form
from jaxvis.kinematics.robot import Robot, fk
from jaxvis.motion.profiles import SEGMENT_SCHEMES
from jaxvis.planning.ibvs.law import ServoConfig
from jaxvis.planning.waypoints import CRITERIA
from jaxvis.scene.scene import Scene
from jaxvis.vision.camera import check_camera


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["q_initial", "T_cam_obj_initial", "T_cam_obj_goal", "T_ee_cam", "points_obj", "scene"],
    meta_fields=[],
)
@dataclasses.dataclass(frozen=True)
class Scenario:
    """One task; every field may carry a leading batch axis for ``vmap``.

    ``q_initial`` ``(n,)`` rad; ``T_cam_obj_initial``, ``T_cam_obj_goal``, ``T_ee_cam``
    ``(4, 4)``; ``points_obj`` ``(N, 3)`` m, the target points (box vertices) in its frame.
    ``scene``: the workcell (a ``jaxvis.Scene``, obstacles in the base frame and the arm's body)
    or ``None`` (the image alone, the paper's problem): with one, every stage accepts only
    paths whose sight lines stay unblocked and whose arm keeps clear (``jaxvis.scene.margins``).
    """

    q_initial: Array
    T_cam_obj_initial: Array
    T_cam_obj_goal: Array
    T_ee_cam: Array
    points_obj: Array
    scene: Scene | None = None

    def T_base_obj(self, robot: Robot) -> Array:
        """Target pose in the world frame, eqs. (1)/(3)."""
        return se3.object_in_base(fk(robot, self.q_initial), self.T_ee_cam, self.T_cam_obj_initial)

    def T_base_ee_goal(self, robot: Robot) -> Array:
        """Goal flange pose, eqs. (2)/(5)."""
        return se3.goal_flange_pose(self.T_base_obj(robot), self.T_cam_obj_goal, self.T_ee_cam)


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["seed", "spread", "distance_spread"],
    meta_fields=["branch_waypoints", "roadmap", "nodes", "neighbors", "edge_samples", "path_nodes"],
)
@dataclasses.dataclass(frozen=True)
class RoadmapConfig:
    """The stages after the paper's method (``planning.roadmap``), for what it leaves unsolved.

    Static: ``branch_waypoints`` / ``roadmap`` switch the two stages on (both off: the paper's
    method alone, whose verdicts ``WAYPOINTS_EXHAUSTED`` / ``SERVO_FAILED`` are then final);
    ``nodes`` roadmap configurations per task (in-limit IK branches of sampled views that see
    the target, and servo path configurations; the start and the 8 goal branches come on top);
    ``neighbors`` joint-space nearest neighbours each node is joined to; ``edge_samples`` samples
    of the visibility check on every roadmap edge; ``path_nodes`` nodes of the roadmap path (evenly
    spaced along it) among which the shortcut is chosen. Traced (a sweep over them is one executable): ``seed`` (a task's samples
    come from ``fold_in(seed, hash of the task)``), ``spread`` (how far sampled view directions
    stray from the start-to-goal arc, a standard deviation on the unit sphere) and
    ``distance_spread`` (the log-normal spread of the sampled camera distances).
    """

    seed: Array = 0
    spread: Array = 0.6
    distance_spread: Array = 0.1
    branch_waypoints: bool = True
    roadmap: bool = True
    nodes: int = 96
    neighbors: int = 16
    edge_samples: int = 16
    path_nodes: int = 12

    def __post_init__(self):
        for name in ("branch_waypoints", "roadmap"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"RoadmapConfig.{name}: need a bool, got {getattr(self, name)!r}")
        for name, lo in (("nodes", 1), ("neighbors", 1), ("edge_samples", 2), ("path_nodes", 2)):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < lo:
                raise ValueError(f"RoadmapConfig.{name}: need an int >= {lo}, got {v!r}")

    @property
    def any_stage(self) -> bool:
        return self.branch_waypoints or self.roadmap


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["border_px", "fps", "blend", "servo", "roadmap"],
    meta_fields=["schemes", "samples", "max_frames", "max_depth", "criterion"],
)
@dataclasses.dataclass(frozen=True)
class PlanConfig:
    """How to plan. Traced: ``border_px`` (forbidden image border, px), ``fps`` (camera frame
    rate, 1/s), ``blend`` (LSPB blend fraction; ``nan`` = follow from the acceleration limits).
    Static: ``schemes`` (tuple of names, ``motion.SEGMENT_SCHEMES``), ``samples`` (dense samples
    per segment), ``max_frames`` (capacity of the frame-rate sampling, 0 = off).

    ``servo``: the virtual IBVS settings (a ``ServoConfig``; its ``border_px`` is the border of
    its lost-view flag, default 0: the image edge). ``roadmap``: the stages that run where the
    paper's method gives up (a ``RoadmapConfig``: branch-aware waypoints, a visibility roadmap).
    Waypoints: static ``max_depth`` (levels of
    splitting, at most ``2**max_depth - 1`` waypoints) and ``criterion`` ("half_distance" |
    "min_jacobian"). Waypoint segments use ``waypoint_scheme``.
    """

    border_px: Array = 10.0
    fps: Array = 30.0
    blend: Array = float("nan")
    servo: ServoConfig = ServoConfig()
    roadmap: RoadmapConfig = RoadmapConfig()
    schemes: tuple = ("linear",)
    samples: int = 256
    max_frames: int = 512
    max_depth: int = 3
    criterion: str = "half_distance"

    def __post_init__(self):
        schemes = (self.schemes,) if isinstance(self.schemes, str) else tuple(self.schemes)
        object.__setattr__(self, "schemes", schemes)
        if not schemes:
            raise ValueError("PlanConfig.schemes: need at least one scheme")
        for s in schemes:
            if s not in SEGMENT_SCHEMES:
                raise ValueError(f"PlanConfig.schemes: unknown scheme {s!r}; choose from {SEGMENT_SCHEMES}")
        if not isinstance(self.servo, ServoConfig):
            raise ValueError(f"PlanConfig.servo: need a ServoConfig, got {type(self.servo).__name__}")
        if not isinstance(self.roadmap, RoadmapConfig):
            raise ValueError(f"PlanConfig.roadmap: need a RoadmapConfig, got {type(self.roadmap).__name__}")
        if not isinstance(self.samples, int) or self.samples < 2:
            raise ValueError(f"PlanConfig.samples: need an int >= 2, got {self.samples!r}")
        if self.criterion not in CRITERIA:
            raise ValueError(f"PlanConfig.criterion: expected one of {CRITERIA}, got {self.criterion!r}")
        if not isinstance(self.max_depth, int) or not 0 <= self.max_depth <= 6:
            raise ValueError(f"PlanConfig.max_depth: need an int in 0..6, got {self.max_depth!r}")
        if not isinstance(self.max_frames, int) or self.max_frames < 0:
            raise ValueError(f"PlanConfig.max_frames: need an int >= 0 (0 = no frame sampling), got {self.max_frames!r}")

    @property
    def waypoint_scheme(self) -> str:
        """The scheme waypoint segments run: ``schemes[0]``, a Cartesian one executed joint-linear."""
        return self.schemes[0] if self.schemes[0] != "cartesian" else "linear"


def validate(robot: Robot, cam, scenario: Scenario, cfg: PlanConfig) -> None:
    """Host-edge checks before tracing; raises ``ValueError`` naming the field and the problem.

    Accepts a single scenario or a batch (leading axis). Visibility at the start and goal is
    not checked here: batched code reports it as a status.
    """
    check_camera(cam)
    check_closed_form(robot)  # the planner's IK is closed-form: refuse a robot it cannot solve
    n = robot.n
    q = se3.check_finite("scenario.q_initial", scenario.q_initial)
    if q.shape[-1] != n:
        raise ValueError(f"scenario.q_initial: expected {n} joint values, got shape {q.shape}")
    lo, hi = np.asarray(robot.qlim, float).T
    out = (q < lo - 1e-9) | (q > hi + 1e-9)
    if out.any():
        first = np.argwhere(out.reshape(-1, n))[0]  # (scenario, joint) of the first offender
        i, j = int(first[0]), int(first[1])
        where = f"[{i}]" if q.ndim > 1 else ""
        raise ValueError(
            f"scenario.q_initial{where}: joint {j + 1} = {q.reshape(-1, n)[i, j]:.6g} rad is outside its limits "
            f"[{lo[j]:.4g}, {hi[j]:.4g}] ({int(out.reshape(-1, n).any(axis=1).sum())} scenario(s) affected)"
        )
    for name in ("T_cam_obj_initial", "T_cam_obj_goal", "T_ee_cam"):
        se3.check_transform(f"scenario.{name}", getattr(scenario, name))
    se3.check_finite("scenario.points_obj", scenario.points_obj, (3,))
    check_scene(robot, scenario.scene)
    b = np.asarray(cfg.border_px, float)
    W, H = float(cam.width), float(cam.height)
    if not np.isfinite(b).all() or (b < 0).any() or (2 * b >= min(W, H)).any():
        raise ValueError(f"cfg.border_px: must be finite, >= 0 and < half the image size ({min(W, H) / 2:g} px), got {b}")
    fps = np.asarray(cfg.fps, float)
    if not np.isfinite(fps).all() or (fps <= 0).any():
        raise ValueError(f"cfg.fps: must be finite and > 0, got {fps}")
    blend = np.asarray(cfg.blend, float)
    if (~np.isnan(blend) & ((blend <= 0) | (blend > 0.5))).any():
        raise ValueError(f"cfg.blend: must be in (0, 0.5] or nan (derive from limits), got {blend}")


def check_scene(robot: Robot, scene) -> None:
    """A scenario's ``scene``: ``None`` or a ``Scene`` whose per-link radii match the arm."""
    if scene is None:
        return
    if not isinstance(scene, Scene):
        raise ValueError(f"scenario.scene: need a jaxvis.Scene (Scene.create) or None, got {type(scene).__name__}")
    batch = np.ndim(scene.table_z)  # the leading axes of a batch of scenes
    r = np.asarray(0.0 if scene.link_radius_m is None else scene.link_radius_m)
    if r.ndim > batch and r.shape[-1] != robot.n:
        raise ValueError(f"scenario.scene.link_radius_m: need one radius or {robot.n} (one per joint), got shape {r.shape}")
    for name in ("box_poses", "sphere_centres", "capsule_ends", "table_z", "link_radius_m", "camera_size_m", "clearance_m"):
        x = np.asarray(0.0 if getattr(scene, name) is None else getattr(scene, name), float)
        if np.isnan(x).any() or (name != "table_z" and not np.isfinite(x).all()):
            raise ValueError(f"scenario.scene.{name}: has non-finite values")


def scenario_from_configurations(
    robot: Robot, q_initial, q_goal, T_ee_cam, T_base_obj, points_obj
) -> Scenario:
    """The scenario of moving from ``q_initial`` to the camera pose the arm has at ``q_goal``.

    Teach-by-showing in joint space: the relative poses ``T_cam_obj`` at both ends follow
    from FK, the hand-eye transform and the target pose ``T_base_obj`` (world frame).
    """
    q_initial = jnp.asarray(q_initial)
    T_ee_cam = jnp.asarray(T_ee_cam, q_initial.dtype)
    T_base_obj = jnp.asarray(T_base_obj, q_initial.dtype)

    def cam_obj(q):
        return se3.inverse(fk(robot, q) @ T_ee_cam) @ T_base_obj

    return Scenario(
        q_initial=q_initial,
        T_cam_obj_initial=cam_obj(q_initial),
        T_cam_obj_goal=cam_obj(jnp.asarray(q_goal, q_initial.dtype)),
        T_ee_cam=T_ee_cam,
        points_obj=jnp.asarray(points_obj, q_initial.dtype),
    )
