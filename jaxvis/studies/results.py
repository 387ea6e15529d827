"""Reading a study back: its manifest, its complete result files, the rows, the summary.

Kept apart from the runner (``studies.runner``) so reports and analyses need nothing of it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from jaxvis.planning.status import Status

MANIFEST = "_manifest.json"
RESULTS = "results"


class StudyError(RuntimeError):
    """A study directory that cannot be used as asked (the message says why and what to do)."""


def read_manifest(out) -> dict:
    path = Path(out) / MANIFEST
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise StudyError(f"{out}: no study here (no {MANIFEST})") from None


def completed(out) -> list:
    """Names of the complete result files."""
    d = Path(out) / RESULTS
    return sorted(p.name for p in d.glob("*.parquet") if not p.name.startswith((".", "_"))) if d.exists() else []


def read(out, columns=None):
    """The whole study as a pyarrow Table (``.to_pandas()`` for a DataFrame), rows by id."""
    import pyarrow.parquet as pq

    files = [Path(out) / RESULTS / f for f in completed(out)]
    if not files:
        raise StudyError(f"{out}: no result files yet")
    t = pq.read_table(files[0].parent, columns=columns)
    keys = [("sweep_index", "ascending")] if "sweep_index" in t.column_names else []
    return t.sort_by(keys + [("scenario_id", "ascending")]) if "scenario_id" in t.column_names else t


SUCCESS = ("DIRECT", "WAYPOINTS")


#: Columns of the completion stages (studies written before them lack these).
_METHOD_COLUMNS = ("method", "paper_status", "roadmap_nodes", "roadmap_edges", "waypoints_before_shortcut",
                   "joint_travel")
#: Tasks no planner can solve whatever it searches: they do not count against "solvable planned".
UNSOLVABLE = ("NOT_VISIBLE_AT_ENDS", "OCCLUDED_AT_ENDS", "COLLISION_AT_ENDS", "NO_IK", "INVALID")


def _method_stats(status, n_wp, cols: dict) -> dict:
    """Plans by method, the paper's method alone, the planned share of the solvable tasks, and
    the roadmap plans' statistics (``cols``: the ``_METHOD_COLUMNS`` present)."""
    if "method" not in cols:
        return {}
    method = cols["method"].astype(object)
    ok = np.isin(status, SUCCESS)
    solvable = ~np.isin(status, UNSOLVABLE)
    paper = cols["paper_status"].astype(str)
    rm = method == "roadmap"
    tried = np.isin(paper, ("WAYPOINTS_EXHAUSTED", "SERVO_FAILED"))
    med = lambda a: float(np.median(a)) if a.size else float("nan")  # noqa: E731
    return {
        "method_counts": {m: int(np.sum(method == m)) for m in ("direct", "waypoints", "branch_waypoints", "roadmap")},
        "paper_success_rate": float(np.isin(paper, SUCCESS).mean()) if paper.size else float("nan"),
        "solvable_planned_rate": float(ok[solvable].mean()) if solvable.any() else float("nan"),
        "roadmap": {
            "plans": int(rm.sum()), "tried": int(tried.sum()),
            "nodes_median": med(cols["roadmap_nodes"][tried]), "edges_median": med(cols["roadmap_edges"][tried]),
            "waypoints_before_median": med(cols["waypoints_before_shortcut"][rm]),
            "waypoints_after_median": med(n_wp[rm]), "waypoints_after_max": int(n_wp[rm].max()) if rm.any() else -1,
            "joint_travel_median": med(cols["joint_travel"][rm]),
        },
    }


def _stats(status: np.ndarray, n_wp: np.ndarray, margin: np.ndarray, cols: dict | None = None) -> dict:

    n = int(status.size)
    counts = {s.name: int(np.sum(status == s.name)) for s in Status}
    ok = np.isin(status, SUCCESS)
    wp = status == "WAYPOINTS"
    hist = {int(k): int(np.sum(n_wp[wp] == k)) for k in np.unique(n_wp[wp])}
    m = margin[ok & np.isfinite(margin)]
    q = (lambda a: float(np.percentile(m, a))) if m.size else (lambda a: float("nan"))
    return {
        "n": n, "status_counts": counts, "status_rates": {k: v / n for k, v in counts.items()},
        "success_rate": float(ok.mean()), "direct_rate": float((status == "DIRECT").mean()),
        "waypoint_histogram": hist, "mean_waypoints": float(n_wp[wp].mean()) if wp.any() else float("nan"),
        "margin_px": {"min": float(m.min()) if m.size else float("nan"), "p5": q(5), "median": q(50), "mean":
                      float(m.mean()) if m.size else float("nan"), "max": float(m.max()) if m.size else float("nan")},
        **_method_stats(status, n_wp, cols or {}),
    }


_POST_COLUMNS = ("refined_status", "refined_n_waypoints", "refined_min_margin_px", "margin_ceiling_px",
                 "refine_dropped", "certified")


