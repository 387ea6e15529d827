"""``jaxvis bench``: every workload, float32 and float64, scaling, flop counts and the peers, in one run.

    jaxvis bench [--quick] [--json FILE] [--markdown FILE] [--repeats 5] [--no-peers] [--cpu-devices N]

Each jitted workload is compiled first (``jit(f).lower(...).compile()``, timed apart), run
once to warm up, then timed ``repeats`` times to completion (``block_until_ready``); the
median, min and max are reported. ``plan_batch`` is a host loop over jitted blocks: its first
call (compiling every stage) is reported apart, then ``repeats`` calls are timed. Workloads
(random inputs, fixed seeds, the CRS-A465 and the XC-HR70 with a 3 mm lens):

* visibility: ``visibility_margin`` (FK + hand-eye + 8 projections + margin) per configuration;
  visibility_ur5e and visibility_chain: the same on a UR5e, from its DH table and as the general
  chain its URDF reads as (``Robot.as_chain``), so the two kernels compare on one arm;
  visibility_panda: the 7-joint Panda (modified DH); visibility_plumb_bob: the A465 again with a
  distorted lens (``plumb_bob``, ``cameras.MODERATE_BARREL`` plus tangential terms), its target
  a ratio of the pinhole row's rate;
* ik: ``ik`` (all 8 branches) per pose, as returned (ik_ur5e: the same on a UR5e, the
  three-parallel-axes closed form); ik_q: ``vmap(lambda T: ik(robot, T).q)``, the
  obvious call for every branch's joints ``(N, 8, 6)``; ik_numeric_ur5e: the numeric
  multi-start IK with the UR5e's start table (``NumericIK.for_robot``, built before the
  timing) forced on the UR5e, its row also giving
  ``branch_recall``, the fraction of the closed form's valid branches it finds; ik_panda: the
  7-joint Panda's closed form at ``FREE_Q7_VALUES`` = 8 values of joint 7 (``ik_free_q7``, 64
  branches a pose);
* evaluation: ``evaluate_direct`` over scenarios x 8 branches x 4 joint schemes x samples;
* robot / camera servo: ``servo`` / ``servo_camera`` (never converging early) per step;
* plan: ``plan_batch`` with the default ``PlanConfig``, and ``jit(plan)`` on one scenario.

Device layouts: the host is split into one XLA CPU device per core (as the other commands
do; ``--cpu-devices``), and each jitted workload runs on one device and again sharded over
all of them: XLA CPU splits a big fused loop over the cores itself, but not the small loops
of a servo step, which only a device per core runs side by side. ``plan_batch`` runs on one
device and on all (its blocks go round-robin). Targets and peer ratios take the faster layout
and say which. Scaling: each workload at batch sizes 1, 100, 10^4, 10^6 (float32, one
device), skipping a size whose predicted time per call exceeds the budget. ``--quick``: small
sizes, one device, scaling at 1 and the main size. Flop counts come from the code (``flops``).
Peers (Robotics / Machine Vision Toolbox, ``pip install -e ".[bench]"``): ``peers``.
Nothing here assumes the CPU: the same run measures a GPU (``jax[cuda]``) as it is.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxvis as jv
from jaxvis.bench import flops as flop_count
from jaxvis.bench.timing import measure, rates, repeat
from jaxvis.planning.ibvs.law import ServoConfig
from jaxvis.planning.problem import scenario_from_configurations
from jaxvis.planning.status import Status

UNITS = {
    "visibility": "configurations/s", "visibility_ur5e": "configurations/s", "visibility_chain": "configurations/s",
    "visibility_panda": "configurations/s", "visibility_plumb_bob": "configurations/s",
    "ik": "poses/s", "ik_ur5e": "poses/s", "ik_q": "poses/s", "ik_numeric_ur5e": "poses/s", "ik_panda": "poses/s",
    "evaluation": "samples/s",
    "robot_servo": "scenario-steps/s", "camera_servo": "steps/s", "plan": "plans/s",
}
TARGETS = {"visibility": 50e6, "ik": 5e6, "ik_q": 5e6, "ik_ur5e": 5e6, "ik_numeric_ur5e": 5e4, "ik_panda": 5e5, "evaluation": 30e6,
           "robot_servo": 5e6, "plan": 1e3}
#: Targets relative to another row's rate (same dtype, each at its best layout): a distorted
#: lens may cost at most 40 % of the pinhole visibility throughput.
RELATIVE_TARGETS = {"visibility_plumb_bob": ("visibility", 0.6)}
#: Ceilings on a first call's compilation (s, float32): ``plan_batch`` with every stage, cold
#: (no compilation cache), on one device, its first layout (the other layouts reuse its tracing).
COMPILE_TARGETS_S = {"plan": 60.0}
#: The distorted lens of visibility_plumb_bob: moderate barrel plus small tangential terms.
PLUMB_BOB_LENS = (-0.25, 0.06, 1.2e-3, -8e-4, 0.0)
#: batch per workload (configurations, poses, scenarios, scenarios, scenarios, scenarios), by mode and dtype
SIZES = {
    ("full", "float32"): dict(visibility=10**6, visibility_ur5e=10**6, visibility_chain=10**6, visibility_panda=10**6, visibility_plumb_bob=10**6, ik=10**6, ik_ur5e=10**6, ik_q=10**6, ik_numeric_ur5e=10**4, ik_panda=10**6, evaluation=1000, robot_servo=10**4, camera_servo=10**4, plan=4096),
    ("full", "float64"): dict(visibility=10**6, visibility_ur5e=10**6, visibility_chain=10**6, visibility_panda=10**6, visibility_plumb_bob=10**6, ik=10**6, ik_ur5e=10**6, ik_q=10**6, ik_numeric_ur5e=10**4, ik_panda=10**6, evaluation=1000, robot_servo=2000, camera_servo=2000, plan=1024),
    ("quick", "float32"): dict(visibility=10**5, visibility_ur5e=10**5, visibility_chain=10**5, visibility_panda=10**5, visibility_plumb_bob=10**5, ik=10**5, ik_ur5e=10**5, ik_q=10**5, ik_numeric_ur5e=2000, ik_panda=10**5, evaluation=100, robot_servo=1000, camera_servo=1000, plan=256),
    ("quick", "float64"): dict(visibility=10**5, visibility_ur5e=10**5, visibility_chain=10**5, visibility_panda=10**5, visibility_plumb_bob=10**5, ik=10**5, ik_ur5e=10**5, ik_q=10**5, ik_numeric_ur5e=2000, ik_panda=10**5, evaluation=100, robot_servo=500, camera_servo=500, plan=0),
}
#: batch sizes of the scaling table; quick: 1 and the main size only (each new size compiles anew)
SCALING = {"full": (1, 100, 10**4, 10**6), "quick": (1,)}
SCALING_BUDGET_S = {"full": 20.0, "quick": 1.0}  # skip a size predicted to take longer per call
SAMPLES = {"full": 256, "quick": 64}  # dense samples per path (evaluation)
STEPS = {"full": 500, "quick": 100}  # servo steps
JOINT_SCHEMES = ("linear", "quintic", "lspb", "sequential")

def _shard(tree, devices: int = 1):
    """Spread the leading (batch) axis over the first ``devices`` local devices when it
    divides evenly; ``devices = 1`` leaves it on the default device."""
    devs = jax.local_devices()[:devices]
    n = jax.tree_util.tree_leaves(tree)[0].shape[0]
    if len(devs) == 1 or n % len(devs):
        return tree
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    return jax.device_put(tree, NamedSharding(Mesh(devs, ("batch",)), PartitionSpec("batch")))


# --------------------------------------------------------------------------- workloads


def models(dtype):
    return jv.robots.crs_a465().astype(dtype), jv.cameras.xc_hr70(focal_mm=3.0).astype(dtype)


def direct_scenarios(robot, n: int, seed: int = 0, dtype=jnp.float32):
    """Start/goal configurations near each other, the cube 0.4 m in front of the start camera
    (benchmarks/bench_direct.py's workload)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(robot.qlim).T
    q0 = rng.uniform(lo * 0.6, hi * 0.6, size=(n, 6))
    q1 = np.clip(q0 + rng.normal(0, 0.3, size=(n, 6)), lo, hi)
    T_ee_cam, T_cam_obj = np.eye(4), np.eye(4)
    T_ee_cam[0, 3], T_cam_obj[2, 3] = 0.05, 0.4
    cube = np.asarray(jv.target.paper_cube(dtype))
    r = robot.astype(dtype)

    def one(a, b):
        T_base_obj = jv.fk(r, a) @ jnp.asarray(T_ee_cam, dtype) @ jnp.asarray(T_cam_obj, dtype)
        return scenario_from_configurations(r, a, b, T_ee_cam, T_base_obj, cube)

    sc = jax.jit(jax.vmap(one))(jnp.asarray(q0, dtype), jnp.asarray(q1, dtype))
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), sc)


