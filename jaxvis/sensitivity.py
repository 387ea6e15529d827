"""How robust is a plan to model error? Monte Carlo loss probability and local sensitivities.

A plan is a list of joint configurations the controller executes with the nominal model's
timing: the commanded joint trajectory (``executed_joints``) is fixed. What is wrong is the
model the plan was made with: the camera intrinsics, the hand-eye transform, the target's
pose and the arm's DH lengths. For a perturbation ``theta`` of those the *executed margin*
is the least image margin of the target's vertices over the commanded trajectory seen by the
true camera on the true arm (``border_px`` defaults to 0: the image edge, so a negative
margin means a vertex left the image — the target is lost).

* Monte Carlo: ``theta`` drawn from independent normals (``Sigmas``), vmapped; the loss
  probability is the fraction with a negative executed margin, with all parameters perturbed
  together and with one group at a time.
* Local sensitivities: ``jax.grad`` of the executed margin at ``theta = 0`` (the gradient of
  the active vertex and sample: the minimum is not smooth where two of them tie), and the
  first-order margin change of each group for a one-sigma error, ``sqrt(sum (g_i sigma_i)^2)``.

Perturbations: ``fx, fy, cx, cy`` add pixels; ``hand_eye`` and ``target`` are twists
``[v (m), w (rad)]`` applied on the right (``T_ee_cam exp(d)``, ``T_base_obj exp(d)``: in the
camera and target frames); ``dh_a``, ``dh_d`` add metres to the arm's DH lengths.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import interp, se3
from .camera import Camera
from .planner import Plan, Status
from .problem import PlanConfig, Scenario
from .robot import Robot
from .visibility import min_margin_at, prepare_view

Array = jnp.ndarray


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

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"sensitivity.Sigmas.{f.name}: must be a finite number >= 0, got {v!r}")


#: Parameter groups: name -> (the components' labels builder, the sigma of each component).
GROUPS = ("intrinsics: focal", "intrinsics: principal point", "hand-eye: translation", "hand-eye: rotation",
          "target: translation", "target: rotation", "DH lengths")


def _zeros(n_joints: int, dtype) -> dict:
    z = lambda *s: jnp.zeros(s, dtype)
    return {"fx": z(), "fy": z(), "cx": z(), "cy": z(), "hand_eye": z(6), "target": z(6), "dh_a": z(n_joints),
            "dh_d": z(n_joints)}


def _sigma_tree(s: Sigmas, n_joints: int, dtype) -> dict:
    deg = np.pi / 180
    tw = lambda m, d: jnp.asarray([m] * 3 + [d * deg] * 3, dtype)
    full = lambda v, *shape: jnp.full(shape, v, dtype)
    return {"fx": full(s.focal_px), "fy": full(s.focal_px), "cx": full(s.principal_px), "cy": full(s.principal_px),
            "hand_eye": tw(s.hand_eye_m, s.hand_eye_deg), "target": tw(s.target_m, s.target_deg),
            "dh_a": full(s.dh_m, n_joints), "dh_d": full(s.dh_m, n_joints)}


def _group_masks(n_joints: int, dtype) -> dict:
    """For each group, a tree of 0/1 masks selecting its components."""
    zero = _zeros(n_joints, dtype)

    def mask(**on):
        return {k: (jnp.ones_like(v) if k in on and on[k] is None else
                    (jnp.asarray(on[k], dtype) if k in on else v)) for k, v in zero.items()}

    t, r = [1, 1, 1, 0, 0, 0], [0, 0, 0, 1, 1, 1]
    return {
        GROUPS[0]: mask(fx=None, fy=None), GROUPS[1]: mask(cx=None, cy=None),
        GROUPS[2]: mask(hand_eye=t), GROUPS[3]: mask(hand_eye=r),
        GROUPS[4]: mask(target=t), GROUPS[5]: mask(target=r), GROUPS[6]: mask(dh_a=None, dh_d=None),
    }


def executed_joints(robot: Robot, plan: Plan, cfg: PlanConfig) -> np.ndarray:
    """The commanded joint trajectory ``(S, n)`` of a plan: ``cfg.samples`` dense samples per
    used segment with the plan's scheme and the nominal model (what the controller executes)."""
    from .direct import _progress, _segment

    st = int(plan.status)
    if st not in (Status.DIRECT, Status.WAYPOINTS, Status.WAYPOINTS_EXHAUSTED):
        raise ValueError(f"sensitivity: the plan has no path (status {Status(st).name})")
    wp = np.asarray(plan.waypoints)
    used = int(plan.n_waypoints) + 1
    scheme = cfg.schemes[int(plan.scheme)] if st == Status.DIRECT else cfg.waypoint_scheme
    s = interp.dense_s(cfg.samples, jnp.asarray(robot.d).dtype)
    out = []
    for j in range(used):
        q0, q1 = jnp.asarray(wp[j]), jnp.asarray(wp[j + 1])
        if scheme == "cartesian":
            qs, _ = interp.cartesian_path(robot, q0, q1, s)
        else:
            seg = _segment(robot, scheme, q0, q1, cfg)
            qs = q0 + jax.vmap(lambda si, seg=seg: _progress(seg, si))(s) * (q1 - q0)
        out.append(np.asarray(qs))
    return np.concatenate(out)


