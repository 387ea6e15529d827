"""``refine_batch``: ``analysis.refine.refine_plan`` on a batch of plans, on every device."""

from __future__ import annotations

import jax
import numpy as np

from jaxvis.analysis.refine import RefineConfig, Refined, refine_plan
from jaxvis.batch.compile_cache import Program
from jaxvis.batch.pool import Pool, built_once, concat, local_devices, prepare
from jaxvis.kinematics.robot import Robot
from jaxvis.planning.planner import Plan
from jaxvis.planning.problem import PlanConfig, Scenario
from jaxvis.planning.status import Status, failing_waypoints
from jaxvis.vision.camera import Camera


def _one(robot, cam, sc, cfg, plan, rcfg):  # the argument order of pool.Pool's calls
    return refine_plan(robot, cam, sc, plan, cfg, rcfg)


def _batch_fn(robot, cam, cfg, rcfg):
    return built_once(("refine", jax.tree_util.tree_structure((robot, cam, cfg, rcfg))),
                      lambda: Program("refine_batch", jax.vmap(_one, in_axes=(None, None, 0, None, 0, None))))


def refine_batch(robot: Robot, cam: Camera, scenarios: Scenario, plans: Plan, cfg: PlanConfig,
                 rcfg: RefineConfig = RefineConfig(), chunk: int = 256, devices=None) -> Refined:
    """Refine a batch of plans (``plan_batch``'s output and its scenarios); returns numpy arrays.

    Only the ``WAYPOINTS`` plans are computed, in blocks of ``chunk`` (rounded up to a multiple
    of ``pool.BLOCK``; the last one padded) sent round-robin to ``devices``; the others are
    copied through. One program serves every block, and each plan's result is bitwise the
    same whatever the batch or device count.
    """
    chunk, sc_np, dt = prepare(robot, cam, scenarios, cfg, chunk, "refine_batch")
    plans = jax.tree_util.tree_map(np.asarray, plans)
    B = plans.status.shape[0]
    if sc_np.q_initial.shape[0] != B:
        raise ValueError(f"refine_batch: {sc_np.q_initial.shape[0]} scenarios but {B} plans")
    before = plans.min_margin.astype(dt)
    out = Refined(jax.tree_util.tree_map(np.array, plans), before, before.copy(), plans.n_waypoints.copy(),
                  np.zeros(B, np.int32), np.zeros(B, bool), before.copy(), np.zeros(B, bool))
    todo = plans.status == Status.WAYPOINTS
    if rcfg.rescue:
        todo |= failing_waypoints(plans.status, plans.paper_status)
    idx = np.nonzero(todo)[0]
    if idx.size == 0:
        return out
    fn = _batch_fn(robot, cam, cfg, rcfg)
    pool = Pool(local_devices(devices, "refine_batch"), robot, cam, cfg, rcfg)
    try:
        res = concat([r for _, r in pool.map_rows(fn, idx, chunk, sc_np, plans)])
    finally:
        pool.close()
    for f, v in zip(Plan._fields, res.plan):
        getattr(out.plan, f)[idx] = v
    for f in Refined._fields[1:]:
        getattr(out, f)[idx] = getattr(res, f)
    return out
