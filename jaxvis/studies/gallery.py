"""A study's gallery: a few example tasks drawn as still figures, so a reader of the report
sees what its numbers mean. For each stage that produced plans, its plan of least margin and
its median one; for each way of failing, its first task.

The tasks are planned again through the study's own programs and block (``plan_batch`` in
``COMPUTE_BLOCK`` rows, as ``jaxvis plan --study DIR --id K`` does), so each figure is the
study's row, bitwise; the gallery checks that it is before drawing.
"""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

from jaxvis.batch.plan import plan_batch
from jaxvis.figures.plan import STAGES, write_plan_figure
from jaxvis.figures.trajectory import trajectory
from jaxvis.planning.status import Status
from jaxvis.studies import results
from jaxvis.studies.runner import COMPUTE_BLOCK, study_tasks

#: Folder of the figures, inside the study directory.
FOLDER = "gallery"


def choose(out) -> list[dict]:
    """The example tasks of the study in ``out``: ``[{"group", "example", "id", "status",
    "method", "min_margin_px", "n_waypoints"}]``: per method the least and the median margin,
    per failure status its first task (by id)."""
    t = results.read(out, ["scenario_id", "status", "method", "min_margin_px", "n_waypoints"])
    ids = t["scenario_id"].to_numpy()
    status = np.asarray(t["status"].to_numpy(zero_copy_only=False)).astype(str)
    method = np.asarray(t["method"].to_numpy(zero_copy_only=False), dtype=object)
    margin = t["min_margin_px"].to_numpy()
    n_wp = t["n_waypoints"].to_numpy()
    order = np.argsort(ids, kind="stable")
    ids, status, method, margin, n_wp = ids[order], status[order], method[order], margin[order], n_wp[order]
    out_rows = []

    def row(group, example, i):
        out_rows.append({"group": group, "example": example, "id": int(ids[i]), "status": str(status[i]),
                         "method": method[i], "min_margin_px": float(margin[i]), "n_waypoints": int(n_wp[i])})

    for m in STAGES:
        sel = np.nonzero((method == m) & np.isin(status, results.SUCCESS) & np.isfinite(margin))[0]
        if not sel.size:
            continue
        least = sel[np.argmin(margin[sel])]
        row(m, "least margin", least)
        median = sel[np.argsort(margin[sel], kind="stable")[(sel.size - 1) // 2]]
        if median != least:
            row(m, "median margin", median)
    for s in Status:
        if s.name in results.SUCCESS:
            continue
        sel = np.nonzero(status == s.name)[0]
        if sel.size:
            row(s.name, "a failure", sel[0])
    return out_rows


def write(out, progress: bool = True) -> list[dict]:
    """Draw ``choose(out)`` into ``out/gallery/task_K.png``; returns the entries, each with its
    ``figure`` path. Sweeps have no gallery (each value is a study of its own): ``[]``."""
    out = Path(out)
    m = results.read_manifest(out)
    if m.get("sweep"):
        return []
    entries = choose(out)
    if not entries:
        return []
    if progress:
        print(f"gallery: planning {len(entries)} example tasks again (the first run on a machine compiles the planner)")
    robot, cam, cfg, scs = study_tasks(out, [e["id"] for e in entries])
    plans = jax.tree_util.tree_map(np.asarray, plan_batch(robot, cam, scs, cfg, chunk=COMPUTE_BLOCK))
    folder = out / FOLDER
    folder.mkdir(exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    for i, e in enumerate(entries):
        got = Status(int(plans.status[i])).name
        if got != e["status"]:
            raise RuntimeError(f"gallery: task {e['id']} planned again gives {got}, its row says {e['status']}")
        tr = trajectory(robot, cam, scs, plans, cfg, index=i)
        title = f"task {e['id']}: {e['example']} of " + (f"the {STAGES[e['group']]} plans" if e["group"] in STAGES
                                                          else f"the {e['group']} tasks")
        e["figure"] = write_plan_figure(folder / f"task_{e['id']}.png", robot, cam, scs, plans, cfg, index=i,
                                        title=title, trajectory_=tr)
    return entries


def markdown(out, entries: list[dict]) -> str:
    """The report's gallery section: a table of the example tasks, their figures, and how to see
    one move."""
    out = Path(out)
    if not entries:
        return ""
    lines = ["## Gallery", "",
             "Example tasks, planned again from the study's own programs (each its row, bitwise). To watch one "
             f"move: `jaxvis plan --study {out} --id K --animate task_K.gif`.", "",
             "| group | example | task | status | waypoints | least margin (px) | figure |",
             "| --- | --- | ---: | --- | ---: | ---: | --- |"]
    for e in entries:
        rel = Path(e["figure"]).relative_to(out)
        lines.append(f"| {e['group']} | {e['example']} | {e['id']} | {e['status']} | {e['n_waypoints']} | "
                     f"{e['min_margin_px']:.1f} | [{rel.name}]({rel.as_posix()}) |")
    lines.append("")
    lines += [f"![task {e['id']}]({Path(e['figure']).relative_to(out).as_posix()})" for e in entries]
    return "\n".join(lines)
