"""Virtual IBVS throughput: robot servo and free-flying camera, float32, jit(vmap(servo)).

    python benchmarks/bench_servo.py [--scenarios 10000] [--steps 500] [--cpu-devices N] [--json FILE]

Rates are scenario-steps per second (one step = features of the 8 cube vertices, the
interaction-matrix normal equations, for the robot also FK + camera Jacobian + the DLS
inverse with its sigma_min estimate, and the integration). Compile time is reported apart.
Scenarios: ``jv.scenarios.random`` (seed 0). ``--cpu-devices N`` splits the CPU into N XLA
devices (``jaxvis.devices.split_cpu``; default 1) and shards the batch over them.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from harness import environment, measure, results_path, table, write_json  # noqa: E402

import jaxvis as jv  # noqa: E402

S = importlib.import_module("jaxvis.servo")  # the package exports the function `servo`


def shard(tree):
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    spec = NamedSharding(Mesh(jax.devices(), ("scenario",)), PartitionSpec("scenario"))
    return jax.device_put(tree, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", type=int, default=10000)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cpu-devices", type=int, default=1)
    ap.add_argument("--json", default=None, help="default benchmarks/results/servo[_<N>dev].json")
    args = ap.parse_args(argv)
    jv.devices.split_cpu(args.cpu_devices)
    args.json = args.json or results_path("servo", args.cpu_devices)
    robot = jv.robots.crs_a465(dtype=jnp.float32)
    cam = jv.cameras.xc_hr70(focal_mm=3.0, dtype=jnp.float32)
    scs = shard(jv.scenarios.random(robot, cam, args.scenarios, seed=0))
    cfg = S.ServoConfig(steps=args.steps, tolerance_px=0.0)  # never converge early: full work per step
    cases = [
        ("robot servo", jax.vmap(lambda s: S.servo(robot, cam, s, cfg))),
        ("free camera", jax.vmap(lambda s: S.servo_camera(cam, s, cfg))),
    ]
    rows = []
    for name, fn in cases:
        m = measure(fn, scs, repeats=args.repeats)
        work = args.scenarios * args.steps
        rows.append({"workload": name, "scenarios": args.scenarios, "steps": args.steps, "scenario_steps": work,
                     "rate": work / m["median_s"], "rate_best": work / m["min_s"], **m})
    env = environment()
    print(f"{env['device']} ({env['cpu']}, {env['cpu_count']} cores), jax {env['jax']}, rev {env['git_revision']}")
    print(table(rows, [("workload", "workload", ""), ("scenario_steps", "scenario-steps", ",d"),
                       ("rate", "steps/s", ".3g"), ("median_s", "median s", ".3f"), ("compile_s", "compile s", ".2f")]))
    write_json(args.json, {"environment": env, "config": {"steps": args.steps, "depth": cfg.depth}, "results": rows})
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
