"""Seeing a plan: the executed motion a figure draws against the kinematics and the projection,
the still figure, the animation read back with Pillow, and the command line's checks."""

from __future__ import annotations

import dataclasses

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from helpers import np_body_segments, np_dh_frames, np_fk, np_trans, ref_box_edges  # noqa: E402
from PIL import Image  # noqa: E402

import jaxvis as jv  # noqa: E402
from jaxvis import figures  # noqa: E402
from jaxvis.cli.main import main  # noqa: E402
from jaxvis.figures import animation  # noqa: E402
from jaxvis.figures.trajectory import trajectory  # noqa: E402


def make_plan(waypoints, status=jv.Status.WAYPOINTS, method=jv.Method.WAYPOINTS, slots: int = 9) -> jv.Plan:
    """A ``Plan`` through ``waypoints`` ``(K, n)`` (start, interior, goal) without planning: the
    figures read only its path and labels."""
    wp = np.asarray(waypoints, float)
    full = np.concatenate([wp, np.repeat(wp[-1:], slots - wp.shape[0], 0)])
    fields = {f: np.asarray(0) for f in jv.Plan._fields}
    fields.update(status=np.asarray(int(status)), paper_status=np.asarray(int(status)), method=np.asarray(int(method)),
                  waypoints=full, n_waypoints=np.asarray(wp.shape[0] - 2), scheme=np.asarray(0),
                  q_goal=wp[-1], segment_margin=np.full(slots - 1, np.inf), min_margin=np.asarray(0.0))
    return jv.Plan(**fields)


@pytest.fixture(scope="module")
def paper():
    robot, cam, sc, cfg = jv.scenarios.paper(reduced_fov=True)
    q0 = np.asarray(sc.q_initial)
    goal = np.radians([-31.8, -38.5, -98.0, -155.2, 19.6, 62.8])
    mid = np.radians([-3.3, -42.0, -63.8, -165.2, 41.4, 22.2])
    return robot, cam, sc, cfg, make_plan([q0, mid, goal])


@pytest.fixture(scope="module")
def still(paper):
    robot, cam, sc, cfg, plan = paper
    return trajectory(robot, cam, sc, plan, cfg)


def test_the_drawn_arm_is_the_kinematics(paper, still):
    robot, cam, sc, cfg, plan = paper
    tr = still
    assert tr.frames == figures.trajectory.STILL_FRAMES and tr.has_path
    for f in (0, 57, tr.frames - 1):
        frames = np_dh_frames(robot, tr.q[f])
        np.testing.assert_allclose(tr.arm[f, tr.joint_index], frames[:, :3, 3], atol=1e-9)
        T_flange = frames[-1] @ np.asarray(robot.T_tool)
        np.testing.assert_allclose(tr.flange_path[f], T_flange[:3, 3], atol=1e-9)
        np.testing.assert_allclose(tr.arm[f, -1], (T_flange @ np.asarray(sc.T_ee_cam))[:3, 3], atol=1e-9)
    # The DH offsets drawn as corners: the A465's shoulder sits d1 above the base.
    np.testing.assert_allclose(tr.arm[0, 1], [0.0, 0.0, float(robot.d[0])], atol=1e-12)
    for w in range(3):
        np.testing.assert_allclose(tr.arm_waypoints[w, tr.joint_index], np_dh_frames(robot, tr.waypoints_q[w])[:, :3, 3],
                                   atol=1e-9)


def test_the_motion_runs_the_plan_in_time(paper, still):
    robot, cam, sc, cfg, plan = paper
    tr = still
    wp = np.asarray(plan.waypoints)[:3]
    np.testing.assert_allclose(tr.q[0], wp[0], atol=1e-12)
    np.testing.assert_allclose(tr.q[-1], wp[2], atol=1e-12)
    # Linear segments at the speed limit: each lasts its slowest joint's |dq| / qd_max.
    qd = np.asarray(robot.qd_max)
    expect = [np.max(np.abs(wp[k + 1] - wp[k]) / qd) for k in range(2)]
    np.testing.assert_allclose(tr.durations_s, expect, rtol=1e-12)
    np.testing.assert_allclose(tr.t_s[-1], sum(expect), rtol=1e-12)
    np.testing.assert_allclose(np.diff(tr.t_s), sum(expect) / (tr.frames - 1), rtol=1e-9)
    # Joint-linear within each segment: the waypoint is passed where the first segment ends.
    f = np.searchsorted(tr.t_s, expect[0])
    s = (tr.t_s[f] - expect[0]) / expect[1]
    np.testing.assert_allclose(tr.q[f], wp[1] + s * (wp[2] - wp[1]), atol=1e-9)
    assert tr.segment[0] == 0 and tr.segment[-1] == 1


