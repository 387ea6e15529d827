"""The numeric multi-start IK: against the closed forms where both exist, round trips on arms
that have none (the Panda, URDF chains, bent DH arms), distinct branches, limits, bad settings."""

from __future__ import annotations

import dataclasses
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import np_fk

import jaxvis as jv
from jaxvis.kinematics import ik as ik_mod
from jaxvis.kinematics import ik_seeds

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"


def _wrap(x):
    return x - 2 * np.pi * np.ceil((x - np.pi) / (2 * np.pi))


def _draw(robot, rng, n):
    lo, hi = np.asarray(robot.qlim).T
    return rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi), (n, robot.n))


def _solve_batch(robot, Ts, q_ref=None):
    """``(q (N, B, n), valid (N, B))`` of ``ik`` over poses, one executable."""
    if q_ref is None:
        f = jax.jit(jax.vmap(lambda r, T: (jv.ik(r, T).q, jv.ik(r, T).valid), in_axes=(None, 0)))
        out = f(robot, jnp.asarray(Ts))
    else:
        f = jax.jit(jax.vmap(lambda r, T, q: (jv.ik(r, T, q).q, jv.ik(r, T, q).valid), in_axes=(None, 0, 0)))
        out = f(robot, jnp.asarray(Ts), jnp.asarray(q_ref))
    return tuple(np.asarray(x) for x in out)


def _numeric_panda():
    return dataclasses.replace(jv.robots.panda(), numeric_ik=jv.NumericIK())


def _fk_batch(robot, Q):
    return np.asarray(jax.jit(jax.vmap(jax.vmap(lambda q: jv.fk(robot, q))))(jnp.asarray(Q)))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5e", "crs_a465"])
def test_numeric_finds_the_closed_form_branches(name, rng):
    """Where a closed form exists, the numeric solver (forced) finds >= 98.5 % of its valid
    branches on poses drawn in the limits (the benchmark measures 99.05 % on 2 x 10^4 UR5e poses
    in float32), and each numeric solution is one of them or another true solution."""
    robot = getattr(jv.robots, name)()
    num = dataclasses.replace(robot, numeric_ik=jv.NumericIK())
    q = _draw(robot, rng, 300)
    Ts = np.stack([np_fk(robot, x) for x in q])
    Qc, Vc = _solve_batch(robot, Ts)
    Qn, Vn = _solve_batch(num, Ts)
    assert Qn.shape == Qc.shape == (300, 8, 6)
    d = np.abs(_wrap(Qc[:, :, None, :] - Qn[:, None, :, :])).max(-1)  # (N, closed, numeric)
    found = ((d < 1e-3) & Vn[:, None, :]).any(-1) & Vc
    frac = found.sum() / Vc.sum()
    print(f"{name}: numeric IK found {found.sum()} of {Vc.sum()} closed-form branches ({100 * frac:.2f} %)")
    assert frac >= 0.985
    err = np.abs(_fk_batch(robot, Qn) - Ts[:, None]).max((-1, -2))
    assert err[Vn].max() < 1e-4  # NumericIK.tol
    assert np.median(err[Vn]) < 1e-12  # converged (quadratically) in float64
    # the closed form is complete, the numeric search says it may not be
    assert jv.ik(robot, Ts[0]).complete and not jv.ik(num, Ts[0]).complete


@pytest.mark.parametrize("source", ["panda", pytest.param("panda.urdf", marks=pytest.mark.slow),
                                    pytest.param("ur5e.urdf", marks=pytest.mark.slow)])