def build(name: str, n: int, dtype, mode: str, devices: int = 1):
    """``(fn, args, work)`` of workload ``name`` at batch ``n`` (sharded over ``devices``):
    ``fn(*args)`` does ``work`` units."""
    robot, cam = models(dtype)
    if name in ("visibility_ur5e", "visibility_chain", "ik_ur5e", "ik_numeric_ur5e"):
        robot = jv.robots.ur5e().astype(dtype)
        robot = robot.as_chain() if name == "visibility_chain" else robot
        if name == "ik_numeric_ur5e":
            robot = dataclasses.replace(robot, numeric_ik=jv.NumericIK.for_robot(robot))
    if name in ("visibility_panda", "ik_panda"):
        robot = jv.robots.panda().astype(dtype)
    if name == "visibility_plumb_bob":
        cam = cam.with_distortion("plumb_bob", PLUMB_BOB_LENS)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(robot.qlim).T
    if name in ("visibility", "visibility_ur5e", "visibility_chain", "visibility_panda", "visibility_plumb_bob", "ik",
                "ik_ur5e", "ik_q", "ik_numeric_ur5e", "ik_panda"):
        # numeric IK: poses of configurations within one turn (the seeds' span; UR limits are two)
        span = (np.maximum(lo, -np.pi), np.minimum(hi, np.pi)) if name == "ik_numeric_ur5e" else (lo, hi)
        q = _shard(jnp.asarray(rng.uniform(*span, size=(n, robot.n)), dtype), devices)
        if name.startswith("visibility"):
            T_ee_cam = jnp.eye(4, dtype=dtype).at[0, 3].set(0.05)
            T_base_obj = jnp.eye(4, dtype=dtype).at[:3, 3].set(jnp.asarray([0.4, 0.0, 0.1], dtype))
            consts = (robot, cam, T_ee_cam, T_base_obj, jv.target.paper_cube(dtype), jnp.asarray(10.0, dtype))

            def vis(consts, q):
                r, c, Tec, Tbo, pts, border = consts
                return jax.vmap(jv.visibility_margin, in_axes=(None, None, None, None, None, 0, None))(
                    r, c, Tec, Tbo, pts, q, border)
            return vis, (consts, q), n
        Ts = jax.jit(jax.vmap(jv.fk, in_axes=(None, 0)))(robot, q)
        if name == "ik_q":  # the obvious user call: every branch's joints, (N, 8, 6)
            return (lambda r, Ts: jax.vmap(lambda T: jv.ik(r, T).q)(Ts)), (robot, Ts), n
        return (lambda r, Ts: jax.vmap(jv.ik, in_axes=(None, 0))(r, Ts)), (robot, Ts), n
    if name == "evaluation":
        cfg = jv.PlanConfig(schemes=JOINT_SCHEMES, samples=SAMPLES[mode], max_frames=0)
        sc = _shard(direct_scenarios(robot, n, dtype=dtype), devices)
        fn = lambda r, c, s: jax.vmap(jv.evaluate_direct, in_axes=(None, None, 0, None))(r, c, s, cfg)
        return fn, (robot, cam, sc), n * 8 * len(JOINT_SCHEMES) * SAMPLES[mode]
    if name in ("robot_servo", "camera_servo"):
        cfg = ServoConfig(steps=STEPS[mode], tolerance_px=0.0)  # never converge early: full work per step
        sc = _shard(jv.scenarios.random(robot, cam, n, seed=0), devices)
        if name == "robot_servo":
            fn = lambda r, c, s: jax.vmap(lambda x: jv.servo(r, c, x, cfg))(s)
        else:
            fn = lambda r, c, s: jax.vmap(lambda x: jv.servo_camera(c, x, cfg))(s)
        return fn, (robot, cam, sc), n * STEPS[mode]
    raise ValueError(f"unknown workload {name!r}")


