"""How robust is a plan to model error? Monte Carlo loss probability and local sensitivities.

A plan is a list of joint configurations the controller executes with the nominal model's
timing: the commanded joint trajectory (``executed_joints``) is fixed. What is wrong is the
model the plan was made with: the camera intrinsics and lens distortion, the hand-eye
transform, the target's pose and the arm's DH lengths. For a perturbation ``theta`` of those the *executed margin*
is the least image margin of the target's vertices over the commanded trajectory seen by the
true camera on the true arm (``border_px`` defaults to 0: the image edge, so a negative
margin means a vertex left the image — the target is lost).

* Monte Carlo (``jaxvis.batch.sensitivity.analyze``): ``theta`` drawn from independent normals
  (``Sigmas``), vmapped; the loss probability is the fraction with a negative executed margin,
  with all parameters perturbed together and with one group at a time.
* Local sensitivities: ``jax.grad`` of the executed margin at ``theta = 0`` (the gradient of
  the active vertex and sample: the minimum is not smooth where two of them tie), and the
  first-order margin change of each group for a one-sigma error, ``sqrt(sum (g_i sigma_i)^2)``.

Perturbations: ``fx, fy, cx, cy`` add pixels; ``distortion`` adds to the distortion
coefficients (a pinhole camera is analysed as ``plumb_bob`` with zero coefficients, so the
error is an unmodelled lens distortion; the valid radius stays the nominal lens's); ``hand_eye`` and ``target`` are twists
``[v (m), w (rad)]`` applied on the right (``T_ee_cam exp(d)``, ``T_base_obj exp(d)``: in the
camera and target frames); ``dh_a``, ``dh_d`` add metres to the arm's DH lengths.

With a scene (``Scenario.scene``) the executed margin is the binding one (``scene.margins``:
the image margin, and the occlusion and clearance margins at 1 px per mm; negative: the target
is lost, hidden, or the arm hits something), and one more error enters: ``obstacles``, a twist
applied on the left in the base frame to every obstacle (``exp(d) T_base_obstacle``: how well
the cell's fixtures are registered to the arm, one rigid error for all of them).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis._types import Array
from jaxvis.kinematics import se3
from jaxvis.kinematics.robot import Robot
from jaxvis.motion.cartesian import cartesian_path
from jaxvis.motion.profiles import dense_s
from jaxvis.planning.direct import segment
from jaxvis.planning.planner import Plan
from jaxvis.planning.problem import PlanConfig, Scenario
from jaxvis.planning.status import Status, failing_waypoints
from jaxvis.scene import margins as cell
from jaxvis.vision.calibration import DISTORTION_MODELS
from jaxvis.vision.camera import Camera


@dataclasses.dataclass(frozen=True)
class Sigmas:
    """Standard deviations of the model errors (defaults: a careful but ordinary calibration)."""

    focal_px: float = 5.0  # fx and fy (about 1 % of a 3 mm lens's 645 px)
    principal_px: float = 5.0  # cx and cy
    hand_eye_m: float = 0.002
    hand_eye_deg: float = 0.5
    target_m: float = 0.005
    target_deg: float = 1.0
    dh_m: float = 0.0005  # every a_i and d_i
    distortion_k: float = 0.01  # every radial coefficient k_i (assumed: ~6 px at a 3 mm lens's corner)
    distortion_p: float = 0.001  # the tangential p1, p2 (assumed)
    obstacle_m: float = 0.01  # the cell's fixtures, registered to the arm by hand (assumed)
    obstacle_deg: float = 1.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"sensitivity.Sigmas.{f.name}: must be a finite number >= 0, got {v!r}")


#: Parameter groups: name -> (the components' labels builder, the sigma of each component).
GROUPS = ("intrinsics: focal", "intrinsics: principal point", "hand-eye: translation", "hand-eye: rotation",
          "target: translation", "target: rotation", "DH lengths", "lens distortion", "obstacles: translation",
          "obstacles: rotation")
#: The groups that exist without a scene (the obstacles' come on top with one).
IMAGE_GROUPS = GROUPS[:8]


def analysed_camera(cam: Camera) -> Camera:
    """The camera the errors are applied to: a pinhole one as ``plumb_bob`` with zeros (host)."""
    return cam if cam.distortion != "none" else cam.with_distortion("plumb_bob", [0.0] * 5)


def zero_errors(n_joints: int, dtype, distortion: str = "plumb_bob") -> dict:
    z = lambda *s: jnp.zeros(s, dtype)
    return {"fx": z(), "fy": z(), "cx": z(), "cy": z(), "hand_eye": z(6), "target": z(6), "dh_a": z(n_joints),
            "dh_d": z(n_joints), "distortion": z(len(DISTORTION_MODELS[distortion])), "obstacles": z(6)}


def sigma_tree(s: Sigmas, n_joints: int, dtype, distortion: str = "plumb_bob") -> dict:
    deg = np.pi / 180
    tw = lambda m, d: jnp.asarray([m] * 3 + [d * deg] * 3, dtype)
    full = lambda v, *shape: jnp.full(shape, v, dtype)
    lens = jnp.asarray([s.distortion_p if c.startswith("p") else s.distortion_k for c in DISTORTION_MODELS[distortion]],
                       dtype)
    return {"fx": full(s.focal_px), "fy": full(s.focal_px), "cx": full(s.principal_px), "cy": full(s.principal_px),
            "hand_eye": tw(s.hand_eye_m, s.hand_eye_deg), "target": tw(s.target_m, s.target_deg),
            "dh_a": full(s.dh_m, n_joints), "dh_d": full(s.dh_m, n_joints), "distortion": lens,
            "obstacles": tw(s.obstacle_m, s.obstacle_deg)}


def group_masks(n_joints: int, dtype, distortion: str = "plumb_bob") -> dict:
    """For each group, a tree of 0/1 masks selecting its components."""
    zero = zero_errors(n_joints, dtype, distortion)

    def mask(**on):
        return {k: (jnp.ones_like(v) if k in on and on[k] is None else
                    (jnp.asarray(on[k], dtype) if k in on else v)) for k, v in zero.items()}

    t, r = [1, 1, 1, 0, 0, 0], [0, 0, 0, 1, 1, 1]
    return {
        GROUPS[0]: mask(fx=None, fy=None), GROUPS[1]: mask(cx=None, cy=None),
        GROUPS[2]: mask(hand_eye=t), GROUPS[3]: mask(hand_eye=r),
        GROUPS[4]: mask(target=t), GROUPS[5]: mask(target=r), GROUPS[6]: mask(dh_a=None, dh_d=None),
        GROUPS[7]: mask(distortion=None), GROUPS[8]: mask(obstacles=t), GROUPS[9]: mask(obstacles=r),
    }


def executed_joints(robot: Robot, plan: Plan, cfg: PlanConfig) -> np.ndarray:
    """The commanded joint trajectory ``(S, n)`` of a plan: ``cfg.samples`` dense samples per
    used segment with the plan's scheme and the nominal model (what the controller executes)."""
    st = int(plan.status)
    if st not in (Status.DIRECT, Status.WAYPOINTS) and not failing_waypoints(st, int(plan.paper_status)):
        raise ValueError(f"sensitivity: the plan has no path (status {Status(st).name})")
    wp = np.asarray(plan.waypoints)
    used = int(plan.n_waypoints) + 1
    scheme = cfg.schemes[int(plan.scheme)] if st == Status.DIRECT else cfg.waypoint_scheme
    s = dense_s(cfg.samples, robot.dtype)
    out = []
    for j in range(used):
        q0, q1 = jnp.asarray(wp[j]), jnp.asarray(wp[j + 1])
        if scheme == "cartesian":
            qs, _ = cartesian_path(robot, q0, q1, s)
        else:
            seg = segment(robot, scheme, q0, q1, cfg)
            qs = q0 + jax.vmap(seg.progress)(s) * (q1 - q0)
        out.append(np.asarray(qs))
    return np.concatenate(out)


