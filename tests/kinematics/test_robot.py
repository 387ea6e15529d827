"""Robot pytree, forward kinematics and geometric Jacobian against float64 numpy references."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import np_dh_frames, np_fk, np_random_transform, np_vee, random_q

import jaxvis as jv
from jaxvis.kinematics import robot as rb

_fk = jax.jit(jv.fk)
_jac = jax.jit(jv.jacobian)
_fk_jacfwd = jax.jit(jax.jacfwd(jv.fk, argnums=1))


def _with_base_tool(robot, rng):
    return dataclasses.replace(
        robot,
        T_base=jnp.asarray(np_random_transform(rng, 0.5)),
        T_tool=jnp.asarray(np_random_transform(rng, 0.2)),
    )


# --------------------------------------------------------------------------- FK


@pytest.mark.parametrize("name", ["crs_a465", "puma560"])
def test_fk_matches_numpy_dh(name, rng):
    robot = getattr(jv.robots, name)()
    for _ in range(25):
        q = random_q(rng, robot)
        np.testing.assert_allclose(np.asarray(_fk(robot, q)), np_fk(robot, q), atol=1e-12)


@pytest.mark.parametrize("name", ["crs_a465", "puma560"])
def test_fk_with_base_and_tool_matches_numpy(name, rng):
    robot = _with_base_tool(getattr(jv.robots, name)(), rng)
    for _ in range(10):
        q = random_q(rng, robot)
        np.testing.assert_allclose(np.asarray(_fk(robot, q)), np_fk(robot, q), atol=1e-12)


@pytest.mark.parametrize("name", ["crs_a465", "puma560"])
def test_fk_frames_match_numpy(name, rng):
    robot = _with_base_tool(getattr(jv.robots, name)(), rng)
    q = random_q(rng, robot)
    frames = np.asarray(rb.fk_frames(robot, q))
    assert frames.shape == (7, 4, 4)
    np.testing.assert_allclose(frames, np_dh_frames(robot, q), atol=1e-12)
    # the last frame times the tool is the flange pose
    np.testing.assert_allclose(frames[-1] @ np.asarray(robot.T_tool), np.asarray(jv.fk(robot, q)), atol=1e-12)


def test_fk_non_catalogue_alpha(rng):
    """A generic alpha (not 0/+-90) exercises the non-folded DH products."""
    robot = jv.Robot.from_dh(
        d=[0.1, 0.2, -0.05], a=[0.3, -0.1, 0.2], alpha=[0.3, -1.2, 2.5], offset=[0.1, -0.4, 0.7]
    )
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, size=3)
        np.testing.assert_allclose(np.asarray(jv.fk(robot, q)), np_fk(robot, q), atol=1e-12)


def test_crs_zero_pose_points_straight_up(crs):
    T = np.asarray(jv.fk(crs, np.zeros(6)))
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.0, 1.0414], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, 1.0], atol=1e-12)  # flange z axis up
    np.testing.assert_allclose(T, np_fk(crs, np.zeros(6)), atol=1e-12)


def test_puma_zero_pose(puma):
    T = np.asarray(jv.fk(puma, np.zeros(6)))
    np.testing.assert_allclose(T, np_fk(puma, np.zeros(6)), atol=1e-12)
    # by hand from the DH table: x = a2 + a3, y = -d3, z = d1 + d4, identity orientation
    np.testing.assert_allclose(T[:3, 3], [0.4318 + 0.0203, -0.15005, 0.67183 + 0.4318], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)


def test_fk_dtype_follows_input(crs, rng):
    q = random_q(rng, crs)
    assert jv.fk(crs, q).dtype == jnp.float64
    r32 = crs.astype(jnp.float32)
    T32 = jv.fk(r32, jnp.asarray(q, jnp.float32))
    assert T32.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(T32, np.float64), np_fk(crs, q), atol=2e-6)


def test_fk_vmap_equals_loop(puma, rng):
    Q = np.stack([random_q(rng, puma) for _ in range(6)])
    batched = np.asarray(jax.vmap(jv.fk, in_axes=(None, 0))(puma, Q))
    for k in range(len(Q)):
        np.testing.assert_allclose(batched[k], np.asarray(jv.fk(puma, Q[k])), atol=1e-14)


# --------------------------------------------------------------------------- Jacobian


def _jacobian_from_fk_derivative(robot, q):
    """Rows [d p / dq; omega] with omega^ = (dR/dq) R^T, from jax.jacfwd of fk."""
    T = np.asarray(jv.fk(robot, q))
    dT = np.asarray(_fk_jacfwd(robot, q))  # (4, 4, n)
    lin = dT[:3, 3, :]
    ang = np.stack([np_vee(dT[:3, :3, i] @ T[:3, :3].T) for i in range(robot.n)], axis=1)
    return np.concatenate([lin, ang], axis=0)


@pytest.mark.parametrize("name", ["crs_a465", "puma560"])
@pytest.mark.parametrize("base_tool", [False, True])
def test_jacobian_matches_jacfwd_of_fk(name, base_tool, rng):
    robot = getattr(jv.robots, name)()
    if base_tool:
        robot = _with_base_tool(robot, rng)
    for _ in range(5):
        q = random_q(rng, robot)
        J = np.asarray(_jac(robot, q))
        assert J.shape == (6, 6)
        np.testing.assert_allclose(J, _jacobian_from_fk_derivative(robot, q), atol=1e-12)


def test_jacobian_against_finite_differences(puma, rng):
    """Fully independent of JAX autodiff: central differences of the numpy FK."""
    robot = _with_base_tool(puma, rng)
    q = random_q(rng, robot)
    J = np.asarray(jv.jacobian(robot, q))
    T = np_fk(robot, q)
    h = 1e-6
    for i in range(6):
        e = np.zeros(6)
        e[i] = h
        Tp, Tm = np_fk(robot, q + e), np_fk(robot, q - e)
        np.testing.assert_allclose(J[:3, i], (Tp[:3, 3] - Tm[:3, 3]) / (2 * h), atol=1e-8)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h)
        np.testing.assert_allclose(J[3:, i], np_vee(dR @ T[:3, :3].T), atol=1e-8)


def test_jacobian_dtype_follows_input(crs, rng):
    q = random_q(rng, crs)
    J32 = jv.jacobian(crs.astype(jnp.float32), jnp.asarray(q, jnp.float32))
    assert J32.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(J32, np.float64), np.asarray(jv.jacobian(crs, q)), atol=5e-6)


# --------------------------------------------------------------------------- Robot pytree


def test_robot_pytree_structure(crs):
    leaves, treedef = jax.tree_util.tree_flatten(crs)
    assert len(leaves) == 9  # d, a, offset, qlim, qd_max, qdd_max, T_base, T_tool, link_radius_m
    assert crs.n == 6
    assert isinstance(crs.alpha, tuple) and all(isinstance(x, float) for x in crs.alpha)
    rebuilt = jax.tree_util.tree_unflatten(treedef, leaves)
    assert rebuilt.alpha == crs.alpha and rebuilt.name == crs.name


def test_astype_casts_every_leaf(crs):
    r32 = crs.astype(jnp.float32)
    assert all(x.dtype == jnp.float32 for x in jax.tree_util.tree_leaves(r32))
    assert r32.alpha == crs.alpha and r32.name == crs.name
    assert all(x.dtype == jnp.float64 for x in jax.tree_util.tree_leaves(crs))


def test_catalogue_numbers(crs, puma):
    deg = np.pi / 180
    np.testing.assert_allclose(np.asarray(crs.qlim)[:, 1], np.array([175, 90, 110, 180, 105, 180]) * deg)
    np.testing.assert_allclose(np.asarray(crs.qd_max), np.array([180, 180, 180, 171, 173, 171]) * deg)
    np.testing.assert_allclose(
        np.asarray(puma.qlim)[:, 0], np.array([-160, -45, -225, -110, -100, -266]) * deg
    )
    np.testing.assert_allclose(np.asarray(puma.qlim)[:, 1], np.array([160, 225, 45, 170, 100, 266]) * deg)
    np.testing.assert_allclose(np.asarray(crs.alpha), np.array([90, 0, 90, -90, 90, 0]) * deg)
    np.testing.assert_allclose(np.asarray(puma.alpha), np.array([90, 0, -90, 90, -90, 0]) * deg)


@pytest.mark.parametrize("make", [jv.robots.crs_a465, jv.robots.puma560, jv.robots.ur3e, jv.robots.ur5e,
                                  jv.robots.ur10e, jv.robots.ur16e, jv.robots.panda])
def test_catalogue_arms_carry_body_radii_that_conversions_keep(make):
    robot = make()
    r = np.asarray(robot.link_radius_m)
    assert r.shape == (robot.n,) and np.all((r >= 0.03) & (r <= 0.1)), r
    np.testing.assert_array_equal(np.asarray(robot.as_chain().link_radius_m), r)
    np.testing.assert_array_equal(np.asarray(robot.as_chain().as_dh().link_radius_m), r)


def test_from_dh_body_radii_default_broadcast_and_refusals():
    args = dict(d=[0.1, 0.2], a=[0.3, 0.4], alpha=[0.0, np.pi / 2])
    assert jv.Robot.from_dh(**args).link_radius_m is None
    np.testing.assert_array_equal(np.asarray(jv.Robot.from_dh(**args, link_radius_m=0.05).link_radius_m), [0.05, 0.05])
    for bad in ([0.1, 0.1, 0.1], -0.01, [0.05, np.nan]):
        with pytest.raises(ValueError, match=r"^link_radius_m: need one radius or 2"):
            jv.Robot.from_dh(**args, link_radius_m=bad)


def test_from_dh_defaults():
    r = jv.Robot.from_dh(d=[0.1, 0.2], a=[0.3, 0.4], alpha=[0.0, np.pi / 2])
    np.testing.assert_array_equal(np.asarray(r.offset), [0, 0])
    np.testing.assert_allclose(np.asarray(r.qlim), [[-np.pi, np.pi]] * 2)
    assert np.all(np.isinf(np.asarray(r.qd_max))) and np.all(np.isinf(np.asarray(r.qdd_max)))
    np.testing.assert_array_equal(np.asarray(r.T_base), np.eye(4))
    np.testing.assert_array_equal(np.asarray(r.T_tool), np.eye(4))
    assert r.d.dtype == jnp.float64
    assert jv.Robot.from_dh(d=[0.1], a=[0.2], alpha=[0.0], dtype=jnp.float32).d.dtype == jnp.float32


def test_within_limits_matches_explicit_check(puma, rng):
    lo, hi = np.asarray(puma.qlim).T
    Q = rng.uniform(lo - 0.3, hi + 0.3, size=(200, 6))
    Q[0] = lo  # the limits themselves are inside
    Q[1] = hi
    expected = np.all((Q >= lo) & (Q <= hi), axis=1)
    assert expected.any() and not expected.all()
    np.testing.assert_array_equal(np.asarray(rb.within_limits(puma, Q)), expected)
    expected_tol = np.all((Q >= lo - 0.1) & (Q <= hi + 0.1), axis=1)
    np.testing.assert_array_equal(np.asarray(rb.within_limits(puma, Q, tol=0.1)), expected_tol)


# --------------------------------------------------------------------------- from_dh validation

_GOOD = dict(
    d=[0.3, 0, 0, 0.3, 0, 0.07],
    a=[0, 0.3, 0, 0, 0, 0],
    alpha=[np.pi / 2, 0, np.pi / 2, -np.pi / 2, np.pi / 2, 0],
)


def _from_dh(**kw):
    return jv.Robot.from_dh(**{**_GOOD, **kw})


def test_from_dh_qlim_out_of_order_names_qlim_and_joint():
    qlim = np.tile([-1.0, 1.0], (6, 1))
    qlim[2] = [0.5, -0.5]
    with pytest.raises(ValueError, match=r"^qlim: joint 3 limits out of order \(lower 0\.5 >= upper -0\.5\)"):
        _from_dh(qlim=qlim)
    qlim[2] = [0.5, 0.5]  # equal limits are out of order too
    with pytest.raises(ValueError, match=r"^qlim: joint 3 limits out of order"):
        _from_dh(qlim=qlim)


def test_from_dh_qlim_wrong_shape_and_nan():
    with pytest.raises(ValueError, match=r"^qlim: expected shape \(6, 2\)"):
        _from_dh(qlim=np.zeros((5, 2)))
    qlim = np.tile([-1.0, 1.0], (6, 1))
    qlim[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"^qlim: contains NaN"):
        _from_dh(qlim=qlim)


@pytest.mark.parametrize("field", ["d", "a", "offset"])
def test_from_dh_wrong_lengths(field):
    with pytest.raises(
        ValueError, match=rf"^{field}: expected 6 values \(one per joint, as alpha has\), got 5"
    ):
        _from_dh(**{field: np.zeros(5)})


@pytest.mark.parametrize("field", ["d", "a", "offset", "alpha"])
def test_from_dh_nan(field):
    x = np.array(_GOOD.get(field, np.zeros(6)), dtype=float)
    x[1] = np.nan
    with pytest.raises(ValueError, match=rf"^{field}: contains NaN or inf \(first at index \(1,\)\)"):
        _from_dh(**{field: x})


@pytest.mark.parametrize("field", ["qd_max", "qdd_max"])
@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan])
def test_from_dh_non_positive_rates(field, bad):
    x = np.ones(6)
    x[3] = bad
    with pytest.raises(ValueError, match=rf"^{field}: joint 4 must be positive, got {bad}"):
        _from_dh(**{field: x})


@pytest.mark.parametrize("field", ["qd_max", "qdd_max"])
def test_from_dh_rate_wrong_length(field):
    with pytest.raises(ValueError, match=rf"^{field}: expected 6 values \(one per joint\), got 7"):
        _from_dh(**{field: np.ones(7)})


@pytest.mark.parametrize("field", ["T_base", "T_tool"])
def test_from_dh_bad_transforms(field):
    with pytest.raises(ValueError, match=rf"^{field}: rotation part is a reflection"):
        _from_dh(**{field: np.diag([-1.0, 1, 1, 1])})
    with pytest.raises(ValueError, match=rf"^{field}: expected shape"):
        _from_dh(**{field: np.eye(3)})
