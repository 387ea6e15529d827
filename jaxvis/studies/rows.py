"""A study's rows: the columns of one result file and how a chunk's plans become them.

Kept apart from the runner (``studies.runner``), which writes these tables, and the reader
(``studies.results``), which reads them back.
"""

from __future__ import annotations

import numpy as np

from jaxvis.analysis.workcell import FailureCause
from jaxvis.planning.status import Method, Status

#: One row per scenario, then the generator's drawn parameters (``scenarios.Sample.params``)
#: and, in a sweep, ``sweep_index`` and the swept value under its own name. Where no path was
#: produced (``NO_IK``, ``NOT_VISIBLE_AT_ENDS``, ``OCCLUDED_AT_ENDS``, ``COLLISION_AT_ENDS``,
#: ``INVALID``, ``SERVO_FAILED``) margins, travel
#: and duration are NaN, ``branch`` -1, ``scheme`` null and ``n_waypoints`` 0 (so too for
#: ``NO_PATH_FOUND`` where the paper's method left no waypoints, i.e. its servo failed).
COLUMNS = {
    "scenario_id": "task index in the seeded stream (int64)",
    "status": "planner status name (DIRECT, WAYPOINTS, ..., NO_PATH_FOUND)",
    "method": "the stage that produced the plan: direct, waypoints, branch_waypoints, roadmap (null: none)",
    "paper_status": "the paper's method's own verdict (WAYPOINTS_EXHAUSTED, SERVO_FAILED where it gave up)",
    "branch": "IK branch of the goal configuration (-1: none)",
    "scheme": "interpolation scheme of the plan (null: none)",
    "n_waypoints": "interior waypoints (0 for a direct move)",
    "min_margin_px": "least image margin along the plan, px (negative: a violation)",
    "joint_travel": "joint-space path length of the plan, rad",
    "duration_s": "duration of the executed motion, s",
    "servo_steps": "virtual IBVS steps used (0 when the servo stage did not decide)",
    "servo_converged": "the servo converged (servo-stage plans)",
    "servo_near_singular": "the servo passed near a singularity (damping active)",
    "servo_joint_limit": "the servo's own path left the joint limits",
    "accepted": "the scenario generator found an accepted draw",
    "roadmap_nodes": "valid nodes of the last completion graph tried (0: none ran)",
    "roadmap_edges": "edges of that graph that passed their check",
    "waypoints_before_shortcut": "interior waypoints of its graph path before shortcutting (-1: no path)",
}


#: Columns added by ``refine=`` (the columns above stay the planner's plan, i.e. "before").
REFINE_COLUMNS = {
    "refined_status": "status after refinement (WAYPOINTS plans may become DIRECT; rescued ones WAYPOINTS)",
    "refined_n_waypoints": "interior waypoints after refinement",
    "refined_min_margin_px": "least image margin along the refined plan, px",
    "margin_ceiling_px": "the smaller margin of the start and goal views: no waypoints can beat it "
                         "(NaN where nothing was refined)",
    "refine_dropped": "waypoints removed by the refinement",
}
#: Columns of a study with a ``[scene]`` (``analysis.workcell``; the margins NaN where
#: ``min_margin_px`` is).
SCENE_COLUMNS = {
    "min_occlusion_m": "least occlusion margin along the plan, m (a sight line's clearance from the obstacles and the arm)",
    "min_clearance_m": "least clearance margin along the plan, m (the arm and camera from the obstacles and the table, "
                       "less the configured clearance)",
    "failure_cause": "why a task has no plan: image, occlusion, collision (at the ends, or what the best direct move "
                     "breaks first), self_collision (the best direct move brings two parts of the arm too near), "
                     "limits (the best direct move leaves the joint limits); null: planned, NO_IK, INVALID",
}
#: Columns added by ``certify=True`` (for the final plan: refined where ``refine=`` was given).
CERTIFY_COLUMNS = {
    "certified": "no vertex can leave the image between samples on any segment (jaxvis.analysis.certify)",
    "certified_lower_bound_px": "least certified lower bound of the margin over the segments, px "
                                "(-inf: a segment could not be certified; NaN: no path)",
}


def _no_path(status, paper_status=None):
    """Rows without a path: no plan and no failing waypoints either."""
    status = np.asarray(status)
    none = np.isin(status, [Status.NO_IK, Status.NOT_VISIBLE_AT_ENDS, Status.OCCLUDED_AT_ENDS, Status.COLLISION_AT_ENDS,
                            Status.INVALID, Status.SERVO_FAILED])
    if paper_status is not None:
        none |= (status == Status.NO_PATH_FOUND) & (np.asarray(paper_status) == Status.SERVO_FAILED)
    return none


def _method_names(method):
    names = np.array([m.name.lower() for m in Method if m >= 0] + [None], dtype=object)
    m = np.asarray(method)
    return names[np.where(m < 0, len(names) - 1, m)].tolist()


