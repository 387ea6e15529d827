"""What a figure of a plan draws, as host numpy arrays: one batched evaluation of the executed
motion (``analysis.execution.execute``, jitted once per scheme and frame count), then the
arm's drawn links, the camera's frustum and the target's edges in the world frame.

The figures read only this: a still figure and an animation of the same plan draw the same
numbers, and a test can hold them against the kinematics (``fk_frames``) and the projection.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from jaxvis.analysis.execution import execute, has_path, plan_scheme
from jaxvis.batch.compile_cache import Program
from jaxvis.batch.pool import built_once, take
from jaxvis.planning.planner import Plan
from jaxvis.planning.problem import PlanConfig, Scenario
from jaxvis.planning.status import Method, Status
from jaxvis.scene import margins as cell
from jaxvis.scene.scene import Scene
from jaxvis.vision.camera import Camera, undistort_points
from jaxvis.vision.target import BOX_EDGES

#: Frames evaluated for a still figure (spread evenly over the motion).
STILL_FRAMES = 240
#: Points along each edge of the frustum's far rectangle (a distorted lens bends its edges).
RIM_POINTS = 9


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A plan's executed motion on the host (float64 numpy), frames ``F`` (``valid`` first),
    waypoints ``K`` (start, interior ones, goal), target points ``N``. ``has_path`` False: the
    plan had none, and the frames are the start pose alone.

    ``arm`` ``(F, P, 3)`` the drawn arm: the joint frames' origins in order, with the DH
    offset corners between them (``d`` along the previous z of a standard table, ``a`` along
    the previous x of a modified one), then the flange and the camera centre; ``joint_index``
    ``(n + 1,)`` where frames 0..n sit in it. ``arm_waypoints`` ``(K, P, 3)`` the same at the
    waypoints. With a ``scene``, the planner's own check (``scene.margins.body_margins``) at
    every frame: ``occlusion_m`` ``(F, N)`` each vertex's sight line's margin to the obstacles
    and the arm; ``body`` ``(F, C, 2, 3)`` the body's capsule axes in the world frame (the
    arm's segments, the mount, the camera body) with ``body_radius_m`` ``(C,)``, and
    ``clearance_m`` ``(F, C)`` each one's clearance margin, ``nearest`` the least one's element
    and what it comes nearest, in words ("link 2 against the table"); ``body_waypoints``,
    ``clearance_waypoints_m`` the same at the waypoints. ``frustum`` ``(F, 4 * RIM_POINTS, 3)``: the image border's rays cut at the
    target's mean depth; ``frustum_waypoints`` likewise. The rest as ``execution.Execution``,
    cut to the used frames and waypoints.
    """

    status: str
    has_path: bool
    method: str | None
    scheme: str
    t_s: np.ndarray
    segment: np.ndarray
    q: np.ndarray
    joint_frames: np.ndarray
    T_base_cam: np.ndarray
    uv: np.ndarray
    depth: np.ndarray
    margin: np.ndarray
    arm: np.ndarray
    joint_index: np.ndarray
    frustum: np.ndarray
    waypoints_q: np.ndarray
    arm_waypoints: np.ndarray
    frustum_waypoints: np.ndarray
    uv_waypoints: np.ndarray
    T_base_cam_waypoints: np.ndarray
    durations_s: np.ndarray
    step_s: float
    T_base_obj: np.ndarray
    points_base: np.ndarray
    edges: tuple
    border_px: float
    scene: object = None
    occlusion_m: np.ndarray | None = None
    clearance_m: np.ndarray | None = None
    clearance_waypoints_m: np.ndarray | None = None
    body: np.ndarray | None = None
    body_waypoints: np.ndarray | None = None
    body_radius_m: np.ndarray | None = None
    nearest: str | None = None

    @property
    def occluded(self) -> np.ndarray:
        """``(F, N)``: the vertex's sight line is blocked by an obstacle or the arm (all False
        without a scene)."""
        return np.zeros(self.margin.shape, bool) if self.occlusion_m is None else self.occlusion_m < 0

    @property
    def colliding(self) -> np.ndarray:
        """``(F, C)``: the body capsule ``body[f, c]`` comes closer than the scene's clearance to an
        obstacle or the table (``(F, 0)`` without a scene)."""
        return np.zeros((self.arm.shape[0], 0), bool) if self.clearance_m is None else self.clearance_m < 0

    @property
    def frames(self) -> int:
        return self.t_s.shape[0]

    @property
    def min_margin_px(self) -> float:
        return float(self.margin.min())

    def least_margin(self) -> tuple[int, int]:
        """``(frame, vertex)`` of the least margin over the motion."""
        f, v = np.unravel_index(np.argmin(self.margin), self.margin.shape)
        return int(f), int(v)

    @property
    def flange_path(self) -> np.ndarray:
        """The flange origin ``(F, 3)``: the arm's drawn points just before the camera centre."""
        return self.arm[:, -2]


