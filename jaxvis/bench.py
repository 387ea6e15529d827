"""``jaxvis bench``: every workload, float32 and float64, scaling, flop counts and the peers, in one run.

    jaxvis bench [--quick] [--json FILE] [--markdown FILE] [--repeats 5] [--no-peers] [--cpu-devices N]

Each jitted workload is compiled first (``jit(f).lower(...).compile()``, timed apart), run
once to warm up, then timed ``repeats`` times to completion (``block_until_ready``); the
median, min and max are reported. ``plan_batch`` is a host loop over jitted blocks: its first
call (compiling every stage) is reported apart, then ``repeats`` calls are timed. Workloads
(random inputs, fixed seeds, the CRS-A465 and the XC-HR70 with a 3 mm lens):

* visibility: ``visibility_margin`` (FK + hand-eye + 8 projections + margin) per configuration;
* ik: ``ik`` (all 8 branches) per pose;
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
sizes, one device, scaling at 1 and the main size. Flop counts come from the code (``bench_flops``).
Peers (Robotics / Machine Vision Toolbox, ``pip install -e ".[bench]"``): ``bench_peers``.
Nothing here assumes the CPU: the same run measures a GPU (``jax[cuda]``) as it is.
"""

from __future__ import annotations

import platform
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import bench_flops

UNITS = {
    "visibility": "configurations/s", "ik": "poses/s", "evaluation": "samples/s",
    "robot_servo": "scenario-steps/s", "camera_servo": "steps/s", "plan": "plans/s",
}
TARGETS = {"visibility": 50e6, "ik": 5e6, "evaluation": 30e6, "robot_servo": 5e6, "plan": 1e3}
#: batch per workload (configurations, poses, scenarios, scenarios, scenarios, scenarios), by mode and dtype
SIZES = {
    ("full", "float32"): dict(visibility=10**6, ik=10**6, evaluation=1000, robot_servo=10**4, camera_servo=10**4, plan=4096),
    ("full", "float64"): dict(visibility=10**6, ik=10**6, evaluation=1000, robot_servo=2000, camera_servo=2000, plan=1024),
    ("quick", "float32"): dict(visibility=10**5, ik=10**5, evaluation=100, robot_servo=1000, camera_servo=1000, plan=256),
    ("quick", "float64"): dict(visibility=10**5, ik=10**5, evaluation=100, robot_servo=500, camera_servo=500, plan=0),
}
#: batch sizes of the scaling table; quick: 1 and the main size only (each new size compiles anew)
SCALING = {"full": (1, 100, 10**4, 10**6), "quick": (1,)}
SCALING_BUDGET_S = {"full": 20.0, "quick": 1.0}  # skip a size predicted to take longer per call
SAMPLES = {"full": 256, "quick": 64}  # dense samples per path (evaluation)
STEPS = {"full": 500, "quick": 100}  # servo steps
JOINT_SCHEMES = ("linear", "quintic", "lspb", "sequential")
PEERS_HINT = ('peers: Robotics Toolbox / Spatial Math / Machine Vision Toolbox not installed; '
              'pip install -e ".[bench]" to run them side by side')


# --------------------------------------------------------------------------- environment and timing


def git_revision() -> str:
    """Short revision of the checkout jaxvis runs from, ``+dirty`` with uncommitted changes."""
    git = lambda *a: subprocess.run(["git", *a], capture_output=True, text=True, check=True,
                                    cwd=Path(__file__).resolve().parent).stdout.strip()
    try:
        rev = git("rev-parse", "--short", "HEAD") or "unknown"
        return rev + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def environment() -> dict:
    """Device kind, versions, CPU model, git revision (and the CPU's peak), recorded with every result."""
    import os

    import jaxlib

    dev = jax.devices()[0]
    return {
        "device": dev.device_kind, "platform": dev.platform, "device_count": jax.device_count(),
        "cpu": cpu_model(), "cpu_count": os.cpu_count(), "jax": jax.__version__, "jaxlib": jaxlib.__version__,
        "numpy": np.__version__, "python": platform.python_version(), "git_revision": git_revision(),
        "cpu_peak": bench_flops.cpu_peak() if dev.platform == "cpu" else None,
        "load_average_at_start": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }


