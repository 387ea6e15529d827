"""Margin-optimal waypoints: move a plan's waypoints to widen its least image margin, then
drop the waypoints the wider path no longer needs.

The planner's waypoints are the first ones that work (the backward half-distance search
stops at the first visible segment), so a waypoint plan often passes by a pixel or two.
``refine_plan`` treats the interior waypoints (joint configurations) as free variables and
maximizes a smooth minimum of every vertex's margin at ``RefineConfig.samples`` points of
every segment,

    soft_min(m) = -tau * log(sum exp(-m / tau))   (tau = ``temperature_px``),

which is below the true minimum by at most ``tau * log(count)`` and has a gradient that
spreads over the near-worst vertices and samples instead of jumping between them. Adam
(optax) runs ``steps`` updates inside one ``lax.scan``; after each update the waypoints are
projected onto the joint limits (joint-space segments move every joint monotonically from
one end to the other, so a segment between in-limit waypoints stays in the limit box).

The smooth objective only steers. Every iterate is judged by the planner's own exact check
(``planner.waypoint_stage``: each segment's least margin over ``PlanConfig.samples`` dense
samples, and the joint limits) and the best one is kept, so the result is never worse than
the plan it started from. Then each waypoint in order is removed when the segment that
replaces it passes the exact check (``RefineConfig.drop``: by default with at least the
original plan's margin, so fewer configurations for the controller and still no smaller
margin than before; or with any margin >= 0, for the fewest waypoints).

With a scene (``Scenario.scene``) the margin is the binding one (``scene.margins``: the pixel
margin, and the occlusion and clearance margins at 1 px per mm): the smooth minimum takes both
scene margins of every sample as two more terms, and the exact check is the planner's, scene
included, so a refined plan is as unblocked and collision-free as the planner requires.

Only ``WAYPOINTS`` plans change (one whose waypoints are all dropped becomes ``DIRECT``);
with ``rescue``, ``WAYPOINTS_EXHAUSTED`` plans (and ``NO_PATH_FOUND`` ones that the paper's method left so) are tried too (waypoints projected onto the
limits first) and become ``WAYPOINTS`` when every segment passes. Direct plans and plans
without a path come back as they were. Everything has fixed shapes, so ``vmap`` batches it
and ``jaxvis.refine_batch`` runs blocks of plans on every device with one compiled program.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxvis._types import Array
from jaxvis.kinematics.robot import Robot
from jaxvis.planning.direct import segment, segment_report
from jaxvis.planning.planner import Plan
from jaxvis.planning.problem import PlanConfig, Scenario
from jaxvis.planning.status import Method, Status, failing_waypoints
from jaxvis.planning.waypoints import compact
from jaxvis.scene import margins as cell
from jaxvis.vision.camera import Camera
from jaxvis.vision.visibility import margins_at

#: Margin (px) given to unused segments in the smooth minimum: far above any real margin, so
#: their terms vanish (exp(-1e4 / tau) underflows to 0) without a NaN in the gradient.
_UNUSED_PX = 1e4


#: ``RefineConfig.drop`` choices.
DROP_MODES = ("keep_margin", "visible", "never")


@partial(jax.tree_util.register_dataclass, data_fields=["learning_rate", "temperature_px"],
         meta_fields=["steps", "samples", "drop", "rescue"])
@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """How to refine. Traced: ``learning_rate`` (Adam's step size, rad per step at most, roughly;
    cosine-decayed to 0 over the steps so the last iterates settle), ``temperature_px`` (the
    smooth minimum's temperature). Static: ``steps`` (optimizer updates), ``samples`` (points
    per segment in the smooth objective; the exact check uses ``PlanConfig.samples``);
    ``drop``, what removing a waypoint afterwards requires of the segment that replaces it:
    ``"keep_margin"`` (default) at least the original plan's margin, so the result is never
    worse; ``"visible"`` only the planner's check (margin >= 0): the fewest waypoints;
    ``"never"``: keep them all. ``rescue``: try ``WAYPOINTS_EXHAUSTED`` plans too."""

    learning_rate: Array = 0.02
    temperature_px: Array = 1.0
    steps: int = 30
    samples: int = 32
    drop: str = "keep_margin"
    rescue: bool = False

    def __post_init__(self):
        if not isinstance(self.steps, int) or isinstance(self.steps, bool) or self.steps < 0:
            raise ValueError(f"RefineConfig.steps: need an int >= 0, got {self.steps!r}")
        if not isinstance(self.samples, int) or isinstance(self.samples, bool) or self.samples < 2:
            raise ValueError(f"RefineConfig.samples: need an int >= 2, got {self.samples!r}")
        if self.drop not in DROP_MODES:
            raise ValueError(f"RefineConfig.drop: expected one of {DROP_MODES}, got {self.drop!r}")
        for f in ("learning_rate", "temperature_px"):
            v = getattr(self, f)
            if isinstance(v, (int, float)) and not (np.isfinite(v) and v > 0):
                raise ValueError(f"RefineConfig.{f}: need a finite number > 0, got {v!r}")


class Refined(NamedTuple):
    """``plan``: the refined plan (the input's shapes and fields; only waypoint plans change).
    ``margin_before_px`` / ``margin_after_px``: the least margin over the plan's segments under
    the exact check (the planner's dense samples), before and after; ``waypoints_before``;
    ``dropped``: waypoints removed; ``moved``: the refined plan differs from the input;
    ``ceiling_px``: the smaller margin of the start and goal configurations, which no choice of
    waypoints can exceed (``margin_after_px`` equal to it: the refinement reached the optimum);
    ``rescued``: a ``WAYPOINTS_EXHAUSTED`` plan repaired into a ``WAYPOINTS`` one (``rescue``)."""

    plan: Plan
    margin_before_px: Array
    margin_after_px: Array
    waypoints_before: Array
    dropped: Array
    moved: Array
    ceiling_px: Array
    rescued: Array


def refine_plan(robot: Robot, cam: Camera, scenario: Scenario, plan: Plan, cfg: PlanConfig,
                rcfg: RefineConfig = RefineConfig()) -> Refined:
    """Refine one plan (jittable; ``vmap`` over scenario and plan for a batch, or ``refine_batch``)."""
    scheme = cfg.waypoint_scheme
    view = cell.scenario_view(robot, scenario)
    nodes = jnp.asarray(plan.waypoints)
    dt = nodes.dtype
    C = nodes.shape[0]
    is_wp = plan.status == Status.WAYPOINTS
    # A plan whose waypoint search ran out of depth may still be repaired by moving its waypoints.
    rescuing = rcfg.rescue & failing_waypoints(plan.status, plan.paper_status)
    n_int = jnp.where(is_wp | rescuing, plan.n_waypoints, 0)
    used = jnp.arange(C - 1) < n_int + 1
    movable = ((jnp.arange(C) >= 1) & (jnp.arange(C) <= n_int))[:, None]
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    # Waypoints taken from a servo path outside the joint limits start from their projection.
    nodes = jnp.where(movable & rescuing, jnp.clip(nodes, lo, hi), nodes)

    def exact(qa, qb):
        """The planner's check of one segment: (least dense binding margin, within limits, duration s)."""
        r = segment_report(robot, cam, view, qa, qb, segment(robot, scheme, qa, qb, cfg), cfg)
        m = r.min_margin
        if view.scene is not None:
            m = jnp.minimum(m, cell.PX_PER_M * jnp.minimum(r.min_occlusion_m, r.min_clearance_m))
        return m, r.limits_ok, r.duration_s

    def exact_margin(nd):
        m, ok, _ = jax.vmap(exact)(nd[:-1], nd[1:])
        return jnp.where(jnp.all(ok | ~used), jnp.min(jnp.where(used, m, jnp.inf)), -jnp.inf)

    s = jnp.linspace(0.0, 1.0, rcfg.samples, dtype=dt)

    def soft_min(nd):
        def margins_along(qa, qb):
            # The timing law is held fixed within a step: the gradient flows through the ends.
            seg = jax.lax.stop_gradient(segment(robot, scheme, qa, qb, cfg))

            def at(q):
                m = margins_at(robot, cam, view.image, q, cfg.border_px)
                if view.scene is None:
                    return m
                w = cell.margins_at(robot, cam, view, q, cfg.border_px)
                return jnp.concatenate([m, cell.PX_PER_M * jnp.stack([w.occlusion_m, w.clearance_m])])

            return jax.vmap(lambda si: at(seg.at(qa, qb, si)))(s)

        m = jax.vmap(margins_along)(nd[:-1], nd[1:])  # (C - 1, samples, N [+ 2])
        m = jnp.where(used[:, None, None], m, _UNUSED_PX)
        tau = rcfg.temperature_px
        return -tau * jax.nn.logsumexp(-m / tau)

    opt = optax.adam(optax.cosine_decay_schedule(rcfg.learning_rate, max(rcfg.steps, 1)))
    m0 = exact_margin(nodes)
    floor = jnp.maximum(m0, 0.0)  # what a kept result must reach (m0 >= 0 for waypoint plans)

    def step(carry, _):
        nd, state, best, best_m = carry
        g = jax.grad(soft_min)(nd)
        upd, state = opt.update(-g, state, nd)  # ascent on the smooth minimum
        nd = jnp.where(movable, jnp.clip(nd + upd, lo, hi), nd)
        m = exact_margin(nd)
        better = m > best_m
        return (nd, state, jnp.where(better, nd, best), jnp.where(better, m, best_m)), None

    carry = (nodes, opt.init(nodes), nodes, m0)
    (_, _, best, best_m), _ = jax.lax.scan(step, carry, None, length=rcfg.steps)

    keep = jnp.arange(C) <= n_int + 1
    if rcfg.drop != "never":
        need = floor if rcfg.drop == "keep_margin" else jnp.zeros((), dt)

        def drop_step(carry, i):
            prev, keep = carry
            m, ok, _ = exact(prev, best[i + 1])
            drop = (i <= n_int) & ok & (m >= need)
            return (jnp.where(drop, prev, best[i]), keep.at[i].set(keep[i] & ~drop)), None

        (_, keep), _ = jax.lax.scan(drop_step, (best[0], keep), jnp.arange(1, C - 1))
    kept, count = compact(best, keep)
    n_new = count - 2
    new_used = jnp.arange(C - 1) < n_new + 1
    m_seg, ok_seg, dur = jax.vmap(exact)(kept[:-1], kept[1:])
    seg_margin = jnp.where(new_used, m_seg, jnp.inf)
    ok_new = jnp.all(ok_seg | ~new_used)
    m_new = jnp.min(seg_margin)
    # Every kept segment was checked above; this re-check of the assembled plan is the guarantee.
    take_new = (is_wp | rescuing) & ok_new & (m_new >= 0) & ((m_new > m0) | (n_new < n_int))
    if rcfg.drop != "visible":
        take_new &= m_new >= floor
    travel = jnp.sum(jnp.where(new_used, jnp.linalg.norm(kept[1:] - kept[:-1], axis=-1), 0.0))
    out = plan._replace(
        # Every waypoint dropped: a direct move with schemes[0] (unless that is Cartesian: waypoint
        # segments run joint-linear, which a direct plan's scheme index could not say).
        status=jnp.where(take_new, jnp.where((n_new > 0) | (scheme != cfg.schemes[0]), Status.WAYPOINTS,
                                             Status.DIRECT), plan.status).astype(plan.status.dtype),
        scheme=jnp.where(take_new, 0, plan.scheme).astype(plan.scheme.dtype),
        method=jnp.where(take_new & rescuing, Method.WAYPOINTS, plan.method).astype(plan.method.dtype),
        waypoints=jnp.where(take_new, kept, nodes),
        n_waypoints=jnp.where(take_new, n_new, plan.n_waypoints),
        segment_margin=jnp.where(take_new, seg_margin, plan.segment_margin),
        min_margin=jnp.where(take_new, m_new, plan.min_margin),
        joint_travel=jnp.where(take_new, travel, plan.joint_travel),
        duration_s=jnp.where(take_new, jnp.sum(jnp.where(new_used, dur, 0.0)), plan.duration_s),
    )
    before = jnp.where(is_wp, m0, plan.min_margin)
    ends = jnp.minimum(cell.min_margin_at(robot, cam, view, nodes[0], cfg.border_px),
                       cell.min_margin_at(robot, cam, view, nodes[n_int + 1], cfg.border_px))
    return Refined(out, before, jnp.where(take_new, m_new, before), plan.n_waypoints,
                   jnp.where(take_new, n_int - n_new, 0), take_new, jnp.where(is_wp | rescuing, ends, before),
                   take_new & rescuing)
