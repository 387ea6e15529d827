"""Image trajectories of the target's vertices, in the style of the paper's Figs. 3-6.

Every function takes numpy data and a matplotlib ``Axes`` or writes a PNG; the data come from
``image_path`` (pixels of the points along a joint path: the library's FK and a numpy change
of frame, independent of the planner's visibility kernels, then the camera's projection with
its lens model).
"""

from __future__ import annotations

import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis.batch.pool import built_once
from jaxvis.kinematics.robot import fk
from jaxvis.vision.camera import project


def _fk(robot, q):
    """Flange poses ``(S, 4, 4)`` of joint rows ``q`` ``(S, n)`` (the library's FK, vmapped)."""
    fn = built_once(("figures", "fk"), lambda: jax.jit(jax.vmap(fk, in_axes=(None, 0))))
    return np.asarray(fn(robot, jnp.asarray(q, robot.dtype)), float)


def image_path(robot, cam, scenario, q_path) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``(S, N, 2)`` and depths ``(S, N)`` of the target points along ``q_path`` ``(S, n)``."""
    q_path = np.asarray(q_path, float)
    T_ee_cam = np.asarray(scenario.T_ee_cam, float)
    q0 = np.asarray(scenario.q_initial, float)[None]
    T_base_obj = _fk(robot, q0)[0] @ T_ee_cam @ np.asarray(scenario.T_cam_obj_initial, float)
    P = np.asarray(scenario.points_obj, float)
    Pw = P @ T_base_obj[:3, :3].T + T_base_obj[:3, 3]
    T_base_cam = _fk(robot, q_path) @ T_ee_cam
    R, t = T_base_cam[:, :3, :3], T_base_cam[:, :3, 3]
    pc = np.einsum("sji,skj->ski", R, Pw[None] - t[:, None, :])
    z = pc[..., 2]
    pc = np.concatenate([pc[..., :2], np.where(z > 1e-3, z, 1e-3)[..., None]], -1)
    fn = built_once(("figures", "project"), lambda: jax.jit(project))
    uv = np.asarray(fn(cam, jnp.asarray(pc, cam.fx.dtype))[0], float) if pc.size else np.zeros(pc.shape[:-1] + (2,))
    return uv, z


def linear_path(q0, q1, samples: int = 200) -> np.ndarray:
    s = np.linspace(0.0, 1.0, samples)[:, None]
    return np.asarray(q0, float)[None] * (1 - s) + np.asarray(q1, float)[None] * s


def waypoint_path(waypoints, samples_per_segment: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Joint-linear path through ``waypoints`` ``(K, n)``; returns ``(q (S, n), node indices)``."""
    wp = np.asarray(waypoints, float)
    parts, nodes = [], [0]
    for a, b in zip(wp[:-1], wp[1:]):
        seg = linear_path(a, b, samples_per_segment)
        parts.append(seg if not parts else seg[1:])
        nodes.append(nodes[-1] + (samples_per_segment - 1))
    return np.concatenate(parts), np.asarray(nodes)


def draw_image(ax, cam, uv, depth, border_px: float, title: str = "", nodes=None) -> bool:
    """Image frame, forbidden border, the 8 trajectories (start o, end x, ``nodes`` squares).

    Samples outside the allowed region (or behind the camera) are drawn red. Returns whether
    the whole path stayed in the allowed region.
    """
    W, H, b = float(cam.width), float(cam.height), float(border_px)
    draw_frame(ax, cam, border_px)
    u, v = uv[..., 0], uv[..., 1]
    bad = (u < b) | (u > W - b) | (v < b) | (v > H - b) | (depth <= 1e-3)
    for k in range(uv.shape[1]):
        ax.plot(u[:, k], v[:, k], lw=1.0, color="tab:blue")
        if bad[:, k].any():
            ax.plot(np.where(bad[:, k], u[:, k], np.nan), np.where(bad[:, k], v[:, k], np.nan), lw=1.6, color="tab:red")
    ax.plot(u[0], v[0], "o", ms=4, color="tab:green", label="start")
    ax.plot(u[-1], v[-1], "x", ms=5, color="k", label="goal")
    if nodes is not None and len(nodes) > 2:
        ax.plot(u[nodes[1:-1]].ravel(), v[nodes[1:-1]].ravel(), "s", ms=4, mfc="none", color="tab:orange",
                label="waypoint")
    ok = not bad.any()
    ax.set_title(f"{title}\n{'visible' if ok else 'leaves the view'}", fontsize=9, color="k" if ok else "tab:red")
    image_limits(ax, cam, uv)
    return ok


