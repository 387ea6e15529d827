"""A plan in motion: the arm and its frustum moving in 3D beside the camera's image, one frame
per camera frame of the executed trajectory (``--speed`` times faster, coarsened to a frame
budget), written as GIF (Pillow, always there with matplotlib) or MP4 (where ffmpeg is).

Every frame's numbers come from one evaluation of the trajectory (``figures.trajectory``);
drawing a frame only moves the artists made for the first.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxvis.figures import image, world
from jaxvis.figures.plan import describe
from jaxvis.figures.trajectory import Trajectory, trajectory
from jaxvis.planning.problem import PlanConfig

#: File types an animation is written as, and the matplotlib writer of each.
WRITERS = {".gif": "pillow", ".mp4": "ffmpeg"}
#: Default frame budget: more frames than this sample the motion more coarsely instead.
MAX_FRAMES = 300
#: Seconds the final pose is held at the end (so a looping GIF shows where the motion ends).
HOLD_S = 0.5
#: Figure size (inches) and resolution of an animation: small files, legible labels.
SIZE_IN, DPI = (8.4, 3.9), 80


def check_path(path, what: str = "path") -> Path:
    """Host edge: ``path`` must end in a known extension whose writer is installed, in a
    directory that exists or can be made and can be written. Returns it as a ``Path``."""
    from matplotlib import animation

    path = Path(path)
    ext = path.suffix.lower()
    if ext not in WRITERS:
        raise ValueError(f"{what}: unknown extension {path.suffix or '(none)'!r} in {path}; write "
                         f"{' or '.join(WRITERS)}")
    if not animation.writers.is_available(WRITERS[ext]):
        raise ValueError(f"{what}: {ext} needs {WRITERS[ext]}, which is not installed here; write .gif "
                         f"(Pillow) instead")
    return image.writable(path, what)


def _hits(tr: Trajectory, f: int) -> np.ndarray:
    """Frame ``f``'s colliding body capsules as a polyline (empty without a scene)."""
    if tr.body is None:
        return np.full((1, 3), np.nan)
    return world.collision_lines(tr.body[f], tr.colliding[f])


def _polyline(uv: np.ndarray, edges) -> np.ndarray:
    """The target's edges in the image as one NaN-separated polyline ``(3 E, 2)``."""
    if not edges:
        return np.empty((0, 2))
    e = np.asarray(edges)
    out = np.full((len(e), 3, 2), np.nan)
    out[:, 0], out[:, 1] = uv[e[:, 0]], uv[e[:, 1]]
    return out.reshape(-1, 2)


