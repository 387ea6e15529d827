"""The 3D view of a plan: the arm as its links, the camera's frustum, the target box, the
flange's path and the floor, drawn on a matplotlib ``Axes3D`` from a ``Trajectory``.

Each ``draw_*`` returns the artists it made, so an animation moves them (``set_data_3d``)
instead of drawing anew every frame.
"""

from __future__ import annotations

import numpy as np

from jaxvis.vision.target import BOX_EDGES, box_vertices

#: Colours: the start, the waypoints, the goal, the moving arm, a violation.
START, WAYPOINT, GOAL, ARM, BAD = "tab:green", "tab:orange", "0.15", "tab:blue", "tab:red"
#: Drawn width of a link (points): a capsule seen from afar.
LINK_WIDTH = 6.0


def draw_arm(ax, points: np.ndarray, joint_index, color=ARM, alpha: float = 1.0, width: float = LINK_WIDTH):
    """One pose of the arm: ``points`` ``(P, 3)`` (``Trajectory.arm[f]``) as round-capped thick
    links, the joints as dots and the camera mount thinner; returns ``(links, joints, mount)``."""
    body = points[:-1]
    (links,) = ax.plot(*body.T, lw=width, color=color, alpha=alpha, solid_capstyle="round", zorder=3)
    j = points[np.asarray(joint_index)]
    (joints,) = ax.plot(*j.T, "o", ms=width * 0.6, color="0.2", alpha=alpha, zorder=4)
    (mount,) = ax.plot(*points[-2:].T, lw=width * 0.5, color="0.35", alpha=alpha, zorder=3)
    return links, joints, mount


def move_arm(artists, points: np.ndarray, joint_index) -> None:
    links, joints, mount = artists
    links.set_data_3d(*points[:-1].T)
    joints.set_data_3d(*points[np.asarray(joint_index)].T)
    mount.set_data_3d(*points[-2:].T)


def _frustum_lines(centre: np.ndarray, rim: np.ndarray) -> np.ndarray:
    """The frustum as one polyline (NaN-separated): the rim closed, then the four corner rays."""
    n = rim.shape[0] // 4
    parts = [np.vstack([rim, rim[:1]])]
    for c in range(4):
        parts += [np.full((1, 3), np.nan), np.vstack([centre, rim[c * n]])]
    return np.vstack(parts)


def draw_frustum(ax, centre: np.ndarray, rim: np.ndarray, color, lw: float = 1.0, alpha: float = 0.9):
    """The camera's view at one pose: the image border's rays from ``centre`` to ``rim``
    (``Trajectory.frustum[f]``); returns the line."""
    (line,) = ax.plot(*_frustum_lines(centre, rim).T, lw=lw, color=color, alpha=alpha, zorder=2)
    return line


def move_frustum(line, centre: np.ndarray, rim: np.ndarray) -> None:
    line.set_data_3d(*_frustum_lines(centre, rim).T)


def draw_target(ax, points_base: np.ndarray, edges, color="tab:purple"):
    """The target's points and, for boxes, their edges."""
    for i, j in edges:
        ax.plot(*points_base[[i, j]].T, lw=1.2, color=color, zorder=2)
    ax.plot(*points_base.T, "o", ms=2.5, color=color, zorder=2)


def draw_floor(ax, lo: np.ndarray, hi: np.ndarray, z: float) -> None:
    """A light grid at height ``z`` under the drawn volume ``[lo, hi]``."""
    xs = np.linspace(lo[0], hi[0], 7)
    ys = np.linspace(lo[1], hi[1], 7)
    for x in xs:
        ax.plot([x, x], [ys[0], ys[-1]], [z, z], lw=0.4, color="0.8", zorder=0)
    for y in ys:
        ax.plot([xs[0], xs[-1]], [y, y], [z, z], lw=0.4, color="0.8", zorder=0)


def bounds(tr) -> tuple[np.ndarray, np.ndarray]:
    """A cube ``(lo, hi)`` holding the arm at every frame and waypoint, the frusta and the target."""
    pts = np.concatenate([tr.arm.reshape(-1, 3), tr.arm_waypoints.reshape(-1, 3), tr.points_base,
                          tr.frustum_waypoints.reshape(-1, 3)])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(0), pts.max(0)
    mid, half = (lo + hi) / 2, 0.55 * float(np.max(hi - lo))
    return mid - half, mid + half


def setup_axes(ax, tr, title: str = "") -> None:
    """Equal-scale limits around the whole motion, the floor under it, quiet ticks."""
    lo, hi = bounds(tr)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect((1, 1, 1))
    draw_floor(ax, lo, hi, 0.0 if lo[2] <= 0.0 <= hi[2] else float(lo[2]))  # the base's plane where in view
    ax.set_xlabel("x (m)", fontsize=7, labelpad=-6)
    ax.set_ylabel("y (m)", fontsize=7, labelpad=-6)
    ax.set_zlabel("z (m)", fontsize=7, labelpad=-6)
    ax.tick_params(labelsize=6, pad=-2)
    if title:
        ax.set_title(title, fontsize=9)


#: Colour of what the workcell hides or hits: occluded sight lines, colliding links.
HIDDEN = "magenta"


def _box_lines(T: np.ndarray, half: np.ndarray) -> np.ndarray:
    """A posed box's 12 edges as one NaN-separated polyline (``box_vertices``' order)."""
    p = np.asarray(box_vertices(np.zeros(3), 2 * np.asarray(half)), float) @ T[:3, :3].T + T[:3, 3]
    parts = []
    for i, j in BOX_EDGES:
        parts += [p[[i, j]], np.full((1, 3), np.nan)]
    return np.vstack(parts)


def draw_scene(ax, scene, lo: np.ndarray, hi: np.ndarray) -> None:
    """The workcell: boxes as wireframes, spheres as three great circles, capsules as their
    axis drawn wide, the table top as a translucent plane over the drawn area."""
    for T, h in zip(np.asarray(scene.box_poses), np.asarray(scene.box_half_extents)):
        ax.plot(*_box_lines(T, h).T, lw=1.0, color="saddlebrown", zorder=1)
    phi = np.linspace(0, 2 * np.pi, 49)
    for c, r in zip(np.asarray(scene.sphere_centres), np.asarray(scene.sphere_radii)):
        for a, b in ((0, 1), (0, 2), (1, 2)):
            ring = np.tile(c, (phi.size, 1))
            ring[:, a] += r * np.cos(phi)
            ring[:, b] += r * np.sin(phi)
            ax.plot(*ring.T, lw=0.8, color="saddlebrown", zorder=1)
    for e, r in zip(np.asarray(scene.capsule_ends), np.asarray(scene.capsule_radii)):
        ax.plot(*e.T, lw=max(2.0, 200 * float(r)), color="saddlebrown", alpha=0.35, solid_capstyle="round")
    z = float(scene.table_z)
    if np.isfinite(z) and lo[2] <= z <= hi[2]:
        xx, yy = np.meshgrid([lo[0], hi[0]], [lo[1], hi[1]])
        ax.plot_surface(xx, yy, np.full_like(xx, z), color="tan", alpha=0.25, linewidth=0, shade=False)


def collision_lines(body: np.ndarray, colliding: np.ndarray) -> np.ndarray:
    """The colliding body capsules of one pose (axes ``body`` ``(C, 2, 3)``, ``colliding``
    ``(C,)``; ``Trajectory.body``) as one NaN-separated polyline (empty where none collides)."""
    parts = []
    for i in np.nonzero(colliding)[0]:
        parts += [body[i], np.full((1, 3), np.nan)]
    return np.vstack(parts) if parts else np.full((1, 3), np.nan)