def _status_names(status):

    return np.array([s.name for s in Status], dtype=object)[np.asarray(status)].tolist()


def table(ids, plans, sample, cfg, refined=None, certs=None, swept=None, checks=None):
    """A chunk's plans and scenario parameters as a pyarrow table (``COLUMNS`` + parameters,
    ``REFINE_COLUMNS`` / ``CERTIFY_COLUMNS`` / ``SCENE_COLUMNS`` (``checks``, a
    ``batch.check_batch`` result) when given; ``swept``: a sweep's ``(index, param, value)``)."""
    import pyarrow as pa

    status = np.asarray(plans.status)
    names = _status_names(status)
    no_path = _no_path(status, plans.paper_status)
    schemes = np.array(list(cfg.schemes) + [None], dtype=object)
    scheme_idx = np.where(no_path | (np.asarray(plans.scheme) < 0), len(cfg.schemes), np.asarray(plans.scheme))

    def f32(x):
        return np.where(no_path, np.nan, np.asarray(x, np.float64)).astype(np.float32)

    cols = {
        "scenario_id": pa.array(np.asarray(ids, np.int64)),
        "status": pa.array(names, pa.string()),
        "method": pa.array(_method_names(plans.method), pa.string()),
        "paper_status": pa.array(_status_names(plans.paper_status), pa.string()),
        "branch": pa.array(np.where(no_path, -1, np.asarray(plans.branch)).astype(np.int8)),
        "scheme": pa.array(schemes[scheme_idx].tolist(), pa.string()),
        "n_waypoints": pa.array(np.where(no_path, 0, np.asarray(plans.n_waypoints)).astype(np.int16)),
        "min_margin_px": pa.array(f32(plans.min_margin)),
        "joint_travel": pa.array(f32(plans.joint_travel)),
        "duration_s": pa.array(f32(plans.duration_s)),
        "servo_steps": pa.array(np.asarray(plans.servo_steps, np.int32)),
        "servo_converged": pa.array(np.asarray(plans.servo_converged, bool)),
        "servo_near_singular": pa.array(np.asarray(plans.servo_near_singular, bool)),
        "servo_joint_limit": pa.array(np.asarray(plans.servo_joint_limit, bool)),
        "accepted": pa.array(np.asarray(sample.accepted, bool)),
        "roadmap_nodes": pa.array(np.asarray(plans.roadmap_nodes).astype(np.int32)),
        "roadmap_edges": pa.array(np.asarray(plans.roadmap_edges).astype(np.int32)),
        "waypoints_before_shortcut": pa.array(np.asarray(plans.waypoints_before_shortcut).astype(np.int16)),
    }
    for k, v in sample.params.items():
        v = np.asarray(v)
        cols[k] = pa.array(v.astype(np.int16) if v.dtype.kind in "iu" else v.astype(np.float32))
    if checks is not None:
        cols["min_occlusion_m"] = pa.array(np.asarray(checks.min_occlusion_m, np.float32))
        cols["min_clearance_m"] = pa.array(np.asarray(checks.min_clearance_m, np.float32))
        causes = np.array([None] + [c.name.lower() for c in FailureCause if c], dtype=object)
        cols["failure_cause"] = pa.array(causes[np.asarray(checks.cause)].tolist(), pa.string())
    if refined is not None:
        rp = refined.plan
        none = _no_path(rp.status, rp.paper_status)
        touched = refined.moved | (status == Status.WAYPOINTS) | refined.rescued
        cols["refined_status"] = pa.array(_status_names(rp.status), pa.string())
        cols["refined_n_waypoints"] = pa.array(np.where(none, 0, np.asarray(rp.n_waypoints)).astype(np.int16))
        cols["refined_min_margin_px"] = pa.array(np.where(none, np.nan, np.asarray(rp.min_margin, np.float64)).astype(np.float32))
        cols["margin_ceiling_px"] = pa.array(np.where(touched, np.asarray(refined.ceiling_px, np.float64), np.nan)
                                             .astype(np.float32))
        cols["refine_dropped"] = pa.array(np.asarray(refined.dropped).astype(np.int16))
    if certs is not None:
        final = status if refined is None else np.asarray(refined.plan.status)
        cols["certified"] = pa.array(np.asarray(certs.certified, bool))
        cols["certified_lower_bound_px"] = pa.array(
            np.where(_no_path(final, plans.paper_status if refined is None else refined.plan.paper_status), np.nan, np.asarray(certs.lower_bound_px, np.float64)).astype(np.float32))
    if swept is not None:
        j, param, value = swept
        cols["sweep_index"] = pa.array(np.full(len(ids), j, np.int16))
        cols[param] = pa.array(np.full(len(ids), value, np.float64))
    return pa.table(cols)