def run_jitted(name: str, n: int, dtype, mode: str, repeats: int, flops: bool = False, devices: int = 1) -> dict:
    fn, args, work = build(name, n, dtype, mode, devices)
    m = measure(fn, *args, repeats=repeats)
    compiled = m.pop("_compiled")
    row = {"workload": name, "dtype": jnp.dtype(dtype).name, "n": n, "devices": devices, "work": work,
           "unit": UNITS[name], **rates(work, m), **m}
    if name == "ik_numeric_ur5e":
        row["branch_recall"] = branch_recall(args[0], args[1])
    if flops:
        c = flop_count.count_flops(fn, *args)
        xf = flop_count.xla_flops(compiled)
        row["flops_per_unit"] = c["flops"] / work
        row["transcendentals_per_unit"] = c["transcendentals"] / work
        row["xla_flops_per_unit"] = None if xf is None else xf / work
        row["gflops"] = row["flops_per_unit"] * row["rate"] / 1e9
    return row


def branch_recall(robot_numeric, Ts) -> float:
    """The fraction of the closed form's valid branches of poses ``Ts`` that the numeric IK of
    the same arm finds (a numeric branch within 1e-3 rad of it in every joint, mod 2 pi)."""
    closed = dataclasses.replace(robot_numeric, numeric_ik=None)
    solve = jax.jit(jax.vmap(lambda r, T: (jv.ik(r, T).q, jv.ik(r, T).valid), in_axes=(None, 0)))
    Qc, Vc = (np.asarray(x, np.float64) for x in solve(closed, Ts))
    Qn, Vn = (np.asarray(x, np.float64) for x in solve(robot_numeric, Ts))
    d = np.abs(np.angle(np.exp(1j * (Qc[:, :, None, :] - Qn[:, None, :, :])))).max(-1)
    found = ((d < 1e-3) & (Vn[:, None, :] > 0)).any(-1) & (Vc > 0)
    return float(found.sum() / max(Vc.sum(), 1))


