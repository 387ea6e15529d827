"""The paper's experiment (sections IV-D and V-E), measured claim by claim.

The setup itself (the frozen scenario, ``PAPER_CONFIG``, ``FOV_SCALE``) is in ``setup``.
``report(robot, cam, scenario)`` runs the whole method on one scenario with the normal lens
and with the field of view reduced by ``FOV_SCALE`` and returns a JSON-able dict (IK
branches, every scheme's direct moves for both lenses, the servo, the waypoint plan);
``check(report)`` turns it into the claim table (what the paper says, what was measured,
pass or fail). ``jaxvis demo`` and ``experiments/paper_reproduction.py`` print it; the
scenario search uses it as the final test.

Definitions used for the claims (the paper gives words, not numbers):

* "field of view reduced by approximately 33 %": the horizontal view angle times
  ``FOV_SCALE`` = 0.67 (``Camera.with_fov_scale``), by a longer lens (focal length x ~1.6);
* "overhead view": the start camera's optical axis within ``OVERHEAD_DEG`` = 10 deg of
  straight down; "significant in-plane and out-of-plane rotation": between the start and
  goal views, the rotation about the optical axis (twist) and the tilt of the optical axis
  (swing) are each at least ``SIGNIFICANT_DEG`` = 30 deg;
* "near a robot singularity": the servo's damped least squares switched on (its smallest
  singular value fell below ``damping_eps``);
* "three configurations sent to the controller": start, the waypoint(s), goal.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from jaxvis.batch.compile_cache import Program
from jaxvis.batch.pool import built_once
from jaxvis.kinematics.ik import branch_labels, ik
from jaxvis.kinematics.robot import Robot, fk
from jaxvis.paper.setup import FOV_SCALE, PAPER_CONFIG
from jaxvis.planning.direct import evaluate_direct
from jaxvis.planning.ibvs.robot import servo
from jaxvis.planning.planner import plan
from jaxvis.planning.problem import PlanConfig, Scenario
from jaxvis.planning.status import Status
from jaxvis.vision.camera import Camera

OVERHEAD_DEG = 10.0
SIGNIFICANT_DEG = 30.0
#: Every interpolation scheme, for the per-scheme tables (the paper reports joint-linear).
ALL_SCHEMES = ("linear", "quintic", "lspb", "sequential", "hermite", "cartesian")

# --------------------------------------------------------------------------- view geometry


def view_rotation(T_base_cam0, T_base_cam1):
    """``(in_plane_deg, out_of_plane_deg)`` between two camera poses: the twist about the
    first camera's optical axis and the angle between the optical axes (swing-twist)."""
    R = jnp.asarray(T_base_cam0)[:3, :3].T @ jnp.asarray(T_base_cam1)[:3, :3]
    swing = jnp.degrees(jnp.arccos(jnp.clip(R[2, 2], -1.0, 1.0)))
    twist = 2.0 * jnp.arctan2(R[1, 0] - R[0, 1], 1.0 + R[0, 0] + R[1, 1] + R[2, 2])
    twist = jnp.abs(jnp.degrees(jnp.arctan2(jnp.sin(twist), jnp.cos(twist))))
    return twist, swing


def tilt_from_vertical(T_base_cam):
    """Angle (deg) between the optical axis and straight down."""
    return jnp.degrees(jnp.arccos(jnp.clip(-jnp.asarray(T_base_cam)[2, 2], -1.0, 1.0)))


def camera_poses(robot: Robot, scenario: Scenario):
    """``(T_base_cam_start, T_base_cam_goal)`` of a scenario."""
    T_base_obj = scenario.T_base_obj(robot)
    T0 = fk(robot, scenario.q_initial) @ scenario.T_ee_cam
    return T0, T_base_obj @ jnp.linalg.inv(scenario.T_cam_obj_goal)


# --------------------------------------------------------------------------- the report


def _jitted(name, fn):
    return built_once(("paper", name), lambda: Program(f"paper.{name}", fn))


def servo_path(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig = PAPER_CONFIG):
    """The virtual servo of the plan's settings (one compiled function per process)."""
    return _jitted("servo", servo)(robot, cam, scenario, cfg.servo)


