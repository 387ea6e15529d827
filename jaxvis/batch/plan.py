"""``plan_batch``: the planner on a batch of scenarios, stage by stage, on every device.

The direct stage runs on every scenario; only those it leaves without a plan (ends visible, a
valid IK branch, no visible direct move) queue up for the servo and waypoint stage, which
then runs on full blocks of that queue, so it costs in proportion to the scenarios that need it.
Where the paper's method gives up, the completion stages (branch-aware waypoints, then the
roadmap, ``PlanConfig.roadmap``) run on what is left as one program, on blocks of
``COMPLETION_BLOCK``.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from jaxvis.batch.compile_cache import Program
from jaxvis.batch.pool import BLOCK, Pool, built_once, concat, local_devices, pad, prepare, take
from jaxvis.kinematics.robot import Robot
from jaxvis.planning.direct import evaluate_direct
from jaxvis.planning.planner import Plan, WaypointStage, assemble, rescue_all, waypoint_stage
from jaxvis.planning.problem import PlanConfig, RoadmapConfig, Scenario
from jaxvis.planning.status import RESCUABLE, Status
from jaxvis.vision.camera import Camera

#: Tasks per call of the completion stages (branch waypoints, roadmap), whatever ``chunk``.
COMPLETION_BLOCK = BLOCK


def _stage_fns(robot, cam, cfg):
    # The tree structure carries the static fields (shapes, schemes); traced numbers are
    # jit arguments, so sweeping them reuses these functions and their executables.
    return built_once(("plan", jax.tree_util.tree_structure((robot, cam, cfg))), _build_stage_fns)


def _paper_config(cfg: PlanConfig) -> PlanConfig:
    """``cfg`` as the paper's stages see it: they never read ``roadmap``, so one setting of it
    stands for all, and every roadmap setting shares their executables (the roadmap's own
    settings travel beside it, to the completion stages only)."""
    return dataclasses.replace(cfg, roadmap=RoadmapConfig())


def _build_stage_fns():
    # Every program takes the roadmap's settings last (the pool's extra constant); the paper's
    # stages ignore them.
    def full(robot, cam, sc, cfg, direct, _roadmap_cfg):
        stage = waypoint_stage(robot, cam, sc, cfg, direct)
        return assemble(robot, cam, sc, cfg, direct, stage), stage.servo.q, stage.servo.steps_used

    def completion(robot, cam, sc, cfg, direct, p, servo_q, steps, roadmap_cfg):
        cfg = dataclasses.replace(cfg, roadmap=roadmap_cfg)
        return rescue_all(robot, cam, sc, cfg, direct, p, servo_q, steps)

    def direct_only(robot, cam, sc, cfg, direct, _roadmap_cfg):
        # The servo is not run: a plan from the direct stage (or a failure status).
        return assemble(robot, cam, sc, cfg, direct, WaypointStage.not_run(sc, cfg))

    direct_fn = Program("plan_batch.direct", jax.vmap(lambda r, c, sc, cfg, _: evaluate_direct(r, c, sc, cfg),
                                                      in_axes=(None, None, 0, None, None)))
    full_fn = Program("plan_batch.full", jax.vmap(full, in_axes=(None, None, 0, None, 0, None)))
    direct_plan_fn = Program("plan_batch.direct_plan", jax.vmap(direct_only, in_axes=(None, None, 0, None, 0, None)))
    completion_fn = Program("plan_batch.completion", jax.vmap(completion, in_axes=(None, None, 0, None, 0, 0, 0, 0, None)))
    return direct_fn, full_fn, direct_plan_fn, completion_fn


def plan_batch(robot: Robot, cam: Camera, scenarios: Scenario, cfg: PlanConfig, chunk: int = 256,
               devices=None) -> Plan:
    """Plan a batch (leading axis on every ``Scenario`` field); returns a ``Plan`` of numpy arrays.

    Validates first (``ValueError`` naming the field). The direct stage runs on every
    scenario in blocks of ``chunk`` (rounded up to a multiple of ``pool.BLOCK``); the scenarios it
    leaves without a plan (ends visible, a valid IK branch, no visible direct move) queue up,
    and the servo and waypoint stage runs on full blocks of the queue (the last one padded), so
    it costs in proportion to the scenarios that need it. Blocks go round-robin to ``devices``
    (default: all local devices), which work in parallel. Every scenario is planned
    independently and every call has the same shape, so for a given ``chunk`` the results are
    bitwise identical whatever the batch, the order, or the device count (tests/planning/test_planner.py).
    The completion stages (``cfg.roadmap``) run the same way on the paper method's failures.
    """
    chunk, sc_np, _ = prepare(robot, cam, scenarios, cfg, chunk, "plan_batch")
    B = sc_np.q_initial.shape[0]
    direct_fn, full_fn, direct_plan_fn, completion_fn = _stage_fns(robot, cam, _paper_config(cfg))
    pool = Pool(local_devices(devices, "plan_batch"), robot, cam, _paper_config(cfg), cfg.roadmap)

    def _direct_stage(call, sc):
        direct = call(direct_fn, sc)
        return direct, call(direct_plan_fn, sc, direct)
    out, queue, pending = [], [], []  # queue: (indices, scenarios, direct results) for the servo

    def run_servo(final):
        idx = np.concatenate([e[0] for e in queue])
        sub, dsub = concat([e[1] for e in queue]), concat([e[2] for e in queue])
        n_run = idx.size if final else idx.size // chunk * chunk
        for lo in range(0, n_run, chunk):
            sl = np.arange(lo, min(lo + chunk, n_run))
            args = (pad(take(sub, sl), chunk), pad(take(dsub, sl), chunk))
            pending.append((idx[sl], pool.submit(pool.next(), lambda call, s, d: call(full_fn, s, d), *args), args[1]))
        rest = np.arange(n_run, idx.size)
        queue[:] = [(idx[rest], take(sub, rest), take(dsub, rest))] if rest.size else []

    try:
        n_dev = len(pool.devs)
        for lo_round in range(0, B, chunk * n_dev):
            calls = []  # dispatch a block per device, then wait for them
            for lo in range(lo_round, min(lo_round + chunk * n_dev, B), chunk):
                n_real = min(chunk, B - lo)
                sc = pad(take(sc_np, np.arange(lo, lo + n_real)), chunk)
                calls.append((lo, n_real, sc, pool.submit(pool.next(), _direct_stage, sc)))
            for lo, n_real, sc, future in calls:
                direct, plans = future.result()
                plans = jax.tree_util.tree_map(np.array, plans)  # writable
                # Without the servo stage every scenario that needs it reads SERVO_FAILED.
                need = np.nonzero(plans.status[:n_real] == Status.SERVO_FAILED)[0]
                if need.size:
                    queue.append((lo + need, take(sc, need), take(jax.tree_util.tree_map(np.asarray, direct), need)))
                out.append(jax.tree_util.tree_map(lambda x, n=n_real: x[:n], plans))
            if sum(e[0].size for e in queue) >= chunk:
                run_servo(final=False)
        if queue:
            run_servo(final=True)
        plans = concat(out)
        parts = []  # the servo stage's blocks, for the completion stages
        for idx, full, d in pending:
            p, q, n = full.result()
            for f, v in zip(Plan._fields, p):
                getattr(plans, f)[idx] = np.asarray(v)[: idx.size]
            if cfg.roadmap.any_stage:
                parts.append((idx, take(d, np.arange(idx.size)), np.asarray(q)[: idx.size], np.asarray(n)[: idx.size]))
        if parts:
            plans = _complete(plans, parts, sc_np, pool, completion_fn)
    finally:
        pool.close()  # also on Ctrl-C: the device threads finish their call and stop
    return plans


def _complete(plans: Plan, parts: list, sc_np, pool: Pool, fn) -> Plan:
    """The completion stages (one program, ``planner.rescue_all``) on the paper method's
    failures; then ``NO_PATH_FOUND`` for what none solved (as ``planner.finalize``). ``parts``:
    the servo stage's blocks, ``(rows, direct results, servo path, servo steps)``; only the
    failures' rows are kept (a servo path is ``steps + 1`` configurations a task)."""
    kept = []
    for idx, d, q, k in parts:
        fail = np.nonzero(np.isin(plans.status[idx], RESCUABLE))[0]
        if fail.size:
            kept.append((idx[fail], take(d, fail), np.asarray(q)[fail], np.asarray(k)[fail]))
    if not kept:
        return plans
    rows = np.concatenate([e[0] for e in kept])
    direct, q, k = (concat([e[i] for e in kept]) for i in (1, 2, 3))
    sub_plans, sub_sc = take(plans, rows), take(sc_np, rows)
    # Blocks of one fixed size, the smallest: these stages cost ~100x a direct move per task, so
    # padding the queue to whole ``chunk``s would cost more than the calls saved.
    for sl, res in pool.map_rows(fn, np.arange(rows.size), COMPLETION_BLOCK, sub_sc, direct, sub_plans, q, k):
        for f, v in zip(Plan._fields, res):
            getattr(sub_plans, f)[sl] = v
    sub_plans.status[np.isin(sub_plans.status, RESCUABLE)] = Status.NO_PATH_FOUND
    for f in Plan._fields:
        getattr(plans, f)[rows] = getattr(sub_plans, f)
    return plans