def test_the_image_is_the_projection_of_the_target(paper, still):
    robot, cam, sc, cfg, plan = paper
    tr = still
    T_base_obj = np.asarray(jv.fk(robot, sc.q_initial)) @ np.asarray(sc.T_ee_cam) @ np.asarray(sc.T_cam_obj_initial)
    P = np.asarray(sc.points_obj) @ T_base_obj[:3, :3].T + T_base_obj[:3, 3]
    np.testing.assert_allclose(tr.points_base, P, atol=1e-12)
    for f in (0, 100, tr.frames - 1):
        T_base_cam = np_dh_frames(robot, tr.q[f])[-1] @ np.asarray(robot.T_tool) @ np.asarray(sc.T_ee_cam)
        pc = (P - T_base_cam[:3, 3]) @ T_base_cam[:3, :3]
        uv = np.stack([float(cam.fx) * pc[:, 0] / pc[:, 2] + float(cam.cx),
                       float(cam.fy) * pc[:, 1] / pc[:, 2] + float(cam.cy)], -1)
        np.testing.assert_allclose(tr.uv[f], uv, atol=1e-7)
        np.testing.assert_allclose(tr.depth[f], pc[:, 2], atol=1e-12)
        b, W, H = cfg.border_px, float(cam.width), float(cam.height)
        margin = np.minimum.reduce([uv[:, 0] - b, W - b - uv[:, 0], uv[:, 1] - b, H - b - uv[:, 1]])
        np.testing.assert_allclose(tr.margin[f], margin, atol=1e-7)
    # The frustum's rim is the image border seen at the target's depth: it projects onto it.
    rim = tr.frustum_waypoints[0]
    T = tr.T_base_cam_waypoints[0]
    pc = (rim - T[:3, 3]) @ T[:3, :3]
    u, v = float(cam.fx) * pc[:, 0] / pc[:, 2] + float(cam.cx), float(cam.fy) * pc[:, 1] / pc[:, 2] + float(cam.cy)
    on_edge = np.minimum.reduce([np.abs(u), np.abs(u - float(cam.width)), np.abs(v), np.abs(v - float(cam.height))])
    assert on_edge.max() < 1e-6


@pytest.mark.slow
def test_a_distorted_lens_is_drawn_as_it_images(paper):
    robot, cam, sc, cfg, plan = paper
    barrel = cam.with_distortion("plumb_bob", (-0.25, 0.06, 0.0, 0.0, 0.0))
    tr = trajectory(robot, barrel, sc, plan, cfg, frames=16)
    pc = (tr.points_base - tr.T_base_cam[5, :3, 3]) @ tr.T_base_cam[5, :3, :3]
    uv, _ = jv.project(barrel, pc)
    np.testing.assert_allclose(tr.uv[5], np.asarray(uv), atol=1e-7)
    pin = trajectory(robot, cam, sc, plan, cfg, frames=16)
    c = np.array([float(cam.cx), float(cam.cy)])
    # The barrel pulls every point towards the centre, by pixels here.
    assert (np.linalg.norm(tr.uv[5] - c, axis=1) < np.linalg.norm(pin.uv[5] - c, axis=1) - 0.5).all()


def test_the_still_figure_shows_the_waypoint_and_the_least_margin(paper, still):
    robot, cam, sc, cfg, plan = paper
    fig, (ax3, axi) = figures.plan_figure(robot, cam, sc, plan, cfg, trajectory_=still)
    lines = {ln.get_label(): ln for ln in axi.get_lines()}
    np.testing.assert_allclose(np.stack(lines["waypoint"].get_data(), -1), still.uv_waypoints[1], atol=1e-9)
    f, k = still.least_margin()
    star = next(ln for name, ln in lines.items() if name.startswith("least margin"))
    np.testing.assert_allclose(np.ravel(star.get_data()), still.uv[f, k], atol=1e-9)
    assert f"{still.margin[f, k]:.1f} px" in star.get_label()
    # In 3D: the arm at the start, the waypoint and the goal, each with its frustum.
    arms = [ln for ln in ax3.get_lines() if ln.get_linewidth() >= 4]
    assert len(arms) == 3
    for ln, w in zip(arms, range(3)):
        np.testing.assert_allclose(np.stack(ln.get_data_3d(), -1), still.arm_waypoints[w, :-1], atol=1e-9)
    assert "1 waypoint," in fig._suptitle.get_text()
    import matplotlib.pyplot as plt

    plt.close(fig)


