"""``jaxvis plan``: one scenario planned, optionally refined and certified, printed as tables,
with an optional JSON record, a still figure of the final plan (the arm, its camera and the
target in 3D beside the image), an animation of its executed motion, and the image
trajectories alone (the plan as planned and, with ``refine``, as refined)."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis.analysis.certify import certify_plan
from jaxvis.analysis.refine import RefineConfig, refine_plan
from jaxvis.analysis.workcell import nearest_contacts, sample_contacts
from jaxvis.batch.certify import certify_batch
from jaxvis.batch.compile_cache import Program
from jaxvis.batch.plan import plan_batch
from jaxvis.batch.pool import built_once
from jaxvis.batch.refine import refine_batch
from jaxvis.cli.options import add_refine_options, add_scenario_options, refine_config, scenario
from jaxvis.figures import animation, image
from jaxvis.figures.animation import write_animation
from jaxvis.figures.plan import write_plan_figure
from jaxvis.planning.direct import dense_samples, evaluate_path
from jaxvis.planning.planner import COMPLETION_STAGES, Plan, completion_stages, plan
from jaxvis.planning.status import RESCUABLE, Method, Status, failing_waypoints
from jaxvis.scene import margins as cell
from jaxvis.studies.runner import COMPUTE_BLOCK


def add(sub) -> None:
    pl = sub.add_parser("plan", help="plan one scenario (the paper's, or one of a study), optionally refined "
                        "and certified: tables, JSON, figure")
    add_scenario_options(pl)
    add_refine_options(pl)
    pl.add_argument("--json", default=None, help="write the plan (and refinement, certificates) as JSON here")
    pl.add_argument("--figure", default=None, help="write a still figure of the final plan here (PNG, PDF or SVG): "
                    "the arm, the camera's frustum and the target in 3D beside the camera's image")
    pl.add_argument("--animate", default=None, help="write an animation of the final plan's executed motion here "
                    "(.gif; .mp4 where ffmpeg is installed)")
    pl.add_argument("--speed", type=float, default=1.0, help="playback speed of --animate against real time "
                    "(default 1: one animation frame per camera frame; 0.25: four times slower)")
    pl.add_argument("--max-frames", type=int, default=animation.MAX_FRAMES,
                    help=f"frame budget of --animate: a longer motion is sampled more coarsely (default {animation.MAX_FRAMES})")
    pl.add_argument("--image-figure", default=None, help="write the image trajectories alone (PNG) here: the plan "
                    "as planned and, with --refine, as refined")
    pl.set_defaults(func=main)


def check_outputs(args) -> None:
    """Host edge, before any planning: the output files can be written as asked."""
    for flag, path in (("--figure", args.figure), ("--image-figure", args.image_figure)):
        if path:
            image.check_figure_path(path, flag)
    if args.animate:
        animation.check_path(args.animate, "--animate")
    elif args.speed != 1.0 or args.max_frames != animation.MAX_FRAMES:
        raise ValueError("--speed and --max-frames set how to animate: add --animate FILE.gif")
    if not (np.isfinite(args.speed) and args.speed > 0):
        raise ValueError(f"--speed: need a playback factor > 0, got {args.speed}")
    if args.max_frames < 2:
        raise ValueError(f"--max-frames: need at least 2, got {args.max_frames}")


def main(args) -> int:
    refine = refine_config(args)
    check_outputs(args)
    robot, cam, sc, cfg, what = scenario(args)
    # A study's task runs through the study's own programs and block, so the plan printed is
    # its row in the study, bitwise.
    chunk = COMPUTE_BLOCK if args.study else None
    run(robot, cam, sc, cfg, what, refine=refine, certify=args.certify, json_path=args.json, figure=args.figure,
        chunk=chunk, animate=args.animate, speed=args.speed, max_frames=args.max_frames,
        image_figure=args.image_figure)
    return 0


def _plan_dict(p: Plan, cfg) -> dict:
    n = int(p.n_waypoints)
    status = Status(int(p.status))
    has_path = status in (Status.DIRECT, Status.WAYPOINTS) or bool(failing_waypoints(status, int(p.paper_status)))
    scheme = cfg.schemes[int(p.scheme)] if status == Status.DIRECT else cfg.waypoint_scheme
    method = Method(int(p.method))
    return {
        "status": status.name, "method": None if method == Method.NONE else method.name.lower(),
        "paper_status": Status(int(p.paper_status)).name, "stages": _stages(p, cfg),
        "roadmap_nodes": int(p.roadmap_nodes), "roadmap_edges": int(p.roadmap_edges),
        "waypoints_before_shortcut": int(p.waypoints_before_shortcut),
        "waypoints": n, "configurations_sent": n + 2 if has_path else 0,
        "scheme": scheme if has_path else None,
        "q": np.asarray(p.waypoints, float)[: n + 2].tolist() if has_path else [],
        "segment_margins_px": np.asarray(p.segment_margin, float)[: n + 1].tolist() if has_path else [],
        "min_margin_px": float(p.min_margin), "joint_travel_rad": float(p.joint_travel),
        "duration_s": float(p.duration_s),
    }


def _workcell(robot, cam, sc, p: Plan, cfg) -> dict:
    """With a scene: the plan's path's least occlusion and clearance margins (the planner's dense
    check, per segment) and the constraint that binds (the least of the image margin, px, and
    the scene margins at 1 px per mm). ``{}`` without a scene or a path."""
    status = Status(int(p.status))
    if sc.scene is None or not (status in (Status.DIRECT, Status.WAYPOINTS)
                                or failing_waypoints(status, int(p.paper_status))):
        return {}
    scheme = cfg.schemes[int(p.scheme)] if status == Status.DIRECT else cfg.waypoint_scheme
    fn = _jit(f"path.{scheme}", lambda r, c, s, a, b, k: evaluate_path(r, c, cell.scenario_view(r, s), scheme, a, b, k))
    wp = np.asarray(p.waypoints)[: int(p.n_waypoints) + 2]
    reps = [fn(robot, cam, sc, jnp.asarray(a), jnp.asarray(b), cfg) for a, b in zip(wp[:-1], wp[1:])]
    image_px = min(float(r.min_margin) for r in reps)
    occ = min(float(r.min_occlusion_m) for r in reps)
    clr = min(float(r.min_clearance_m) for r in reps)
    # Which elements come nearest: the same dense samples, per element (a second program).
    def sampled(r, s, a, b, k):
        qs, ok = dense_samples(r, scheme, a, b, k)
        return qs, sample_contacts(r, cell.scenario_view(r, s), qs, ok)

    per = [_jit(f"contacts.{scheme}", sampled)(robot, sc, jnp.asarray(a), jnp.asarray(b), cfg)
           for a, b in zip(wp[:-1], wp[1:])]
    qs = np.stack([q for q, _ in per])
    contacts = nearest_contacts(robot, cell.scenario_view(robot, sc), *(np.stack(x) for x in zip(*(m for _, m in per))),
                                qs=qs)
    self_binds = contacts["clearance"] is not None and contacts["clearance"]["kind"] == "self-collision"
    terms = {"image border": image_px, "occlusion": cell.PX_PER_M * occ,
             "self-collision" if self_binds else "collision": cell.PX_PER_M * clr}
    return {"min_occlusion_m": occ, "min_clearance_m": clr, "binds": min(terms, key=terms.get),
            "nearest": contacts,
            "segment_occlusion_m": [float(r.min_occlusion_m) for r in reps],
            "segment_clearance_m": [float(r.min_clearance_m) for r in reps]}


def _stages(p: Plan, cfg) -> list:
    """The stages tried, in order, each with what it gave: ``[(stage, outcome)]``."""
    paper = Status(int(p.paper_status))
    method = Method(int(p.method))
    out = [("direct", "plan" if paper == Status.DIRECT else ("not run" if paper in (
        Status.INVALID, Status.NOT_VISIBLE_AT_ENDS, Status.OCCLUDED_AT_ENDS, Status.COLLISION_AT_ENDS, Status.NO_IK)
        else "no visible move"))]
    if paper in (Status.WAYPOINTS, *RESCUABLE):
        out.append(("waypoints", "plan" if paper == Status.WAYPOINTS else paper.name))
    if paper in RESCUABLE:
        on = set(completion_stages(cfg))
        for m in COMPLETION_STAGES:
            if m not in on:
                out.append((m.name.lower(), "off"))
            elif method == m:
                out.append((m.name.lower(), "plan"))
                break
            else:
                out.append((m.name.lower(), "no plan"))
    return out


def _print_plan(title: str, d: dict) -> None:
    print(f"\n{title}: {d['status']}, {d['waypoints']} waypoint(s), {d['scheme']} segments, "
          f"least margin {d['min_margin_px']:.1f} px, travel {d['joint_travel_rad']:.3f} rad, {d['duration_s']:.2f} s")
    print("  stages: " + "; ".join(f"{s} {o}" for s, o in d["stages"]))
    if "binds" in d:
        where = {k: "" if v is None else f" ({v['what']}, segment {v['segment']})" for k, v in d["nearest"].items()}
        print(f"  workcell: least occlusion margin {1e3 * d['min_occlusion_m']:.1f} mm{where['occlusion']}, least "
              f"clearance {1e3 * d['min_clearance_m']:.1f} mm{where['clearance']}; binding: {d['binds']}")
    if d["stages"][-1][0] == "roadmap":
        print(f"  roadmap: {d['roadmap_nodes']} nodes, {d['roadmap_edges']} passing edges, path of "
              f"{d['waypoints_before_shortcut']} waypoint(s) before shortcutting")
    if not d["q"]:
        return
    print(f"  {'node':<6}" + "".join(f"{'q' + str(j + 1) + ' deg':>10}" for j in range(len(d["q"][0])))
          + f"{'next segment margin px':>25}")
    for k, q in enumerate(d["q"]):
        seg = f"{d['segment_margins_px'][k]:>25.1f}" if k < len(d["segment_margins_px"]) else ""
        print(f"  {k:<6}" + "".join(f"{np.degrees(x):>10.1f}" for x in q) + seg)


def _jit(name, fn):
    return built_once(("cli plan", name), lambda: Program(f"cli.plan.{name}", fn))


class _Single:
    """Plan, refine and certify one scenario: single-scenario programs."""

    @staticmethod
    def plan(robot, cam, sc, cfg):
        return _jit("plan", plan)(robot, cam, sc, cfg)

    @staticmethod
    def refine(robot, cam, sc, p, cfg, rcfg):
        return _jit("refine", refine_plan)(robot, cam, sc, p, cfg, rcfg)

    @staticmethod
    def certify(robot, cam, sc, p, cfg):
        return _jit("certify", certify_plan)(robot, cam, sc, p, cfg)


class _Batched:
    """The same through the batch entry points on a batch of one, in blocks of ``chunk``."""

    def __init__(self, chunk: int):
        self.chunk = chunk

    @staticmethod
    def _one(tree):
        return jax.tree_util.tree_map(lambda x: np.asarray(x)[None], tree)

    @staticmethod
    def _first(tree):
        return jax.tree_util.tree_map(lambda x: np.asarray(x)[0], tree)

    def plan(self, robot, cam, sc, cfg):
        return self._first(plan_batch(robot, cam, self._one(sc), cfg, chunk=self.chunk))

    def refine(self, robot, cam, sc, p, cfg, rcfg):
        return self._first(refine_batch(robot, cam, self._one(sc), self._one(p), cfg, rcfg, chunk=self.chunk))

    def certify(self, robot, cam, sc, p, cfg):
        c = certify_batch(robot, cam, self._one(sc), self._one(p), cfg, chunk=self.chunk)
        return self._first(c.segments), bool(c.certified[0])


def run(robot, cam, scenario, cfg, what: str, refine: RefineConfig | None = None, certify: bool = False,
        json_path=None, figure=None, chunk: int | None = None, animate=None, speed: float = 1.0,
        max_frames: int = animation.MAX_FRAMES, image_figure=None) -> dict:
    """Plan ``scenario``; ``refine``: a ``RefineConfig`` to refine with; ``certify``: certify the
    final plan's segments. ``chunk``: run through ``plan_batch`` / ``refine_batch`` /
    ``certify_batch`` in blocks of ``chunk`` (a study's task: the study's results bitwise); default
    the single-scenario programs. Prints the tables; returns (and writes to ``json_path``) the record."""
    calls = _Single() if chunk is None else _Batched(chunk)
    p = calls.plan(robot, cam, scenario, cfg)
    out = {"scenario": what, "border_px": float(cfg.border_px), "plan": _plan_dict(p, cfg)}
    out["plan"].update(_workcell(robot, cam, scenario, p, cfg))
    print(what)
    _print_plan("planned", out["plan"])
    final = p
    if refine is not None:
        r = calls.refine(robot, cam, scenario, p, cfg, refine)
        final = r.plan
        out["refined"] = {**_plan_dict(r.plan, cfg), **_workcell(robot, cam, scenario, r.plan, cfg), "margin_before_px": float(r.margin_before_px),
                          "margin_after_px": float(r.margin_after_px), "dropped": int(r.dropped),
                          "ceiling_px": float(r.ceiling_px), "rescued": bool(r.rescued), "changed": bool(r.moved)}
        if Status(int(p.status)) == Status.WAYPOINTS or bool(r.rescued):
            _print_plan("refined", out["refined"])
            print(f"  margin {float(r.margin_before_px):.1f} -> {float(r.margin_after_px):.1f} px (the start and goal "
                  f"views allow at most {float(r.ceiling_px):.1f} px); {int(r.dropped)} waypoint(s) dropped")
        else:
            print(f"\nrefine: nothing to refine ({Status(int(p.status)).name} plan)")
    if certify:
        certs, ok = calls.certify(robot, cam, scenario, final, cfg)
        n_seg = int(final.n_waypoints) + 1
        out["certified"] = {
            "plan": bool(ok),
            "segments": np.asarray(certs.certified)[:n_seg].tolist(),
            "lower_bound_px": [float(x) for x in np.asarray(certs.lower_bound_px)[:n_seg]],
            "sampled_min_margin_px": [float(x) for x in np.asarray(certs.sampled_min_margin_px)[:n_seg]],
        }
        c = out["certified"]
        print(f"\ncertified visible between samples: {'yes' if c['plan'] else 'no'}")
        for k in range(n_seg):
            print(f"  segment {k}: {'certified' if c['segments'][k] else 'not certified'}, certified lower bound "
                  f"{c['lower_bound_px'][k]:.1f} px, least sampled margin {c['sampled_min_margin_px'][k]:.1f} px")
    if figure or animate:
        import matplotlib

        matplotlib.use("Agg")
        name = "refined" if "refined" in out and out["refined"]["changed"] else "planned"
        if figure:
            out["figure"] = str(write_plan_figure(figure, robot, cam, scenario, final, cfg, title=what))
            print(f"\nfigure ({name} plan): {out['figure']}")
        if animate:
            film = write_animation(animate, robot, cam, scenario, final, cfg, speed=speed, max_frames=max_frames,
                                   title=what)
            out["animation"] = {"path": str(film["path"]), "frames": film["frames"], "bytes": film["bytes"],
                                "played_at": film["played_at"]}
            print(f"animation ({name} plan): {film['path']}, {film['frames']} frames, {film['bytes'] / 1e6:.2f} MB, "
                  f"{film['duration_s']:.1f} s played at {film['played_at']:.3g}x real time")
    if image_figure:
        out["image_figure"] = str(write_figure(robot, cam, scenario, cfg, out, image_figure))
        print(f"image trajectories: {out['image_figure']}")
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(out, indent=1) + "\n")
        print(f"json: {json_path}")
    return out


def write_figure(robot, cam, scenario, cfg, record: dict, path) -> Path:
    """The image trajectories of the plan (and of the refined plan) along joint-linear segments."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [("planned", record["plan"])]
    if "refined" in record and record["refined"]["changed"]:
        panels.append(("refined", record["refined"]))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.0), squeeze=False)
    for ax, (name, d) in zip(axes[0], panels):
        if not d["q"]:
            ax.set_title(f"{name}: {d['status']}")
            continue
        q, nodes = image.waypoint_path(np.asarray(d["q"]))
        uv, z = image.image_path(robot, cam, scenario, q)
        image.draw_image(ax, cam, uv, z, cfg.border_px,
                           f"{name}: {d['waypoints']} waypoint(s), least margin {d['min_margin_px']:.1f} px", nodes)
    axes[0][0].legend(fontsize=7, loc="lower right")
    return image.save(fig, path)
