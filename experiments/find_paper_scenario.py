"""Seeded search for a scenario that meets every claim of the paper's experiment (IV-D, V-E).

    python experiments/find_paper_scenario.py [--seed 0] [--n 20000] [--rounds 10] [--write]

Candidates follow the paper's description and the leads in paper-scenario.md: the goal is
a joint configuration with a nearly straight wrist (|q5| <= 25 deg), the camera sits near the
J6 axis (hand-eye offset 0-3 cm sideways, 0-6 cm along the flange axis), the 20 cm cube
stands upright (random yaw) 0.30-0.45 m along the goal camera's optical axis (aim offset
<= 4 cm) on a plausible table spot (centre 0.20-0.60 m from the base axis, 0.0-0.3 m high),
and the start camera looks down at it from 0.30-0.45 m (tilt <= 10 deg, any roll), the arm on
a random in-limit IK branch of that pose. Lenses 2.5, 3.0 and 3.5 mm; the reduced field of
view is 33 % narrower in angle (``Camera.with_fov_scale(0.67)``).

Funnel (batched, float32, then float64 checks of the survivors with ``jaxvis.paper``):
  1. goal pose: 8 reachable IK branches, exactly 4 within limits; start overhead; in-plane
     and out-of-plane rotation between start and goal views both >= 30 deg;
  2. normal lens, joint-linear: exactly 2 of the 4 branches visible (border 10 px), robustly
     (visible ones >= 3 px inside, failing ones <= -3 px);
  3. reduced lens: no branch visible (all <= -3 px);
  4. plan with the reduced lens (``jaxvis.paper.PAPER_CONFIG``): waypoints, 1 waypoint (3
     configurations), the servo converged with damping active, over 1000 path points;
  5. ``jaxvis.paper.check`` of the whole claim table in float64.
The first qualifying candidate in id order is the result; ``--write`` freezes it into
``jaxvis/data/paper_scenario.json`` (the data behind ``jv.scenarios.paper()``).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxvis as jv  # noqa: E402
from jaxvis import paper  # noqa: E402
from jaxvis.planner import ends_visible  # noqa: E402
from jaxvis.scenarios import camera_pose  # noqa: E402

DEG = np.pi / 180
LENSES_MM = (2.5, 3.0, 3.5)
ROBUST_PX = 3.0
DISTANCE_M = (0.35, 0.60)  # camera to target centre at both ends (the reduced lens must fit the cube)
OVERHEAD_MAX = 10.0  # deg, the start view's largest tilt from straight down
Q5_MAX = 25.0  # deg, the goal wrist's largest bend
TABLE_MIN_Z = -0.6  # m, lowest target centre (the arm may stand on a pedestal)


def _u(k, lo, hi, dtype, shape=()):
    return jax.random.uniform(k, shape, dtype, lo, hi)


def candidate(robot, key, dtype):
    """One candidate ``(Scenario, facts)`` from its key (module notes)."""
    ks = jax.random.split(key, 16)
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    # the goal: a joint configuration with a nearly straight wrist; the target ahead of its camera
    q_goal = _u(ks[0], 0.9 * lo, 0.9 * hi, dtype, (6,)).at[4].set(_u(ks[1], -Q5_MAX * DEG, Q5_MAX * DEG, dtype))
    T_ee_cam = jnp.eye(4, dtype=dtype).at[0, 3].set(_u(ks[2], 0.0, 0.03, dtype)).at[2, 3].set(_u(ks[3], 0.0, 0.06, dtype))
    T1 = jv.fk(robot, q_goal) @ T_ee_cam
    aim = _u(ks[4], -0.04, 0.04, dtype, (2,))
    p_t = (T1 @ jnp.stack([aim[0], aim[1], _u(ks[5], *DISTANCE_M, dtype), jnp.ones((), dtype)]))[:3]
    T_base_obj = jv.se3.make_transform(jv.se3.rot_z(_u(ks[6], -np.pi, np.pi, dtype)), p_t)
    # the start: looking down at the target from 0.30-0.45 m, on the in-limit IK branch with
    # the straightest wrist (its wrist-flip twin is then nearly a roll about the optical axis)
    T0 = camera_pose(p_t, _u(ks[7], *DISTANCE_M, dtype), _u(ks[8], 0.0, OVERHEAD_MAX * DEG, dtype),
                     _u(ks[9], -np.pi, np.pi, dtype), _u(ks[10], -np.pi, np.pi, dtype))
    sol0 = jv.ik(robot, T0 @ jv.se3.inverse(T_ee_cam))
    score = jnp.where(sol0.valid, -jnp.abs(sol0.q[:, 4]), -jnp.inf)
    q0 = jnp.clip(sol0.q[jnp.argmax(score)], lo, hi)
    sc = jv.Scenario(q_initial=q0, T_cam_obj_initial=jv.se3.inverse(T0) @ T_base_obj,
                     T_cam_obj_goal=jv.se3.inverse(T1) @ T_base_obj, T_ee_cam=T_ee_cam,
                     points_obj=jv.target.paper_cube(dtype))
    # the target below the shoulder, not inside the base's footprint (the arm may stand on a pedestal)
    table = (jnp.linalg.norm(p_t[:2]) >= 0.15) & (p_t[2] >= TABLE_MIN_Z) & (p_t[2] <= 0.33)
    in_plane, out_of_plane = paper.view_rotation(T0, T1)
    facts = dict(table=table, start_ok=jnp.any(sol0.valid) & table, in_plane_deg=in_plane,
                 out_of_plane_deg=out_of_plane, start_tilt_deg=paper.tilt_from_vertical(T0))
    return sc, facts


def stage_fns(robot, cfg):
    def one(cam, cam_small, key):
        sc, facts = candidate(robot, key, robot.d.dtype)
        sol = jv.ik(robot, sc.T_base_ee_goal(robot), q_ref=sc.q_initial)
        d = jv.evaluate_direct(robot, cam, sc, cfg)
        ds = jv.evaluate_direct(robot, cam_small, sc, cfg)
        m, ms = d.paths.min_margin[0], ds.paths.min_margin[0]
        inl = d.branch_valid
        vis = d.visible[0]
        robust = jnp.all(jnp.where(inl, (m >= ROBUST_PX) | (m <= -ROBUST_PX), True))
        ok = (facts["start_ok"] & jnp.all(sol.reachable) & (jnp.sum(inl) == 4)
              & (facts["start_tilt_deg"] <= OVERHEAD_MAX + 0.5)
              & (jnp.sum(vis & inl) == 2) & robust
              & jnp.all(jnp.where(inl, ms <= -ROBUST_PX, True))
              & ends_visible(robot, cam_small, sc, cfg.border_px))  # the servo needs both ends in view
        return sc, ok

    return jax.jit(jax.vmap(one, in_axes=(None, None, 0)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n", type=int, default=100000, help="candidates per lens and round")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--write", action="store_true", help="freeze the result into jaxvis/data/paper_scenario.json")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    robot32 = jv.robots.crs_a465(dtype=jnp.float32)
    cfg32 = dataclasses.replace(paper.PAPER_CONFIG, schemes=("linear",))
    fn = stage_fns(robot32, cfg32)
    examined, funnel = 0, {"direct_claims": 0, "plan_claims": 0, "all_claims": 0}
    found = best = None
    plan_mix = collections.Counter()  # (status, waypoints, damping active, > 1000 points) of direct hits
    base = jax.random.PRNGKey(args.seed)
    for r in range(args.rounds):
        for li, lens in enumerate(LENSES_MM):
            cam = jv.cameras.xc_hr70(focal_mm=lens, dtype=jnp.float32)
            small = cam.with_fov_scale(paper.FOV_SCALE)
            ids = np.arange(r * args.n, (r + 1) * args.n)
            keys = jax.vmap(lambda i, li=li: jax.random.fold_in(jax.random.fold_in(base, li), i))(jnp.asarray(ids))
            scs, ok = fn(cam, small, keys)
            ok = np.asarray(ok)
            examined += args.n
            funnel["direct_claims"] += int(ok.sum())
            hits = np.nonzero(ok)[0]
            if hits.size:
                sub = jax.tree_util.tree_map(lambda x, h=hits: np.asarray(x)[h], scs)
                plans = jv.plan_batch(robot32, small, sub, paper.PAPER_CONFIG)
                good = ((plans.status == jv.Status.WAYPOINTS) & (plans.n_waypoints == 1) & plans.servo_converged
                        & plans.servo_near_singular & (plans.servo_steps + 1 > 1000))
                funnel["plan_claims"] += int(good.sum())
                for k in range(hits.size):
                    plan_mix[(jv.Status(int(plans.status[k])).name, int(plans.n_waypoints[k]), bool(plans.servo_near_singular[k]),
                              bool(plans.servo_steps[k] + 1 > 1000))] += 1
                # float64 claim tables: every plan-qualified hit, else a few near misses
                order = list(np.nonzero(good)[0]) or list(range(min(hits.size, 5)))
                for h in order:
                    sc64 = jax.tree_util.tree_map(lambda x, h=h: jnp.asarray(np.asarray(x)[h], jnp.float64), sub)
                    rep = paper.report(jv.robots.crs_a465(), jv.cameras.xc_hr70(focal_mm=lens), sc64)
                    passed = sum(c["pass"] for c in paper.check(rep))
                    entry = dict(seed=args.seed, round=r, lens_mm=lens, candidate=int(ids[hits[h]]),
                                 claims_passed=passed, claims=len(paper.check(rep)), scenario=sc64)
                    if passed == entry["claims"]:
                        funnel["all_claims"] += 1
                        found = found or entry
                    if best is None or passed > best["claims_passed"]:
                        best = entry
            print(f"round {r} lens {lens} mm: examined {examined:,}, direct claims {funnel['direct_claims']}, "
                  f"plan claims {funnel['plan_claims']}, all claims {funnel['all_claims']} "
                  f"({time.perf_counter() - t_start:.0f} s)", flush=True)
            if found is not None:
                break
        if found is not None:
            break
    print(f"examined {examined:,} candidates; qualified: {funnel}")
    print("plans of the direct-claim candidates (status, waypoints, damping active, > 1000 points):")
    for k, v in plan_mix.most_common():
        print(f"  {v:5d}  {k}")
    if found is None:
        if best is None:
            print("no candidate met the direct-move claims; nothing to freeze")
            return 1
        print(f"no candidate met every claim; the closest met {best['claims_passed']} of {best['claims']}")
        found = best
    sc = found.pop("scenario")
    data = {**found, **paper.scenario_to_json(sc)}
    print(json.dumps(found))
    if args.write:
        path = Path(jv.__file__).parent / "data" / "paper_scenario.json"
        path.parent.mkdir(exist_ok=True)
        path.write_text(json.dumps(data, indent=1) + "\n")
        print(f"wrote {path}")
    else:
        frozen = paper.frozen_data()
        same = frozen is not None and all(frozen.get(k) == v for k, v in found.items())
        same = same and np.allclose(frozen["q_initial"], data["q_initial"], atol=1e-12)
        print("matches the frozen scenario" if same else "differs from the frozen scenario (use --write to freeze)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
