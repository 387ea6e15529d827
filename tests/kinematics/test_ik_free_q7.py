"""The Panda's closed form with joint 7 as a parameter (``ik_free_q7``): round trips against the
float64 numpy FK, completeness at the configuration's own q7, the numeric IK's solutions among
its branches, float32, the grid, a pose out of reach, the singular shoulder, and the host edge."""

from __future__ import annotations

import dataclasses
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import np_fk, np_fk_batch

import jaxvis as jv

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"


def _wrap(x):
    return x - 2 * np.pi * np.ceil((x - np.pi) / (2 * np.pi))


def _draw(robot, rng, n):
    lo, hi = np.asarray(robot.qlim).T
    return rng.uniform(lo, hi, (n, robot.n))


def _solve(robot, Ts, grids):
    """``(q (N, 8K, 7), reachable, valid)`` of ``ik_free_q7`` at per-pose grids ``(N, K)``."""
    f = jax.jit(jax.vmap(lambda T, g: (lambda s: (s.q, s.reachable, s.valid))(jv.ik_free_q7(robot, T, g))))
    return tuple(np.asarray(x) for x in f(jnp.asarray(Ts), jnp.asarray(grids)))


def _pose_err(robot, Q, Ts):
    """Largest entry of ``|fk(q) - T|`` per branch, by the float64 numpy FK."""
    T = np_fk_batch(robot, Q.reshape(-1, robot.n)).reshape(*Q.shape[:-1], 4, 4)
    return np.abs(T - Ts[:, None]).max((-1, -2))


def test_round_trips_and_the_configuration_is_among_its_branches(rng):
    """Configurations drawn in the limits, solved with their own q7 and two other values: every
    reachable branch meets the pose (float64, numpy FK), the drawn configuration is one of the
    8 branches at its q7, and the grid value is joint 7 of its 8 branches."""
    robot = jv.robots.panda()
    assert jv.ik_solver(robot) == "free_q7"
    q = _draw(robot, rng, 400)
    Ts = np_fk_batch(robot, q)
    grids = np.stack([q[:, 6], np.full(len(q), -1.0), np.full(len(q), 2.0)], axis=1)
    Q, R, V = _solve(robot, Ts, grids)
    assert Q.shape == (400, 24, 7) and np.isfinite(Q).all()
    np.testing.assert_array_equal(Q[:, :, 6], np.repeat(grids, 8, axis=1))
    err = _pose_err(robot, Q, Ts)
    assert err[R].max() < 1e-10
    d = np.abs(_wrap(Q[:, :8] - q[:, None])).max(-1)  # the branches at the drawn q7
    hit = d.min(-1) < 1e-8
    assert hit.all(), np.sort(d.min(-1))[-5:]
    assert V[np.arange(400), d[:, :8].argmin(-1)].all()  # ... and valid (reachable, in the limits)
    lo, hi = np.asarray(robot.qlim).T
    np.testing.assert_array_equal(V, R & ((Q >= lo) & (Q <= hi)).all(-1))


@pytest.mark.slow  # compiles its own programs (10-20 s)
def test_the_numeric_solutions_are_among_the_closed_form_branches(rng):
    """Where both solve the Panda: each solution of the numeric multi-start IK (arbitrary q7) is
    one of the closed form's 8 branches at that q7. Two independent solvers agree."""
    robot = jv.robots.panda()
    num = dataclasses.replace(robot, numeric_ik=jv.NumericIK())
    lo, hi = np.asarray(robot.qlim).T
    q = rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi), (60, 7))
    Ts = np_fk_batch(robot, q)
    f = jax.jit(jax.vmap(lambda T: (jv.ik(num, T).q, jv.ik(num, T).valid)))
    Qn, Vn = (np.asarray(x) for x in f(jnp.asarray(Ts)))
    assert Vn.sum() > 300
    Q, R, V = _solve(robot, Ts, Qn[:, :, 6])  # the closed form at each numeric solution's q7
    Qk = Q.reshape(60, 8, 8, 7)  # (pose, numeric solution k, branch, joint)
    d = np.abs(_wrap(Qk - Qn[:, :, None, :])).max(-1).min(-1)
    # the numeric solve stops within NumericIK.tol of the pose: compare the ones it converged
    exact = Vn & (_pose_err(robot, Qn, Ts) < 1e-10)
    print(f"{Vn.sum()} numeric solutions ({exact.sum()} to 1e-10): worst distance to a closed-form "
          f"branch {d[exact].max():.2e} rad ({d[Vn].max():.2e} for all)")
    assert exact.sum() > 0.8 * Vn.sum() and d[exact].max() < 1e-6 and d[Vn].max() < 1e-2


