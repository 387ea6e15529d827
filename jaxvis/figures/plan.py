"""A still figure of one plan: the arm, the camera's frustum and the target in 3D beside the
image view of the target's vertices, from one evaluation of the executed motion.

``plan_figure(robot, cam, scenario, plan, cfg)`` returns the matplotlib figure and its two
axes (a notebook shows it as it is); ``write_plan_figure`` saves it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxvis.figures import image, world
from jaxvis.figures.trajectory import Trajectory, trajectory

#: How a title names the stage that produced a plan.
STAGES = {"direct": "a direct move", "waypoints": "the paper's servo waypoints",
          "branch_waypoints": "branch-aware waypoints", "roadmap": "the visibility roadmap"}


def describe(tr: Trajectory) -> str:
    """One line: status, the stage that planned it, waypoints, scheme, least margin, duration."""
    if not tr.has_path:
        return f"{tr.status}: no path; the start pose, least margin {tr.min_margin_px:.1f} px"
    by = f" ({STAGES.get(tr.method, tr.method)})" if tr.method else ""
    n = tr.waypoints_q.shape[0] - 2
    return (f"{tr.status}{by}: {n} waypoint{'s' if n != 1 else ''}, {tr.scheme} segments, least margin "
            f"{tr.min_margin_px:.1f} px, {float(tr.durations_s.sum()):.2f} s" + workcell(tr))


def workcell(tr: Trajectory) -> str:
    """What the scene does to the motion, for a title ('' without a scene)."""
    if tr.scene is None:
        return ""
    hidden, hit = tr.occluded.any(axis=1), tr.colliding.any(axis=1)
    return (f"\nsight lines blocked in {int(hidden.sum())} of {tr.frames} frames; links hit the workcell in "
            f"{int(hit.sum())} (least clearance {1000 * float(tr.clearance_m.min()):.0f} mm"
            + (f": {tr.nearest})" if tr.nearest else ")"))


def draw_world(ax, tr: Trajectory) -> None:
    """The 3D panel: the arm at the start, each waypoint and the goal, their frusta, the flange's
    path, the target, and the sight line to the vertex of least margin at that moment."""
    world.setup_axes(ax, tr)
    if tr.scene is not None:
        world.draw_scene(ax, tr.scene, *world.bounds(tr))
    world.draw_target(ax, tr.points_base, tr.edges)
    K = tr.arm_waypoints.shape[0]
    for w in range(K):
        color = world.START if w == 0 else world.GOAL if w == K - 1 else world.WAYPOINT
        world.draw_arm(ax, tr.arm_waypoints[w], tr.joint_index, color=color, alpha=1.0 if w == K - 1 else 0.45,
                       width=world.LINK_WIDTH if w == K - 1 else world.LINK_WIDTH * 0.7)
        world.draw_frustum(ax, tr.arm_waypoints[w, -1], tr.frustum_waypoints[w], color)
        if tr.clearance_waypoints_m is not None and (tr.clearance_waypoints_m[w] < 0).any():
            ax.plot(*world.collision_lines(tr.body_waypoints[w], tr.clearance_waypoints_m[w] < 0).T,
                    lw=world.LINK_WIDTH, color=world.HIDDEN, solid_capstyle="round", zorder=5)
    if tr.colliding.any():  # the pose of least clearance, its colliding links marked
        f = int(np.argmin(tr.clearance_m.min(axis=1)))
        world.draw_arm(ax, tr.arm[f], tr.joint_index, color="0.5", alpha=0.6, width=world.LINK_WIDTH * 0.5)
        ax.plot(*world.collision_lines(tr.body[f], tr.colliding[f]).T, lw=world.LINK_WIDTH, color=world.HIDDEN,
                solid_capstyle="round", label=f"a link hits the workcell ({tr.t_s[f]:.2f} s)", zorder=5)
    ax.plot(*tr.flange_path.T, lw=1.2, color=world.ARM, ls="--", label="flange path", zorder=2)
    f, k = tr.least_margin()
    worst = world.BAD if tr.margin[f, k] < 0 else "goldenrod"
    world.draw_frustum(ax, tr.arm[f, -1], tr.frustum[f], worst, lw=0.8, alpha=0.8)
    ax.plot(*np.stack([tr.arm[f, -1], tr.points_base[k]]).T, ":", lw=1.2, color=worst,
            label=f"least margin, vertex {k} at {tr.t_s[f]:.2f} s", zorder=2)
    ax.legend(fontsize=6, loc="upper left")


def plan_figure(robot, cam, scenario, plan, cfg=None, *, scene=None, index: int | None = None,
                title: str | None = None, trajectory_: Trajectory | None = None):
    """The still figure of ``plan`` (from ``jv.plan``, or ``jv.plan_batch`` with ``index``):
    ``(fig, (ax_3d, ax_image))``. ``cfg``: the ``PlanConfig`` it was planned with (default
    ``PlanConfig()``); it sets the schemes' timing and the border. ``scene``: a ``jv.Scene``
    drawn too, with the sight lines it blocks and the links it touches marked (magenta).
    ``trajectory_``: an evaluated ``Trajectory`` to draw instead of evaluating the plan again.
    """
    import matplotlib.pyplot as plt

    tr = (trajectory(robot, cam, scenario, plan, cfg, index=index, scene=scene) if trajectory_ is None
          else trajectory_)
    fig = plt.figure(figsize=(10.0, 4.6))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    axi = fig.add_subplot(1, 2, 2)
    draw_world(ax3, tr)
    image.draw_plan_image(axi, cam, tr, "the camera's image")
    axi.legend(fontsize=6, loc="lower right")
    ax3.view_init(elev=22, azim=-60)
    text = describe(tr) if title is None else f"{title}\n{describe(tr)}"
    fig.suptitle(text, fontsize=10)
    # Room for the title's lines above the panels' own titles.
    fig.subplots_adjust(left=0.0, right=0.98, bottom=0.07, top=0.90 - 0.06 * text.count("\n"), wspace=0.05)
    return fig, (ax3, axi)


def write_plan_figure(path, robot, cam, scenario, plan, cfg=None, **kwargs) -> Path:
    """``plan_figure`` saved as an image file at ``path`` (PNG, PDF, SVG: by its extension)."""
    fig, _ = plan_figure(robot, cam, scenario, plan, cfg, **kwargs)
    return image.save(fig, path)
