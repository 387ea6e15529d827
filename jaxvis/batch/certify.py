"""``certify_batch``: ``analysis.certify.certify_plan`` on a batch of plans, on every device."""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from jaxvis.analysis.certify import Certificate, certify_plan
from jaxvis.batch.compile_cache import Program
from jaxvis.batch.pool import Pool, built_once, local_devices, prepare
from jaxvis.kinematics.robot import Robot
from jaxvis.planning.problem import PlanConfig
from jaxvis.planning.status import Status
from jaxvis.vision.camera import Camera


def _batch_fn(robot, cam, cfg, segments, budget, split):
    def build():
        def one(robot, cam, sc, cfg, plan):  # the argument order of pool.Pool's calls
            return certify_plan(robot, cam, sc, plan, cfg, budget, split, segments)

        return Program(f"certify_batch(segments={segments}, budget={budget}, split={split})",
                       jax.vmap(one, in_axes=(None, None, 0, None, 0)))

    return built_once(("certify", jax.tree_util.tree_structure((robot, cam, cfg)), segments, budget, split), build)


class PlanCertificates(NamedTuple):
    """``certify_batch``'s result (numpy): ``certified`` ``(B,)`` the whole plan; per plan, over
    its used segments, ``lower_bound_px`` the least certified lower bound (``-inf``: none) and
    ``uncertified_segments``; ``segments`` the full per-segment ``Certificate`` ``(B, S)``."""

    certified: np.ndarray
    lower_bound_px: np.ndarray
    uncertified_segments: np.ndarray
    segments: Certificate


def certify_batch(robot: Robot, cam: Camera, scenarios, plans, cfg: PlanConfig, chunk: int = 256, devices=None,
                  budget: int = 64, split: int = 4) -> PlanCertificates:
    """Certify a batch of plans (``plan_batch``'s output or ``refine_batch``'s ``.plan``).

    Direct plans (one segment) and waypoint plans (every segment) run as two programs in
    blocks of ``chunk`` on the block pool (``batch.pool``); plans without a path read
    uncertified with ``-inf`` bounds.
    """
    chunk, sc_np, dt = prepare(robot, cam, scenarios, cfg, chunk, "certify_batch")
    plans = jax.tree_util.tree_map(np.asarray, plans)
    B, C = plans.waypoints.shape[:2]
    S = C - 1
    inf = np.full((B, S), -np.inf, dt)
    seg = Certificate(np.zeros((B, S), bool), np.zeros((B, S), bool), inf, inf.copy(), np.full((B, S), -1, np.int32))
    out = np.zeros(B, bool)
    pool = Pool(local_devices(devices, "certify_batch"), robot, cam, cfg)
    try:
        for status, n_seg in ((Status.DIRECT, 1), (Status.WAYPOINTS, S)):
            idx = np.nonzero(plans.status == status)[0]
            fn = _batch_fn(robot, cam, cfg, n_seg, budget, split)
            for sl, (c, ok) in pool.map_rows(fn, idx, chunk, sc_np, plans):
                out[sl] = ok
                for f in Certificate._fields:
                    getattr(seg, f)[sl, :n_seg] = getattr(c, f)
                seg.certified[sl, n_seg:] = True
                seg.sampled_visible[sl, n_seg:] = True
    finally:
        pool.close()
    used = np.arange(S)[None] < plans.n_waypoints[:, None] + 1
    has = np.isin(plans.status, [Status.DIRECT, Status.WAYPOINTS])
    lower = np.where(has, np.min(np.where(used, seg.lower_bound_px, np.inf), axis=1), -np.inf)
    unc = np.where(has, np.sum(used & ~seg.certified, axis=1), 0).astype(np.int32)
    return PlanCertificates(out, lower.astype(dt), unc, seg)