@pytest.mark.slow
def test_a_plan_without_a_path_shows_the_start_pose(paper, tmp_path):
    robot, cam, sc, cfg, plan = paper
    failed = plan._replace(status=np.asarray(int(jv.Status.NOT_VISIBLE_AT_ENDS)),
                           paper_status=np.asarray(int(jv.Status.NOT_VISIBLE_AT_ENDS)),
                           method=np.asarray(int(jv.Method.NONE)), waypoints=np.full_like(plan.waypoints, np.nan))
    tr = trajectory(robot, cam, sc, failed, cfg, frames=8)
    assert not tr.has_path and tr.frames == 1
    np.testing.assert_allclose(tr.q[0], np.asarray(sc.q_initial), atol=0)
    path = figures.write_plan_figure(tmp_path / "failed.png", robot, cam, sc, failed, cfg, trajectory_=tr)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    film = figures.write_animation(tmp_path / "failed.gif", robot, cam, sc, failed, cfg, trajectory_=tr)
    with Image.open(film["path"]) as im:  # the start pose, held
        assert im.n_frames == film["frames"] == 1 and im.info["duration"] >= 500


def test_a_batch_of_plans_is_drawn_by_index(paper, still):
    robot, cam, sc, cfg, plan = paper
    other = plan._replace(n_waypoints=np.asarray(0), waypoints=np.repeat(np.asarray(plan.waypoints)[2:3], 9, 0))
    batch = jv.Plan(*[np.stack([a, b]) for a, b in zip(other, plan)])
    scs = jv.Scenario(*[np.stack([np.asarray(x)] * 2) for x in dataclasses.astuple(sc)])
    tr = trajectory(robot, cam, scs, batch, cfg, index=1)
    np.testing.assert_array_equal(tr.uv, still.uv)
    with pytest.raises(ValueError, match="index="):
        trajectory(robot, cam, scs, batch, cfg)


@pytest.mark.slow
def test_the_animation_is_written_frame_by_frame(paper, tmp_path):
    robot, cam, sc, cfg, plan = paper
    info = figures.write_animation(tmp_path / "plan.gif", robot, cam, sc, plan, cfg, speed=0.5, max_frames=300)
    tr = trajectory(robot, cam, sc, plan, cfg, speed=0.5, frames=300)
    # One frame every speed / fps seconds of the motion, then the final pose.
    expect = int(np.floor(tr.t_s[-1] / (0.5 / float(cfg.fps)) - 1e-9)) + 2
    assert info["frames"] == tr.frames == expect and info["played_at"] == pytest.approx(0.5)
    with Image.open(info["path"]) as im:
        assert im.format == "GIF" and im.n_frames == info["frames"]
        total = 0
        for k in range(im.n_frames):
            im.seek(k)
            total += im.info["duration"]
        size = im.size
    assert total == pytest.approx(1000 * (info["frames"] + animation.HOLD_S * float(cfg.fps)) / float(cfg.fps), abs=15)
    assert size == (int(animation.SIZE_IN[0] * animation.DPI), int(animation.SIZE_IN[1] * animation.DPI))
    assert 10_000 < info["bytes"] < 5e6
    # Past the frame budget the motion is sampled more coarsely and plays faster.
    capped = figures.write_animation(tmp_path / "capped.gif", robot, cam, sc, plan, cfg, speed=0.01, max_frames=40,
                                     hold_s=0.0)
    assert capped["frames"] == 40 and capped["played_at"] > 0.01
    with Image.open(capped["path"]) as im:
        assert im.n_frames == 40


def test_the_animation_moves_the_arm_and_the_image(paper):
    robot, cam, sc, cfg, plan = paper
    anim = figures.animate_plan(robot, cam, sc, plan, cfg, speed=1.0)
    assert anim.frame_count == anim.trajectory.frames + round(animation.HOLD_S * float(cfg.fps))
    movie = anim._func.__self__
    for f in (0, anim.trajectory.frames - 1):
        movie.update(f)
        np.testing.assert_allclose(np.stack(movie.arm[0].get_data_3d(), -1), anim.trajectory.arm[f, :-1], atol=1e-9)
        np.testing.assert_allclose(movie.dots.get_offsets(), anim.trajectory.uv[f], atol=1e-9)
    import matplotlib.pyplot as plt

    anim._draw_was_started = True  # drawn by hand above; no warning that it never rendered
    plt.close(anim._fig)


