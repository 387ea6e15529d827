"""Planner throughput: ``plan_batch`` on random scenarios with the default configuration.

    python benchmarks/bench_plan.py [--n 4096] [--chunk 256] [--cpu-devices N] [--json FILE]

Scenarios: ``jv.scenarios.random`` (seed 1, default options), planned with the default
``PlanConfig``, in float32 unless ``--dtype float64``.
Reports plans/s over the batch (first call apart: it compiles), the status mix (the servo
stage only runs where no direct move works), the latency of one scenario, and peak memory
(peak resident set size of the process). ``--cpu-devices N`` splits the CPU into N XLA
devices (``jaxvis.devices.split_cpu``), over which ``plan_batch`` spreads its blocks.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from harness import environment, results_path, write_json  # noqa: E402

import jaxvis as jv  # noqa: E402
from jaxvis.planner import Status, plan, plan_batch  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--chunk", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cpu-devices", type=int, default=1)
    ap.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    ap.add_argument("--json", default=None, help="default benchmarks/results/plan[_<N>dev].json")
    args = ap.parse_args(argv)
    jv.devices.split_cpu(args.cpu_devices)
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    args.json = args.json or results_path("plan", args.cpu_devices)
    dtype = jnp.dtype(args.dtype)
    robot = jv.robots.crs_a465(dtype=dtype)
    cam = jv.cameras.xc_hr70(focal_mm=3.0, dtype=dtype)
    cfg = jv.PlanConfig()
    t0 = time.perf_counter()
    scs = jax.tree_util.tree_map(np.asarray, jv.scenarios.random(robot, cam, args.n, seed=1))
    gen_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    plans = plan_batch(robot, cam, scs, cfg, chunk=args.chunk)
    first_s = time.perf_counter() - t0
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        plans = plan_batch(robot, cam, scs, cfg, chunk=args.chunk)
        times.append(time.perf_counter() - t0)
    mix = {Status(i).name: int((plans.status == i).sum()) for i in range(len(Status))}
    one = jax.tree_util.tree_map(lambda x: jnp.asarray(x[0]), scs)
    f = jax.jit(plan)
    t0 = time.perf_counter()
    jax.block_until_ready(f(robot, cam, one, cfg))
    compile_one = time.perf_counter() - t0
    lat = []
    for _ in range(5):
        t0 = time.perf_counter()
        jax.block_until_ready(f(robot, cam, one, cfg))
        lat.append(time.perf_counter() - t0)
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    res = {
        "n": args.n, "chunk": args.chunk, "dtype": args.dtype, "cpu_devices": args.cpu_devices,
        "generate_s_incl_compile": gen_s, "first_call_s": first_s, "median_s": float(np.median(times)),
        "plans_per_s": args.n / float(np.median(times)), "status_mix": mix,
        "single_latency_s": float(np.median(lat)), "single_compile_s": compile_one, "peak_rss_mib": peak_mib,
    }
    env = environment()
    print(f"{env['device']} ({env['cpu']}, {env['cpu_count']} cores), jax {env['jax']}, rev {env['git_revision']}")
    print(f"plan_batch: {args.n} scenarios in {res['median_s']:.2f} s -> {res['plans_per_s']:.0f} plans/s "
          f"(first call {first_s:.1f} s incl. compile)")
    print(f"status mix: {mix}")
    print(f"single scenario: {res['single_latency_s'] * 1e3:.1f} ms (compile {compile_one:.1f} s); peak RSS {peak_mib:.0f} MiB")
    write_json(args.json, {"environment": env, "results": res})
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
