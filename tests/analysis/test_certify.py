"""Certified visibility between samples: no false certificate against 100x denser sampling,
most visible segments certified, exits that sampling misses are never certified."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxvis as jv
from jaxvis import certify_batch
from jaxvis.analysis.certify import _state, certify_plan, certify_segment, lever_bounds
from jaxvis.vision.visibility import min_margin_at, prepare_view

N = 2000  # thousands of random segments, each also sampled 100x more densely


@pytest.fixture(scope="module")
def segments():
    """Direct joint-linear moves of random tasks: start -> the goal branch nearest the start."""
    robot = jv.robots.crs_a465()
    cam = jv.cameras.xc_hr70(focal_mm=3.0)
    scs = jv.scenarios.random(robot, cam, N, seed=11)
    q1, ok = _nearest_goal(robot, scs)
    return robot, cam, scs, q1, ok


def _nearest_goal(robot, scs):
    """Each task's goal branch nearest its start ``(B, n)``, and whether it has a valid one."""

    def goal(sc):
        sol = jv.ik(robot, sc.T_base_ee_goal(robot), q_ref=sc.q_initial)
        d = jnp.where(sol.valid, jnp.linalg.norm(sol.q - sc.q_initial, axis=-1), jnp.inf)
        return sol.q[jnp.argmin(d)], jnp.any(sol.valid)

    q1, ok = jax.jit(jax.vmap(goal))(scs)
    return q1, np.asarray(ok)


def _run(robot, cam, scs, q1, samples, dense_factor=100):
    cfg = jv.PlanConfig(samples=samples, max_frames=0)

    def one(sc, qb):
        c = certify_segment(robot, cam, sc.T_ee_cam, sc.T_base_obj(robot), sc.points_obj, sc.q_initial, qb,
                            "linear", cfg)
        view = prepare_view(robot, sc.T_ee_cam, sc.T_base_obj(robot), sc.points_obj)
        s = jnp.linspace(0.0, 1.0, samples * dense_factor)
        m = jax.vmap(lambda si: min_margin_at(robot, cam, view, sc.q_initial + si * (qb - sc.q_initial), cfg.border_px))(s)
        return c, jnp.min(m)

    c, dense = jax.jit(jax.vmap(one))(scs, q1)
    return jax.tree_util.tree_map(np.asarray, c), np.asarray(dense)


@pytest.mark.slow
def test_no_false_certificates_and_most_visible_segments_certified(segments):
    robot, cam, scs, q1, ok = segments
    c, dense = _run(robot, cam, scs, q1, samples=64)
    visible = ok & (dense >= 0)
    assert visible.sum() > 200  # a meaningful population
    assert not (ok & c.certified & (dense < 0)).any()  # zero false certificates
    assert (c.lower_bound_px[ok & c.certified] <= dense[ok & c.certified] + 1e-9).all()  # a true lower bound
    frac = (ok & c.certified).sum() / visible.sum()
    assert frac > 0.7, frac


@pytest.mark.slow
def test_exits_between_samples_are_never_certified(segments):
    robot, cam, scs, q1, ok = segments
    c, dense = _run(robot, cam, scs, q1, samples=4, dense_factor=400)  # very coarse sampling
    missed = ok & c.sampled_visible & (dense < 0)  # every sample in view, yet the path leaves it
    assert missed.sum() >= 5  # coarse sampling does miss exits here...
    assert not c.certified[missed].any()  # ...and the certificate does not


@pytest.mark.slow
def test_lever_bounds_bound_the_axis_distances(segments):
    robot, cam, scs, q1, ok = segments
    L = np.asarray(lever_bounds(robot, scs.T_ee_cam[0]))
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(robot.qlim).T
    X = np.zeros((8, 3))
    for _ in range(50):
        q = rng.uniform(lo, hi)
        _, _, r = _state(robot, cam, scs.T_ee_cam[0], jnp.asarray(X), jnp.asarray(q), 0.0)
        assert (np.asarray(r) <= L + 1e-12).all()
    assert np.all(np.diff(L) <= 0)  # farther joints have shorter chains