def repeat(call, repeats: int) -> dict:
    """Time ``repeats`` calls of ``call()`` (which must return only when done): median, min, max."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    t = np.asarray(times)
    return {"median_s": float(np.median(t)), "min_s": float(t.min()), "max_s": float(t.max()), "repeats": repeats}


def measure(fn, *args, repeats: int = 5) -> dict:
    """Compile (timed apart), warm up once, then time ``repeats`` calls to completion."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    call = lambda: jax.block_until_ready(compiled(*args))
    call()
    return {"compile_s": compile_s, **repeat(call, repeats), "_compiled": compiled}


def _rates(work: float, m: dict) -> dict:
    """Units/s at the median, slowest and fastest repeat of timings ``m``."""
    return {"rate": work / m["median_s"], "rate_min": work / m["max_s"], "rate_max": work / m["min_s"]}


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
    import jaxvis as jv

    return jv.robots.crs_a465().astype(dtype), jv.cameras.xc_hr70(focal_mm=3.0).astype(dtype)


def direct_scenarios(robot, n: int, seed: int = 0, dtype=jnp.float32):
    """Start/goal configurations near each other, the cube 0.4 m in front of the start camera
    (benchmarks/bench_direct.py's workload)."""
    import jaxvis as jv
    from jaxvis.problem import scenario_from_configurations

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
    import jaxvis as jv
    from jaxvis.servo import ServoConfig

    robot, cam = models(dtype)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(robot.qlim).T
    if name in ("visibility", "ik"):
        q = _shard(jnp.asarray(rng.uniform(lo, hi, size=(n, 6)), dtype), devices)
        if name == "visibility":
            T_ee_cam = jnp.eye(4, dtype=dtype).at[0, 3].set(0.05)
            T_base_obj = jnp.eye(4, dtype=dtype).at[:3, 3].set(jnp.asarray([0.4, 0.0, 0.1], dtype))
            consts = (robot, cam, T_ee_cam, T_base_obj, jv.target.paper_cube(dtype), jnp.asarray(10.0, dtype))

            def vis(consts, q):
                r, c, Tec, Tbo, pts, border = consts
                return jax.vmap(jv.visibility_margin, in_axes=(None, None, None, None, None, 0, None))(
                    r, c, Tec, Tbo, pts, q, border)
            return vis, (consts, q), n
        Ts = jax.jit(jax.vmap(jv.fk, in_axes=(None, 0)))(robot, q)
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
           "unit": UNITS[name], **_rates(work, m), **m}
    if flops:
        c = bench_flops.count_flops(fn, *args)
        xf = bench_flops.xla_flops(compiled)
        row["flops_per_unit"] = c["flops"] / work
        row["transcendentals_per_unit"] = c["transcendentals"] / work
        row["xla_flops_per_unit"] = None if xf is None else xf / work
        row["gflops"] = row["flops_per_unit"] * row["rate"] / 1e9
    return row


