"""The scene planner's first call: how long ``plan_batch`` takes to trace and compile each of
its programs with a workcell, and how long a second call (compiled) takes.

    python benchmarks/bench_scene_compile.py [--n 64] [--obstacles 4] [--json FILE]

The tasks are a study's (``jaxvis.studies``, seed 3, tasks ``0 .. n-1``) with a ``[scene]`` of
``--obstacles`` random boxes around the target and the table (``studies.clutter``), planned with
the configuration a scene study of the tests uses (float32, 64 dense samples, no frame check,
300 servo steps, self-collision off). JAX's compile log gives each program's tracing and XLA
compile time; no compilation cache is used, so every number is a cold compile. The scene's
per-sample kernel is the programs' largest part, and each place a program checks a path is a
copy of it to compile: this is the figure that fewer copies lower.
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxvis as jv
from jaxvis.batch.plan import plan_batch
from jaxvis.bench.report import results_path, write_json
from jaxvis.bench.timing import environment
from jaxvis.studies import clutter
from jaxvis.studies import config as studyconfig

_FINISHED = re.compile(r"Finished (XLA compilation of|tracing) jit\((.+?)\) in ([\d.]+) sec|"
                       r"Finished tracing (.+?) for jit in ([\d.]+) sec")


class _CompileLog(logging.Handler):
    """Seconds of tracing and of XLA compilation per program name, summed."""

    def __init__(self):
        super().__init__(logging.DEBUG)
        self.seconds: dict = {}

    def emit(self, record):
        m = _FINISHED.search(record.getMessage())
        if not m:
            return
        if m.group(1):
            key, s = (m.group(2), "compile"), float(m.group(3))
        else:
            key, s = (m.group(4), "trace"), float(m.group(5))
        self.seconds[key] = self.seconds.get(key, 0.0) + s


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--obstacles", type=int, default=4)
    ap.add_argument("--json", default=None, help="default benchmarks/results/scene_compile.json")
    args = ap.parse_args(argv)
    args.json = args.json or results_path("scene_compile", 1)
    jax.config.update("jax_log_compiles", True)
    log = _CompileLog()
    lg = logging.getLogger("jax._src.dispatch")
    lg.setLevel(logging.DEBUG)
    lg.addHandler(log)
    lg.propagate = False  # the log's lines are counted, not printed
    logging.getLogger("jax._src.interpreters.pxla").setLevel(logging.ERROR)  # its "Compiling ..." lines
    config = {"dtype": "float32", "plan": {"samples": 64, "max_frames": 0, "servo": {"steps": 300}},
              "scene": {"obstacles": args.obstacles, "self_collision": False}}
    m = studyconfig.build(studyconfig.resolve(config))
    ids = list(range(args.n))
    parts = [jv.scenarios.random(m.robot, m.camera, 1, 3, i, **m.scenario_options) for i in ids]
    scs = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *parts)
    scs = clutter.with_clutter(m.robot, scs, ids, 3, m.scene)
    log.seconds.clear()  # the programs above (sampling the tasks) are not the planner's
    t0 = time.perf_counter()
    p = plan_batch(m.robot, m.camera, scs, m.plan, chunk=64)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    plan_batch(m.robot, m.camera, scs, m.plan, chunk=64)
    second = time.perf_counter() - t0
    programs = {}
    for (name, kind), s in sorted(log.seconds.items()):
        if s >= 0.5:
            programs.setdefault(name, {})[kind] = round(s, 2)
    for name, row in programs.items():
        print(f"{name:14s} trace {row.get('trace', 0):6.1f} s   compile {row.get('compile', 0):6.1f} s")
    status = np.asarray(p.status)
    print(f"first call {first:.1f} s, second {second:.1f} s ({args.n} tasks, {args.obstacles} boxes; statuses "
          + ", ".join(f"{jv.Status(int(k)).name} {int(c)}" for k, c in zip(*np.unique(status, return_counts=True)))
          + ")")
    write_json(args.json, {"environment": environment(), "n": args.n, "obstacles": args.obstacles,
                           "first_call_s": first, "second_call_s": second, "programs": programs})
    return 0


if __name__ == "__main__":
    sys.exit(main())