def save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def image_limits(ax, cam, uv) -> None:
    """Axes limits: the image with a quarter of its width around it, widened to the points
    (at most two images' sizes beyond the border), v pointing down."""
    W, H = float(cam.width), float(cam.height)
    u, v = uv[..., 0][np.isfinite(uv[..., 0])], uv[..., 1][np.isfinite(uv[..., 1])]
    pad = 0.25 * W
    lo_u = max(min(-pad, u.min() - 20 if u.size else -pad), -2 * W)
    hi_u = min(max(W + pad, u.max() + 20 if u.size else W + pad), 3 * W)
    lo_v = max(min(-pad, v.min() - 20 if v.size else -pad), -2 * H)
    hi_v = min(max(H + pad, v.max() + 20 if v.size else H + pad), 3 * H)
    ax.set_xlim(lo_u, hi_u)
    ax.set_ylim(hi_v, lo_v)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)


def draw_frame(ax, cam, border_px: float) -> None:
    """The image rectangle, the allowed region inside the border and, for a distorted lens whose
    model stops short of the corners, the valid radius (dotted): beyond it no point counts."""
    import matplotlib.patches as mpatches

    W, H, b = float(cam.width), float(cam.height), float(border_px)
    ax.add_patch(mpatches.Rectangle((0, 0), W, H, fill=False, lw=1.5, ec="k"))
    ax.add_patch(mpatches.Rectangle((b, b), W - 2 * b, H - 2 * b, fill=False, lw=0.8, ec="0.5", ls="--"))
    if cam.distortion != "none":
        r = float(cam.valid_radius)
        phi = np.linspace(0, 2 * np.pi, 181)
        ring = np.stack([r * np.cos(phi), r * np.sin(phi), np.ones_like(phi)], -1)
        fn = built_once(("figures", "project"), lambda: jax.jit(project))
        uv = np.asarray(fn(cam, jnp.asarray(ring, cam.fx.dtype))[0], float)
        inside = (uv[:, 0] > -W) & (uv[:, 0] < 2 * W) & (uv[:, 1] > -H) & (uv[:, 1] < 2 * H)
        if inside.any():
            ax.plot(np.where(inside, uv[:, 0], np.nan), np.where(inside, uv[:, 1], np.nan), ":", lw=0.8,
                    color="0.4", label="lens model's valid radius")


def draw_plan_image(ax, cam, tr, title: str = "") -> None:
    """The image view of a ``Trajectory``: every vertex's path (red where its margin is negative),
    the start (o), the goal (x), the waypoints (squares) and the least margin (star, with its
    value and time)."""
    draw_frame(ax, cam, tr.border_px)
    u, v = tr.uv[..., 0], tr.uv[..., 1]
    bad = tr.margin < 0
    for k in range(tr.uv.shape[1]):
        ax.plot(u[:, k], v[:, k], lw=1.0, color="tab:blue")
        if bad[:, k].any():
            ax.plot(np.where(bad[:, k], u[:, k], np.nan), np.where(bad[:, k], v[:, k], np.nan), lw=1.6,
                    color="tab:red")
    if tr.occlusion_m is not None and tr.occluded.any():
        hid = tr.occluded
        ax.plot(np.where(hid, u, np.nan).T.ravel(), np.where(hid, v, np.nan).T.ravel(), ".", ms=3, color="magenta",
                label=f"sight line blocked ({int(hid.any(axis=1).sum())} frames)")
    ax.plot(*tr.uv_waypoints[0].T, "o", ms=4, color="tab:green", label="start")
    ax.plot(*tr.uv_waypoints[-1].T, "x", ms=5, color="k", label="goal")
    if tr.uv_waypoints.shape[0] > 2:
        ax.plot(*tr.uv_waypoints[1:-1].reshape(-1, 2).T, "s", ms=4, mfc="none", color="tab:orange", label="waypoint")
    f, k = tr.least_margin()
    ax.plot(u[f, k], v[f, k], "*", ms=11, color="tab:red" if tr.margin[f, k] < 0 else "gold", mec="k", mew=0.6,
            label=f"least margin {tr.margin[f, k]:.1f} px at {tr.t_s[f]:.2f} s", zorder=5)
    image_limits(ax, cam, tr.uv)
    if title:
        ax.set_title(title, fontsize=9)


def check_figure_path(path, what: str = "path") -> Path:
    """Host edge: ``path`` ends in an image type matplotlib writes (png, pdf, svg, ...), in a
    directory that exists or can be made and can be written. Returns it as a ``Path``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    types = FigureCanvasAgg(Figure()).get_supported_filetypes()
    if path.suffix.lower().lstrip(".") not in types:
        raise ValueError(f"{what}: unknown image type {path.suffix or '(none)'!r} in {path}; write one of "
                         f"{', '.join('.' + t for t in sorted(types))}")
    return writable(path, what)


def writable(path, what: str = "path") -> Path:
    """Host edge: ``path`` is no directory, and its directory exists (or can be made) and can be
    written. Returns it as a ``Path``."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{what}: {path} is a directory; give a file name")
    existing = path.parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{what}: cannot write {path} ({existing} is not a writable directory)")
    return path
