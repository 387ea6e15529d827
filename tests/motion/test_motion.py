"""Tests of jaxvis.interp against closed forms and independent numpy references (x64 via conftest)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import np_fk
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxvis import motion as interp
from jaxvis.kinematics import robots

ROBOT = robots.crs_a465()
LO, HI = np.asarray(ROBOT.qlim).T
QD = np.asarray(ROBOT.qd_max)
QDD = np.asarray(ROBOT.qdd_max)


def random_pair(seed, spread=None):
    """A random in-limit configuration pair (q1 near q0 when ``spread`` is given)."""
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(0.8 * LO, 0.8 * HI)
    q1 = rng.uniform(0.8 * LO, 0.8 * HI) if spread is None else q0 + rng.uniform(-spread, spread, 6)
    return q0, q1


# Jitted entry points (one executable per scheme and shape): eager op-by-op dispatch of these
# functions would compile every primitive separately and dominate the test time.
interpolate = jax.jit(interp.interpolate, static_argnums=0, static_argnames=("order",))
segment_duration = jax.jit(interp.segment_duration, static_argnums=1)
profile = jax.jit(interp.profile, static_argnums=0)
hermite = jax.jit(interp.hermite_spline)
stop_at_waypoints = jax.jit(interp.stop_at_waypoints, static_argnums=0)
frame_times = jax.jit(interp.frame_times, static_argnums=2)
frame_s = jax.jit(interp.frame_s, static_argnums=2)

S_CART = interp.CARTESIAN_TIMING_SAMPLES


def _cartesian(robot, q0, q1):
    """Everything the tests need of one cartesian segment, sampled at ``dense_s(S_CART)``."""
    s = interp.dense_s(S_CART, q0.dtype)
    q, ok = interp.cartesian_path(robot, q0, q1, s)
    T, _ = interp.segment_duration(robot, "cartesian", q0, q1)
    return q, ok, T, interp.interpolate("cartesian", q0, q1, s, robot=robot)


_cartesian_jit = jax.jit(_cartesian)


def cartesian(robot, q0, q1):
    return _cartesian_jit(robot, jnp.asarray(q0), jnp.asarray(q1))


# --------------------------------------------------------------------------- numpy references


def np_rotvec(R):
    """Rotation vector of R (angle in (0, pi)) by the trace and skew part."""
    angle = math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2 * math.sin(angle))
    return axis * angle


def np_jtraj(q0, q1, tv):
    """Robotics Toolbox jtraj on normalized time, zero end velocities (its coefficient form)."""
    dq = q1 - q0
    A, B, C, F = 6 * dq, -15 * dq, 10 * dq, q0
    t = tv[:, None]
    return A * t**5 + B * t**4 + C * t**3 + F


def np_trapezoidal(q0, q1, t, tf, V):
    """Robotics Toolbox ``trapezoidal(q0, qf, t, V)`` (scalar joint, cruise speed V)."""
    tb = (q0 - q1 + V * tf) / V
    a = V / tb
    return np.where(
        t <= tb,
        q0 + a / 2 * t**2,
        np.where(
            t <= tf - tb, (q1 + q0 - V * tf) / 2 + V * t, q1 - a / 2 * tf**2 + a * tf * t - a / 2 * t**2
        ),
    )


def derivatives(q, T):
    """Speed and acceleration (rad/s, rad/s^2) of a path q (S, n) sampled evenly over T s."""
    dt = T / (q.shape[0] - 1)
    v = np.diff(q, axis=0) / dt
    a = np.diff(q, n=2, axis=0) / dt**2
    return np.abs(v), np.abs(a)


# --------------------------------------------------------------------------- profiles


@jax.jit
def lspb_derivatives(s, blend):
    p = lambda x: interp.profile("lspb", x, blend)
    return jax.vmap(jax.grad(p))(s), jax.vmap(jax.grad(jax.grad(p)))(s)


def test_quintic_profile_and_end_derivatives():
    s = interp.dense_s(101)
    np.testing.assert_allclose(profile("quintic", s), 10 * s**3 - 15 * s**4 + 6 * s**5, atol=1e-14)
    p = lambda x: interp.profile("quintic", x)
    d1, d2 = jax.jit(jax.grad(p)), jax.jit(jax.grad(jax.grad(p)))
    for end in (0.0, 1.0):
        assert abs(float(d1(end))) < 1e-12 and abs(float(d2(end))) < 1e-12
    assert float(profile("quintic", 0.0)) == 0.0 and float(profile("quintic", 1.0)) == 1.0
    assert float(d1(0.5)) == pytest.approx(15 / 8)


def test_quintic_equals_jtraj():
    q0, q1 = random_pair(0)
    s = interp.dense_s(101)
    np.testing.assert_allclose(interpolate("quintic", q0, q1, s), np_jtraj(q0, q1, np.asarray(s)), atol=1e-12)


@pytest.mark.parametrize("blend", [0.1, 1 / 3, 0.5])
def test_lspb_piecewise_quadratic_linear_quadratic(blend):
    s = jnp.linspace(0.0, 1.0, 2001)
    v, acc = lspb_derivatives(s, blend)
    a = 1 / (blend * (1 - blend))
    first, last = s < blend - 1e-9, s > 1 - blend + 1e-9
    mid = (s > blend + 1e-9) & (s < 1 - blend - 1e-9)
    np.testing.assert_allclose(acc[first], a, rtol=1e-12)
    np.testing.assert_allclose(acc[last], -a, rtol=1e-12)
    np.testing.assert_allclose(acc[mid], 0.0, atol=1e-12)
    np.testing.assert_allclose(v[mid], 1 / (1 - blend), rtol=1e-12)
    # Continuous velocity: no step larger than what the acceleration allows over one sample.
    assert np.abs(np.diff(v)).max() <= a * float(s[1] - s[0]) * (1 + 1e-9)
    assert float(v[0]) == 0.0 and abs(float(v[-1])) < 1e-12
    p = profile("lspb", jnp.asarray([0.0, 1.0]), blend)
    assert float(p[0]) == 0.0 and float(p[1]) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("blend", [0.2, 1 / 3, 0.45])
def test_lspb_matches_numpy_trapezoidal(blend):
    q0, q1 = random_pair(1)
    s = np.linspace(0, 1, 101)
    got = interpolate("lspb", q0, q1, jnp.asarray(s), blend=blend)
    for j in range(6):
        V = (q1[j] - q0[j]) / (1 - blend)
        np.testing.assert_allclose(got[:, j], np_trapezoidal(q0[j], q1[j], s, 1.0, V), atol=1e-12)


def test_lspb_default_blend_and_clipping():
    s = interp.dense_s(101)
    q0, q1 = random_pair(2)
    # The toolbox's default cruise speed 1.5 dq / tf is the blend 1/3.
    rtb = [np_trapezoidal(q0[j], q1[j], np.asarray(s), 1.0, 1.5 * (q1[j] - q0[j])) for j in range(6)]
    np.testing.assert_allclose(interp.interpolate("lspb", q0, q1, s), np.stack(rtb, 1), atol=1e-12)
    np.testing.assert_array_equal(profile("lspb", s, 0.9), profile("lspb", s, 0.5))
    near_linear = profile("lspb", s, 0.0)
    assert np.all(np.isfinite(near_linear))
    np.testing.assert_allclose(near_linear, s, atol=1e-9)


# --------------------------------------------------------------------------- sequential


@pytest.mark.parametrize("with_robot", [True, False])
def test_sequential_one_joint_at_a_time(with_robot):
    q0, q1 = random_pair(3)
    q1[4] = q0[4]  # a joint that does not move takes no time
    order = (2, 0, 5, 4, 1, 3)
    s = np.linspace(0.0, 1.0, 4001)
    robot = ROBOT if with_robot else None
    q = np.asarray(interpolate("sequential", q0, q1, jnp.asarray(s), order=order, robot=robot))
    np.testing.assert_array_equal(q[0], q0)
    np.testing.assert_array_equal(q[-1], q1)
    # At every sample at most one joint is strictly between its end values.
    partial = (q != q0) & (q != q1)
    assert partial.sum(axis=1).max() == 1
    # Joints move in the given order, each over its share of the time, proportional to
    # |dq| / qd (or |dq| without a robot); the still joint takes none.
    w = np.abs(q1 - q0) / (QD if with_robot else 1.0)
    ends = np.cumsum(w[list(order)]) / w.sum()
    starts = np.concatenate([[0.0], ends[:-1]])
    for k, j in enumerate(order):
        moving = partial[:, j]
        if w[j] == 0:
            assert not moving.any()
            continue
        np.testing.assert_array_equal(q[s <= starts[k], j], q0[j])
        np.testing.assert_array_equal(q[s >= ends[k], j], q1[j])
        inside = (s > starts[k] + 1e-9) & (s < ends[k] - 1e-9)
        assert moving[inside].all()
        u = (s[inside] - starts[k]) / (ends[k] - starts[k])
        np.testing.assert_allclose(q[inside, j], q0[j] + u * (q1[j] - q0[j]), atol=1e-10)


def test_sequential_order_must_be_a_permutation():
    q0, q1 = random_pair(4)
    with pytest.raises(ValueError, match="order: expected a permutation"):
        interp.interpolate("sequential", q0, q1, interp.dense_s(5), order=(0, 1, 2))


def test_unknown_scheme_and_missing_robot():
    q0, q1 = random_pair(4)
    with pytest.raises(ValueError, match="scheme: expected one of"):
        interp.interpolate("spline", q0, q1, interp.dense_s(5))
    with pytest.raises(ValueError, match="scheme: expected one of"):
        interp.profile("sequential", 0.5)
    with pytest.raises(ValueError, match="robot: the cartesian scheme needs the robot"):
        interp.interpolate("cartesian", q0, q1, interp.dense_s(5))


# --------------------------------------------------------------------------- hermite, waypoints


def _waypoints(K=5, seed=5):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.6 * LO, 0.6 * HI, size=(K, 6))


@jax.jit
def hermite_velocity(wp, s, knots):
    """dq/ds ``(S, n)`` of the spline by forward-mode differentiation at each ``s``."""
    return jax.vmap(jax.jacfwd(lambda x: interp.hermite_spline(wp, x[None], knots)[0]))(s)


@pytest.mark.parametrize("given_knots", [False, True])
def test_hermite_through_waypoints_c1_and_rest_at_ends(given_knots):
    wp = _waypoints()
    K = wp.shape[0]
    if given_knots:
        t = np.array([0.0, 0.1, 0.45, 0.5, 1.0])
        knots = jnp.asarray(t)
        q_at_knots = hermite(wp, knots, knots)
    else:
        chord = np.linalg.norm(np.diff(wp, axis=0), axis=1)
        t = np.concatenate([[0.0], np.cumsum(chord)]) / chord.sum()  # the documented default
        knots = jnp.asarray(t)
        q_at_knots = hermite(wp, knots)
    np.testing.assert_allclose(q_at_knots, wp, atol=1e-13)
    # Velocity just right of each knot (the next segment) and just left (the previous one).
    v_right = np.asarray(hermite_velocity(wp, knots, knots))
    v_left = np.asarray(hermite_velocity(wp, knots - 1e-12, knots))
    for k in range(1, K - 1):
        catmull_rom = (wp[k + 1] - wp[k - 1]) / (t[k + 1] - t[k - 1])
        np.testing.assert_allclose(v_right[k], catmull_rom, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(v_left[k], catmull_rom, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(v_right[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(v_right[-1], 0.0, atol=1e-12)  # s = 1 evaluates the last segment
    # Finite differences on a dense grid: no velocity step anywhere (C1), unlike a polyline.
    s = jnp.linspace(0.0, 1.0, 20001)
    v = np.diff(np.asarray(hermite(wp, s, knots)), axis=0) / float(s[1] - s[0])
    assert np.abs(np.diff(v, axis=0)).max() < 0.05 * np.abs(v).max()


def test_hermite_two_waypoints_is_smoothstep_and_needs_two():
    wp = _waypoints(2)
    s = interp.dense_s(21)
    u = np.asarray(s)[:, None]
    np.testing.assert_allclose(hermite(wp, s), wp[0] + (3 * u**2 - 2 * u**3) * (wp[1] - wp[0]), atol=1e-13)
    with pytest.raises(ValueError, match="at least 2 waypoints"):
        interp.hermite_spline(wp[:1], s)


@pytest.mark.parametrize("scheme", interp.JOINT_SCHEMES)
def test_stop_at_waypoints(scheme):
    wp = _waypoints(4)
    durations = jnp.asarray([1.0, 3.0, 2.0])
    bounds = np.array([0.0, 1 / 6, 4 / 6, 1.0])
    s = np.sort(np.concatenate([np.linspace(0, 1, 61), bounds]))
    q = np.asarray(stop_at_waypoints(scheme, wp, jnp.asarray(s), durations, robot=ROBOT, blend=0.25))
    for k in range(3):
        inside = (s >= bounds[k]) & (s <= bounds[k + 1])
        u = np.clip((s - bounds[k]) / (bounds[k + 1] - bounds[k]), 0, 1)
        ref = interpolate(scheme, wp[k], wp[k + 1], jnp.asarray(u), robot=ROBOT, blend=0.25)
        np.testing.assert_allclose(q[inside], ref[inside], atol=1e-12)
    for k in range(4):
        np.testing.assert_allclose(q[np.argmax(s == bounds[k])], wp[k], atol=1e-12)


def test_stop_at_waypoints_rejects_unknown_parameters():
    with pytest.raises(TypeError, match=r"unexpected parameters \['blnd'\]"):
        interp.stop_at_waypoints("lspb", _waypoints(3), interp.dense_s(5), jnp.ones(2), blnd=0.2)


@pytest.mark.slow
def test_stop_at_waypoints_cartesian():
    q0, q1 = _cartesian_pair()
    wp = np.stack([q0, q1, q0])
    s = jnp.linspace(0.0, 1.0, 2 * S_CART - 1)  # each half is dense_s(S_CART)
    q = stop_at_waypoints("cartesian", wp, s, jnp.asarray([1.0, 1.0]), robot=ROBOT)
    np.testing.assert_allclose(q[:S_CART], cartesian(ROBOT, q0, q1)[0], atol=1e-9)
    np.testing.assert_allclose(q[S_CART - 1 :], cartesian(ROBOT, q1, q0)[0], atol=1e-9)


# --------------------------------------------------------------------------- cartesian


def _cartesian_pair():
    q0, q1 = random_pair(7, spread=0.4)
    q0[4], q1[4] = 0.8, 0.5  # keep the wrist clear of its q5 = 0 singularity
    return q0, q1


@pytest.mark.slow
def test_cartesian_line_and_geodesic():
    q0, q1 = _cartesian_pair()
    s = np.asarray(interp.dense_s(S_CART))
    q, ok, _, q_interp = cartesian(ROBOT, q0, q1)
    assert bool(ok.all())
    np.testing.assert_allclose(q[0], q0, atol=1e-9)
    np.testing.assert_allclose(q[-1], q1, atol=1e-9)
    np.testing.assert_array_equal(q_interp, q)
    T0, T1 = np_fk(ROBOT, q0), np_fk(ROBOT, q1)
    w01 = np_rotvec(T0[:3, :3].T @ T1[:3, :3])
    assert np.linalg.norm(w01) > 0.1
    for sk, qk in zip(s, np.asarray(q), strict=True):
        Tk = np_fk(ROBOT, qk)
        # On the line, at the fraction s of the way (so collinear and monotone).
        np.testing.assert_allclose(Tk[:3, 3], T0[:3, 3] + sk * (T1[:3, 3] - T0[:3, 3]), atol=1e-9)
        # On the geodesic: same axis as R0^T R1, angle growing linearly with s.
        if sk > 0:
            np.testing.assert_allclose(np_rotvec(T0[:3, :3].T @ Tk[:3, :3]), sk * w01, atol=1e-9)


@pytest.mark.slow
def test_cartesian_flags_singularity_crossing():
    # The arm leans forward, then backward in the same vertical plane: the straight flange path
    # passes over the J1 axis, where the start's branch needs J1 = pi (beyond +-175 deg), and
    # through the wrist singularity q5 = 0.
    q0 = np.array([0.0, 0.4, 0.3, 0.0, 0.5, 0.2])
    q1 = np.array([0.0, -0.4, -0.3, 0.0, -0.5, 0.2])
    q, ok, _, _ = cartesian(ROBOT, q0, q1)
    q, ok = np.asarray(q), np.asarray(ok)
    assert ok[0] and not ok[-1]
    assert ok[: S_CART // 8].all() and not ok[S_CART * 5 // 8 :].any()
    assert np.abs(np.abs(q[-1, 0]) - np.pi) < 1e-6  # J1 flipped, out of limits
    assert np.abs(np.diff(q, axis=0)).max() > interp.MAX_STEP_RAD  # and it jumped


@pytest.mark.slow
def test_cartesian_flags_wrist_singularity_jump():
    # q5 goes from +0.4 to -0.4: the straight path crosses the wrist singularity, where the
    # start's branch (q5 >= 0) swings q4 and q6 by about pi between two samples. Every sample
    # is reachable and within limits; only the step criterion (and the end) flag it.
    q0 = np.array([0.3, 0.2, 0.3, 0.5, 0.4, 0.2])
    q1 = np.array([0.3, 0.25, 0.35, 0.5, -0.4, 0.2])
    q, ok, _, _ = cartesian(ROBOT, q0, q1)
    ok = np.asarray(ok)
    assert ok[: S_CART // 3].all() and ok[S_CART * 5 // 8 : -1].all() and not ok[-1]
    assert not ok[S_CART // 3 : S_CART * 5 // 8].all()
    assert np.abs(np.diff(np.asarray(q), axis=0)).max() > 3.0


@pytest.mark.slow
def test_cartesian_flags_end_on_another_branch():
    q0, _ = _cartesian_pair()
    # The wrist flip (q4 + pi, -q5, q6 + pi) reaches the same flange pose on another branch.
    q1 = q0 + np.array([0, 0, 0, np.pi, -2 * q0[4], np.pi])
    q1[[3, 5]] = np.mod(q1[[3, 5]] + np.pi, 2 * np.pi) - np.pi
    np.testing.assert_allclose(np_fk(ROBOT, q1), np_fk(ROBOT, q0), atol=1e-12)
    q, ok, T, _ = cartesian(ROBOT, q0, q1)
    ok = np.asarray(ok)
    assert ok[:-1].all() and not ok[-1]
    np.testing.assert_allclose(q, np.tile(q0, (S_CART, 1)), atol=1e-9)


# --------------------------------------------------------------------------- timing


def _ratios(scheme, q0, q1, samples=4001, blend=None):
    """Duration and the peak speed / acceleration over the limits, per joint, numerically."""
    T, b = segment_duration(ROBOT, scheme, q0, q1, blend)
    q = np.asarray(interpolate(scheme, q0, q1, interp.dense_s(samples), blend=b, robot=ROBOT))
    v, a = derivatives(q, float(T))
    return float(T), v.max(axis=0) / QD, a.max(axis=0) / QDD


def test_linear_duration_reaches_speed_limit():
    q0, q1 = random_pair(8)
    T, vr, _ = _ratios("linear", q0, q1)
    assert T == pytest.approx(np.max(np.abs(q1 - q0) / QD), rel=1e-12)
    assert vr.max() == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("seed", [8, 9, 10])
def test_quintic_duration_minimal_within_limits(seed):
    q0, q1 = random_pair(seed)
    T, vr, ar = _ratios("quintic", q0, q1)
    dq = np.abs(q1 - q0)
    assert T == pytest.approx(np.max(np.maximum(15 * dq / (8 * QD), np.sqrt(10 * dq / (np.sqrt(3) * QDD)))))
    assert vr.max() <= 1 + 1e-6 and ar.max() <= 1 + 1e-4
    assert max(vr.max(), ar.max()) == pytest.approx(1.0, abs=1e-4)


def np_min_trapezoid(dq, qd, qdd):
    """Per-joint minimum-time trapezoid/triangle ``(T, t_blend)``."""
    trap = dq >= qd**2 / qdd
    T = np.where(trap, dq / qd + qd / qdd, 2 * np.sqrt(dq / qdd))
    return T, np.where(trap, qd / qdd, T / 2)


def _lspb_check(q0, q1, samples=4001):
    T, vr, ar = _ratios("lspb", q0, q1, samples)
    assert vr.max() <= 1 + 1e-6 and ar.max() <= 1 + 2e-3
    assert max(vr.max(), ar.max()) == pytest.approx(1.0, abs=2e-3)
    Tj, _ = np_min_trapezoid(np.abs(q1 - q0), QD, QDD)
    assert T >= Tj.max() - 1e-12
    return T, vr, ar, Tj


def test_lspb_duration_single_limiting_joint_is_its_min_trapezoid():
    q0 = np.zeros(6)
    q1 = np.array([2.0, 0.3, -0.2, 0.5, 0.1, 0.0])  # joint 1 limits both speed and acceleration
    T, vr, ar, Tj = _lspb_check(q0, q1)
    assert T == pytest.approx(Tj.max(), rel=1e-12)
    _, tb = np_min_trapezoid(2.0, QD[0], QDD[0])
    assert float(segment_duration(ROBOT, "lspb", q0, q1)[1]) == pytest.approx(tb / T, rel=1e-12)
    assert vr[0] == pytest.approx(1.0, abs=1e-6) and ar[0] == pytest.approx(1.0, abs=2e-3)


def test_lspb_duration_two_limiting_joints_stay_within_limits():
    # Joint 4 sets the speed bound, joint 1 the acceleration bound: the slowest joint's own
    # trapezoid (T = 1.12 s, blend 0.106) would accelerate joint 1 at 1.33 x its limit.
    q0 = np.zeros(6)
    q1 = np.array([2.0, 0.0, 0.0, 3.0, 0.0, 0.0])
    T, vr, ar, Tj = _lspb_check(q0, q1)
    assert T > Tj.max() + 0.01
    assert vr[3] == pytest.approx(1.0, abs=1e-6) and ar[0] == pytest.approx(1.0, abs=2e-3)


def test_lspb_duration_triangular_and_given_blend():
    q0 = np.zeros(6)
    q1 = np.array([0.3, 0.1, 0.0, 0.0, 0.0, 0.0])  # short move: triangle
    T, b = segment_duration(ROBOT, "lspb", q0, q1)
    assert float(b) == 0.5 and float(T) == pytest.approx(2 * np.sqrt(0.3 / QDD[0]))
    q0, q1 = random_pair(11)
    for blend in (0.1, 0.25, 0.5):
        T, vr, ar = _ratios("lspb", q0, q1, blend=blend)
        assert vr.max() <= 1 + 1e-6 and ar.max() <= 1 + 2e-3
        assert max(vr.max(), ar.max()) == pytest.approx(1.0, abs=2e-3)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_lspb_duration_property(seed):
    q0, q1 = random_pair(seed)
    _lspb_check(q0, q1, samples=2001)


def test_sequential_duration_each_joint_at_its_speed():
    q0, q1 = random_pair(12)
    T, vr, _ = _ratios("sequential", q0, q1, samples=20001)
    assert T == pytest.approx(np.sum(np.abs(q1 - q0) / QD), rel=1e-12)
    np.testing.assert_allclose(vr, 1.0, rtol=1e-6)


@pytest.mark.slow
def test_cartesian_duration_from_path():
    q0, q1 = _cartesian_pair()
    s = np.asarray(interp.dense_s(S_CART))
    q, _, T, _ = cartesian(ROBOT, q0, q1)
    q = np.asarray(q)
    ref = np.max(np.abs(np.diff(q, axis=0)) / np.diff(s)[:, None] / QD)
    assert float(T) == pytest.approx(ref, rel=1e-9)
    v, _ = derivatives(q, float(T))
    assert (v / QD).max() == pytest.approx(1.0, rel=1e-9)
    T2, _ = segment_duration(ROBOT, "cartesian", q0, q1, s=jnp.asarray(s), q_path=jnp.asarray(q))
    assert float(T2) == pytest.approx(float(T), rel=1e-12)


@pytest.mark.parametrize("scheme", interp.JOINT_SCHEMES)
def test_zero_move_takes_no_time(scheme):
    q0, _ = _cartesian_pair()
    T, b = segment_duration(ROBOT, scheme, q0, q0)
    assert float(T) == 0.0 and 0 < float(b) <= 0.5
    g = jax.jit(jax.grad(lambda q: interp.segment_duration(ROBOT, scheme, q0, q)[0]))(jnp.asarray(q0))
    assert np.all(np.isfinite(g))
    q = interpolate(scheme, q0, q0, interp.dense_s(5), robot=ROBOT)
    np.testing.assert_array_equal(q, np.tile(q0, (5, 1)))


@pytest.mark.slow
def test_cartesian_zero_move_takes_no_time():
    q0, _ = _cartesian_pair()
    q, ok, T, _ = cartesian(ROBOT, q0, q0)
    assert float(T) == 0.0 and bool(ok.all())
    np.testing.assert_allclose(q, np.tile(q0, (S_CART, 1)), atol=1e-12)


def test_infinite_limits_do_not_nan():
    robot = robots.crs_a465(qd_max=None, qdd_max=None)
    q0, q1 = random_pair(13)
    for scheme in interp.JOINT_SCHEMES:
        T, b = segment_duration(robot, scheme, q0, q1)
        assert float(T) == 0.0 and np.isfinite(float(b))
    q = interpolate("sequential", q0, q1, interp.dense_s(101), robot=robot)
    np.testing.assert_array_equal(q, interpolate("sequential", q0, q1, interp.dense_s(101)))


# --------------------------------------------------------------------------- frame sampling


@pytest.mark.parametrize(
    "duration, fps, count", [(1.0, 10.0, 11), (1.05, 10.0, 12), (0.3, 30.0, 10), (0.001, 30.0, 2)]
)
def test_frame_times(duration, fps, count):
    t, valid, truncated = frame_times(duration, fps, 20)
    t, valid = np.asarray(t), np.asarray(valid)
    assert valid.sum() == count and valid[:count].all() and not bool(truncated)
    assert t[0] == 0.0 and t[count - 1] == duration
    np.testing.assert_allclose(np.diff(t[: count - 1]), 1 / fps, rtol=1e-12)
    assert 0 < t[count - 1] - t[count - 2] <= 1 / fps + 1e-12
    assert (t[count:] == duration).all()
    s, valid_s, _ = frame_s(duration, fps, 20)
    np.testing.assert_array_equal(valid_s, valid)
    np.testing.assert_allclose(s, t / duration, rtol=1e-15)
    assert float(s[count - 1]) == 1.0


def test_frame_times_truncated_and_zero_duration():
    t, valid, truncated = frame_times(2.0, 10.0, 8)
    assert bool(truncated) and np.asarray(valid).all()
    np.testing.assert_allclose(t, [0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 2.0], atol=1e-15)
    t, valid, truncated = frame_times(0.7, 10.0, 8)  # exactly 8 frames: fits
    assert not bool(truncated) and np.asarray(valid).all() and float(t[-1]) == 0.7
    t, valid, truncated = frame_times(0.0, 10.0, 8)
    np.testing.assert_array_equal(valid, [True] + [False] * 7)
    np.testing.assert_array_equal(t, 0.0)
    s, _, _ = frame_s(0.0, 10.0, 8)
    np.testing.assert_array_equal(s, 1.0)
    with pytest.raises(ValueError, match="max_frames: must be at least 1"):
        interp.frame_times(1.0, 10.0, 0)


def test_dense_s():
    s = interp.dense_s(7, jnp.float32)
    assert s.dtype == jnp.float32 and float(s[0]) == 0.0 and float(s[-1]) == 1.0
    np.testing.assert_allclose(s, np.linspace(0, 1, 7), atol=1e-7)


# --------------------------------------------------------------------------- batching, dtypes


@pytest.mark.parametrize("scheme", interp.JOINT_SCHEMES)
def test_vmap_equals_loop(scheme):
    pairs = [random_pair(20 + i) for i in range(3)]
    Q0 = jnp.asarray(np.stack([p[0] for p in pairs]))
    Q1 = jnp.asarray(np.stack([p[1] for p in pairs]))
    blends = jnp.asarray([0.1, 0.3, 0.5])
    s = interp.dense_s(9)

    def one(q0, q1, blend):
        q = interp.interpolate(scheme, q0, q1, s, blend=blend, robot=ROBOT)
        return (q, *interp.segment_duration(ROBOT, scheme, q0, q1, blend))

    batched = jax.jit(jax.vmap(one))(Q0, Q1, blends)
    one = jax.jit(one)
    for i in range(3):
        for x, y in zip(batched, one(Q0[i], Q1[i], blends[i]), strict=True):
            np.testing.assert_allclose(x[i], y, atol=1e-12)


@pytest.mark.slow
def test_vmap_equals_loop_cartesian():
    q0, q1 = _cartesian_pair()
    Q0 = jnp.asarray(np.stack([q0 + 0.05 * i for i in range(3)]))
    Q1 = jnp.asarray(np.stack([q1 - 0.05 * i for i in range(3)]))
    batched = jax.jit(jax.vmap(_cartesian, in_axes=(None, 0, 0)))(ROBOT, Q0, Q1)
    for i in range(3):
        for x, y in zip(batched, cartesian(ROBOT, Q0[i], Q1[i]), strict=True):
            np.testing.assert_allclose(x[i], y, atol=1e-12)


def test_vmap_frames_and_waypoints():
    durations = jnp.asarray([0.0, 0.55, 1.0, 3.0])
    batched = jax.jit(jax.vmap(lambda d: interp.frame_s(d, 10.0, 16)))(durations)
    for i, d in enumerate(durations):
        for x, y in zip(batched, frame_s(d, 10.0, 16), strict=True):
            np.testing.assert_array_equal(x[i], y)
    wps = jnp.asarray(np.stack([_waypoints(4, seed) for seed in range(3)]))
    s = interp.dense_s(17)
    d = jnp.asarray([1.0, 2.0, 0.5])
    h = jax.jit(jax.vmap(lambda w: interp.hermite_spline(w, s)))(wps)
    stop = jax.jit(jax.vmap(lambda w: interp.stop_at_waypoints("quintic", w, s, d)))(wps)
    for i in range(3):
        np.testing.assert_allclose(h[i], hermite(wps[i], s), atol=1e-13)
        np.testing.assert_allclose(stop[i], stop_at_waypoints("quintic", wps[i], s, d), atol=1e-13)


def test_blend_and_limit_sweeps_do_not_retrace():
    traces = []

    @jax.jit
    def f(robot, q0, q1, blend):
        traces.append(1)
        T, b = interp.segment_duration(robot, "lspb", q0, q1, blend)
        return T, interp.interpolate("lspb", q0, q1, interp.dense_s(5), blend=b)

    q0, q1 = random_pair(30)
    for k, blend in enumerate((0.1, 0.2, 0.3)):
        f(robots.crs_a465(qd_max=QD * (1 + k)), q0, q1, blend)
    assert len(traces) == 1


@pytest.mark.parametrize("scheme", interp.JOINT_SCHEMES)
def test_float32_in_float32_out(scheme):
    robot32 = ROBOT.astype(jnp.float32)
    q0, q1 = random_pair(31)
    s64 = interp.dense_s(9, jnp.float64)
    q0_32, q1_32, s32 = (jnp.asarray(x, jnp.float32) for x in (q0, q1, s64))
    q32 = interpolate(scheme, q0_32, q1_32, s32, robot=robot32)
    q64 = interpolate(scheme, q0, q1, s64, robot=ROBOT)
    assert q32.dtype == jnp.float32 and q64.dtype == jnp.float64
    np.testing.assert_allclose(q32, q64, atol=1e-5)
    T32, b32 = segment_duration(robot32, scheme, q0_32, q1_32)
    T64, _ = segment_duration(ROBOT, scheme, q0, q1)
    assert T32.dtype == jnp.float32 and b32.dtype == jnp.float32
    assert float(T32) == pytest.approx(float(T64), rel=1e-5)


@pytest.mark.slow
def test_float32_cartesian():
    q0, q1 = _cartesian_pair()
    q32, ok, T32, _ = cartesian(
        ROBOT.astype(jnp.float32), jnp.asarray(q0, jnp.float32), jnp.asarray(q1, jnp.float32)
    )
    q64, _, T64, _ = cartesian(ROBOT, q0, q1)
    assert q32.dtype == jnp.float32 and T32.dtype == jnp.float32 and bool(ok.all())
    np.testing.assert_allclose(q32, q64, atol=1e-4)
    assert float(T32) == pytest.approx(float(T64), rel=1e-2)


def test_float32_other_functions():
    f32 = jnp.float32
    assert profile("quintic", jnp.asarray(0.5, f32)).dtype == f32
    assert profile("lspb", interp.dense_s(5, f32), 0.25).dtype == f32
    wp = jnp.asarray(_waypoints(3), f32)
    s32 = interp.dense_s(5, f32)
    h = hermite(wp, s32)
    assert h.dtype == f32
    np.testing.assert_allclose(h, hermite(np.asarray(wp, float), np.asarray(s32, float)), atol=1e-5)
    assert stop_at_waypoints("lspb", wp, s32, jnp.ones(2, f32)).dtype == f32
    t, valid, truncated = frame_times(jnp.asarray(1.0, f32), 10.0, 12)
    assert t.dtype == f32 and valid.dtype == jnp.bool_ and truncated.dtype == jnp.bool_
    assert int(valid.sum()) == 11 and float(t[10]) == 1.0
    assert frame_s(jnp.asarray(1.0, f32), 10.0, 12)[0].dtype == f32
