"""The workcell's cost: direct-move evaluation samples per second with and without a scene.

    python benchmarks/bench_scene.py [--n 2000] [--repeats 3] [--json FILE]
    python benchmarks/bench_scene.py --breakdown   # the kernel's flops, check by check

``evaluate_direct`` over ``--n`` of a study's random tasks (``jv.scenarios.random``, seed 0) x 8
branches x 4 joint schemes x 256 samples, float32, the CRS A465 and a 3 mm XC-HR70, one device,
three ways: no scene (the image alone); the workcell a study's ``[scene]`` table draws
(``studies.clutter``, seed 0) without obstacles (the table under the target, the arm's 6 links
as capsules checked for self-occlusion and against the table and the target, the camera body,
and against each other: ``Scene.self_collision``), the same without self-collision (its cost
alone); and with ``obstacles = 4`` boxes around the target. (``jaxvis bench``'s evaluation
tasks put the target 0.4 m in front of a random start camera, often above the shoulder: a table
under it cuts through the arm, and every path collides from its first sample.) The figures of
issue 20 are the second's overhead over the first (target: at most 25 %) and the third's rate
(target: 20 M samples/s). Each row also gives XLA's count of the margin kernel's floating-point
operations a sample (``cost_analysis``), the rate the evaluation runs them at, and the 4-box
row's ceiling at this CPU's float32 peak: how far the exact distance kernels are from the
target, whatever their efficiency.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import jax
import jax.numpy as jnp
import numpy as np

import jaxvis as jv
from jaxvis.bench.report import results_path, write_json
from jaxvis.bench.timing import environment, measure
from jaxvis.bench.workloads import JOINT_SCHEMES
from jaxvis.studies import clutter


def _tasks(robot, cam, n: int):
    """``n`` of a study's random tasks (``jv.scenarios.random``, seed 0)."""
    return jv.scenarios.random(robot, cam, n, seed=0)


def _scene(sc, robot, n: int, boxes: int):
    """Every task's workcell as a study's ``[scene]`` draws it (``studies.clutter``, seed 0): the
    table under the target, ``boxes`` boxes around it (0: the table and the arm's body alone)."""
    return clutter.scenes(robot, sc, np.arange(n), 0, {"obstacles": boxes})


def _kernel_flops(robot, cam, sc, border_px) -> float:
    """XLA's count of floating-point operations a sample of the margin kernel alone
    (``scene.margins.min_margin_at`` over 1,000 configurations of the first scenario): the
    evaluation's own count would read its ``lax.map`` loop's body once, not once a batch."""
    from jaxvis.scene import margins as cell

    one = jax.tree_util.tree_map(lambda x: x[0], sc)
    view = cell.scenario_view(robot, one)
    qs = jnp.zeros((1000, robot.n), robot.dtype)
    f = jax.jit(lambda v, qs: jax.vmap(lambda q: cell.min_margin_at(robot, cam, v, q, border_px))(qs))
    ca = f.lower(view, qs).compile().cost_analysis()
    ca = ca[0] if isinstance(ca, (list, tuple)) else ca
    return float((ca or {}).get("flops", float("nan"))) / 1000


#: The scene's checks switched off one after another (``--breakdown``), cumulatively.
STEPS_OFF = (("all on", {}), ("self-collision off", dict(self_collision=False)),
             ("and self-occlusion off", dict(self_collision=False, self_occlusion=False)),
             ("and the target no obstacle", dict(self_collision=False, self_occlusion=False, target_is_obstacle=False)))


def _breakdown(robot, cam, cfg) -> int:
    """``--breakdown``: the margin kernel's flops a sample for 0 and 4 boxes, each check off in turn."""
    sc = _tasks(robot, cam, 4)
    print(f"image alone: {_kernel_flops(robot, cam, sc, cfg.border_px):,.0f} flops a sample (XLA's count)")
    print("| scene | " + " | ".join(name for name, _ in STEPS_OFF) + " |")
    print("| --- |" + " ---: |" * len(STEPS_OFF))
    for boxes in (0, 4):
        base = _scene(sc, robot, 4, boxes)
        counts = [_kernel_flops(robot, cam, dataclasses.replace(sc, scene=dataclasses.replace(base, **kw)), cfg.border_px)
                  for _, kw in STEPS_OFF]
        print(f"| {boxes} boxes | " + " | ".join(f"{c:,.0f}" for c in counts) + " |", flush=True)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None, help="default benchmarks/results/scene.json")
    ap.add_argument("--breakdown", action="store_true",
                    help="only the kernel's flops a sample with the scene's checks switched off one after "
                    "another (self-collision, self-occlusion, the target as an obstacle): where the cost is")
    args = ap.parse_args(argv)
    args.json = args.json or results_path("scene", 1)
    dt = jnp.float32
    robot = jv.robots.crs_a465(dtype=dt)
    cam = jv.cameras.xc_hr70(focal_mm=3.0, dtype=dt)
    cfg = jv.PlanConfig(schemes=JOINT_SCHEMES, samples=256, max_frames=0)
    if args.breakdown:
        return _breakdown(robot, cam, cfg)
    sc = _tasks(robot, cam, args.n)
    work = args.n * 8 * len(JOINT_SCHEMES) * cfg.samples
    fn = lambda r, c, s: jax.vmap(jv.evaluate_direct, in_axes=(None, None, 0, None))(r, c, s, cfg)  # noqa: E731
    rows = {}
    for name, boxes, own in (("image alone", None, True), ("scene, no obstacles", 0, True),
                             ("  without self-collision", 0, False), ("scene, 4 boxes", 4, True)):
        cell = None if boxes is None else dataclasses.replace(_scene(sc, robot, args.n, boxes), self_collision=own)
        s = sc if cell is None else dataclasses.replace(sc, scene=cell)
        m = measure(fn, robot, cam, s, repeats=args.repeats)
        m.pop("_compiled")
        flops = _kernel_flops(robot, cam, s, cfg.border_px)
        rows[name] = {**m, "samples_per_s": work / m["median_s"], "flops_per_sample": flops,
                      "gflops": flops * work / m["median_s"] / 1e9}
        print(f"{name:22s} {work / m['median_s'] / 1e6:8.2f} M samples/s   median {m['median_s']:.3f} s   "
              f"compile {m['compile_s']:.1f} s   kernel {flops:,.0f} flops a sample (XLA's count), "
              f"{rows[name]['gflops']:.1f} GFLOP/s", flush=True)
    peak = environment().get("cpu_peak", {}).get("float32_gflops")
    if peak:
        f4 = rows["scene, 4 boxes"]["flops_per_sample"]
        print(f"at this CPU's float32 peak ({peak:.0f} GFLOP/s) 4 boxes could reach at most {peak * 1e9 / f4 / 1e6:.2f} M "
              f"samples/s; 20 M needs <= {peak * 1e9 / 20e6:,.0f} flops a sample")
    base = rows["image alone"]["median_s"]
    print(f"scene without obstacles: +{100 * (rows['scene, no obstacles']['median_s'] / base - 1):.0f} % "
          f"evaluation time (target <= 25 %); 4 boxes: {rows['scene, 4 boxes']['samples_per_s'] / 1e6:.2f} M "
          f"samples/s (target >= 20 M)")
    write_json(args.json, {"environment": environment(), "n": args.n, "samples_per_path": cfg.samples, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