def run_plan(n: int, dtype, repeats: int, single: bool = True, devices: int = 1) -> dict:
    """``plan_batch`` over the first ``devices`` local devices (its blocks go round-robin)."""
    robot, cam = models(dtype)
    cfg = jv.PlanConfig()
    scs = jax.tree_util.tree_map(np.asarray, jv.scenarios.random(robot, cam, n, seed=1))
    devs = jax.local_devices()[:devices]
    t0 = time.perf_counter()
    plans = jv.plan_batch(robot, cam, scs, cfg, devices=devs)
    first_s = time.perf_counter() - t0
    m = repeat(lambda: jv.plan_batch(robot, cam, scs, cfg, devices=devs), repeats)  # numpy out: done on return
    row = {"workload": "plan", "dtype": jnp.dtype(dtype).name, "n": n, "devices": devices, "work": n,
           "unit": UNITS["plan"], **rates(n, m), **m,
           "first_call_s": first_s, "compile_s": max(first_s - m["median_s"], 0.0),
           "status_mix": {Status(i).name: int((plans.status == i).sum()) for i in range(len(Status))}}
    if single:
        one = jax.tree_util.tree_map(lambda x: jnp.asarray(x[0]), scs)
        m = measure(lambda sc: jv.plan(robot, cam, sc, cfg), one, repeats=max(repeats, 5))
        m.pop("_compiled")
        row["single_latency_s"], row["single_compile_s"] = m["median_s"], m["compile_s"]
    return row