def executed_margin(theta: dict, robot: Robot, cam: Camera, scenario: Scenario, q_path: Array, border_px=0.0):
    """Least margin (px) over ``q_path`` ``(S, n)`` with the models perturbed by ``theta``."""
    T_base_obj = scenario.T_base_obj(robot)  # where the nominal model puts the target
    robot_t = dataclasses.replace(robot, a=robot.a + theta["dh_a"], d=robot.d + theta["dh_d"])
    cam_t = dataclasses.replace(cam, fx=cam.fx + theta["fx"], fy=cam.fy + theta["fy"], cx=cam.cx + theta["cx"],
                                cy=cam.cy + theta["cy"])
    T_ee_cam = scenario.T_ee_cam @ se3.exp_twist(theta["hand_eye"])
    T_obj = T_base_obj @ se3.exp_twist(theta["target"])
    view = prepare_view(robot_t, T_ee_cam, T_obj, scenario.points_obj)
    return jnp.min(jax.vmap(lambda q: min_margin_at(robot_t, cam_t, view, q, border_px))(q_path))


# Compiled once per shape (robot, camera, scenario and the path are arguments, not constants).
_margin = jax.jit(executed_margin)
_grad = jax.jit(jax.grad(executed_margin))
_batch = jax.jit(jax.vmap(executed_margin, in_axes=(0, None, None, None, None, None)))


class Report(NamedTuple):
    """``analyze``'s result. Per group (``GROUPS`` order): ``first_order_px`` margin change
    for a one-sigma error, ``loss_probability`` with only that group perturbed. ``gradient``:
    d margin / d theta at 0 (a tree like ``theta``)."""

    nominal_margin_px: float
    loss_probability: float
    margins_px: np.ndarray
    groups: tuple
    first_order_px: np.ndarray
    group_loss_probability: np.ndarray
    gradient: dict
    most_sensitive: str
    n_samples: int
    sigmas: Sigmas


def analyze(robot: Robot, cam: Camera, scenario: Scenario, plan: Plan, cfg: PlanConfig, sigmas: Sigmas = Sigmas(),
            n: int = 10_000, seed: int = 0, border_px: float = 0.0) -> Report:
    """Monte Carlo loss probability and local sensitivities of one plan (see the module notes)."""
    if not isinstance(sigmas, Sigmas):
        raise ValueError(f"sensitivity: sigmas must be a Sigmas, got {type(sigmas).__name__}")
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"sensitivity: n must be an int >= 1, got {n!r}")
    dt = jnp.asarray(robot.d).dtype
    sc = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dt), scenario)
    q_path = jnp.asarray(executed_joints(robot, plan, cfg), dt)
    nj = robot.n
    sig = _sigma_tree(sigmas, nj, dt)
    masks = _group_masks(nj, dt)
    zero = _zeros(nj, dt)
    border = jnp.asarray(border_px, dt)
    nominal = float(_margin(zero, robot, cam, sc, q_path, border))
    grad = jax.tree_util.tree_map(np.asarray, _grad(zero, robot, cam, sc, q_path, border))
    first = np.array([np.sqrt(sum(float(np.sum((grad[k] * np.asarray(sig[k]) * np.asarray(m[k])) ** 2)) for k in zero))
                      for m in masks.values()])
    # One set of standard-normal draws, scaled per group (the same draws for every group).
    leaves, tdef = jax.tree_util.tree_flatten(zero)
    keys = jax.random.split(jax.random.PRNGKey(seed), len(leaves))
    noise = jax.tree_util.tree_unflatten(tdef, [jax.random.normal(k, (n,) + x.shape, dt) for k, x in zip(keys, leaves)])

    def margins_with(mask):
        th = jax.tree_util.tree_map(lambda e, s, m: e * s * m, noise, sig, mask)
        return np.asarray(_batch(th, robot, cam, sc, q_path, border))

    margins = margins_with(jax.tree_util.tree_map(jnp.ones_like, zero))
    group_p = np.array([float(np.mean(margins_with(m) < 0)) for m in masks.values()])
    order = np.lexsort((first, group_p))  # by loss probability, ties by first-order effect
    return Report(nominal, float(np.mean(margins < 0)), margins, GROUPS, first, group_p, grad,
                  GROUPS[int(order[-1])], int(n), sigmas)


def report_markdown(r: Report) -> str:
    s = r.sigmas
    sig = {GROUPS[0]: f"{s.focal_px:g} px", GROUPS[1]: f"{s.principal_px:g} px", GROUPS[2]: f"{1e3 * s.hand_eye_m:g} mm",
           GROUPS[3]: f"{s.hand_eye_deg:g} deg", GROUPS[4]: f"{1e3 * s.target_m:g} mm",
           GROUPS[5]: f"{s.target_deg:g} deg", GROUPS[6]: f"{1e3 * s.dh_m:g} mm"}
    lines = [f"nominal executed margin {r.nominal_margin_px:.1f} px; with every error at once the target is lost in "
             f"{100 * r.loss_probability:.2f} % of {r.n_samples:,} draws (margin 5th percentile "
             f"{np.percentile(r.margins_px, 5):.1f} px)", "",
             "| parameter group | sigma | margin change per sigma (px, first order) | P(lost), this group only |",
             "| --- | ---: | ---: | ---: |"]
    for g, f, p in zip(r.groups, r.first_order_px, r.group_loss_probability):
        lines.append(f"| {g} | {sig[g]} | {f:.2f} | {100 * p:.2f} % |")
    lines += ["", f"matters most: {r.most_sensitive}"]
    return "\n".join(lines)
