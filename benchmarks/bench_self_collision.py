"""Self-collision in the catalogue: which body pairs each arm checks, which it leaves out, and
how often a configuration drawn uniformly within the joint limits touches itself.

    python benchmarks/bench_self_collision.py [--n 2000] [--seed 0]

Per catalogue arm (its own radii, the default camera body, 5 cm in front of the flange, no
clearance): the candidates (``scene.margins.self_index``: capsule pairs on links two or more
apart, and the camera body against the links below the last), the ones left out because the
capsule model fuses them (they touch at the middle of the limits, ``View.self_pairs``), and the
fraction of ``--n`` uniform in-limit configurations where a checked pair touches, with the
pairs that touch most often. What a user of each arm should expect a ``[scene]`` study to
reject as ``COLLISION_AT_ENDS`` before any obstacle is placed. Float64.
"""

from __future__ import annotations

import argparse
import sys

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxvis as jv  # noqa: E402
from jaxvis.scene import margins as cell  # noqa: E402

ARMS = ("crs_a465", "puma560", "ur3e", "ur5e", "ur10e", "ur16e", "panda")


def _label(pair) -> str:
    return f"link {pair[0]} - {'the camera' if pair[1] == 'camera' else f'link {pair[1]}'}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    T_ee_cam = np.eye(4)
    T_ee_cam[2, 3] = 0.05
    for name in ARMS:
        robot = getattr(jv.robots, name)()
        scene = jv.Scene.create(target_is_obstacle=False)
        view = cell.prepare(robot, T_ee_cam, np.eye(4), np.zeros((1, 3)), scene)
        names = [_label(p) for p in cell.self_pair_bodies(robot, view)]
        kept = np.asarray(view.self_pairs)
        lim = np.asarray(robot.qlim)
        qs = np.random.default_rng(args.seed).uniform(lim[:, 0], lim[:, 1], (args.n, robot.n))
        m = np.where(kept, np.asarray(jax.jit(jax.vmap(cell.self_margins_at, (None, None, 0)))(robot, view, jnp.asarray(qs))), np.inf)
        touch = m < 0
        left_out = sorted({names[k] for k in np.nonzero(~kept)[0]})
        by_pair = {name: touch[:, [k for k, x in enumerate(names) if x == name]].any(axis=1).mean() for name in set(names)}
        top = sorted((f, name) for name, f in by_pair.items() if f > 0)[::-1][:3]
        often = ", ".join(f"{name} {100 * f:.1f} %" for f, name in top)
        print(f"{name:9s} {len(kept):3d} candidates, {int(kept.sum()):3d} checked; left out: {'; '.join(left_out) or '-'}")
        print(f"{'':9s} {100 * touch.any(axis=1).mean():5.1f} % of {args.n} in-limit configurations touch themselves"
              f"{'; most often ' + often if often else ''}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