def _direct_table(res, labels, in_limits, schemes) -> dict:
    m = np.asarray(res.paths.min_margin, float)
    vis = np.asarray(res.visible) & in_limits[None, :]
    travel = np.asarray(res.joint_travel, float)
    out = {}
    for k, s in enumerate(schemes):
        b = int(np.asarray(res.best_branch)[k])
        cand = np.nonzero(vis[k])[0]
        margins = {labels[i]: float(m[k, i]) for i in np.nonzero(in_limits)[0]}
        out[s] = {
            "visible_branches": int(vis[k].sum()),
            "visible": [labels[i] for i in cand],
            "chosen_branch": b if b >= 0 else None,
            "chosen_label": labels[b] if b >= 0 else None,
            "chosen_is_min_travel": bool(b >= 0 and travel[b] <= travel[cand].min()),
            "min_margin_px": float(m[k, b]) if b >= 0 else max(margins.values(), default=float("nan")),
            "branch_margins_px": margins,
        }
    return out


def report(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig = PAPER_CONFIG,
           fov_scale: float = FOV_SCALE, criteria=("half_distance",)) -> dict:
    """Run the paper's experiment on one scenario; a JSON-able dict (module notes).

    ``criteria``: waypoint criteria to plan with (the first is the main one, reported under
    ``waypoints``; all appear under ``criteria``).
    """
    small = cam.with_fov_scale(fov_scale)
    labels = branch_labels(robot)
    q0 = jnp.asarray(scenario.q_initial)
    sol = _jitted("ik", lambda r, T, q: ik(r, T, q_ref=q))(robot, scenario.T_base_ee_goal(robot), q0)
    reach, inl = np.asarray(sol.reachable), np.asarray(sol.valid)
    q_goal = np.asarray(sol.q, float)
    travel = np.linalg.norm(q_goal - np.asarray(q0, float), axis=1)
    cfg_all = dataclasses.replace(cfg, schemes=ALL_SCHEMES)
    direct_fn = _jitted("direct", evaluate_direct)
    d_normal, d_small = direct_fn(robot, cam, scenario, cfg_all), direct_fn(robot, small, scenario, cfg_all)
    plans = {c: _jitted(f"plan_{c}", plan)(robot, small, scenario, dataclasses.replace(cfg, criterion=c))
             for c in criteria}
    p = plans[criteria[0]]
    res = servo_path(robot, small, scenario, cfg)
    T0, T1 = camera_poses(robot, scenario)
    in_plane, out_of_plane = view_rotation(T0, T1)
    fov, fov_small = [float(x) for x in cam.fov_deg()], [float(x) for x in small.fov_deg()]

    def plan_summary(pl):
        n = int(pl.n_waypoints)
        wp = np.asarray(pl.waypoints, float)[: n + 2]
        seg = np.asarray(pl.segment_margin, float)[: n + 1]
        return {
            "status": Status(int(pl.status)).name, "count": n, "configurations_sent": n + 2,
            "q": wp.tolist(), "all_segments_visible": bool(int(pl.status) == Status.WAYPOINTS),
            "min_margin_px": float(pl.min_margin), "segment_margins_px": seg.tolist(),
            "joint_travel": float(pl.joint_travel), "duration_s": float(pl.duration_s), "scheme": cfg.schemes[0],
        }

    steps = int(res.steps_used)
    return {
        "setup": {
            "robot": robot.name, "camera": cam.name, "focal_px": float(cam.fx), "fov_deg": fov,
            "border_px": float(cfg.border_px), "fps": float(cfg.fps), "target_points": int(np.shape(scenario.points_obj)[0]),
            "start_tilt_deg": float(tilt_from_vertical(T0)), "in_plane_deg": float(in_plane),
            "out_of_plane_deg": float(out_of_plane),
        },
        "ik": {
            "solutions": int(reach.sum()), "within_limits": int(inl.sum()),
            "branches": [{"label": labels[b], "q": q_goal[b].tolist(), "reachable": bool(reach[b]),
                          "within_limits": bool(inl[b]), "joint_travel": float(travel[b])} for b in range(8)],
        },
        "direct": _direct_table(d_normal, labels, inl, ALL_SCHEMES),
        "reduced_fov": {
            "fov_reduction": round(1.0 - fov_small[0] / fov[0], 4), "focal_ratio": float(small.fx / cam.fx),
            "fov_deg": fov_small, "direct": _direct_table(d_small, labels, inl, ALL_SCHEMES),
        },
        "servo": {
            "converged": bool(res.converged), "steps": steps, "path_points": steps + 1,
            "damping_active": bool(res.near_singular), "max_damping": float(np.max(np.asarray(res.damping))),
            "final_error_px": float(np.asarray(res.error_px)[-1]), "local_minimum": bool(res.local_minimum),
            "joint_limit": bool(res.joint_limit), "lost_view": bool(res.lost_view),
        },
        "waypoints": plan_summary(p),
        "criteria": {c: plan_summary(pl) for c, pl in plans.items()},
    }


