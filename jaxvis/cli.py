"""The ``jaxvis`` command line."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .devices import MAX_DEFAULT_DEVICES


def _example(args) -> int:
    """A worked example: IK branches of a goal camera pose and the direct move of eq. (7)."""
    import jax

    import jaxvis as jv
    from jaxvis.problem import validate

    robot = jv.robots.crs_a465()
    cam = jv.cameras.xc_hr70(focal_mm=args.focal_mm)
    # A 20 cm cube on the table 0.45 m in front of the base; the camera sits 5 cm off the J6
    # axis. It starts 0.4 m overhead and must end 0.36 m away, to the side, rolled by -29 deg.
    p_obj = np.array([0.45, 0.0, 0.0])
    T_base_obj = np.eye(4)
    T_base_obj[:3, 3] = p_obj
    T_ee_cam = np.eye(4)
    T_ee_cam[0, 3] = 0.05
    T_base_cam0 = np.asarray(jv.se3.look_at(p_obj + [0.0, 0.0, 0.4], p_obj, up=(1, 0, 0)))
    T_base_cam1 = np.asarray(jv.se3.look_at(p_obj + [0.0, 0.15, 0.33], p_obj, up=(1, 0, 0), roll=-0.5))
    start = jv.ik(robot, T_base_cam0 @ np.linalg.inv(T_ee_cam))
    # Start on the valid branch farthest from every joint limit.
    lo, hi = np.asarray(robot.qlim).T
    room = np.min(np.minimum(np.asarray(start.q) - lo, hi - np.asarray(start.q)), axis=1)
    q_initial = np.asarray(start.q)[int(np.argmax(np.where(np.asarray(start.valid), room, -np.inf)))]
    sc = jv.Scenario(
        q_initial=q_initial,
        T_cam_obj_initial=np.linalg.inv(T_base_cam0) @ T_base_obj,
        T_cam_obj_goal=np.linalg.inv(T_base_cam1) @ T_base_obj,
        T_ee_cam=T_ee_cam,
        points_obj=jv.target.paper_cube(),
    )
    cfg = jv.PlanConfig(border_px=args.border_px, schemes=("linear", "quintic", "lspb", "sequential", "cartesian"))
    validate(robot, cam, sc, cfg)
    res = jax.jit(jv.evaluate_direct)(robot, cam, sc, cfg)
    labels = jv.branch_labels(robot)
    h, v = (float(x) for x in cam.fov_deg())
    print(f"{robot.name}, {cam.name} with a {args.focal_mm:g} mm lens ({h:.0f} x {v:.0f} deg), "
          f"border {args.border_px:g} px, target: 20 cm cube")
    print("\nminimum image margin (px) along each direct move; '-': branch out of limits or unreachable,")
    print("'x': the controller cannot execute it (a Cartesian line that would need a branch change)")
    print(f"{'branch':<18}{'travel rad':>11}" + "".join(f"{s:>12}" for s in cfg.schemes))
    margins = np.asarray(res.paths.min_margin)
    feasible = np.asarray(res.paths.path_ok) & np.asarray(res.paths.limits_ok)
    for b in range(8):
        row = f"{labels[b]:<18}{float(res.joint_travel[b]):>11.2f}"
        for k in range(len(cfg.schemes)):
            if not bool(res.branch_valid[b]):
                row += f"{'-':>12}"
            else:
                row += f"{margins[k, b]:>12.1f}" if feasible[k, b] else f"{'x':>12}"
        print(row)
    k, b = int(res.scheme), int(res.branch)
    if b < 0:
        print("\nno direct move keeps the cube in view: waypoints are needed")
    else:
        d = float(res.paths.duration_s[k, b])
        print(f"\nchosen (eq. 7): branch {labels[b]}, {cfg.schemes[k]} interpolation, "
              f"travel {float(res.joint_travel[b]):.2f} rad, {d:.2f} s")
        for kk, scheme in enumerate(cfg.schemes):
            bb = int(res.best_branch[kk])
            print(f"  best with {scheme:<10}: " + (labels[bb] if bb >= 0 else "none"))
    return 0



def _start_jax(args) -> None:
    """Devices first (before any JAX computation), then the optional multi-process runtime."""
    import jax

    import jaxvis as jv

    if args.cpu_devices is not None and args.cpu_devices < 1:
        raise ValueError(f"--cpu-devices: at least 1, got {args.cpu_devices}")
    jv.devices.split_cpu(jv.devices.default_count() if args.cpu_devices is None else args.cpu_devices)
    if args.num_processes > 1 or args.coordinator:
        if not args.coordinator or args.process_id is None:
            raise ValueError("multi-process: give --coordinator HOST:PORT, --num-processes N and --process-id I")
        jax.distributed.initialize(coordinator_address=args.coordinator, num_processes=args.num_processes,
                                   process_id=args.process_id, local_device_ids=None)


def _study(args) -> int:
    from jaxvis import report, study, studyconfig

    # Bad input first (exit 2, no traceback), before JAX starts.
    config = studyconfig.load(args.config) if args.config else studyconfig.resolve(None)
    sweep = None
    if args.command == "sweep":
        sweep = study.Sweep(args.param, study.parse_values(args.values))
    refine = _refine_config(args)
    _start_jax(args)
    s = study.run(args.out, args.n, args.seed, chunk=args.chunk, config=config, resume=args.resume,
                  progress=not args.no_progress, sweep=sweep, refine=refine, certify=args.certify)
    if s is not None:
        print(study.summary_markdown(s))
        if sweep is not None:
            r = report.write(args.out)
            print(f"\nreport: {r['markdown']}, figure: {r['figure']}")
    print(f"\nresults: {args.out}/{study.RESULTS}/ (pandas.read_parquet reads the directory)")
    return 0


def _report(args) -> int:
    from jaxvis import report

    r = report.write(args.dir)
    print(r["markdown"].read_text())
    print(f"wrote {r['markdown']} and {r['figure']}")
    return 0


def _scenario(args):
    """``(robot, cam, scenario, cfg, description)``: the paper's scenario (``--reduced-fov``) or
    row ``--id`` of the study in ``--study``."""
    import jax

    import jaxvis as jv
    from jaxvis import studyconfig
    from jaxvis.study import read_manifest

    if args.study:
        m = read_manifest(args.study)
        if args.id is None or not 0 <= args.id < m["n"]:
            raise ValueError(f"--id: give a scenario id in [0, {m['n']}) of the study in {args.study}")
        models = studyconfig.build(m["config"])
        robot, cam, cfg = models.robot, models.camera, models.plan
        sc = jv.scenarios.random(robot, cam, 1, m["seed"], args.id, **models.scenario_options)
        sc = jax.tree_util.tree_map(lambda x: x[0], sc)
        return robot, cam, sc, cfg, f"scenario {args.id} of the study in {args.study}"
    robot, cam, sc, cfg = jv.scenarios.paper(reduced_fov=args.reduced_fov)
    return robot, cam, sc, cfg, "the paper's scenario" + (" with the reduced field of view" if args.reduced_fov else "")


def _sensitivity(args) -> int:
    import jax

    import jaxvis as jv
    from jaxvis import sensitivity

    sig = sensitivity.Sigmas(**{f: getattr(args, f) for f in sensitivity.Sigmas.__dataclass_fields__})
    robot, cam, sc, cfg, what = _scenario(args)
    plan = jax.jit(jv.plan)(robot, cam, sc, cfg)
    status = jv.Status(int(plan.status))
    if status not in (jv.Status.DIRECT, jv.Status.WAYPOINTS, jv.Status.WAYPOINTS_EXHAUSTED):
        raise ValueError(f"{what}: the planner found no path ({status.name}); nothing to analyze")
    print(f"{what}: {status.name} plan, {int(plan.n_waypoints)} waypoint(s), planned margin "
          f"{float(plan.min_margin):.1f} px (border {float(cfg.border_px):g} px)")
    r = sensitivity.analyze(robot, cam, sc, plan, cfg, sig, n=args.samples, seed=args.seed, border_px=args.border_px)
    print(sensitivity.report_markdown(r))
    return 0


def _refine_config(args):
    """The ``RefineConfig`` of ``--refine`` and its options (None without ``--refine``)."""
    from jaxvis.refine import RefineConfig

    rcfg = RefineConfig(steps=args.refine_steps, drop=args.drop.replace("-", "_"), rescue=args.rescue)
    if not args.refine:
        if rcfg != RefineConfig():
            raise ValueError("--refine-steps, --drop and --rescue set how to refine: add --refine")
        return None
    return rcfg


def _plan(args) -> int:
    from jaxvis import plan_cmd

    refine = _refine_config(args)
    robot, cam, sc, cfg, what = _scenario(args)
    plan_cmd.run(robot, cam, sc, cfg, what, refine=refine, certify=args.certify, json_path=args.json,
                 figure=args.figure)
    return 0


def _add_scenario_options(p) -> None:
    p.add_argument("--reduced-fov", action="store_true", help="the paper's scenario with the narrower lens (a waypoint plan)")
    p.add_argument("--study", default=None, help="take the scenario from this study directory (with --id)")
    p.add_argument("--id", type=int, default=None, help="scenario id in --study")


def _add_refine_options(p) -> None:
    from jaxvis.refine import DROP_MODES, RefineConfig

    p.add_argument("--refine", action="store_true", help="move the waypoints to widen the least margin (optax), "
                   "then drop unneeded ones (jaxvis.refine)")
    p.add_argument("--refine-steps", type=int, default=RefineConfig.steps, help=f"optimizer steps (default {RefineConfig.steps})")
    p.add_argument("--drop", default="keep-margin", choices=[m.replace("_", "-") for m in DROP_MODES],
                   help="drop a waypoint when its replacement keeps the original margin (default), "
                        "is merely visible, or never")
    p.add_argument("--rescue", action="store_true", help="also try to repair WAYPOINTS_EXHAUSTED plans")
    p.add_argument("--certify", action="store_true", help="certify every segment visible between samples (jaxvis.certify)")


def _add_study_options(p, out_default: str) -> None:
    p.add_argument("--n", type=int, default=10_000, help="scenarios (default 10,000)")
    p.add_argument("--seed", type=int, default=0, help="random stream (default 0)")
    p.add_argument("--out", default=out_default, help=f"study directory (default ./{out_default})")
    p.add_argument("--chunk", type=int, default=None, help="scenarios per result file (default 10,000)")
    p.add_argument("--config", default=None, help="TOML file: [robot] [camera] [scenarios] [plan] (jaxvis.studyconfig)")
    p.add_argument("--resume", action="store_true", help="continue the study in --out (same configuration)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--cpu-devices", type=int, default=None, help=f"XLA CPU devices (default: one per core, at most {MAX_DEFAULT_DEVICES})")
    p.add_argument("--coordinator", default=None, help="multi-process: coordinator HOST:PORT (jax.distributed)")
    p.add_argument("--num-processes", type=int, default=1, help="multi-process: number of processes")
    p.add_argument("--process-id", type=int, default=None, help="multi-process: this process's index")
    _add_refine_options(p)
    p.set_defaults(func=_study)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="jaxvis", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    ex = sub.add_parser("example", help="worked example of FK, IK branches and target visibility")
    ex.add_argument("--focal-mm", type=float, default=3.0, help="lens focal length in mm (default 3)")
    ex.add_argument("--border-px", type=float, default=10.0, help="forbidden image border in px")
    ex.set_defaults(func=_example)
    demo = sub.add_parser("demo", help="the paper's experiment end to end: table, figures (PNG) and JSON")
    demo.add_argument("--out", default="jaxvis-demo", help="output directory (default ./jaxvis-demo)")
    demo.add_argument("--json", default=None, help="JSON report file (default OUT/demo.json)")
    demo.set_defaults(func=lambda a: __import__("jaxvis.demo", fromlist=["run"]).run(a.out, a.json))
    st = sub.add_parser("study", help="a randomized study: Parquet results per chunk, resumable, summary table")
    _add_study_options(st, "jaxvis-study")
    sw = sub.add_parser("sweep", help="plan the same scenarios once per value of a setting (border_px, fov_scale, ...)")
    sw.add_argument("--param", required=True, help="what to sweep: one of " + ", ".join(_sweepable()))
    sw.add_argument("--values", required=True, help="'a,b,c' or 'start:stop:count' (ends included)")
    _add_study_options(sw, "jaxvis-sweep")
    pl = sub.add_parser("plan", help="plan one scenario (the paper's, or one of a study), optionally refined "
                        "and certified: tables, JSON, figure")
    _add_scenario_options(pl)
    _add_refine_options(pl)
    pl.add_argument("--json", default=None, help="write the plan (and refinement, certificates) as JSON here")
    pl.add_argument("--figure", default=None, help="write the image trajectories (PNG) here")
    pl.set_defaults(func=_plan)
    se = sub.add_parser("sensitivity", help="probability that a plan loses the target under model error, and "
                        "which error matters most (Monte Carlo and jax.grad)")
    _add_scenario_options(se)
    se.add_argument("--samples", type=int, default=10_000, help="Monte Carlo draws (default 10,000)")
    se.add_argument("--seed", type=int, default=0)
    se.add_argument("--border-px", type=float, default=0.0, help="margin counted from here (default 0: the image edge)")
    from jaxvis.sensitivity import Sigmas

    for f, d in Sigmas.__dataclass_fields__.items():
        se.add_argument("--" + f.replace("_", "-"), dest=f, type=float, default=d.default,
                        help=f"standard deviation (default {d.default:g})")
    se.set_defaults(func=_sensitivity)
    rp = sub.add_parser("report", help="summary (markdown) and figure (PNG) of a study or sweep directory")
    rp.add_argument("dir", help="study or sweep directory")
    rp.set_defaults(func=_report)
    be = sub.add_parser("bench", help="benchmarks: every workload in float32 and float64, scaling, flop counts "
                        "and the toolboxes side by side (tables, JSON, PNG)")
    from jaxvis import bench

    bench.add_arguments(be)
    be.set_defaults(func=bench.main_args)
    args = parser.parse_args(argv)
    from jaxvis.study import StudyError

    try:
        return args.func(args)
    except (StudyError, ValueError) as e:  # ConfigError is a ValueError: bad input, no traceback
        print(f"jaxvis {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jaxvis {args.command}: interrupted; complete result files are kept (rerun with --resume)",
              file=sys.stderr)
        return 130


def _sweepable():
    from jaxvis.studyconfig import SWEEPABLE

    return SWEEPABLE


if __name__ == "__main__":
    sys.exit(main())
