"""``jaxvis study`` and ``jaxvis sweep``: randomized studies on disk, and sweeps of a setting."""

from __future__ import annotations

from jaxvis.cli.options import add_device_options, add_refine_options, refine_config, start_jax
from jaxvis.studies.config import SWEEPABLE


def add(sub) -> None:
    st = sub.add_parser("study", help="a randomized study: Parquet results per chunk, resumable, summary table")
    _add_study_options(st, "jaxvis-study")
    sw = sub.add_parser("sweep", help="plan the same scenarios once per value of a setting (border_px, fov_scale, ...)")
    sw.add_argument("--param", required=True, help="what to sweep: one of " + ", ".join(SWEEPABLE))
    sw.add_argument("--values", required=True, help="'a,b,c' or 'start:stop:count' (ends included)")
    _add_study_options(sw, "jaxvis-sweep")


def _add_study_options(p, out_default: str) -> None:
    p.add_argument("--n", type=int, default=10_000, help="scenarios (default 10,000)")
    p.add_argument("--seed", type=int, default=0, help="random stream (default 0)")
    p.add_argument("--out", default=out_default, help=f"study directory (default ./{out_default})")
    p.add_argument("--chunk", type=int, default=None, help="scenarios per result file (default 10,000)")
    p.add_argument("--config", default=None, help="TOML file: [robot] [camera] [scenarios] [plan] [scene] [plan.servo] (jaxvis.studies.config)")
    p.add_argument("--resume", action="store_true", help="continue the study in --out (same configuration)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_device_options(p)
    p.add_argument("--coordinator", default=None, help="multi-process: coordinator HOST:PORT (jax.distributed)")
    p.add_argument("--num-processes", type=int, default=1, help="multi-process: number of processes")
    p.add_argument("--process-id", type=int, default=None, help="multi-process: this process's index")
    add_refine_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from jaxvis.studies import config as studyconfig
    from jaxvis.studies import report
    from jaxvis.studies import runner as study
    from jaxvis.studies.results import RESULTS, summary_markdown

    # Bad input first (exit 2, no traceback), before JAX starts.
    config = studyconfig.load(args.config) if args.config else studyconfig.resolve(None)
    sweep = None
    if args.command == "sweep":
        sweep = study.Sweep(args.param, study.parse_values(args.values))
    refine = refine_config(args)
    start_jax(args)
    s = study.run(args.out, args.n, args.seed, chunk=args.chunk, config=config, resume=args.resume,
                  progress=not args.no_progress, sweep=sweep, refine=refine, certify=args.certify)
    if s is not None:
        print(summary_markdown(s))
        if sweep is not None:
            r = report.write(args.out)
            print(f"\nreport: {r['markdown']}, figure: {r['figure']}")
    print(f"\nresults: {args.out}/{RESULTS}/ (pandas.read_parquet reads the directory)")
    return 0