@pytest.mark.slow  # compiles its own programs (10-20 s)
def test_default_grid_float32_and_labels(rng):
    """``ik`` on the Panda: 64 branches at ``FREE_Q7_VALUES`` values of q7 through its limits
    (``q_ref``'s q7 first where given), labelled; float32 meets the pose to ~3e-7 (median)."""
    robot = jv.robots.panda()
    K = jv.kinematics.ik.FREE_Q7_VALUES
    lo, hi = np.asarray(robot.qlim).T
    grid = np.asarray(jv.free_q7_grid(robot))
    np.testing.assert_allclose(grid, lo[6] + (np.arange(K) + 0.5) / K * (hi[6] - lo[6]))
    q = _draw(robot, rng, 300)
    Ts = np_fk_batch(robot, q).astype(np.float32)
    r32 = robot.astype(jnp.float32)
    f = jax.jit(jax.vmap(lambda T, qr: (jv.ik(r32, T).q, jv.ik(r32, T).valid, jv.ik(r32, T, q_ref=qr).q)))
    Q, V, Qr = (np.asarray(x) for x in f(jnp.asarray(Ts), jnp.asarray(q, jnp.float32)))
    assert Q.shape == (300, 8 * K, 7) and Q.dtype == np.float32
    assert len(jv.branch_labels(robot)) == 8 * K and jv.branch_labels(robot)[9] == "q7[1]/elbow+/wrist+/shoulder-"
    np.testing.assert_allclose(Q[:, ::8, 6], np.broadcast_to(grid, (300, K)), atol=1e-6)
    np.testing.assert_allclose(Qr[:, 0, 6], q[:, 6], atol=1e-6)  # q_ref's q7 leads the grid
    assert V.any(1).mean() > 0.85  # 93 % measured (float64, FREE_Q7_VALUES' notes)
    err = _pose_err(robot, Q.astype(np.float64), Ts.astype(np.float64))
    assert np.median(err[V]) < 2e-6 and err[V].max() < 1e-3
    assert not jv.ik(robot, Ts[0].astype(np.float64)).complete  # the q7 curves are sampled


@pytest.mark.slow  # compiles its own programs (10-20 s)
def test_out_of_reach_and_the_shoulder_on_the_base_axis():
    """A pose beyond the reach: finite numbers, nothing reachable. Axis 3 on the base axis (q2
    = 0, so q1 and q3 are one freedom): the solve still meets the pose."""
    robot = jv.robots.panda()
    far = np.eye(4)
    far[:3, 3] = [1.5, 0.0, 0.4]
    sol = jax.jit(jv.ik)(robot, jnp.asarray(far))
    assert np.isfinite(np.asarray(sol.q)).all() and not np.asarray(sol.reachable).any()
    q = np.array([0.4, 0.0, 0.3, -1.8, 0.2, 1.5, 0.5])
    T = np_fk(robot, q)
    Q, R, V = _solve(robot, T[None], q[None, 6:])
    err = _pose_err(robot, Q, T[None])
    assert R.any() and err[R].max() < 1e-9
    assert V.any()


def test_a_bent_panda_is_refused_by_name_and_other_seven_joint_arms_go_numeric():
    """The structure is read from alpha, the lengths checked at the host edge: an offset between
    axes 5 and 6 would make the closed form silently wrong, so it is refused, with the way out."""
    bent = jv.robots.panda(a=[0.0, 0.0, 0.0, 0.0825, -0.0825, 0.02, 0.088])
    with pytest.raises(ValueError, match=r"robot\.a\[5\]: must be 0 for the free-q7 closed form.*numeric_ik"):
        jv.ik(bent, np_fk(bent, np.zeros(7)))
    jv.kinematics.check_closed_form(dataclasses.replace(bent, numeric_ik=jv.NumericIK()))
    # 7 joints in standard DH, or a bent alpha: no closed form claims them
    std = jv.Robot.from_dh(d=[0.3, 0, 0.3, 0, 0.3, 0, 0.1], a=[0] * 7, alpha=[np.pi / 2, -np.pi / 2] * 3 + [0.0])
    assert jv.ik_solver(std) == "numeric"
    al = np.array([0, -90, 90, 90, -90, 60, 90]) * np.pi / 180
    assert jv.ik_solver(jv.robots.panda(alpha=al)) == "numeric"


@pytest.mark.slow  # compiles its own solve (~7 s)
def test_the_panda_urdf_gets_the_closed_form(rng):
    """The Panda read from a URDF is a chain (the numeric IK); ``prefer_closed_form`` finds its
    modified DH table (other signs and offsets than the maker's), with the same FK, and the
    closed form solves it."""
    chain = jv.Robot.from_urdf(DATA / "panda.urdf")
    assert jv.ik_solver(chain) == "numeric"
    robot = jv.prefer_closed_form(chain)
    assert jv.ik_solver(robot) == "free_q7" and robot.convention == "modified"
    q = _draw(robot, rng, 200)
    Ts = np_fk_batch(robot, q)
    np.testing.assert_allclose(Ts, np.stack([np_fk(chain, x) for x in q]), atol=1e-12)
    Q, R, V = _solve(robot, Ts, q[:, 6:])
    assert _pose_err(robot, Q, Ts)[R].max() < 1e-10
    assert (np.abs(_wrap(Q - q[:, None])).max(-1).min(-1) < 1e-8).all()