def executed_margin(theta: dict, robot: Robot, cam: Camera, scenario: Scenario, q_path: Array, border_px=0.0):
    """Least margin (px; with a scene the binding margin) over ``q_path`` ``(S, n)`` with the
    models perturbed by ``theta``."""
    T_base_obj = scenario.T_base_obj(robot)  # where the nominal model puts the target
    robot_t = dataclasses.replace(robot, a=robot.a + theta["dh_a"], d=robot.d + theta["dh_d"])
    cam_t = dataclasses.replace(cam, fx=cam.fx + theta["fx"], fy=cam.fy + theta["fy"], cx=cam.cx + theta["cx"],
                                cy=cam.cy + theta["cy"])
    if cam.distortion != "none" and "distortion" in theta:  # see analysed_camera
        cam_t = dataclasses.replace(cam_t, coeffs=cam.coeffs + theta["distortion"])
    T_ee_cam = scenario.T_ee_cam @ se3.exp_twist(theta["hand_eye"])
    T_obj = T_base_obj @ se3.exp_twist(theta["target"])
    scene = scenario.scene
    if scene is not None:
        scene = scene.moved(se3.exp_twist(theta["obstacles"]))
    view = cell.prepare(robot_t, T_ee_cam, T_obj, scenario.points_obj, scene)
    at = lambda q: cell.min_margin_at(robot_t, cam_t, view, q, border_px)  # noqa: E731
    if scene is None:
        return jnp.min(jax.vmap(at)(q_path))
    return jnp.min(cell.map_samples(at, q_path))
