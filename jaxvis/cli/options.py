"""Options several commands share: the scenario to take, how to refine, the devices."""

from __future__ import annotations

from jaxvis.analysis.refine import DROP_MODES, RefineConfig
from jaxvis.batch.devices import MAX_DEFAULT_DEVICES


def start_jax(args) -> None:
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


def scenario(args):
    """``(robot, cam, scenario, cfg, description)``: the paper's scenario (``--reduced-fov``) or
    row ``--id`` of the study in ``--study``."""
    import jax

    import jaxvis as jv
    from jaxvis.studies.results import read_manifest
    from jaxvis.studies.runner import study_tasks

    if args.study:
        m = read_manifest(args.study)
        if args.id is None or not 0 <= args.id < m["n"]:
            raise ValueError(f"--id: give a scenario id in [0, {m['n']}) of the study in {args.study}")
        robot, cam, cfg, scs = study_tasks(args.study, [args.id])
        sc = jax.tree_util.tree_map(lambda x: x[0], scs)
        return robot, cam, sc, cfg, f"scenario {args.id} of the study in {args.study}"
    robot, cam, sc, cfg = jv.scenarios.paper(reduced_fov=args.reduced_fov)
    return robot, cam, sc, cfg, "the paper's scenario" + (" with the reduced field of view" if args.reduced_fov else "")


def refine_config(args):
    """The ``RefineConfig`` of ``--refine`` and its options (None without ``--refine``)."""
    rcfg = RefineConfig(steps=args.refine_steps, drop=args.drop.replace("-", "_"), rescue=args.rescue)
    if not args.refine:
        if rcfg != RefineConfig():
            raise ValueError("--refine-steps, --drop and --rescue set how to refine: add --refine")
        return None
    return rcfg


def add_scenario_options(p) -> None:
    p.add_argument("--reduced-fov", action="store_true", help="the paper's scenario with the narrower lens (a waypoint plan)")
    p.add_argument("--study", default=None, help="take the scenario from this study directory (with --id)")
    p.add_argument("--id", type=int, default=None, help="scenario id in --study")


def add_refine_options(p) -> None:
    p.add_argument("--refine", action="store_true", help="move the waypoints to widen the least margin (optax), "
                   "then drop unneeded ones (jaxvis.analysis.refine)")
    p.add_argument("--refine-steps", type=int, default=RefineConfig.steps, help=f"optimizer steps (default {RefineConfig.steps})")
    p.add_argument("--drop", default="keep-margin", choices=[m.replace("_", "-") for m in DROP_MODES],
                   help="drop a waypoint when its replacement keeps the original margin (default), "
                        "is merely visible, or never")
    p.add_argument("--rescue", action="store_true", help="also try to repair WAYPOINTS_EXHAUSTED plans")
    p.add_argument("--certify", action="store_true", help="certify every segment visible between samples (jaxvis.analysis.certify)")




def add_device_options(p) -> None:
    p.add_argument("--cpu-devices", type=int, default=None,
                   help=f"XLA CPU devices (default: one per core, at most {MAX_DEFAULT_DEVICES})")