def run_workload(name, n, dtype, mode, repeats, flops=False, single=True, devices=1):
    if name == "plan":
        return run_plan(n, dtype, repeats, single=single, devices=devices)
    return run_jitted(name, n, dtype, mode, repeats, flops=flops, devices=devices)


def layouts(mode: str) -> tuple:
    """Device counts each workload runs on: one device, and all local devices when there are
    several (``jaxvis bench --cpu-devices``; the CLI's default is one per core). The quick mode
    runs one device only, except ``plan_batch``, which always uses all (as users get it)."""
    n = jax.local_device_count()
    return (1,) if n == 1 or mode == "quick" else (1, n)


def scaling(mode: str, repeats: int, main_rows: list, log=print) -> list:
    """Each workload at the batch sizes of ``SCALING[mode]`` (float32, one device; ``plan_batch``
    on all), reusing the main-size rows."""
    rows = []
    for name in UNITS:
        prev = None  # (n, seconds per call) of the last size run
        # plan_batch pads to blocks of 256 scenarios: it costs per block, not per scenario
        cost = (lambda n: -(-n // 256)) if name == "plan" else (lambda n: n)
        main_n = SIZES[(mode, "float32")][name]
        for n in sorted(set(SCALING[mode]) | ({main_n} if mode == "quick" else set())):
            devices = jax.local_device_count() if name == "plan" else 1
            done = [r for r in main_rows if r["workload"] == name and r["dtype"] == "float32" and r["n"] == n
                    and r["devices"] == devices]
            predicted = None if prev is None else prev[1] * cost(n) / cost(prev[0])
            if done:
                r = done[0]
            elif predicted is not None and predicted > SCALING_BUDGET_S[mode]:
                rows.append({"workload": name, "n": n, "skipped": f"predicted {predicted:.0f} s per call"})
                continue
            else:
                r = run_workload(name, n, jnp.float32, mode, repeats, single=False, devices=devices)
            prev, rate = (n, r["median_s"]), r["rate"]
            rows.append({k: r[k] for k in ("workload", "n", "devices", "work", "rate", "rate_min", "rate_max",
                                           "median_s", "compile_s")})
            log(f"  scaling {name:<13} n={n:>8,}: {rate:.3g} {UNITS[name]}")
    return rows


def best(rows: list, name: str, dtype: str):
    """The fastest row of ``name`` in ``dtype`` over the device layouts (``None`` if not run)."""
    r = [x for x in rows if x["workload"] == name and x["dtype"] == dtype]
    return max(r, key=lambda x: x["rate"]) if r else None


def targets(rows: list) -> list:
    """Each float32 target against the best layout's rate, with that layout's device count."""
    out = []
    for name, goal in TARGETS.items():
        r = best(rows, name, "float32")
        if r:
            one = [x["rate"] for x in rows if x["workload"] == name and x["dtype"] == "float32" and x["devices"] == 1]
            out.append({"workload": name, "target": goal, "measured": r["rate"], "devices": r["devices"],
                        "one_device": one[0] if one else None, "met": r["rate"] >= goal})
    for name, (base, ratio) in RELATIVE_TARGETS.items():
        r, b = best(rows, name, "float32"), best(rows, base, "float32")
        if r and b:
            out.append({"workload": name, "target": ratio * b["rate"], "relative_to": f"{ratio:g}x {base}",
                        "measured": r["rate"], "devices": r["devices"], "one_device": None,
                        "met": r["rate"] >= ratio * b["rate"]})
    for name, limit in COMPILE_TARGETS_S.items():
        r = [x for x in rows if x["workload"] == name and x["dtype"] == "float32" and x["devices"] == 1]
        if r:
            out.append({"workload": f"{name} first-call compile (s)", "target": limit, "measured": r[0]["compile_s"],
                        "devices": 1, "one_device": r[0]["compile_s"], "ceiling": True,
                        "met": r[0]["compile_s"] <= limit})
    return out
