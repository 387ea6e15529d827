"""``[scene]`` in a study file and the random clutter it draws (``jaxvis.studies.clutter``):
key errors, reproducibility per task whatever else is drawn, and the documented geometry
(boxes stand on the table, clear of the target, within their ranges)."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxvis as jv
from jaxvis.studies import clutter
from jaxvis.studies import config as studyconfig


@pytest.mark.parametrize("body, match", [
    ({"obstacle": 3}, "unknown key"),
    ({"table": "floor"}, "table"),
    ({"obstacles": 40}, "obstacles"),
    ({"obstacles": 2.0}, "obstacles"),
    ({"height_m": [0.3, 0.1]}, "height_m"),
    ({"link_radius_m": -0.01}, "link_radius_m"),
    ({"camera_size_m": [0.1, 0.1]}, "camera_size_m"),
    ({"self_occlusion": "yes"}, "self_occlusion"),
    ({"self_collision": 1}, "self_collision"),
])
def test_bad_scene_tables_name_the_key(body, match):
    with pytest.raises(studyconfig.ConfigError, match=f"scene.*{match}"):
        studyconfig.resolve({"scene": body})


def test_a_study_without_scene_keeps_its_configuration():
    assert "scene" not in studyconfig.resolve({})
    r = studyconfig.resolve({"scene": {"obstacles": 3}})
    assert r["scene"]["obstacles"] == 3 and r["scene"]["table"] == "under_target"
    assert studyconfig.digest(studyconfig.resolve({})) != studyconfig.digest(r)


@pytest.fixture(scope="module")
def tasks():
    robot = jv.robots.crs_a465()
    cam = jv.cameras.xc_hr70()
    return robot, jv.scenarios.random(robot, cam, 12, seed=4)


@pytest.mark.slow
def test_clutter_is_the_same_per_task_whatever_is_drawn_with_it(tasks):
    robot, sc = tasks
    opts = {"obstacles": 5}
    whole = clutter.scenes(robot, sc, np.arange(12), 4, opts)
    part = clutter.scenes(robot, jax.tree_util.tree_map(lambda x: x[7:], sc), np.arange(7, 12), 4, opts)
    np.testing.assert_array_equal(np.asarray(whole.box_poses)[7:], np.asarray(part.box_poses))
    np.testing.assert_array_equal(np.asarray(whole.box_half_extents)[7:], np.asarray(part.box_half_extents))
    other = clutter.scenes(robot, sc, np.arange(12), 5, opts)
    assert not np.array_equal(np.asarray(other.box_poses), np.asarray(whole.box_poses))


def test_boxes_stand_on_the_table_clear_of_the_target(tasks):
    robot, sc = tasks
    o = {"obstacles": 6, "distance_m": [0.05, 0.40]}  # near draws are pushed out
    cell = clutter.scenes(robot, sc, np.arange(12), 4, o)
    pts = clutter._targets(robot, sc)
    centre = 0.5 * (pts.min(1) + pts.max(1))
    reach = np.linalg.norm(pts[:, :, :2] - centre[:, None, :2], axis=-1).max(1)
    P, H = np.asarray(cell.box_poses, float), np.asarray(cell.box_half_extents, float)
    table = np.asarray(cell.table_z, float)
    np.testing.assert_allclose(table, pts[:, :, 2].min(1), atol=1e-6)
    np.testing.assert_allclose(P[..., 2, 3] - H[..., 2], np.broadcast_to(table[:, None], H.shape[:2]), atol=1e-6)
    d = np.linalg.norm(P[..., :2, 3] - centre[:, None, :2], axis=-1)
    assert np.all(d >= reach[:, None] + np.hypot(H[..., 0], H[..., 1]) + 0.01 - 1e-6)
    assert np.all((2 * H[..., 2] >= 0.05 - 1e-6) & (2 * H[..., 2] <= 0.35 + 1e-6))
    # The scenario validation accepts the batch.
    scs = clutter.with_clutter(robot, sc, np.arange(12), 4, o)
    jv.planning.problem.validate(robot, jv.cameras.xc_hr70(), scs, jv.PlanConfig())