def run_plan(n: int, dtype, repeats: int, single: bool = True, devices: int = 1) -> dict:
    """``plan_batch`` over the first ``devices`` local devices (its blocks go round-robin)."""
    import jaxvis as jv
    from jaxvis.planner import Status

    robot, cam = models(dtype)
    cfg = jv.PlanConfig()
    scs = jax.tree_util.tree_map(np.asarray, jv.scenarios.random(robot, cam, n, seed=1))
    devs = jax.local_devices()[:devices]
    t0 = time.perf_counter()
    plans = jv.plan_batch(robot, cam, scs, cfg, devices=devs)
    first_s = time.perf_counter() - t0
    m = repeat(lambda: jv.plan_batch(robot, cam, scs, cfg, devices=devs), repeats)  # numpy out: done on return
    row = {"workload": "plan", "dtype": jnp.dtype(dtype).name, "n": n, "devices": devices, "work": n,
           "unit": UNITS["plan"], **_rates(n, m), **m,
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


# --------------------------------------------------------------------------- run and report


def run(mode: str = "full", repeats: int = 5, peers: bool = True, log=print) -> dict:
    env = environment()
    log(f"{env['device']} ({env['cpu']}, {env['cpu_count']} cores), jax {env['jax']}, jaxlib {env['jaxlib']}, "
        f"numpy {env['numpy']}, rev {env['git_revision']}")
    rows = []
    x64 = jax.config.jax_enable_x64
    try:
        for dt in ("float32", "float64"):
            jax.config.update("jax_enable_x64", dt == "float64")
            for name in UNITS:
                n = SIZES[(mode, dt)][name]
                lays = (jax.local_device_count(),) if name == "plan" and mode == "quick" else layouts(mode)
                for d in lays if n else ():
                    # latency of one scenario: once, on one device; flops: counted once (per unit)
                    r = run_workload(name, n, jnp.dtype(dt), mode, repeats, flops=name != "plan" and d == 1,
                                     single=mode == "full" and d == 1, devices=d)
                    if d > 1 and name != "plan":
                        one = rows[-1]
                        r.update({k: one[k] for k in ("flops_per_unit", "transcendentals_per_unit",
                                                      "xla_flops_per_unit")})
                        r["gflops"] = r["flops_per_unit"] * r["rate"] / 1e9
                    rows.append(r)
                    log(f"  {name:<13} {dt}  n={n:>8,} devices={d}: {r['rate']:.3g} {r['unit']} "
                        f"(min {r['rate_min']:.3g}, max {r['rate_max']:.3g}; compile {r['compile_s']:.1f} s)")
        jax.config.update("jax_enable_x64", False)
        scale = scaling(mode, repeats, rows, log)
        peer = None
        if peers:
            from . import bench_peers

            jax.config.update("jax_enable_x64", True)
            peer = bench_peers.run(rows, mode, log=log)
    finally:
        jax.config.update("jax_enable_x64", x64)
    peak = env["cpu_peak"]
    for r in rows:
        if peak and "gflops" in r:
            r["peak_fraction"] = r["gflops"] / peak[f"{r['dtype']}_gflops"]
    return {"mode": mode, "environment": env, "config": {"samples": SAMPLES[mode], "servo_steps": STEPS[mode],
            "schemes": JOINT_SCHEMES, "repeats": repeats}, "results": rows, "scaling": scale, "peers": peer,
            "targets": targets(rows)}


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
    return out


def add_arguments(p) -> None:
    p.add_argument("--quick", action="store_true",
                   help="small sizes, one device, scaling at 1 and the main size (about two minutes)")
    p.add_argument("--json", default=None, help="write the results as JSON here (and the scaling PNG beside it)")
    p.add_argument("--markdown", default=None, help="write the tables as markdown here")
    p.add_argument("--repeats", type=int, default=5, help="timed repeats per workload (default 5, at least 5)")
    p.add_argument("--no-peers", action="store_true", help="skip the Robotics / Machine Vision Toolbox comparison")
    p.add_argument("--cpu-devices", type=int, default=None,
                   help="XLA CPU devices to split the host into (default: one per core, as the other commands)")


def main_args(args) -> int:
    if args.repeats < 5:
        raise ValueError("--repeats: at least 5")
    if args.cpu_devices is not None and args.cpu_devices < 1:
        raise ValueError(f"--cpu-devices: at least 1, got {args.cpu_devices}")
    from . import bench_report, devices

    devices.split_cpu(devices.default_count() if args.cpu_devices is None else args.cpu_devices)
    res = run("quick" if args.quick else "full", args.repeats, peers=not args.no_peers)
    print(bench_report.to_markdown(res))
    for p in bench_report.write(res, args.json, args.markdown):
        print(f"wrote {p}")
    return 0


def main(argv=None) -> int:
    """``jaxvis bench`` (what ``python -m benchmarks`` and ``benchmarks/run.py`` call): the CLI's
    parsing and error handling (bad input: a message and exit status 2, no traceback)."""
    from .cli import main as cli_main

    return cli_main(["bench", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
