"""What it costs to see a plan: evaluating its motion, drawing the still figure, rendering and
writing the animation, and the files' sizes.

    python benchmarks/bench_figures.py [--n 24] [--seed 3] [--json FILE]

The paper's waypoint plan (reduced field of view) and the plans of ``--n`` random tasks
(``jv.scenarios.random``, defaults, float32) are each evaluated (``figures.trajectory``: one
jitted call, compiled once beforehand), drawn as a still figure (PNG) and written as a GIF
at the default settings (one frame per camera frame, 30 fps, 300 frames at most, 0.5 s hold).
Then one 300-frame animation (the paper's plan slowed to fill the budget). Times are wall
clock on this machine, compilation excluded (it is reported apart).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import jax  # noqa: E402
import numpy as np  # noqa: E402

import jaxvis as jv  # noqa: E402
from jaxvis import figures  # noqa: E402
from jaxvis.bench.report import results_path, write_json  # noqa: E402
from jaxvis.bench.timing import environment  # noqa: E402
from jaxvis.figures.trajectory import trajectory  # noqa: E402


def one(robot, cam, sc, plan, cfg, folder: Path, name: str, **film) -> dict:
    t0 = time.perf_counter()
    tr = trajectory(robot, cam, sc, plan, cfg, frames=film.get("max_frames", figures.animation.MAX_FRAMES),
                    speed=film.get("speed", 1.0))
    t1 = time.perf_counter()
    still = figures.write_plan_figure(folder / f"{name}.png", robot, cam, sc, plan, cfg)
    t2 = time.perf_counter()
    info = figures.write_animation(folder / f"{name}.gif", robot, cam, sc, plan, cfg, trajectory_=tr,
                                   hold_s=film.get("hold_s", figures.animation.HOLD_S))
    t3 = time.perf_counter()
    return {"name": name, "status": tr.status, "motion_s": float(tr.durations_s.sum()), "frames": info["frames"],
            "evaluate_s": t1 - t0, "still_s": t2 - t1, "still_bytes": still.stat().st_size, "animation_s": t3 - t2,
            "gif_bytes": info["bytes"], "played_at": info["played_at"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=24)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--json", default=str(results_path("figures")))
    args = ap.parse_args(argv)
    folder = Path(tempfile.mkdtemp(prefix="jaxvis-bench-figures-"))
    robot, small, sc, cfg = jv.scenarios.paper(reduced_fov=True, dtype=np.float32)
    paper_plan = jax.jit(jv.plan)(robot, small, sc, cfg)
    t = time.perf_counter()
    trajectory(robot, small, sc, paper_plan, cfg, frames=figures.animation.MAX_FRAMES, speed=1.0)
    compile_s = time.perf_counter() - t
    rows = [one(robot, small, sc, paper_plan, cfg, folder, "paper")]
    rows[0]["name"] = "the paper's waypoint plan"
    cam = jv.cameras.xc_hr70()
    scs = jv.scenarios.random(robot, cam, args.n, seed=args.seed)
    plans = jv.plan_batch(robot, cam, scs, jv.PlanConfig())
    picked = [i for i in range(args.n) if int(plans.status[i]) in (jv.Status.DIRECT, jv.Status.WAYPOINTS)]
    for i in picked:
        p = jax.tree_util.tree_map(lambda x, i=i: np.asarray(x)[i], plans)
        s = jax.tree_util.tree_map(lambda x, i=i: np.asarray(x)[i], scs)
        rows.append(one(robot, cam, s, p, jv.PlanConfig(), folder, f"task_{i}"))
    slow = paper_plan.duration_s * float(cfg.fps) / (figures.animation.MAX_FRAMES - 1)
    budget = one(robot, small, sc, paper_plan, cfg, folder, "paper_300", speed=float(slow), hold_s=0.0)
    budget["name"] = "the paper's waypoint plan, 300 frames"
    random_rows = rows[1:]
    summary = {
        "trajectory_compile_s": compile_s,
        "random_plans": len(random_rows),
        "gif_bytes": {"median": float(np.median([r["gif_bytes"] for r in random_rows])),
                      "max": float(np.max([r["gif_bytes"] for r in random_rows]))},
        "frames": {"median": float(np.median([r["frames"] for r in random_rows])),
                   "max": int(np.max([r["frames"] for r in random_rows]))},
        "animation_s": {"median": float(np.median([r["animation_s"] for r in random_rows])),
                        "max": float(np.max([r["animation_s"] for r in random_rows]))},
        "still_s_median": float(np.median([r["still_s"] for r in rows])),
        "evaluate_s_median": float(np.median([r["evaluate_s"] for r in rows])),
        "frames_300": budget,
    }
    print("| plan | status | motion (s) | frames | evaluate (s) | still (s) | GIF (s) | GIF (MB) |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows + [budget]:
        print(f"| {r['name']} | {r['status']} | {r['motion_s']:.2f} | {r['frames']} | {r['evaluate_s']:.2f} | "
              f"{r['still_s']:.2f} | {r['animation_s']:.2f} | {r['gif_bytes'] / 1e6:.2f} |")
    print(f"\n{len(random_rows)} random plans: GIF median {summary['gif_bytes']['median'] / 1e6:.2f} MB, largest "
          f"{summary['gif_bytes']['max'] / 1e6:.2f} MB; frames median {summary['frames']['median']:.0f}, most "
          f"{summary['frames']['max']}; rendering median {summary['animation_s']['median']:.2f} s. 300 frames: "
          f"{budget['animation_s']:.1f} s, {budget['gif_bytes'] / 1e6:.2f} MB. Trajectory program compiled in "
          f"{compile_s:.1f} s.")
    write_json(args.json, {"n": args.n, "seed": args.seed, "environment": environment(), "summary": summary,
                           "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