def check(rep: dict) -> list[dict]:
    """The claim table: ``{"claim", "paper", "measured", "pass"}`` per stated claim."""
    s, ik_, lin = rep["setup"], rep["ik"], rep["direct"]["linear"]
    red, sv, wp = rep["reduced_fov"], rep["servo"], rep["waypoints"]
    rows = [
        ("overhead start", f"start view within {OVERHEAD_DEG:g} deg of straight down",
         f"{s['start_tilt_deg']:.1f} deg", s["start_tilt_deg"] <= OVERHEAD_DEG),
        ("significant in-plane and out-of-plane rotation", f"each >= {SIGNIFICANT_DEG:g} deg",
         f"in-plane {s['in_plane_deg']:.0f} deg, out-of-plane {s['out_of_plane_deg']:.0f} deg",
         min(s["in_plane_deg"], s["out_of_plane_deg"]) >= SIGNIFICANT_DEG),
        ("8 IK solutions of the goal pose", "8", str(ik_["solutions"]), ik_["solutions"] == 8),
        ("4 of them violate the joint limits", "4 within limits", str(ik_["within_limits"]), ik_["within_limits"] == 4),
        ("joint-linear: 2 of the 4 keep the target in view", "2",
         f"{lin['visible_branches']} ({', '.join(lin['visible'])})", lin["visible_branches"] == 2),
        ("the visible one with least joint travel is chosen", "yes",
         f"{lin['chosen_label']} (margin {lin['min_margin_px']:.1f} px)", lin["chosen_is_min_travel"]),
        ("field of view reduced by ~33 % (longer lens)", "~0.33",
         f"{red['fov_reduction']:.2f} (focal x{red['focal_ratio']:.2f})", abs(red["fov_reduction"] - 0.33) < 0.02),
        ("reduced FOV: every IK solution fails (joint-linear)", "0 visible",
         str(red["direct"]["linear"]["visible_branches"]), red["direct"]["linear"]["visible_branches"] == 0),
        ("virtual IBVS converges", "yes", f"{sv['converged']} ({sv['final_error_px']:.2f} px)", sv["converged"]),
        ("IBVS passes near a singularity (DLS active)", "yes", f"{sv['damping_active']} (max mu {sv['max_damping']:.3f})",
         sv["damping_active"]),
        ("1 or 2 waypoints restore visibility", "1-2", f"{wp['count']} ({wp['status']}, min margin {wp['min_margin_px']:.1f} px)",
         wp["status"] == "WAYPOINTS" and wp["count"] in (1, 2)),
        ("over a thousand IBVS points -> three configurations", "> 1000 -> 3",
         f"{sv['path_points']} -> {wp['configurations_sent']}", sv["path_points"] > 1000 and wp["configurations_sent"] == 3),
    ]
    return [dict(claim=c, paper=p, measured=m, **{"pass": bool(ok)}) for c, p, m, ok in rows]


def claims_markdown(rows: list[dict]) -> str:
    lines = ["| claim | paper | jaxvis | |", "|---|---|---|---|"]
    lines += [f"| {r['claim']} | {r['paper']} | {r['measured']} | {'pass' if r['pass'] else 'FAIL'} |" for r in rows]
    return "\n".join(lines)


def schemes_markdown(rep: dict) -> str:
    """Per scheme: visible in-limit branches with each lens, and the chosen one."""
    lines = ["| scheme | visible (normal lens) | chosen | margin px | visible (reduced FOV) |", "|---|---|---|---|---|"]
    for s in ALL_SCHEMES:
        a, b = rep["direct"][s], rep["reduced_fov"]["direct"][s]
        lines.append(f"| {s} | {a['visible_branches']} {', '.join(a['visible'])} | {a['chosen_label'] or '-'} | "
                     f"{a['min_margin_px']:.1f} | {b['visible_branches']} {', '.join(b['visible'])} |")
    return "\n".join(lines)
