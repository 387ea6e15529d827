"""Monte Carlo sensitivity of one plan: the jitted host edge of ``analysis.sensitivity``.

``analyze`` draws the model errors, runs ``executed_margin`` on every draw (one vmapped,
jitted program, compiled once per shape) and its gradient at zero, and summarizes them per
parameter group. See ``jaxvis.analysis.sensitivity`` for what is perturbed and how.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis.analysis.sensitivity import (
    GROUPS,
    IMAGE_GROUPS,
    Sigmas,
    analysed_camera,
    executed_joints,
    executed_margin,
    group_masks,
    sigma_tree,
    zero_errors,
)
from jaxvis.batch.pool import built_once
from jaxvis.kinematics.robot import Robot
from jaxvis.planning.planner import Plan
from jaxvis.planning.problem import PlanConfig, Scenario
from jaxvis.vision.camera import Camera


def _programs():
    # Robot, camera, scenario and the path are arguments, not constants: one executable per shape.
    return built_once(("sensitivity",), lambda: (
        jax.jit(executed_margin),
        jax.jit(jax.grad(executed_margin)),
        jax.jit(jax.vmap(executed_margin, in_axes=(0, None, None, None, None, None))),
    ))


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
    if robot.convention == "chain":
        raise ValueError(f"sensitivity: robot {robot.name!r} is a general chain (from a URDF); the link-length "
                         "errors are defined on DH tables (d, a) only, so build the arm with Robot.from_dh")
    dt = robot.dtype
    sc = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dt), scenario)
    q_path = jnp.asarray(executed_joints(robot, plan, cfg), dt)
    nj = robot.n
    cam = analysed_camera(cam)
    sig = sigma_tree(sigmas, nj, dt, cam.distortion)
    groups = GROUPS if scenario.scene is not None else IMAGE_GROUPS
    masks = {g: m for g, m in group_masks(nj, dt, cam.distortion).items() if g in groups}
    zero = zero_errors(nj, dt, cam.distortion)
    border = jnp.asarray(border_px, dt)
    _margin, _grad, _batch = _programs()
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
    return Report(nominal, float(np.mean(margins < 0)), margins, groups, first, group_p, grad,
                  groups[int(order[-1])], int(n), sigmas)


def report_markdown(r: Report) -> str:
    s = r.sigmas
    sig = {GROUPS[0]: f"{s.focal_px:g} px", GROUPS[1]: f"{s.principal_px:g} px", GROUPS[2]: f"{1e3 * s.hand_eye_m:g} mm",
           GROUPS[3]: f"{s.hand_eye_deg:g} deg", GROUPS[4]: f"{1e3 * s.target_m:g} mm",
           GROUPS[5]: f"{s.target_deg:g} deg", GROUPS[6]: f"{1e3 * s.dh_m:g} mm",
           GROUPS[7]: f"k {s.distortion_k:g}, p {s.distortion_p:g}", GROUPS[8]: f"{1e3 * s.obstacle_m:g} mm",
           GROUPS[9]: f"{s.obstacle_deg:g} deg"}
    lines = [f"nominal executed margin {r.nominal_margin_px:.1f} px; with every error at once the target is lost in "
             f"{100 * r.loss_probability:.2f} % of {r.n_samples:,} draws (margin 5th percentile "
             f"{np.percentile(r.margins_px, 5):.1f} px)", "",
             "| parameter group | sigma | margin change per sigma (px, first order) | P(lost), this group only |",
             "| --- | ---: | ---: | ---: |"]
    for g, f, p in zip(r.groups, r.first_order_px, r.group_loss_probability):
        lines.append(f"| {g} | {sig[g]} | {f:.2f} | {100 * p:.2f} % |")
    lines += ["", f"matters most: {r.most_sensitive}"]
    return "\n".join(lines)
