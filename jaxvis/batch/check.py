"""``check_batch``: ``analysis.workcell``'s re-check of a batch of plans, on every device."""

from __future__ import annotations

import jax
import numpy as np

from jaxvis.analysis.workcell import (
    PlanCheck,
    ends_cause,
    failure_cause,
    has_path,
    plan_margins,
    tried_and_failed,
)
from jaxvis.batch.compile_cache import Program
from jaxvis.batch.pool import Pool, built_once, local_devices, prepare
from jaxvis.kinematics.robot import Robot
from jaxvis.planning.problem import PlanConfig
from jaxvis.planning.status import Status
from jaxvis.vision.camera import Camera


def _program(robot, cam, cfg, what: str, segments: int):
    def build():
        if what == "margins":
            def one(robot, cam, sc, cfg, plan):  # the argument order of pool.Pool's calls
                return plan_margins(robot, cam, sc, plan, cfg, segments)
        else:
            def one(robot, cam, sc, cfg, plan):
                return failure_cause(robot, cam, sc, plan, cfg)

        return Program(f"check_batch({what}, segments={segments})", jax.vmap(one, in_axes=(None, None, 0, None, 0)))

    return built_once(("check", what, jax.tree_util.tree_structure((robot, cam, cfg)), segments), build)


def check_batch(robot: Robot, cam: Camera, scenarios, plans, cfg: PlanConfig, chunk: int = 256, devices=None) -> PlanCheck:
    """``analysis.workcell.check_plan`` on a batch of plans (``plan_batch``'s output), as numpy.

    Three programs in blocks of ``chunk``, each only on the rows it concerns: the margins of
    direct plans (one segment), of waypoint paths (every segment), and the best direct move's
    failure cause of the tasks that got no plan; the other rows read ``nan`` margins and
    ``FailureCause.NONE`` (or their end's cause)."""
    chunk, sc_np, dt = prepare(robot, cam, scenarios, cfg, chunk, "check_batch")
    plans = jax.tree_util.tree_map(np.asarray, plans)
    B, C = plans.waypoints.shape[:2]
    out = [np.full(B, np.nan, dt) for _ in range(3)]
    status = np.asarray(plans.status)
    cause = np.array(ends_cause(status), np.int32)
    path = np.asarray(has_path(plans))
    pool = Pool(local_devices(devices, "check_batch"), robot, cam, cfg)
    try:
        for rows, segments in ((path & (status == Status.DIRECT), 1), (path & (status != Status.DIRECT), C - 1)):
            for sl, res in pool.map_rows(_program(robot, cam, cfg, "margins", segments), np.nonzero(rows)[0],
                                         chunk, sc_np, plans):
                for o, r in zip(out, res):
                    o[sl] = r
        failed = np.nonzero(np.asarray(tried_and_failed(status)))[0]
        for sl, res in pool.map_rows(_program(robot, cam, cfg, "cause", 0), failed, chunk, sc_np, plans):
            cause[sl] = res
    finally:
        pool.close()
    return PlanCheck(*out, cause)