def box_edges(points_obj) -> tuple:
    """Index pairs of the edges of the boxes in ``points_obj`` ``(8 B, 3)``, in
    ``box_vertices`` order (``BOX_EDGES`` per box), where every pair of ``BOX_EDGES`` is
    perpendicular to its neighbours as a box's are; other point sets get no edges."""
    P = np.asarray(points_obj, float)
    if P.shape[0] % 8 or P.shape[0] == 0:
        return ()
    edges = []
    for b in range(P.shape[0] // 8):
        box = P[8 * b : 8 * b + 8]
        # Edges from vertex 0 to 1, 2 and 4 span the box: they must be mutually perpendicular.
        e = np.stack([box[1] - box[0], box[2] - box[0], box[4] - box[0]])
        n = np.linalg.norm(e, axis=1)
        if np.any(n < 1e-12) or np.max(np.abs(np.triu((e / n[:, None]) @ (e / n[:, None]).T, 1))) > 1e-6:
            return ()
        edges += [(8 * b + i, 8 * b + j) for i, j in BOX_EDGES]
    return tuple(edges)


def _drawn_arm(robot, joint_frames, T_base_flange, T_base_cam) -> tuple[np.ndarray, np.ndarray]:
    """``(points (..., P, 3), joint_index (n + 1,))``: the arm as the polyline a figure draws."""
    o = joint_frames[..., :3, 3]
    pts, index = [o[..., 0, :]], [0]
    for i in range(1, joint_frames.shape[-3]):
        if robot.convention == "standard":
            d = float(np.asarray(robot.d)[i - 1])
            if abs(d) > 1e-9:
                pts.append(o[..., i - 1, :] + d * joint_frames[..., i - 1, :3, 2])
        elif robot.convention == "modified":
            a = float(np.asarray(robot.a)[i - 1])
            if abs(a) > 1e-9:
                pts.append(o[..., i - 1, :] + a * joint_frames[..., i - 1, :3, 0])
        index.append(len(pts))
        pts.append(o[..., i, :])
    pts += [T_base_flange[..., :3, 3], T_base_cam[..., :3, 3]]
    return np.stack(pts, axis=-2), np.asarray(index)


def frustum_rays(cam: Camera) -> np.ndarray:
    """Unit-depth rays ``(4 * RIM_POINTS, 3)`` of the image border in the camera frame, corner
    to corner around the image (through the lens model: a distorted lens's border is curved)."""
    W, H = float(cam.width), float(cam.height)
    s = np.linspace(0.0, 1.0, RIM_POINTS, endpoint=False)
    border = np.concatenate([np.stack([s * W, 0 * s], 1), np.stack([W + 0 * s, s * H], 1),
                             np.stack([W * (1 - s), H + 0 * s], 1), np.stack([0 * s, H * (1 - s)], 1)])
    xy = undistort_points(cam, border)
    return np.concatenate([xy, np.ones((xy.shape[0], 1))], 1)


def _frustum(rays, T_base_cam, depth) -> np.ndarray:
    """The rays cut at ``depth`` ``(...,)`` m, in the world frame: ``(..., R, 3)``."""
    p = rays * depth[..., None, None]
    return np.einsum("...ij,...rj->...ri", T_base_cam[..., :3, :3], p) + T_base_cam[..., None, :3, 3]


def _workcell(robot, scenario, q, q_wp):
    """``scene.margins.body_margins`` at the frames ``q`` ``(F, n)`` and the waypoints ``q_wp``."""
    view = cell.scenario_view(robot, scenario)
    fn = jax.vmap(lambda q: cell.body_margins(robot, view, q))
    return fn(q), fn(q_wp)


def _to_world(robot, x):
    T = np.asarray(robot.T_base, float)
    return x @ T[:3, :3].T + T[:3, 3]


def _as(tree, dtype):
    return jax.tree_util.tree_map(
        lambda x: np.asarray(x, dtype) if np.issubdtype(np.asarray(x).dtype, np.floating) else np.asarray(x), tree)


def trajectory(robot, cam: Camera, scenario: Scenario, plan: Plan, cfg: PlanConfig | None = None, *,
               index: int | None = None, frames: int = STILL_FRAMES, speed: float = float("inf"),
               fps: float | None = None, scene: Scene | None = None) -> Trajectory:
    """Evaluate ``plan`` (from ``plan`` or ``plan_batch``; with ``index``, row ``index`` of a
    batch of plans and scenarios) at up to ``frames`` frames: ``speed = inf`` spreads them
    evenly over the motion (a still figure), a finite ``speed`` samples every ``speed / fps``
    s (``fps``: default ``cfg.fps``), coarser where more than ``frames`` would be needed.

    A plan without a path (``NO_IK``, ``NOT_VISIBLE_AT_ENDS``, ...) gives the start pose alone
    (``has_path`` False): what the camera sees there is often the reason. ``scene``: the workcell
    to check the motion in (default the scenario's own, if it has one): a plan made without it
    shows what it would meet.
    """
    cfg = PlanConfig() if cfg is None else cfg
    if not isinstance(plan, Plan):
        raise TypeError(f"plan: need a jaxvis Plan (from jv.plan or jv.plan_batch), got {type(plan).__name__}")
    if index is not None:
        plan, scenario = take(plan, index), take(scenario, index)
    if np.ndim(plan.status) != 0:
        raise ValueError(f"plan: a batch of {np.shape(plan.status)[0]} plans; pick one with index=")
    path = has_path(plan)
    if not path:
        # Nothing to execute (NO_IK, NOT_VISIBLE_AT_ENDS, ...): the start pose, still, shows why.
        q0 = np.broadcast_to(np.asarray(scenario.q_initial), np.shape(plan.waypoints))
        plan = plan._replace(waypoints=q0, n_waypoints=np.zeros_like(plan.n_waypoints))
    if not (frames >= 2):
        raise ValueError(f"frames: need at least 2, got {frames}")
    if not speed > 0:
        raise ValueError(f"speed: need a playback factor > 0, got {speed}")
    dtype = np.dtype(robot.dtype)
    plan, scenario = _as(plan, dtype), _as(scenario, dtype)
    scheme = plan_scheme(plan, cfg)
    frames = int(frames)
    fn = built_once(("figures", "execute", scheme, frames), lambda: Program(
        f"figures.execute({scheme}, {frames})",
        lambda r, c, sc, p, g, speed, fps: execute(r, c, sc, p, g, scheme, frames, speed, fps)))
    ex = _as(fn(robot, cam, scenario, plan, cfg, float(speed), fps), np.float64)
    F = int(ex.valid.sum())
    K = int(plan.n_waypoints) + 2
    arm, joint_index = _drawn_arm(robot, ex.joint_frames[:F], ex.T_base_flange[:F], ex.T_base_cam[:F])
    arm_wp, _ = _drawn_arm(robot, ex.joint_frames_waypoints[:K], ex.T_base_flange_waypoints[:K],
                           ex.T_base_cam_waypoints[:K])
    rays = frustum_rays(cam)
    centre = ex.points_base.mean(0)

    def reach(T):  # the target's distance along the optical axis
        return np.maximum(np.einsum("...i,...i->...", centre - T[..., :3, 3], T[..., :3, 2]), 0.05)

    work = {}
    scene = getattr(scenario, "scene", None) if scene is None else scene
    if scene is not None:
        if not isinstance(scene, Scene):
            raise TypeError(f"scene: need a jaxvis Scene (jv.Scene.create), got {type(scene).__name__}")
        scene = jax.tree_util.tree_map(lambda x: np.asarray(x, dtype), scene)
        check = built_once(("figures", "workcell"), lambda: Program("figures.workcell", _workcell))
        at, at_wp = _as(check(robot, dataclasses.replace(scenario, scene=scene), np.asarray(ex.q[:F], dtype),
                              np.asarray(plan.waypoints, dtype)[:K]), np.float64)
        # What the least clearance is to, in words, at its frame (scene.margins.element_partners).
        f, e = np.unravel_index(np.argmin(at.clearance_m), at.clearance_m.shape)
        view = cell.scenario_view(robot, dataclasses.replace(scenario, scene=scene))
        partners = cell.element_partners(robot, view, np.asarray(ex.q[f], dtype), int(e))
        nearest = (f"{cell.body_name(cell.element_bodies(robot, view)[e])} against {partners[0][0]}"
                   if partners else None)  # None: nothing the element is checked against (an empty cell)
        work = dict(scene=scene, occlusion_m=at.occlusion_m, clearance_m=at.clearance_m, nearest=nearest,
                    clearance_waypoints_m=at_wp.clearance_m, body_radius_m=at.radius_m[0],
                    body=_to_world(robot, np.stack([at.a, at.b], axis=-2)),
                    body_waypoints=_to_world(robot, np.stack([at_wp.a, at_wp.b], axis=-2)))
    method = Method(int(plan.method))
    return Trajectory(
        status=Status(int(plan.status)).name, has_path=path, method=None if method == Method.NONE else method.name.lower(),
        scheme=scheme, t_s=ex.t_s[:F], segment=ex.segment[:F], q=ex.q[:F], joint_frames=ex.joint_frames[:F],
        T_base_cam=ex.T_base_cam[:F], uv=ex.uv[:F], depth=ex.depth[:F], margin=ex.margin[:F], arm=arm,
        joint_index=joint_index, frustum=_frustum(rays, ex.T_base_cam[:F], reach(ex.T_base_cam[:F])),
        waypoints_q=np.asarray(plan.waypoints, float)[:K], arm_waypoints=arm_wp,
        frustum_waypoints=_frustum(rays, ex.T_base_cam_waypoints[:K], reach(ex.T_base_cam_waypoints[:K])),
        uv_waypoints=ex.uv_waypoints[:K], T_base_cam_waypoints=ex.T_base_cam_waypoints[:K],
        durations_s=ex.durations_s[: K - 1], step_s=float(ex.step_s), T_base_obj=ex.T_base_obj,
        points_base=ex.points_base, edges=box_edges(scenario.points_obj), border_px=float(cfg.border_px), **work,
    )