@pytest.mark.slow
def test_certify_batch_marks_each_used_segment(segments):
    robot, cam, scs, q1, ok = segments
    # tests/test_planner.py's CFG and studies' block of 256: the planner programs are shared,
    # and tests/studies/test_runner.py's certified study uses these certification programs
    cfg = jv.PlanConfig(border_px=10.0, schemes=("linear",), samples=64, max_frames=0,
                    servo=jv.ServoConfig(steps=300))
    sub = jax.tree_util.tree_map(lambda x: np.asarray(x)[:256], scs)
    plans = jv.plan_batch(robot, cam, sub, cfg, chunk=256)
    res = certify_batch(robot, cam, sub, plans, cfg, chunk=256)
    c = res.segments
    S = 2**cfg.max_depth
    assert c.certified.shape == (256, S)
    used = np.arange(S)[None] < plans.n_waypoints[:, None] + 1
    has = np.isin(plans.status, [jv.Status.DIRECT, jv.Status.WAYPOINTS])
    assert {int(s) for s in plans.status[has]} == {jv.Status.DIRECT, jv.Status.WAYPOINTS}
    assert c.certified[has][~used[has]].all()  # unused segments of a plan read certified
    assert c.sampled_visible[has][used[has]].all()  # the planner's own (sampled) verdict
    np.testing.assert_array_equal(res.certified, has & c.certified.all(axis=1))
    lb = np.where(used, c.lower_bound_px, np.nan)[has]
    seg = np.where(used, plans.segment_margin, np.nan)[has]
    fin = np.isfinite(lb)
    assert (lb[fin] <= seg[fin] + 1e-9).all()  # a lower bound on the sampled margin
    assert not res.certified[~has].any() and np.isneginf(res.lower_bound_px[~has]).all()
    assert 0.6 < res.certified[has].mean() <= 1.0
    # one plan through certify_plan directly: the same verdicts
    i = int(np.nonzero(plans.status == jv.Status.WAYPOINTS)[0][0])
    one = jax.tree_util.tree_map(lambda x: np.asarray(x)[i], (sub, plans))
    c1, ok1 = jax.jit(certify_plan)(robot, cam, *one, cfg)  # as `jaxvis plan --certify` calls it
    assert bool(ok1) == bool(res.certified[i])
    np.testing.assert_array_equal(np.asarray(c1.certified), c.certified[i])


# --------------------------------------------------------------------------- lens distortion
# The same zero-false-certificate check through distorted lenses: the bound then runs through
# the distortion's gain profile and the valid radius (analysis.certify's module notes). Tasks
# are drawn with the camera under test, so the end views are in its (distorted) image.

N_DISTORTED = 600  # per lens: each parametrization stays under a minute on 2 cores


def _plumb_bob_tangential():
    """``MODERATE_BARREL`` with small tangential terms (``p1, p2``): an asymmetric profile."""
    k1, k2, _, _, k3 = jv.cameras.MODERATE_BARREL
    return jv.cameras.xc_hr70().with_distortion("plumb_bob", (k1, k2, 1e-3, -8e-4, k3))


def _equidistant():
    return jv.cameras.xc_hr70().with_distortion("equidistant", (-0.02, 0.011, -0.003, 0.0005))


def _folding():
    """``k1 = -0.5`` folds back (at r = 0.816) before the image's corners: the visible image
    is a disk of 351 px radius inside the 1024 x 768 frame, whose rim is the valid radius, so ``fx (valid_radius - r)``
    decides the margin of vertices near it."""
    with pytest.warns(UserWarning, match="folds back"):
        return jv.cameras.xc_hr70().with_distortion("plumb_bob", (-0.5, 0.0, 0.0, 0.0, 0.0))


# lens -> (camera, least certified fraction of the visible segments: a floor below the
# measured 0.83 / 0.86 / 0.94 at seed 12, float64; 1000 tasks in float32 gave 0.79 / 0.85 / 0.94)
DISTORTED_LENSES = {
    "plumb_bob_tangential": (_plumb_bob_tangential, 0.7),
    "equidistant": (_equidistant, 0.75),
    "plumb_bob_folding": (_folding, 0.85),
}