@pytest.mark.slow
def test_round_trips_on_arms_without_a_closed_form(source, rng):
    """Panda (modified DH, 7 joints, the numeric solver forced over its closed form) and URDF
    chains: nearly every pose drawn in the limits gets solutions, every solution reaches its
    pose, lies in the limits, and the branches are distinct. A pose beyond the reach (the last)
    gets finite numbers and no solution."""
    robot = _numeric_panda() if source == "panda" else jv.Robot.from_urdf(DATA / source)
    assert jv.ik_solver(robot) == "numeric"
    q = _draw(robot, rng, 200)
    Ts = np.stack([np_fk(robot, x) for x in q])
    Ts[-1, :3, 3] = [2.5, 0.0, 0.3]  # beyond the reach (under 1 m for both arms)
    Q, V = _solve_batch(robot, Ts)
    assert np.isfinite(Q).all() and not V[-1].any()
    Q, V, Ts, q = Q[:-1], V[:-1], Ts[:-1], q[:-1]
    print(f"{source}: {100 * V.any(1).mean():.1f} % of poses solved, {V.sum(1).mean():.2f} solutions a pose")
    assert V.any(1).mean() >= 0.97 and V.sum(1).mean() > 5
    err = np.abs(_fk_batch(robot, Q) - Ts[:, None]).max((-1, -2))
    assert err[V].max() < 1e-4
    lo, hi = np.asarray(robot.qlim).T
    assert ((Q >= lo) & (Q <= hi)).all(-1)[V].all()
    cfg = jv.NumericIK()
    for k in range(len(q)):
        good = Q[k][V[k]]
        if len(good) > 1:
            sep = np.abs(_wrap(good[:, None] - good[None])).max(-1) + np.eye(len(good)) * 10
            assert sep.min() >= cfg.distinct_rad


@pytest.mark.slow
def test_q_ref_is_the_first_branch_when_it_solves(rng):
    """Seed 0 is ``q_ref``: the first branch is the configuration the pose came from (what a
    tracking caller wants). A 3-joint arm reaches only poses of its own, found from q_ref."""
    robot = jv.Robot.from_dh(d=[0.3, 0.0, 0.0], a=[0.0, 0.4, 0.3], alpha=[np.pi / 2, 0.0, 0.0],
                             name="three joints", qlim=[[-3, 3]] * 3)
    q = _draw(robot, rng, 50)
    Ts = np.stack([np_fk(robot, x) for x in q])
    Q, V = _solve_batch(robot, Ts, q_ref=q)
    assert V[:, 0].all()
    assert np.abs(Q[:, 0] - q).max() < 1e-9


@pytest.mark.slow
def test_float32_solutions(rng):
    robot = _numeric_panda()
    q = _draw(robot, rng, 100)
    Ts = np.stack([np_fk(robot, x) for x in q]).astype(np.float32)
    Q, V = _solve_batch(robot.astype(jnp.float32), Ts)
    assert Q.dtype == np.float32 and V.any(1).mean() >= 0.97
    err = np.abs(np.stack([[np_fk(robot, x) for x in row] for row in Q.astype(np.float64)]) - Ts[:, None]).max((-1, -2))
    assert err[V].max() < 1e-4 and np.median(err[V]) < 2e-6


@pytest.mark.slow
def test_settings_shape_the_solution_and_bad_settings_are_named():
    robot = jv.Robot.from_dh(d=[0.3, 0.0, 0.0], a=[0.0, 0.4, 0.3], alpha=[np.pi / 2, 0.0, 0.0])
    robot = dataclasses.replace(robot, numeric_ik=jv.NumericIK(branches=12, seeds=30))
    T = np.asarray(jv.fk(robot, np.full(3, 0.2)))
    sol = jax.jit(jv.ik)(robot, T)
    assert sol.q.shape == (12, 3) and sol.n_branches == 12 and len(jv.branch_labels(robot)) == 12
    for field, bad in (("seeds", 0), ("branches", 2.5), ("iters", -1), ("tol", 0.0), ("distinct_rad", float("nan")),
                       ("chain_steps", 0)):
        with pytest.raises(ValueError, match=rf"^NumericIK\.{field}: must be a positive"):
            jv.NumericIK(**{field: bad})


