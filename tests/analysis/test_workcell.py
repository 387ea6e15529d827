"""A plan re-checked in its workcell (``analysis.workcell``, ``batch.check_batch``) and a study
with a ``[scene]``: the scene-margin columns agree with ``jaxvis plan``'s per-segment re-check,
the failure causes agree with the statuses and with the direct moves, and the summary splits
the failures by cause."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxvis as jv
from jaxvis import studies as study
from jaxvis.analysis.workcell import FailureCause
from jaxvis.batch.plan import plan_batch
from jaxvis.cli.plan import _workcell
from jaxvis.planning.direct import evaluate_direct
from jaxvis.studies.runner import COMPUTE_BLOCK, study_tasks

pytestmark = pytest.mark.slow  # a scene study end to end

# Self-collision off: the A465 never touches itself within its limits (bench_self_collision), so
# the study's rows are the same, and its planner compiles a fifth faster; tests/scene covers it.
CFG = {"dtype": "float32", "plan": {"samples": 64, "max_frames": 0, "servo": {"steps": 300}},
       "scene": {"obstacles": 4, "self_collision": False}}
N = 48


@pytest.fixture(scope="module")
def scene_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("scene") / "study"
    s = study.run(out, N, 3, chunk=N, config=CFG, progress=False)
    return out, s, study.read(out)


def _col(t, name):
    return np.asarray(t[name].to_numpy(zero_copy_only=False))


def test_scene_columns_follow_the_statuses(scene_study):
    out, s, t = scene_study
    assert {"min_occlusion_m", "min_clearance_m", "failure_cause"} <= set(study.read_manifest(out)["columns"])
    st, cause = _col(t, "status").astype(str), _col(t, "failure_cause")
    occ, clr, px = (_col(t, c).astype(float) for c in ("min_occlusion_m", "min_clearance_m", "min_margin_px"))
    ok = np.isin(st, ["DIRECT", "WAYPOINTS"])
    assert ok.any() and (~ok).any()  # a mix, or the test says nothing
    # A plan passes every constraint, so its margins are >= 0 and it has no failure cause.
    assert (occ[ok] >= 0).all() and (clr[ok] >= 0).all() and all(c is None for c in cause[ok])
    # The scene margins exist exactly where the image margin does (a path was kept).
    np.testing.assert_array_equal(np.isnan(occ), np.isnan(px))
    np.testing.assert_array_equal(np.isnan(clr), np.isnan(px))
    assert (cause[st == "OCCLUDED_AT_ENDS"] == "occlusion").all()
    assert (cause[st == "COLLISION_AT_ENDS"] == "collision").all()
    assert (cause[st == "NOT_VISIBLE_AT_ENDS"] == "image").all()
    assert all(c is None for c in cause[np.isin(st, ["NO_IK", "INVALID"])])
    failed = np.isin(st, ["NO_PATH_FOUND", "SERVO_FAILED", "WAYPOINTS_EXHAUSTED"])
    assert set(cause[failed]) <= {"image", "occlusion", "collision", "limits"}
    # The summary: the failures by cause, as counted from the rows.
    assert s["failure_causes"] == {c: int(np.sum(cause == c)) for c in ("image", "occlusion", "collision", "self_collision", "limits")}
    assert s["failures"] == int((~ok).sum())
    assert s["occlusion_m"]["min"] == pytest.approx(occ[ok].min())
    text = study.summary_markdown(s)
    assert "failures by cause" in text and "| occlusion |" in text


def test_scene_margins_match_the_per_segment_recheck_and_causes_the_direct_moves(scene_study):
    out, _, t = scene_study
    st = _col(t, "status").astype(str)
    ids = np.nonzero(np.isin(st, ["DIRECT", "WAYPOINTS"]))[0][:3]
    robot, cam, cfg, scs = study_tasks(out, ids)
    plans = plan_batch(robot, cam, scs, cfg, chunk=COMPUTE_BLOCK)
    # check_batch's image margin is the planner's own (the same path, samples and scheme).
    c = jv.check_batch(robot, cam, scs, plans, cfg, chunk=COMPUTE_BLOCK)
    np.testing.assert_allclose(c.min_margin_px, np.asarray(plans.min_margin), atol=1e-3)
    for j, i in enumerate(ids):
        sc = jax.tree_util.tree_map(lambda x, j=j: x[j], scs)
        p = jax.tree_util.tree_map(lambda x, j=j: x[j], plans)
        w = _workcell(robot, cam, sc, p, cfg)  # jaxvis plan's re-check: one segment at a time
        assert float(_col(t, "min_occlusion_m")[i]) == pytest.approx(w["min_occlusion_m"], abs=1e-6)
        assert float(_col(t, "min_clearance_m")[i]) == pytest.approx(w["min_clearance_m"], abs=1e-6)
        # What it names as nearest attains those margins, at the same samples, element by element.
        near = w["nearest"]
        assert near["occlusion"]["margin_m"] == pytest.approx(w["min_occlusion_m"], abs=1e-6)
        assert near["clearance"]["margin_m"] == pytest.approx(w["min_clearance_m"], abs=1e-6)
        assert near["clearance"]["kind"] == "collision" and w["binds"] != "self-collision"  # self-collision off
    # A failed task's cause is what a direct move breaks: some valid path fails by it, none passes.
    failed = np.nonzero(np.isin(st, ["NO_PATH_FOUND", "SERVO_FAILED", "WAYPOINTS_EXHAUSTED"]))[0][:4]
    if not failed.size:
        pytest.skip("no failed task in this draw")
    robot, cam, cfg, scs = study_tasks(out, failed)
    ev = jax.jit(jax.vmap(evaluate_direct, in_axes=(None, None, 0, None)))(robot, cam, scs, cfg)
    code = {c.name.lower(): int(c) for c in FailureCause}
    for j, i in enumerate(failed):
        paths = jax.tree_util.tree_map(lambda x, j=j: np.asarray(x[j]), ev.paths)
        valid = np.broadcast_to(np.asarray(ev.branch_valid[j])[None], paths.min_margin.shape)
        assert not (valid & np.asarray(paths.passes)).any()
        want = code[_col(t, "failure_cause")[i]]
        got = np.where(paths.first_violation_cause != 0, paths.first_violation_cause,
                       np.where(paths.limits_ok, 0, int(FailureCause.LIMITS)))
        assert (valid & (got == want)).any()