class _Movie:
    """The figure of an animation and the artists that move: ``update(f)`` shows frame ``f``."""

    def __init__(self, cam, tr: Trajectory, fps: float, hold_s: float, title: str | None):
        import matplotlib.pyplot as plt

        self.tr, self.fps = tr, fps
        F = tr.frames
        self.order = list(range(F)) + [F - 1] * int(round(hold_s * fps))
        self.fig = fig = plt.figure(figsize=SIZE_IN)
        ax3 = fig.add_subplot(1, 2, 1, projection="3d")
        axi = fig.add_subplot(1, 2, 2)
        world.setup_axes(ax3, tr)
        ax3.view_init(elev=22, azim=-60)
        if tr.scene is not None:
            world.draw_scene(ax3, tr.scene, *world.bounds(tr))
        world.draw_target(ax3, tr.points_base, tr.edges)
        self.K = K = tr.arm_waypoints.shape[0]
        for w in (0, K - 1):
            world.draw_arm(ax3, tr.arm_waypoints[w], tr.joint_index, color=world.START if w == 0 else world.GOAL,
                           alpha=0.25, width=world.LINK_WIDTH * 0.6)
        self.arm = world.draw_arm(ax3, tr.arm[0], tr.joint_index)
        self.frustum = world.draw_frustum(ax3, tr.arm[0, -1], tr.frustum[0], world.ARM)
        (self.path3,) = ax3.plot(*tr.flange_path[:1].T, lw=1.0, ls="--", color=world.ARM)
        (self.hits,) = ax3.plot(*_hits(tr, 0).T, lw=world.LINK_WIDTH,
                                color=world.HIDDEN, solid_capstyle="round")
        image.draw_frame(axi, cam, tr.border_px)
        if K > 2:
            axi.plot(*tr.uv_waypoints[1:-1].reshape(-1, 2).T, "s", ms=3, mfc="none", color=world.WAYPOINT)
        axi.plot(*tr.uv_waypoints[-1].T, "x", ms=4, color="k")
        self.trails = [axi.plot([], [], lw=0.8, color="tab:blue", alpha=0.5)[0] for _ in range(tr.uv.shape[1])]
        (self.box,) = axi.plot([], [], lw=1.2, color="tab:purple")
        self.dots = axi.scatter(tr.uv[0, :, 0], tr.uv[0, :, 1], s=14, zorder=5)
        image.image_limits(axi, cam, tr.uv)
        self.text = axi.text(0.02, 0.02, "", transform=axi.transAxes, fontsize=8, va="bottom",
                             bbox=dict(fc="white", ec="0.7", alpha=0.85))
        self.played_at = tr.step_s * fps
        text = ((f"{title}\n" if title else "") + describe(tr)
                + (f"; played at {self.played_at:.2g}x" if abs(self.played_at - 1.0) > 1e-6 else ""))
        fig.suptitle(text, fontsize=9)
        fig.subplots_adjust(left=0.0, right=0.98, bottom=0.06, top=0.93 - 0.05 * text.count("\n"), wspace=0.05)
        self.moving = [*self.arm, self.frustum, self.path3, self.hits, *self.trails, self.box, self.dots, self.text]

    def update(self, f: int) -> list:
        tr = self.tr
        world.move_arm(self.arm, tr.arm[f], tr.joint_index)
        world.move_frustum(self.frustum, tr.arm[f, -1], tr.frustum[f])
        self.path3.set_data_3d(*tr.flange_path[: f + 1].T)
        self.hits.set_data_3d(*_hits(tr, f).T)
        m = tr.margin[f]
        bad = m < 0
        hidden = tr.occluded[f]
        self.frustum.set_color(world.BAD if bad.any() else world.ARM)
        for k, line in enumerate(self.trails):
            line.set_data(tr.uv[: f + 1, k, 0], tr.uv[: f + 1, k, 1])
        self.box.set_data(*_polyline(tr.uv[f], tr.edges).T)
        self.box.set_color(world.BAD if bad.any() else "tab:purple")
        self.dots.set_offsets(tr.uv[f])
        self.dots.set_color(np.where(hidden, world.HIDDEN, np.where(bad, world.BAD, "tab:green")).tolist())
        self.text.set_text(f"t = {tr.t_s[f]:.2f} s   segment {tr.segment[f] + 1}/{self.K - 1}\n"
                           f"margin {m.min():.1f} px (vertex {int(np.argmin(m))})"
                           + (f"\n{int(bad.sum())} vert{'ices' if bad.sum() > 1 else 'ex'} outside" if bad.any() else "")
                           + (f"\n{int(hidden.sum())} hidden by the workcell" if hidden.any() else "")
                           + ("\na link hits the workcell" if tr.colliding[f].any() else ""))
        return self.moving

    def images(self, dpi: float):
        """Every distinct frame as an RGB array ``(H, W, 3)`` uint8: the still parts drawn once,
        then per frame only the moving artists over a copy of them (a full redraw of the 3D
        axes per frame took four times as long)."""
        self.fig.set_dpi(dpi)
        for a in self.moving:
            a.set_animated(True)
        canvas = self.fig.canvas
        canvas.draw()
        background = canvas.copy_from_bbox(self.fig.bbox)
        for f in range(self.tr.frames):
            canvas.restore_region(background)
            self.update(f)
            for a in self.moving:
                a.axes.draw_artist(a)
            yield np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _trajectory(robot, cam, scenario, plan, cfg, index, speed, max_frames, trajectory_, scene):
    if not max_frames >= 2:
        raise ValueError(f"max_frames: need at least 2, got {max_frames}")
    if trajectory_ is not None:
        return trajectory_
    return trajectory(robot, cam, scenario, plan, cfg, index=index, frames=int(max_frames), speed=speed, scene=scene)


