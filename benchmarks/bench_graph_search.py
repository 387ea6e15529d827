"""The roadmap's graph search: in JAX (inside the program) or on the host with scipy.

    python benchmarks/bench_graph_search.py [--n 2048] [--repeats 7] [--json FILE]

The graphs are the roadmap's own: ``--n`` ``jv.scenarios.random`` tasks (seed 3) at the study
defaults (float32, default ``PlanConfig``), each task's servo path, then
``planning.roadmap.roadmap_graph`` (nodes, checked edges, joint-travel weights ``W``). Only the
tasks with no visible direct move are kept (the roadmap runs on those the waypoint stage then
leaves). On that batch of dense ``(V, V)`` matrices, the median of ``--repeats`` runs of

* ``jax``: ``jit(vmap(roadmap.shortest_path))``, the dense Bellman-Ford the planner runs inside
  its program;
* ``scipy``: ``scipy.sparse.csgraph.dijkstra`` from every task's start at once, on one
  block-diagonal sparse graph of all tasks (the fastest way to call it on a batch), counting
  the copy of ``W`` to the host and building the sparse matrix; ``scipy, search only`` times
  the ``dijkstra`` call alone, on the graph built beforehand.

Both must give the same distances (float32 against float64 sums: relative 1e-5) and the same
goal branch. A host search inside the planner would also cost a round trip between two device
programs per block, not counted here.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

import jaxvis as jv
from jaxvis.bench.report import write_json
from jaxvis.bench.timing import environment, repeat
from jaxvis.planning import roadmap
from jaxvis.planning.ibvs.robot import servo
from jaxvis.studies import config


def block_diagonal(W: np.ndarray) -> csr_matrix:
    """The batch ``W`` ``(N, V, V)`` (``inf``: no edge) as one sparse graph of ``N * V`` nodes."""
    N, V, _ = W.shape
    t, i, j = np.nonzero(np.isfinite(W))
    return csr_matrix((W[t, i, j].astype(np.float64), (t * V + i, t * V + j)), shape=(N * V, N * V))


def scipy_search(W: np.ndarray, G: csr_matrix | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Distances and predecessors from each graph's node 0, for a batch ``W`` ``(N, V, V)``, in
    one ``dijkstra`` call on the block-diagonal graph of the batch (``G``, built if not given)."""
    N, V, _ = W.shape
    G = block_diagonal(W) if G is None else G
    dist, pred, _ = dijkstra(G, directed=True, indices=np.arange(N) * V, min_only=True, return_predecessors=True)
    pred = np.where(pred < 0, -1, pred % V)  # back to node numbers within each graph
    return dist.reshape(N, V), pred.reshape(N, V)


def _median_s(call, repeats: int) -> float:
    return repeat(call, repeats)["median_s"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    m = config.build(config.resolve({}))
    robot, cam, cfg = m.robot, m.camera, m.plan
    scs = jv.scenarios.random(robot, cam, args.n, seed=3, **m.scenario_options)

    def graph(sc):
        direct = jv.evaluate_direct(robot, cam, sc, cfg)
        res = servo(robot, cam, sc, cfg.servo)
        _, valid, W = roadmap.roadmap_graph(robot, cam, sc, cfg, direct, res.q, res.steps_used)
        return W, direct.branch, jnp.sum(valid), direct.branch_valid

    W, branch, nodes, goal_valid = jax.jit(jax.vmap(graph))(scs)
    keep = np.asarray(branch) < 0
    W = jax.device_put(np.asarray(W)[keep])
    N, V, _ = W.shape
    B = goal_valid.shape[1]  # the goal's IK branches: nodes 1 .. B
    edges = np.isfinite(np.asarray(W)).sum(axis=(1, 2)) / 2

    search = jax.jit(jax.vmap(roadmap.shortest_path))
    t0 = time.perf_counter()
    d_jax, p_jax = jax.block_until_ready(search(W))
    compile_s = time.perf_counter() - t0
    jax_s = _median_s(lambda: jax.block_until_ready(search(W)), args.repeats)
    W_host = np.asarray(W)
    G = block_diagonal(W_host)
    scipy_s = _median_s(lambda: scipy_search(np.asarray(W)), args.repeats)
    scipy_only_s = _median_s(lambda: scipy_search(W_host, G), args.repeats)

    d_jax, p_jax = np.asarray(d_jax, np.float64), np.asarray(p_jax)
    d_sp, _ = scipy_search(W_host)
    same_reach = bool(np.array_equal(np.isfinite(d_jax), np.isfinite(d_sp)))
    fin = np.isfinite(d_sp)
    rel = float(np.max(np.abs(d_jax[fin] - d_sp[fin]) / np.maximum(d_sp[fin], 1e-9))) if fin.any() else 0.0
    goal_jax = np.argmin(np.where(np.isfinite(d_jax[:, 1:B + 1]), d_jax[:, 1:B + 1], np.inf), axis=1)
    goal_sp = np.argmin(d_sp[:, 1:B + 1], axis=1)
    connected = np.isfinite(d_sp[:, 1:B + 1]).any(axis=1)
    same_goal = bool(np.array_equal(goal_jax[connected], goal_sp[connected]))

    rows = {"jax": jax_s, "scipy": scipy_s, "scipy, search only": scipy_only_s}
    res = {
        "n_tasks": args.n, "graphs": int(N), "nodes_per_graph": int(V),
        "valid_nodes_mean": float(np.asarray(nodes)[keep].mean()), "edges_mean": float(edges.mean()),
        "connected_fraction": float(connected.mean()), "jax_compile_s": compile_s,
        "us_per_graph": {k: 1e6 * v / N for k, v in rows.items()},
        "same_reachability": same_reach, "max_relative_distance_difference": rel, "same_goal_branch": same_goal,
    }
    env = environment()
    print(f"{env['device']} ({env['cpu']}), jax {env['jax']}, rev {env['git_revision']}")
    print(f"{N:,} roadmap graphs (of {args.n:,} tasks: those with no direct move), {V} nodes "
          f"({res['valid_nodes_mean']:.0f} valid), {res['edges_mean']:.0f} edges on average, "
          f"{100 * res['connected_fraction']:.1f} % reach a goal branch")
    for k, v in rows.items():
        print(f"  {k:<20} {1e6 * v / N:8.1f} us a graph  ({v * 1e3:.1f} ms the batch, median of {args.repeats})")
    print(f"  same reachability {same_reach}, same goal branch {same_goal}, "
          f"largest relative distance difference {rel:.1e}")
    if args.json:
        write_json(args.json, {**res, "environment": env})
    return 0 if same_reach and same_goal and rel < 1e-5 else 1


if __name__ == "__main__":
    sys.exit(main())