def _post_stats(status, margin, post: dict) -> dict:
    """Refinement (margins of the waypoint plans before and after, drops, rescues) and the
    certified fraction, where the study has those columns."""
    out = {}
    pct = lambda a, q: float(np.percentile(a, q)) if a.size else float("nan")  # noqa: E731
    mean = lambda a: float(a.mean()) if a.size else float("nan")  # noqa: E731
    if "refined_status" in post:
        after_status = post["refined_status"].astype(str)
        wp = status == "WAYPOINTS"
        before, after = margin[wp], post["refined_min_margin_px"][wp]
        ceiling = post["margin_ceiling_px"][wp]
        out["refine"] = {
            "waypoint_plans": int(wp.sum()),
            "margin_before_px": {"p5": pct(before, 5), "median": pct(before, 50), "mean": mean(before)},
            "margin_after_px": {"p5": pct(after, 5), "median": pct(after, 50), "mean": mean(after)},
            "improved": int(np.sum(after > before + 1e-3)),
            "at_ceiling": int(np.sum(after >= ceiling - 0.5)),
            "waypoints_dropped": int(post["refine_dropped"][wp].sum()),
            "became_direct": int(np.sum(wp & (after_status == "DIRECT"))),
            "rescued": int(np.sum(np.isin(status, ("WAYPOINTS_EXHAUSTED", "NO_PATH_FOUND")) & (after_status == "WAYPOINTS"))),
            "success_rate_after": float(np.isin(after_status, SUCCESS).mean()),
        }
    if "certified" in post:
        final = post["refined_status"].astype(str) if "refined_status" in post else status
        has = np.isin(final, SUCCESS)
        cert = post["certified"].astype(bool)
        out["certified"] = {
            "plans": int(has.sum()), "certified": int(cert[has].sum()),
            "fraction": mean(cert[has]), "direct_fraction": mean(cert[final == "DIRECT"]),
            "waypoints_fraction": mean(cert[final == "WAYPOINTS"]),
        }
    return out


_SCENE_COLUMNS = ("min_occlusion_m", "min_clearance_m", "failure_cause")
#: The failure causes in the summary's order (``rows.SCENE_COLUMNS``' ``failure_cause``).
CAUSES = ("image", "occlusion", "collision", "self_collision", "limits")


def _scene_stats(status, scene: dict) -> dict:
    """With a scene: the failures split by cause, and the scene margins of the plans."""
    if "failure_cause" not in scene:
        return {}
    cause = scene["failure_cause"]
    ok = np.isin(status, SUCCESS)

    def q(x):
        x = x[ok & np.isfinite(x)]
        return {"min": float(x.min()) if x.size else float("nan"),
                "p5": float(np.percentile(x, 5)) if x.size else float("nan"),
                "median": float(np.median(x)) if x.size else float("nan")}

    return {"failure_causes": {c: int(np.sum(cause == c)) for c in CAUSES},
            "failures": int((~ok).sum()),
            "occlusion_m": q(scene["min_occlusion_m"].astype(float)),
            "clearance_m": q(scene["min_clearance_m"].astype(float))}


def summarize(out) -> dict:
    """Status counts and rates, waypoint-count histogram, margin statistics (successful
    plans); for a sweep, one such block per value. Raises ``StudyError`` if incomplete."""
    m = read_manifest(out)
    if len(completed(out)) < m["units"]:
        raise StudyError(f"{out}: {len(completed(out))} of {m['units']} result files complete; run with --resume to finish")
    extra = [c for c in _POST_COLUMNS if c in m["columns"]]
    meth = [c for c in _METHOD_COLUMNS if c in m["columns"]]
    scn = [c for c in _SCENE_COLUMNS if c in m["columns"]]
    cols = ["status", "n_waypoints", "min_margin_px"] + extra + meth + scn + (["sweep_index"] if m["sweep"] else [])
    t = read(out, cols)
    status = np.asarray(t["status"].to_numpy(zero_copy_only=False)).astype(str)
    n_wp = t["n_waypoints"].to_numpy()
    margin = t["min_margin_px"].to_numpy()
    post = {c: np.asarray(t[c].to_numpy(zero_copy_only=False)) for c in extra}
    mc = {c: np.asarray(t[c].to_numpy(zero_copy_only=False)) for c in meth}
    sc = {c: np.asarray(t[c].to_numpy(zero_copy_only=False)) for c in scn}
    if not m["sweep"]:
        return {"kind": "study", "n": m["n"], "seed": m["seed"], **_stats(status, n_wp, margin, mc),
                **_post_stats(status, margin, post), **_scene_stats(status, sc)}
    idx = t["sweep_index"].to_numpy()
    per = [dict(value=v, **_stats(status[idx == j], n_wp[idx == j], margin[idx == j],
                                  {c: a[idx == j] for c, a in mc.items()}))
           for j, v in enumerate(m["sweep"]["values"])]
    return {"kind": "sweep", "n": m["n"], "seed": m["seed"], "param": m["sweep"]["param"], "values": per}