def animate_plan(robot, cam, scenario, plan, cfg=None, *, scene=None, index: int | None = None, speed: float = 1.0,
                 max_frames: int = MAX_FRAMES, hold_s: float = HOLD_S, title: str | None = None,
                 trajectory_: Trajectory | None = None):
    """The animation of ``plan`` (from ``jv.plan``, or ``jv.plan_batch`` with ``index``): a
    ``matplotlib.animation.FuncAnimation`` (a notebook shows it with ``to_jshtml()``) whose
    ``trajectory`` attribute is the evaluated motion, ``fps`` its playback rate and
    ``frame_count`` its frames. Frames fall every ``speed / cfg.fps`` s of the motion and play
    at ``cfg.fps`` (``speed`` times real time), at most ``max_frames`` of them (a longer motion
    is sampled more coarsely and plays faster), then the final pose for ``hold_s`` s.
    ``scene``: a ``jv.Scene`` drawn too; vertices it hides and links it touches turn magenta.
    ``trajectory_``: an evaluated ``Trajectory`` (``trajectory(..., speed=, frames=)``) to draw.
    """
    from matplotlib import animation

    cfg = PlanConfig() if cfg is None else cfg
    if not hold_s >= 0:
        raise ValueError(f"hold_s: need a duration >= 0 s, got {hold_s}")
    tr = _trajectory(robot, cam, scenario, plan, cfg, index, speed, max_frames, trajectory_, scene)
    movie = _Movie(cam, tr, float(cfg.fps), hold_s, title)
    anim = animation.FuncAnimation(movie.fig, movie.update, frames=movie.order, interval=1000.0 / movie.fps,
                                   blit=False, repeat=True)
    anim.trajectory, anim.fps, anim.frame_count, anim.played_at = tr, movie.fps, len(movie.order), movie.played_at
    return anim


def _write_gif(path: Path, frames: list, order: list, fps: float) -> None:
    from PIL import Image

    # One palette for the whole film (from the first frame and the last, which between them
    # hold every colour drawn), so unchanged pixels stay equal and Pillow stores only changes.
    probe = Image.fromarray(np.concatenate([frames[0], frames[-1]], axis=0))
    palette = probe.quantize(colors=96, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    # The hold is the last frame shown longer (Pillow would merge repeated frames anyway). A GIF
    # counts time in 10 ms steps: each frame ends on the step nearest its true end, so 30 fps
    # plays as 30, 40, 30, ... ms and keeps time instead of running 10 % fast.
    ends = np.arange(1, len(frames) + 1) * (1000.0 / fps)
    ends[-1] += (len(order) - len(frames)) * 1000.0 / fps
    ticks = np.round(ends / 10.0).astype(int) * 10
    durations = np.diff(ticks, prepend=0).tolist()
    images[0].save(path, save_all=True, append_images=images[1:], duration=durations, loop=0, optimize=False,
                   disposal=1)


def _write_mp4(path: Path, frames: list, order: list, fps: float) -> None:
    import subprocess

    import matplotlib

    h, w = frames[0].shape[:2]
    h2, w2 = h - h % 2, w - w % 2  # yuv420p needs even sizes
    cmd = [matplotlib.rcParams["animation.ffmpeg_path"], "-y", "-loglevel", "error", "-f", "rawvideo",
           "-pix_fmt", "rgb24", "-s", f"{w2}x{h2}", "-r", f"{fps:g}", "-i", "-", "-pix_fmt", "yuv420p",
           "-vcodec", "libx264", str(path)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    for f in order:
        proc.stdin.write(np.ascontiguousarray(frames[f][:h2, :w2]).tobytes())
    _, err = proc.communicate()
    if proc.returncode:
        raise RuntimeError(f"ffmpeg failed writing {path}: {err.decode(errors='replace').strip()}")


def write_animation(path, robot, cam, scenario, plan, cfg=None, *, scene=None, index: int | None = None,
                    speed: float = 1.0,
                    max_frames: int = MAX_FRAMES, hold_s: float = HOLD_S, title: str | None = None,
                    trajectory_: Trajectory | None = None) -> dict:
    """``animate_plan``'s film written to ``path`` (``.gif``, or ``.mp4`` where ffmpeg is
    installed): ``{"path", "frames", "bytes", "played_at", "duration_s"}``: the distinct frames
    (a GIF shows the last one ``hold_s`` longer; an MP4 repeats it), the file's size,
    the playback speed against real time (``speed`` unless the frame budget made it faster)
    and the film's length."""
    import matplotlib.pyplot as plt

    path = check_path(path)
    cfg = PlanConfig() if cfg is None else cfg
    if not hold_s >= 0:
        raise ValueError(f"hold_s: need a duration >= 0 s, got {hold_s}")
    tr = _trajectory(robot, cam, scenario, plan, cfg, index, speed, max_frames, trajectory_, scene)
    movie = _Movie(cam, tr, float(cfg.fps), hold_s, title)
    try:
        frames = list(movie.images(DPI))
    finally:
        plt.close(movie.fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    (_write_gif if path.suffix.lower() == ".gif" else _write_mp4)(path, frames, movie.order, movie.fps)
    return {"path": path, "frames": len(frames), "bytes": path.stat().st_size, "played_at": movie.played_at,
            "duration_s": len(movie.order) / movie.fps}