def _valid_radius_term(robot, cam, scs, q1, samples):
    """Dense minimum, over a segment, of the margin's valid-radius term ``fx (valid_radius -
    r)`` alone (``inf`` for vertices behind the near plane, where it does not apply)."""
    from jaxvis.vision.camera import MIN_DEPTH_M
    from jaxvis.vision.visibility import points_in_camera

    def one(sc, qb):
        view = prepare_view(robot, sc.T_ee_cam, sc.T_base_obj(robot), sc.points_obj)

        def at(si):
            out = jnp.inf
            for x, y, z in points_in_camera(robot, view, sc.q_initial + si * (qb - sc.q_initial)):
                zs = jnp.where(z > MIN_DEPTH_M, z, MIN_DEPTH_M)
                t = cam.fx * (cam.valid_radius - jnp.hypot(x / zs, y / zs))
                out = jnp.minimum(out, jnp.where(z > MIN_DEPTH_M, t, jnp.inf))
            return out

        return jnp.min(jax.vmap(at)(jnp.linspace(0.0, 1.0, samples)))

    return np.asarray(jax.jit(jax.vmap(one))(scs, q1))


@pytest.mark.slow
@pytest.mark.parametrize("lens", list(DISTORTED_LENSES))
def test_no_false_certificates_through_distorted_lenses(lens):
    make, floor = DISTORTED_LENSES[lens]
    cam = make()
    assert cam.distortion != "none"
    robot = jv.robots.crs_a465()
    scs = jv.scenarios.random(robot, cam, N_DISTORTED, seed=12)
    q1, ok = _nearest_goal(robot, scs)
    c, dense = _run(robot, cam, scs, q1, samples=64)
    visible = ok & (dense >= 0)
    assert visible.sum() > 100, visible.sum()  # a meaningful population
    false = ok & c.certified & (dense < 0)
    assert not false.any(), (np.flatnonzero(false), c.lower_bound_px[false], dense[false])  # zero false certificates
    cert = ok & c.certified
    assert (c.lower_bound_px[cert] <= dense[cert] + 1e-9).all()  # a true lower bound
    frac = cert.sum() / visible.sum()
    assert frac > floor, frac
    if lens == "plumb_bob_folding":
        # the valid radius decides the dense minimum of some visible segments (42 of 448
        # measured), certified ones among them (20): its term is exercised, not just present
        decided = ok & (_valid_radius_term(robot, cam, scs, q1, 64 * 100) <= dense + 1e-6)
        assert (decided & visible).sum() >= 25, (decided & visible).sum()
        assert (decided & cert).sum() >= 10, (decided & cert).sum()


@pytest.mark.slow
def test_no_false_certificates_in_a_cluttered_cell(segments):
    """With a workcell (the table, 4 random boxes, the target box, self-collision) the
    certificate bounds the binding margin (``scene.margins``: pixels, and the occlusion and
    clearance at 1 px per mm): never above the minimum of 50x denser sampling, and no segment
    certified whose dense samples fail."""
    from jaxvis.scene import margins as cell
    from jaxvis.studies.clutter import check_options, with_clutter

    robot, cam, scs, q1, ok = segments
    B, samples = 64, 32
    take = lambda x: x[:B]  # noqa: E731
    scs, q1, ok = jax.tree_util.tree_map(take, scs), q1[:B], ok[:B]
    scs = with_clutter(robot, scs, np.arange(B), 5, check_options({"obstacles": 4}))
    cfg = jv.PlanConfig(samples=samples, max_frames=0)

    def one(sc, qb):
        T_obj = sc.T_base_obj(robot)
        c = certify_segment(robot, cam, sc.T_ee_cam, T_obj, sc.points_obj, sc.q_initial, qb, "linear", cfg,
                            scene=sc.scene)
        view = cell.prepare(robot, sc.T_ee_cam, T_obj, sc.points_obj, sc.scene)
        s = jnp.linspace(0.0, 1.0, samples * 50)
        m = cell.map_samples(lambda si: cell.min_margin_at(robot, cam, view, sc.q_initial + si * (qb - sc.q_initial),
                                                           cfg.border_px), s)
        return c, jnp.min(m)

    c, dense = jax.tree_util.tree_map(np.asarray, jax.jit(jax.vmap(one))(scs, q1))
    assert not (c.certified & ok & (dense < 0)).any()
    bounded = ok & np.isfinite(c.lower_bound_px)
    assert (c.lower_bound_px[bounded] <= dense[bounded] + 1e-3).all()
    assert (c.certified & ok).sum() >= 5 and (ok & (dense < 0)).sum() >= 5  # both kinds present
