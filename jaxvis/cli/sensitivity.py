"""``jaxvis sensitivity``: how likely a plan loses the target under model error, and which
error matters most (Monte Carlo and ``jax.grad``)."""

from __future__ import annotations

from jaxvis.analysis.sensitivity import Sigmas
from jaxvis.cli.options import add_scenario_options, scenario
from jaxvis.planning.status import failing_waypoints


def add(sub) -> None:
    se = sub.add_parser("sensitivity", help="probability that a plan loses the target under model error, and "
                        "which error matters most (Monte Carlo and jax.grad)")
    add_scenario_options(se)
    se.add_argument("--samples", type=int, default=10_000, help="Monte Carlo draws (default 10,000)")
    se.add_argument("--seed", type=int, default=0)
    se.add_argument("--border-px", type=float, default=0.0, help="margin counted from here (default 0: the image edge)")
    for f, d in Sigmas.__dataclass_fields__.items():
        se.add_argument("--" + f.replace("_", "-"), dest=f, type=float, default=d.default,
                        help=f"standard deviation (default {d.default:g})")
    se.set_defaults(func=run)


def run(args) -> int:
    import jax

    import jaxvis as jv
    from jaxvis.batch import sensitivity

    sig = Sigmas(**{f: getattr(args, f) for f in Sigmas.__dataclass_fields__})
    robot, cam, sc, cfg, what = scenario(args)
    plan = jax.jit(jv.plan)(robot, cam, sc, cfg)
    status = jv.Status(int(plan.status))
    if status not in (jv.Status.DIRECT, jv.Status.WAYPOINTS) and not failing_waypoints(status, int(plan.paper_status)):
        raise ValueError(f"{what}: the planner found no path ({status.name}); nothing to analyze")
    print(f"{what}: {status.name} plan, {int(plan.n_waypoints)} waypoint(s), planned margin "
          f"{float(plan.min_margin):.1f} px (border {float(cfg.border_px):g} px)")
    r = sensitivity.analyze(robot, cam, sc, plan, cfg, sig, n=args.samples, seed=args.seed, border_px=args.border_px)
    print(sensitivity.report_markdown(r))
    return 0