def summary_markdown(s: dict) -> str:
    """The summary as markdown tables."""

    def pct(x):
        return f"{100 * x:.1f} %"

    if s["kind"] == "study":
        lines = [f"{s['n']:,} scenarios (seed {s['seed']}): {pct(s['success_rate'])} planned, "
                 f"{pct(s['direct_rate'])} by a direct move", "", "| status | count | rate |", "| --- | ---: | ---: |"]
        lines += [f"| {k} | {v:,} | {pct(s['status_rates'][k])} |" for k, v in s["status_counts"].items() if v]
        if "method_counts" in s:
            lines += ["", f"planned {pct(s['solvable_planned_rate'])} of the tasks a planner could solve (visible ends, "
                      f"an in-limit goal branch); the paper's method alone: {pct(s['paper_success_rate'])} of all",
                      "", "| method | plans | rate |", "| --- | ---: | ---: |"]
            lines += [f"| {k} | {v:,} | {pct(v / s['n'])} |" for k, v in s["method_counts"].items()]
            r = s["roadmap"]
            lines += ["", f"roadmap: tried on {r['tried']:,} tasks (median {r['nodes_median']:.0f} nodes, "
                      f"{r['edges_median']:.0f} passing edges), {r['plans']:,} plans; waypoints median "
                      f"{r['waypoints_before_median']:.0f} before shortcutting, {r['waypoints_after_median']:.0f} after "
                      f"(max {r['waypoints_after_max']}); joint travel median {r['joint_travel_median']:.2f} rad"]
        if "failure_causes" in s:
            fc = s["failure_causes"]
            causeless = s["failures"] - sum(fc.values())
            lines += ["", f"failures by cause ({s['failures']:,} tasks without a plan"
                      + (f", {causeless:,} of them NO_IK or INVALID, which have none)" if causeless else ")"),
                      "", "| cause | tasks | rate |", "| --- | ---: | ---: |"]
            lines += [f"| {k} | {v:,} | {pct(v / s['n'])} |" for k, v in fc.items()]
            o, c = s["occlusion_m"], s["clearance_m"]
            lines += ["", f"scene margins of the plans (m): occlusion min {o['min']:.3f}, 5th percentile {o['p5']:.3f}, "
                      f"median {o['median']:.3f}; clearance min {c['min']:.3f}, 5th percentile {c['p5']:.3f}, "
                      f"median {c['median']:.3f}"]
        lines += ["", "| waypoints | plans |", "| ---: | ---: |"]
        lines += [f"| {k} | {v:,} |" for k, v in s["waypoint_histogram"].items()]
        mm = s["margin_px"]
        lines += ["", "minimum image margin of the successful plans (px): "
                  f"min {mm['min']:.1f}, 5th percentile {mm['p5']:.1f}, median {mm['median']:.1f}, "
                  f"mean {mm['mean']:.1f}, max {mm['max']:.1f}"]
        if "refine" in s:
            r = s["refine"]
            b, a = r["margin_before_px"], r["margin_after_px"]
            lines += ["", f"refinement of the {r['waypoint_plans']:,} waypoint plans: least margin median "
                      f"{b['median']:.1f} -> {a['median']:.1f} px, 5th percentile {b['p5']:.1f} -> {a['p5']:.1f} px, "
                      f"mean {b['mean']:.1f} -> {a['mean']:.1f} px; {r['improved']:,} improved, {r['at_ceiling']:,} at "
                      f"the bound the start and goal views set; {r['waypoints_dropped']:,} waypoints dropped "
                      f"({r['became_direct']:,} plans became direct); {r['rescued']:,} exhausted plans rescued "
                      f"(planned after refinement: {pct(r['success_rate_after'])})"]
        if "certified" in s:
            c = s["certified"]
            lines += ["", f"certified visible between samples: {c['certified']:,} of {c['plans']:,} plans "
                      f"({pct(c['fraction'])}; direct {pct(c['direct_fraction'])}, waypoints {pct(c['waypoints_fraction'])})"]
        return "\n".join(lines)
    head = "| " + s["param"] + " | planned | solvable planned | direct | " + " | ".join(
        st.name for st in Status if st.name not in SUCCESS) + " | mean waypoints | margin p5 (px) | margin median (px) |"
    lines = [f"Sweep of {s['param']} over {len(s['values'])} values, {s['n']:,} scenarios each (seed {s['seed']})",
             "", head, "|" + " ---: |" * (head.count("|") - 1)]
    for v in s["values"]:
        fails = " | ".join(f"{v['status_counts'][st.name]:,}" for st in Status if st.name not in SUCCESS)
        lines.append(f"| {v['value']:g} | {pct(v['success_rate'])} | {pct(v.get('solvable_planned_rate', float('nan')))} | "
                     f"{pct(v['direct_rate'])} | {fails} | "
                     f"{v['mean_waypoints']:.2f} | {v['margin_px']['p5']:.1f} | {v['margin_px']['median']:.1f} |")
    return "\n".join(lines)