@pytest.mark.parametrize("flags, message", [
    (["--animate", "plan.avi"], r"--animate: unknown extension '\.avi'"),
    (["--animate", "plan"], r"--animate: unknown extension '\(none\)'"),
    (["--animate", "afile/plan.gif"], r"--animate: cannot write"),
    (["--figure", "plan.xyz"], r"--figure: unknown image type '\.xyz'"),
    (["--image-figure", "afile/i.png"], r"--image-figure: cannot write"),
    (["--animate", "plan.gif", "--speed", "0"], r"--speed: need a playback factor > 0"),
    (["--animate", "plan.gif", "--max-frames", "1"], r"--max-frames: need at least 2"),
    (["--speed", "2"], r"--speed and --max-frames set how to animate: add --animate"),
])
def test_bad_figure_arguments_fail_before_planning(flags, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("a file, not a directory")
    assert main(["plan", "--no-compile-cache", *flags]) == 2
    import re

    assert re.search(message, capsys.readouterr().err)


def test_mp4_needs_ffmpeg(tmp_path):
    from matplotlib import animation as mpl_animation

    if mpl_animation.writers.is_available("ffmpeg"):
        assert animation.check_path(tmp_path / "a.mp4") == tmp_path / "a.mp4"
    else:
        with pytest.raises(ValueError, match=r"\.mp4 needs ffmpeg, which is not installed here; write \.gif"):
            animation.check_path(tmp_path / "a.mp4")


def test_mp4_frames_reach_the_encoder_whole(paper, tmp_path, monkeypatch):
    """The MP4 path pipes raw RGB frames to ffmpeg; a stand-in encoder counts the bytes."""
    import matplotlib as mpl

    fake = tmp_path / "ffmpeg"
    fake.write_text('#!/bin/sh\nfor a; do out="$a"; done\nwc -c > "$out"\n')
    fake.chmod(0o755)
    monkeypatch.setitem(mpl.rcParams, "animation.ffmpeg_path", str(fake))
    robot, cam, sc, cfg, plan = paper
    info = figures.write_animation(tmp_path / "plan.mp4", robot, cam, sc, plan, cfg, speed=1.0, hold_s=0.2)
    w, h = int(animation.SIZE_IN[0] * animation.DPI), int(animation.SIZE_IN[1] * animation.DPI)
    shown = info["frames"] + round(0.2 * float(cfg.fps))  # an MP4 repeats the last frame for the hold
    assert int(info["path"].read_text()) == shown * (w - w % 2) * (h - h % 2) * 3


def _segment_hits_box(a, b, T, half) -> bool:
    """Slab test (numpy): does the segment a -> b pass through the box ``T``, ``half``?"""
    R, t = T[:3, :3], T[:3, 3]
    p, d = R.T @ (a - t), R.T @ (b - a)
    lo, hi = 0.0, 1.0
    for k in range(3):
        if abs(d[k]) < 1e-15:
            if abs(p[k]) > half[k]:
                return False
            continue
        t0, t1 = sorted(((-half[k] - p[k]) / d[k], (half[k] - p[k]) / d[k]))
        lo, hi = max(lo, t0), min(hi, t1)
        if lo > hi:
            return False
    return True


@pytest.fixture(scope="module")
def cell(paper, still):
    """A 4 cm box on vertex 0's sight line at the start (the only thing that blocks sight lines:
    self-occlusion off), and a table top 3 cm under the shoulder joint."""
    robot, cam, sc, cfg, plan = paper
    T = np.eye(4)
    T[:3, 3] = 0.5 * (still.arm[0, -1] + still.points_base[0])
    scene = jv.Scene.create(boxes=[(T, (0.04, 0.04, 0.04))], table_z=0.3, dtype=np.float64, self_occlusion=False,
                            target_is_obstacle=False)
    return scene, trajectory(robot, cam, sc, plan, cfg, scene=scene, frames=64)


@pytest.mark.slow
def test_the_workcell_blocks_sight_lines_and_touches_links(paper, cell):
    robot, cam, sc, cfg, plan = paper
    scene, tr = cell
    T, half = np.asarray(scene.box_poses[0]), np.asarray(scene.box_half_extents[0])
    hits = np.array([[_segment_hits_box(tr.arm[f, -1], p, T, half) for p in tr.points_base] for f in range(tr.frames)])
    assert hits[0, 0] and not hits.all()  # the box hides vertex 0 at the start, not everything all the time
    clear = np.abs(tr.occlusion_m) > 1e-6  # away from grazing lines the margin's sign is the slab test's
    np.testing.assert_array_equal(tr.occluded[clear], hits[clear])
    # The body drawn is the planner's: the numpy reference's link segments, then the camera body.
    for f in (0, tr.frames // 2, tr.frames - 1):
        ends, body, T_cam = np_body_segments(robot, tr.q[f], sc.T_ee_cam)
        np.testing.assert_allclose(tr.body[f, :-1], ends, atol=1e-9)
        np.testing.assert_allclose(tr.body[f, -1, 0], T_cam[:3, 3], atol=1e-9)
    # Against the table: the first link stands on the mount; the shoulder's capsule (radius
    # 4.5 cm, 3 cm above the table top) touches it in every frame; the camera's box is no
    # farther from it than its lowest corner.
    on_table = np.concatenate([body > 1, [True]])
    low = tr.body[..., 2].min(-1) - tr.body_radius_m - 0.3
    assert (tr.clearance_m[:, :-1][:, on_table[:-1]] <= low[:, :-1][:, on_table[:-1]] + 1e-9).all()
    w, h, length = np.asarray(scene.camera_size_m, float)
    for f in range(tr.frames):
        T_cam = np_fk(robot, tr.q[f]) @ np.asarray(sc.T_ee_cam, float) @ np_trans(0.0, 0.0, -length / 2)
        corners = ref_box_edges(T_cam, (w / 2, h / 2, length / 2)).reshape(-1, 3)
        assert tr.clearance_m[f, -1] <= corners[:, 2].min() - 0.3 + 1e-9
    assert tr.colliding[:, np.nonzero(body == 2)[0][0]].all() and not tr.colliding[:, ~on_table].any()
    # The title names the element of least clearance, and the table where the reference's height
    # says so (here the wrist, 11 cm into the table top at the end).
    f, e = np.unravel_index(np.argmin(tr.clearance_m), tr.clearance_m.shape)
    assert tr.nearest.startswith(f"link {body[e]} against " if e < body.shape[0] else "the camera against ")
    if e < body.shape[0] and abs(tr.clearance_m[f, e] - (low[f, e] - float(scene.clearance_m))) < 1e-6:
        assert tr.nearest.endswith(" against the table")
    fig, (ax3, axi) = figures.plan_figure(robot, cam, sc, plan, cfg, trajectory_=tr)
    labels = [ln.get_label() for ln in axi.get_lines()] + [ln.get_label() for ln in ax3.get_lines()]
    assert any(name.startswith("sight line blocked") for name in labels)
    assert any(name.startswith("a link hits the workcell") for name in labels)
    assert "sight lines blocked in" in fig._suptitle.get_text() and tr.nearest in fig._suptitle.get_text()
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_bad_scenes_are_refused_by_name():
    with pytest.raises(ValueError, match=r"scene\.boxes\[0\] size: need 3 finite edge lengths > 0"):
        jv.Scene.create(boxes=[(np.eye(4), (0.1, -1.0, 0.1))])
    with pytest.raises(ValueError, match=r"scene\.boxes\[1\] pose"):
        jv.Scene.create(boxes=[(np.eye(4), 0.1), (np.zeros((4, 4)), 0.1)])
    with pytest.raises(ValueError, match=r"scene\.spheres\[0\] radius"):
        jv.Scene.create(spheres=[((0, 0, 0), 0.0)])
    with pytest.raises(ValueError, match=r"scene\.capsules\[0\] ends"):
        jv.Scene.create(capsules=[((0, 0), (1, 1, 1), 0.1)])
    with pytest.raises(ValueError, match=r"scene\.table_z"):
        jv.Scene.create(table_z=float("nan"))
    s = jv.Scene.create(boxes=[(np.eye(4), 0.1)], spheres=[((1, 0, 0), 0.2)], table_z=0.0)
    assert s.n_obstacles == 2 and s.capsule_ends.shape == (0, 2, 3)
