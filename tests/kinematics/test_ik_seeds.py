"""The numeric IK's start table (``kinematics.ik_seeds``): the canonical coordinates' invariance
under joints 1 and n, the starts it gives, reproducibility, and the tabled solver against the
closed form."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import np_fk

import jaxvis as jv
from jaxvis.kinematics import ik_seeds, se3


def _wrap(x):
    return (x + np.pi) % (2 * np.pi) - np.pi


def _coords(robot, Q):
    frame = jnp.asarray(ik_seeds.axis_frame(robot))

    def one(q):
        c, phi, psi = ik_seeds.canonical(frame, jv.kinematics.robot.fk_rt(robot, q))
        return jnp.stack(c), phi, psi

    return tuple(np.asarray(x) for x in jax.jit(jax.vmap(one))(jnp.asarray(Q)))


def _draw(robot, rng, n):
    lo, hi = np.asarray(robot.qlim).T
    return rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi), (n, robot.n))


def _bent_arm():
    """A 6R arm no closed form here solves (the UR5e with its wrist axes bent off)."""
    ur = jv.robots.ur5e()
    return jv.Robot.from_dh(d=np.asarray(ur.d), a=np.asarray(ur.a) + np.array([0, 0, 0, 0.02, 0.03, 0]),
                            alpha=np.asarray(ur.alpha) + np.array([0, 0, 0, 0.2, -0.15, 0]),
                            qlim=np.asarray(ur.qlim), name="bent")


@pytest.mark.parametrize("name", ["ur5e", "panda", "chain", "bent"])
def test_joint_1_and_the_last_joint_move_only_phi_and_psi(name, rng):
    """Turning joint 1 by d adds d to phi and leaves the other coordinates; turning the last joint
    by d adds d to psi and leaves the rest: what lets one table entry serve every turn of both."""
    robot = {"chain": lambda: jv.robots.ur5e().as_chain(), "bent": _bent_arm}.get(name, lambda: getattr(jv.robots, name)())()
    q = _draw(robot, rng, 200)
    d = rng.uniform(-2.5, 2.5, 200)
    C, phi, psi = _coords(robot, q)
    for j, moved, kept in ((0, phi, psi), (robot.n - 1, psi, phi)):
        q2 = q.copy()
        q2[:, j] += d
        C2, phi2, psi2 = _coords(robot, q2)
        moved2, kept2 = (phi2, psi2) if j == 0 else (psi2, phi2)
        np.testing.assert_allclose(C2, C, atol=1e-9)
        assert np.abs(_wrap(moved2 - moved - d)).max() < 1e-9
        assert np.abs(_wrap(kept2 - kept)).max() < 1e-9
    # The coordinates do vary with the other joints (the test above could not pass on constants).
    q3 = q.copy()
    q3[:, 1] += 0.3
    assert np.abs(_coords(robot, q3)[0] - C).max() > 0.05


def test_the_table_is_reproducible_and_compares_by_its_numbers():
    robot = jv.robots.ur5e()
    a = ik_seeds.build_seed_table(robot, samples=20_000, bins=(4, 4, 4, 4), slots=8)
    b = ik_seeds.build_seed_table(robot, samples=20_000, bins=(4, 4, 4, 4), slots=8)
    c = ik_seeds.build_seed_table(robot, samples=20_000, bins=(4, 4, 4, 4), slots=8, seed=1)
    assert a == b and hash(a) == hash(b) and a.digest == b.digest
    np.testing.assert_array_equal(a.q, b.q)
    assert a != c
    assert a.q.shape == (256, 8, 6) and a.filled.shape == (256, 8)
    # Filled slots first in every cell, and distinct by the first spread (1 rad) among the first pass.
    assert not (np.diff(a.filled.astype(int), axis=1) > 0).any()
    assert 0.2 < a.filled.mean() < 1.0


def test_a_pose_gets_a_table_start_near_its_own_configuration(rng):
    """Each pose comes from a configuration, one of its branches; the table (built from other
    samples) gives a start within 0.8 rad of it in every joint for nearly every pose, where the
    quasi-random starts the untabled solver uses are rarely that near."""
    robot = jv.robots.ur5e()
    table = ik_seeds.build_seed_table(robot, samples=400_000)
    q = _draw(robot, rng, 400)
    Ts = jnp.asarray(np.stack([np_fk(robot, x) for x in q]))
    S = np.asarray(jax.jit(jax.vmap(lambda T: ik_seeds.table_starts(table, se3.rt_from_matrix(T))))(Ts))
    assert S.shape == (400, 24, 6)
    near = np.abs(_wrap(S - q[:, None, :])).max(-1).min(-1)
    H = np.asarray(ik_seeds.halton_starts(robot.qlim, 24, jnp.float64))
    near_h = np.abs(_wrap(H[None] - q[:, None, :])).max(-1).min(-1)
    assert (near < 0.8).mean() > 0.9, np.percentile(near, [50, 90])
    assert (near_h < 0.8).mean() < 0.3


@pytest.mark.slow
def test_the_tabled_solver_finds_the_closed_form_branches_in_fewer_steps(rng):
    """``NumericIK.for_robot`` on the UR5e: 256 steps a pose (32 starts x 8) find as many of the
    closed form's branches as the untabled 640 (40 x 16), >= 98.5 % (the benchmark: 99.1 % on
    2 x 10^4 float32 poses), and every solution is one (FK round trip within ``tol``, most at
    rounding)."""
    robot = jv.robots.ur5e()
    tabled = dataclasses.replace(robot, numeric_ik=jv.NumericIK.for_robot(robot, samples=400_000))
    plain = dataclasses.replace(robot, numeric_ik=jv.NumericIK())
    assert tabled.numeric_ik.seeds * tabled.numeric_ik.chain_steps + 24 * 8 == 256
    q = _draw(robot, rng, 300)
    Ts = jnp.asarray(np.stack([np_fk(robot, x) for x in q]))
    solve = jax.jit(jax.vmap(lambda r, T: (jv.ik(r, T).q, jv.ik(r, T).valid), in_axes=(None, 0)))
    Qc, Vc = (np.asarray(x) for x in solve(robot, Ts))

    def recall(r):
        Qn, Vn = (np.asarray(x) for x in solve(r, Ts))
        d = np.abs(_wrap(Qc[:, :, None, :] - Qn[:, None, :, :])).max(-1)
        found = ((d < 1e-3) & Vn[:, None, :]).any(-1) & Vc
        err = np.abs(np.asarray(jax.vmap(jax.vmap(lambda x: jv.fk(robot, x)))(jnp.asarray(Qn))) - np.asarray(Ts)[:, None])
        e = err.max((-1, -2))[Vn]  # a start out of steps under tol is accepted, so under 1e-4
        assert e.max() < 1e-4 and np.median(e) < 1e-12
        return found.sum() / Vc.sum()

    r_tab, r_plain = recall(tabled), recall(plain)
    assert r_tab >= 0.985 and r_tab >= r_plain - 0.005, (r_tab, r_plain)


@pytest.mark.slow
def test_an_arm_without_a_closed_form_is_solved_from_its_table(rng):
    robot = _bent_arm()
    assert jv.ik_solver(robot) == "numeric"
    tabled = dataclasses.replace(robot, numeric_ik=jv.NumericIK.for_robot(robot, samples=300_000))
    q = _draw(robot, rng, 100)
    Ts = jnp.asarray(np.stack([np_fk(robot, x) for x in q]))
    sol = jax.jit(jax.vmap(lambda r, T: (jv.ik(r, T).q, jv.ik(r, T).valid), in_axes=(None, 0)))
    Qn, Vn = (np.asarray(x) for x in sol(tabled, Ts))
    _, Vp = (np.asarray(x) for x in sol(dataclasses.replace(robot, numeric_ik=jv.NumericIK()), Ts))
    err = np.abs(np.asarray(jax.vmap(jax.vmap(lambda x: jv.fk(robot, x)))(jnp.asarray(Qn))) - np.asarray(Ts)[:, None])
    e = err.max((-1, -2))[Vn]
    assert Vn.any(-1).all() and e.max() < 1e-4 and np.median(e) < 1e-12
    # every pose's own configuration is among its solutions, and as many branches as untabled
    d = np.abs(_wrap(Qn - q[:, None, :])).max(-1)
    assert ((d < 1e-3) & Vn).any(-1).mean() > 0.97
    assert Vn.sum() >= 0.98 * Vp.sum()


def test_bad_table_settings_are_named():
    robot = jv.robots.ur5e()
    for kw, field in ((dict(bins=(8, 8, 8)), "bins"), (dict(slots=0), "slots"), (dict(samples=2.5), "samples"),
                      (dict(spread_rad=(1.0, -0.5)), "spread_rad")):
        with pytest.raises(ValueError, match=rf"^build_seed_table: {field}"):
            ik_seeds.build_seed_table(robot, **kw)
    with pytest.raises(ValueError, match=r"^NumericIK\.seed_table: must be a SeedTable"):
        jv.NumericIK(seed_table=np.zeros((4, 24, 6)))
    table = ik_seeds.build_seed_table(robot, samples=5_000, bins=(2, 2, 2, 2), slots=4)
    panda = dataclasses.replace(jv.robots.panda(), numeric_ik=jv.NumericIK(seed_table=table))
    with pytest.raises(ValueError, match=r"^NumericIK\.seed_table: built for 6 joints, the robot has 7"):
        jv.ik(panda, jnp.eye(4))