@pytest.mark.slow
def test_the_chain_of_starts_ends_where_the_starts_run_apart_end(rng):
    """``NumericIK.chain_steps``: the starts run one after another in one chain, each until it
    settles or runs out of steps. With steps enough for every start, each start ends where it ends run
    on its own for all its steps (the same solution, or unconverged in both); a smaller budget
    leaves the last starts unreached (unconverged), never wrong."""
    robot = jv.robots.ur5e()
    cfg = jv.NumericIK(chain_steps=None)
    q = _draw(robot, rng, 60)
    Ts = jnp.asarray(np.stack([np_fk(robot, x) for x in q]))
    n, S = robot.n, cfg.seeds
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    seeds = 0.5 * (lo + hi) + jnp.asarray(ik_seeds.halton(S, n) - 0.5) * jnp.minimum(hi - lo, 2 * np.pi)

    def apart(T):
        target = jv.kinematics.se3.rt_from_matrix(T)
        q_end, ep, er = jax.vmap(lambda q0: ik_mod._lm_solve(robot, target, tuple(q0[j] for j in range(n)), cfg))(seeds)
        return jnp.stack(q_end, -1), ep + er

    def chain(T, steps):
        return ik_mod._lm_chain(robot, jv.kinematics.se3.rt_from_matrix(T), seeds,
                                dataclasses.replace(cfg, chain_steps=steps))

    Qa, Ra = (np.asarray(x) for x in jax.jit(jax.vmap(apart))(Ts))
    Qb, Rb = (np.asarray(x) for x in jax.jit(jax.vmap(lambda T: chain(T, cfg.iters + 1)))(Ts))
    ok_a, ok_b = Ra < cfg.tol, Rb < cfg.tol
    assert ok_a.mean() > 0.8
    np.testing.assert_array_equal(ok_a, ok_b)
    assert np.abs(_wrap(Qa - Qb)).max(-1)[ok_a].max() < 1e-9
    # Settled at float64's floor, not merely under tol (where a start ends slowly converging
    # after all its steps, so does the start run alone).
    err_a, err_b = (np.abs(_fk_batch(robot, Q) - np.asarray(Ts)[:, None]).max((-1, -2)) for Q in (Qa, Qb))
    assert np.median(err_b[ok_b]) < 1e-14 and (err_b <= err_a + 1e-9)[ok_b].all()
    Qc, Rc = (np.asarray(x) for x in jax.jit(jax.vmap(lambda T: chain(T, 5)))(Ts))
    ok_c = Rc < cfg.tol
    assert ok_c.sum() < ok_a.sum() and not (ok_c & ~ok_a).any()
    assert np.abs(_wrap(Qa - Qc)).max(-1)[ok_c].max() < 1e-9
    reached = np.isfinite(Rc)
    assert not reached[:, -1].all() and (np.diff(reached.astype(int), axis=1) <= 0).all()  # in seed order


BENT = dict(a=[0.0, 0.3048, 0.0, 0.0, 0.05, 0.0])  # alpha says spherical wrist, but a5 != 0


def test_a_bent_wrist_is_refused_by_name():
    """The closed form would be silently wrong, so the host edge names the field."""
    bent = jv.robots.crs_a465(**BENT)
    with pytest.raises(ValueError, match=r"robot\.a\[4\]: must be 0 for a spherical wrist.*numeric_ik"):
        jv.ik(bent, np_fk(bent, np.zeros(6)))
    jv.kinematics.check_closed_form(dataclasses.replace(bent, numeric_ik=jv.NumericIK()))


@pytest.mark.slow  # compiles the numeric IK (~8 s)
def test_a_bent_wrist_with_numeric_ik_set_solves():
    bent = jv.robots.crs_a465(**BENT)
    q = np.array([0.2, -0.5, 1.0, 0.3, 0.6, -0.4])
    T = np_fk(bent, q)
    fixed = dataclasses.replace(bent, numeric_ik=jv.NumericIK())
    sol = jv.ik(fixed, T)
    Q, V = np.asarray(sol.q), np.asarray(sol.valid)
    assert V.any() and np.abs(_wrap(Q[V] - q)).max(-1).min() < 1e-6


def test_halton_points():
    h = ik_seeds.halton(4, 2)
    np.testing.assert_allclose(h[:, 0], [0.5, 0.25, 0.75, 0.125])
    np.testing.assert_allclose(h[:, 1], [1 / 3, 2 / 3, 1 / 9, 4 / 9])
    assert ik_seeds.halton(40, 7).min() > 0 and ik_seeds.halton(40, 7).max() < 1
