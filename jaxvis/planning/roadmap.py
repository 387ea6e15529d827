"""Where the paper's method gives up: branch-aware waypoints and a visibility roadmap.

The paper's servo path keeps the target in view but may leave the joint limits (a 6-DoF task
leaves the servo no null space to avoid them), and its eq. (13) waypoints inherit that. Both
stages here search a graph whose nodes are in-limit IK branches of camera poses that see the
whole target (with the border), joined by the waypoint scheme's segments:

* ``branch_waypoints``: the camera poses of the servo path at evenly spaced steps, all the IK
  branches of each (8 for the closed forms, ``NumericIK.branches`` otherwise) (turned into the limits nearest the servo's own values), in layers between
  the start and the goal branches; a dynamic program over (layer, branch) picks the sequence
  of least joint travel whose segments all pass.
* ``roadmap``: camera poses sampled around the target (distances and directions around the
  start-to-goal arc, and the servo path's poses), all their in-limit IK branches, the start
  and the goal branches; each node joined to its ``neighbors`` nearest in joint space; the
  shortest path by joint travel (Bellman-Ford over the dense edge matrix: fixed shapes, no
  host round trip).

Edges are checked at ``edge_samples`` samples (visibility with the border, joint limits).
The path found is then shortcut: every pair of its nodes is checked at ``samples // 4``
samples and the path of fewest segments (then least travel) through the pairs that pass is
kept; finally every kept segment gets the planner's own check (``segment_report``: dense
samples, joint limits, and the frame-rate samples where ``max_frames > 0``), so a plan from
these stages is held to the same test as any other. Everything has fixed shapes and a task's
samples come from ``fold_in(seed, hash of the task)``: its plan is bitwise independent of its
neighbours in a batch, the chunk, the order and the device count.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxvis._types import Array
from jaxvis._xla import materialize
from jaxvis.kinematics import se3
from jaxvis.kinematics.ik import ik
from jaxvis.kinematics.robot import Robot, fk, within_limits
from jaxvis.motion.profiles import dense_s
from jaxvis.planning.direct import DirectResult, segment, segment_report
from jaxvis.planning.problem import PlanConfig, Scenario
from jaxvis.scene import margins as cell
from jaxvis.vision.camera import Camera
from jaxvis.vision.visibility import min_margin_at, pose_margin

#: Roadmap view directions stray from the start-to-goal arc by ``spread`` times these, in turn.
SPREAD_LEVELS = (0.25, 0.5, 1.0, 2.0)
#: ... and their rolls from the ends' by these (a standard deviation added to the unit x axis).
ROLL_LEVELS = (0.3, 1.0, 10.0)
#: Shortcut pairs are checked at ``samples // PAIR_DIV`` samples (at least ``edge_samples``).
PAIR_DIV = 8
#: The roadmap's candidates include at most this many configurations of the servo path.
SERVO_CANDIDATES = 32


class Completion(NamedTuple):
    """What a completion stage leaves for the plan (fields as ``WaypointStage``'s where shared).

    ``found`` a plan passed every check; ``nodes`` ``(2**max_depth + 1, n)`` start, waypoints,
    goal, then the goal repeated (``count`` used); ``branch`` the goal's IK branch;
    ``segment_margin`` ``(2**max_depth,)`` px (``inf`` past the used ones); ``graph_nodes`` /
    ``graph_edges`` the valid nodes and the edges that passed; ``path_waypoints`` interior
    waypoints of the graph path before shortcutting (-1: no path).
    """

    found: Array
    nodes: Array
    count: Array
    branch: Array
    segment_margin: Array
    duration_s: Array
    joint_travel: Array
    graph_nodes: Array
    graph_edges: Array
    path_waypoints: Array


def task_hash(scenario: Scenario) -> Array:
    """A ``uint32`` of the task's numbers (its start and both views): the per-task seed, the same
    wherever in a batch (and on whichever device) the task is planned."""
    words = []
    for x in (scenario.q_initial, scenario.T_cam_obj_initial, scenario.T_cam_obj_goal):
        x = jnp.ravel(jnp.asarray(x))
        w = jax.lax.bitcast_convert_type(x, jnp.uint32)
        words.append(jnp.ravel(w))
    w = jnp.concatenate(words)
    # A multiply-xorshift per word, weighted by an odd constant per position, summed mod 2**32.
    w = (w ^ (w >> 16)) * jnp.uint32(0x7FEB352D)
    w = (w ^ (w >> 15)) * jnp.uint32(0x846CA68B)
    k = jnp.arange(w.shape[0], dtype=jnp.uint32) * jnp.uint32(2) + jnp.uint32(1)
    return jnp.sum(w * (k * jnp.uint32(0x9E3779B9)), dtype=jnp.uint32)


def _segments_check(robot, cam, view, cfg: PlanConfig, qa, qb, S: int):
    """Segments ``qa -> qb`` ``(E, n)`` under the waypoint scheme at ``S`` samples each: visible
    with the border and within the limits, ``(E,)`` (the cheap check of graph edges)."""
    s = dense_s(S, qa.dtype)
    if cfg.waypoint_scheme == "sequential":  # one joint at a time: its own path, limits checked
        def one(a, b):
            seg = segment(robot, cfg.waypoint_scheme, a, b, cfg)
            def at(si):
                q = seg.at(a, b, si)
                return jnp.where(within_limits(robot, q), cell.min_margin_at(robot, cam, view, q, cfg.border_px), -jnp.inf)
            return jax.vmap(at)(s)
    else:
        # The other joint schemes move every joint in sync: the straight line, whatever the
        # timing law, and inside the limits (a box) between in-limit ends. No Segment: its
        # timing is not needed here and cost as much as the samples.
        def one(a, b):
            return jax.vmap(lambda si: cell.min_margin_at(robot, cam, view, a + si * (b - a), cfg.border_px))(s)
    if view.scene is not None:  # the scene's kernels hold per-sample intermediates: edges in batches
        m = cell.map_samples(lambda ab: one(*ab), (qa, qb), max(1, cell.SCENE_BATCH * 32 // S))
        return jnp.min(m, axis=-1) >= SCENE_BUFFER
    # (E, S) margins in a loop of their own, then the minimum per edge (jaxvis._xla rule 10:
    # fused into the reduction, the samples ran 5x slower). With a scene (above) an edge must
    # clear by ``SCENE_BUFFER``: a path that only grazes an obstacle at these samples (a
    # shortest path hugs it) is often refused by the final check's denser ones.
    return jnp.min(materialize(jax.vmap(one)(qa, qb)), axis=-1) >= 0


def _finish(robot, cam, view, cfg: PlanConfig, q_path, count, ok_pairs_of) -> tuple:
    """Shortcut a path ``q_path`` ``(P, n)`` (``count`` used nodes, start first, goal last) and
    give it the planner's check; returns ``(found, nodes (C, n), count, seg margin, duration,
    travel)``. ``ok_pairs_of(qa, qb)`` checks the pairs ``(E, n)``."""
    P, n = q_path.shape
    C = 2**cfg.max_depth + 1
    ii, jj = jnp.triu_indices(P, 1)
    ok = ok_pairs_of(q_path[ii], q_path[jj]) & (jj < count)
    ok_m = jnp.zeros((P, P), bool).at[ii, jj].set(ok)
    # Consecutive nodes passed as graph edges; the pair check is denser and may still refuse one.
    travel_m = jnp.linalg.norm(q_path[:, None] - q_path[None, :], axis=-1)
    # Fewest segments first, then least travel (travel < 1e3 rad: the hop term dominates).
    score = [jnp.zeros((), q_path.dtype)]
    pred = [jnp.int32(0)]
    for j in range(1, P):
        cand = jnp.stack([score[i] + 1e3 + travel_m[i, j] for i in range(j)])
        cand = jnp.where(ok_m[:j, j], cand, jnp.inf)
        pred.append(jnp.argmin(cand).astype(jnp.int32))
        score.append(jnp.min(cand))
    score, pred = jnp.stack(score), jnp.stack(pred)
    last = count - 1
    reached = jnp.isfinite(score[last])
    # Walk back from the goal: at most P nodes.
    seq = [last]
    for _ in range(P - 1):
        v = seq[-1]
        seq.append(jnp.where(v > 0, pred[v], 0))
    seq = jnp.stack(seq)  # goal ... start, then start repeated
    m = jnp.argmax(seq == 0).astype(jnp.int32) + 1  # nodes on the shortcut path
    fits = reached & (m <= C)
    order = jnp.clip(m - 1 - jnp.arange(C), 0, P - 1)  # start first
    idx = jnp.where(jnp.arange(C) < m, seq[order], last)
    q_nodes = q_path[idx]
    reps = jax.vmap(lambda qa, qb: segment_report(robot, cam, view, qa, qb,
                                                  segment(robot, cfg.waypoint_scheme, qa, qb, cfg), cfg))(
        q_nodes[:-1], q_nodes[1:])
    used = jnp.arange(C - 1) < m - 1
    seg_ok = reps.passes
    if cfg.max_frames:
        seg_ok = seg_ok & ~(reps.min_margin_frames < 0)
    found = fits & jnp.all(seg_ok | ~used)
    seg_margin = jnp.where(used, reps.min_margin, jnp.inf)
    duration = jnp.sum(jnp.where(used, reps.duration_s, 0.0))
    travel = jnp.sum(jnp.where(used, jnp.linalg.norm(q_nodes[1:] - q_nodes[:-1], axis=-1), 0.0))
    return found, q_nodes, jnp.where(fits, m, 2).astype(jnp.int32), seg_margin, duration, travel


def _completion(found, nodes, count, branch, seg_margin, duration, travel, n_nodes, n_edges, path_wp):
    return Completion(found, nodes, count, branch.astype(jnp.int32), seg_margin, duration, travel,
                      n_nodes.astype(jnp.int32), n_edges.astype(jnp.int32), path_wp.astype(jnp.int32))


def _servo_poses(servo_q, steps_used, M: int):
    """``M`` configurations of the servo path at evenly spaced steps strictly inside it."""
    f = jnp.arange(1, M + 1, dtype=servo_q.dtype) / (M + 1)
    idx = jnp.clip(jnp.round(f * steps_used).astype(jnp.int32), 0, servo_q.shape[0] - 1)
    return servo_q[idx]


def _branch_graph(robot, cam, view, cfg: PlanConfig, q0, direct: DirectResult, q_servo, sol_q, sol_valid):
    """Branch-aware waypoints' graph: layers of the servo poses' IK branches between the start
    and the goal branches. Returns its edges ``qa, qb`` ``(E, n)`` and ``chain(edge_ok (E,))``,
    which gives ``(path (M + 2, n), count, goal branch, chained, nodes, edges, path waypoints)``
    from their check (``complete`` checks both stages' edges in one call)."""
    n = q0.shape[0]
    M, B = sol_q.shape[:2]  # B: the IK's branch count (8 for the closed forms)
    # The servo poses' camera poses see the target (the image alone: the scene depends on the
    # branch, and the edges' dense check decides it for each).
    seen = jax.vmap(lambda q: min_margin_at(robot, cam, view.image, q, cfg.border_px) >= 0)(q_servo)
    layers_q = jnp.concatenate([jnp.broadcast_to(q0, (1, B, n)), sol_q, direct.q_goal[None]])  # (M + 2, B, n)
    layers_ok = jnp.concatenate([(jnp.arange(B) == 0)[None], sol_valid & seen[:, None], direct.branch_valid[None]])
    qa = jnp.broadcast_to(layers_q[:-1, :, None], (M + 1, B, B, n)).reshape(-1, n)
    qb = jnp.broadcast_to(layers_q[1:, None, :], (M + 1, B, B, n)).reshape(-1, n)
    return qa, qb, lambda edge_ok: _branch_chain(q0, layers_q, layers_ok, edge_ok)


def _branch_chain(q0, layers_q, layers_ok, edge_ok):
    """``_branch_graph``'s least-travel chain through the layers, from its edges' check."""
    M, B = layers_q.shape[0] - 2, layers_q.shape[1]
    edge_ok = edge_ok.reshape(M + 1, B, B) & layers_ok[:-1, :, None] & layers_ok[1:, None, :]
    w = jnp.where(edge_ok, jnp.linalg.norm(layers_q[1:, None] - layers_q[:-1, :, None], axis=-1), jnp.inf)
    cost = jnp.where(jnp.arange(B) == 0, 0.0, jnp.inf).astype(q0.dtype)
    back = []
    for lay in range(M + 1):  # forward: cost of the best chain to each branch of the next layer
        c = cost[:, None] + w[lay]
        back.append(jnp.argmin(c, axis=0).astype(jnp.int32))
        cost = jnp.min(c, axis=0)
    b_goal = jnp.argmin(cost).astype(jnp.int32)
    chained = jnp.isfinite(cost[b_goal])
    picks = [b_goal]
    for lay in range(M, -1, -1):
        picks.append(back[lay][picks[-1]])
    picks = jnp.stack(picks[::-1])  # (M + 2,) branch per layer, start first
    q_path = layers_q[jnp.arange(M + 2), picks]
    count = jnp.where(chained, M + 2, 2)
    return q_path, count, b_goal, chained, jnp.sum(layers_ok), jnp.sum(edge_ok), jnp.where(chained, M, -1)


def _unit(v):
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


def sample_views(key, scenario: Scenario, cfg: PlanConfig, K: int) -> Array:
    """``K`` camera poses ``T_cam_obj`` ``(K, 4, 4)`` around the target: distance and direction
    between the start and goal views' (a random fraction along the arc), directions strayed
    by ``spread * SPREAD_LEVELS`` in turn, distances log-normal by ``distance_spread``, the
    optical axis at the target's centre (jittered by a tenth of its radius), the roll near
    the start's and goal's. Not every pose sees the target: the caller checks."""
    rc = cfg.roadmap
    pts = jnp.asarray(scenario.points_obj)
    dt = pts.dtype
    centre = jnp.mean(pts, axis=0)
    radius = jnp.max(jnp.linalg.norm(pts - centre, axis=-1))
    T_oc = jnp.stack([se3.inverse(jnp.asarray(scenario.T_cam_obj_initial)), se3.inverse(jnp.asarray(scenario.T_cam_obj_goal))])
    p_ends = T_oc[:, :3, 3] - centre
    r_ends = jnp.linalg.norm(p_ends, axis=-1)
    u_ends = p_ends / r_ends[:, None]
    x_ends = T_oc[:, :3, 0]
    k_t, k_dir, k_r, k_aim, k_roll = jax.random.split(key, 5)
    t = jax.random.uniform(k_t, (K, 1), dt)
    levels = jnp.asarray(SPREAD_LEVELS, dt)[jnp.arange(K) % len(SPREAD_LEVELS)][:, None]
    base = _unit((1 - t) * u_ends[0] + t * u_ends[1] + 1e-6)
    u = _unit(base + rc.spread * levels * jax.random.normal(k_dir, (K, 3), dt))
    r = ((1 - t) * r_ends[0] + t * r_ends[1]) * jnp.exp(rc.distance_spread * jax.random.normal(k_r, (K, 1), dt))
    p = centre + r * u
    z = _unit(centre + 0.1 * radius * jax.random.normal(k_aim, (K, 3), dt) - p)
    # Rolls near the ends' for most views, any roll for some: a wrist at its limit unwinds the
    # other way round only through views rolled far from both ends.
    roll_levels = jnp.asarray(ROLL_LEVELS, dt)[(jnp.arange(K) // len(SPREAD_LEVELS)) % len(ROLL_LEVELS)][:, None]
    hint = (1 - t) * x_ends[0] + t * x_ends[1] + roll_levels * jax.random.normal(k_roll, (K, 3), dt)
    x = _unit(hint - jnp.sum(hint * z, axis=-1, keepdims=True) * z)
    y = jnp.cross(z, x)
    R = jnp.stack([x, y, z], axis=-1)
    T_obj_cam = jax.vmap(se3.make_transform)(R, p)
    return jax.vmap(se3.inverse)(T_obj_cam)


def _roadmap_edges(robot, cam, view, cfg: PlanConfig, q0, direct: DirectResult, k_pick, seen, sol_q, sol_valid,
                   q_servo):
    """The roadmap's nodes and checked edges (see ``roadmap``); returns ``(q_nodes (V, n),
    valid (V,), A (V, V) the edges that passed, W (V, V))``: node 0 the start, nodes ``1 .. B``
    the goal's IK branches, ``W`` the joint travel of each edge in ``A``, ``inf`` elsewhere
    (both symmetric)."""
    qa, qb, graph = _roadmap_edge_list(robot, cam, view, cfg, q0, direct, k_pick, seen, sol_q, sol_valid, q_servo)
    return graph(_segments_check(robot, cam, view, cfg, qa, qb, cfg.roadmap.edge_samples))


def _roadmap_edge_list(robot, cam, view, cfg: PlanConfig, q0, direct: DirectResult, k_pick, seen, sol_q, sol_valid,
                       q_servo):
    """``_roadmap_edges`` before the edges' check: ``(qa, qb (E, n), graph(ok (E,)))``."""
    rc = cfg.roadmap
    dt, n = q0.dtype, q0.shape[0]
    servo_ok = within_limits(robot, q_servo)
    if view.scene is None:  # (with a scene, every candidate's check below covers the servo's too)
        servo_ok = servo_ok & jax.vmap(lambda q: cell.min_margin_at(robot, cam, view, q, cfg.border_px) >= 0)(q_servo)
    q_cand = jnp.concatenate([sol_q.reshape(-1, n), q_servo])
    ok_cand = jnp.concatenate([(sol_valid & seen[:, None]).reshape(-1), servo_ok])
    ok_cand = ok_cand & jnp.all(jnp.isfinite(q_cand), axis=-1)
    if view.scene is not None:  # nodes where the arm is clear and nothing hides the target
        ok_cand = ok_cand & cell.map_samples(lambda q: cell.min_margin_at(robot, cam, view, q, cfg.border_px) >= 0,
                                             q_cand, 4 * cell.SCENE_BATCH)
    # ``nodes`` of the good candidates, at random (noise in [0, 1) below the validity bit).
    score = ok_cand.astype(dt) + jax.random.uniform(k_pick, ok_cand.shape, dt)
    _, chosen = jax.lax.top_k(score, rc.nodes)
    B = direct.q_goal.shape[0]  # the goal's IK branches (8 for the closed forms)
    q_nodes = jnp.concatenate([q0[None], direct.q_goal, q_cand[chosen]])  # (V, n): start, B goals, samples
    valid = jnp.concatenate([jnp.ones((1,), bool), direct.branch_valid, ok_cand[chosen]])
    V = q_nodes.shape[0]
    D = jnp.linalg.norm(q_nodes[:, None] - q_nodes[None, :], axis=-1)
    pair = valid[:, None] & valid[None, :] & (D > 1e-6)  # distinct valid nodes (IK may repeat one)
    D = jnp.where(pair, D, jnp.inf)
    k = min(rc.neighbors, V - 1)
    k_end = min(2 * rc.neighbors, V - 1)
    _, nbr = jax.lax.top_k(-D, k)  # (V, k) nearest
    _, nbr_end = jax.lax.top_k(-D[:B + 1], k_end)  # (B + 1, k_end): the start and goal branches reach further
    src = jnp.concatenate([jnp.repeat(jnp.arange(V), k), jnp.repeat(jnp.arange(B + 1), k_end)])
    dst = jnp.concatenate([nbr.reshape(-1), nbr_end.reshape(-1)])
    # Each joined pair once (a neighbour list often holds a node whose list holds it back), the
    # shortest first where they exceed the capacity: three quarters of the listed edges.
    listed = jnp.zeros((V, V), bool).at[src, dst].set(True)
    upper = (listed | listed.T) & jnp.isfinite(D) & (jnp.arange(V)[:, None] < jnp.arange(V)[None, :])
    E = (3 * src.shape[0]) // 4
    _, flat = jax.lax.top_k(jnp.where(upper, -D, -jnp.inf).reshape(-1), E)
    ea, eb = flat // V, flat % V

    def graph(ok):
        ok = ok & upper[ea, eb]
        A = jnp.zeros((V, V), bool).at[ea, eb].set(ok)
        A = A | A.T  # joint-space segments are checked one way and used both ways
        return q_nodes, valid, A, jnp.where(A, D, jnp.inf)

    return q_nodes[ea], q_nodes[eb], graph


#: With a scene: the binding margin (px, or mm of scene margin) a coarse edge check requires.
SCENE_BUFFER = 2.0
#: With a scene: rounds of re-checking the roadmap path's first ``LAZY_EDGES`` edges densely.
LAZY_ROUNDS = 3
LAZY_EDGES = 12


def shortest_path(W: Array) -> tuple[Array, Array]:
    """Shortest paths from node 0 over the dense edge weights ``W`` ``(V, V)`` (``inf``: no
    edge): ``(dist (V,), pred (V,) int32)`` (jittable; batch it with ``vmap``).

    Bellman-Ford, pulling over the dense matrix until nothing improves (at most ``V`` rounds):
    fixed shapes and no host round trip, so it runs inside the roadmap's program. Measured
    against ``scipy.sparse.csgraph.dijkstra`` on the roadmap's own graphs by
    ``benchmarks/bench_graph_search.py``.
    """
    V = W.shape[0]
    dist0 = jnp.where(jnp.arange(V) == 0, 0.0, jnp.inf).astype(W.dtype)

    def body(state):
        dist, _, it = state
        new = jnp.minimum(dist, jnp.min(dist[:, None] + W, axis=0))
        return new, jnp.any(new < dist), it + 1

    dist, _, _ = jax.lax.while_loop(lambda s: s[1] & (s[2] < V), body, (dist0, jnp.asarray(True), jnp.int32(0)))
    return dist, jnp.argmin(dist[:, None] + W, axis=0).astype(jnp.int32)


def _roadmap_graph(robot, cam, view, cfg: PlanConfig, q0, direct: DirectResult, q_nodes, valid, A, W):
    """The shortest path on the roadmap's checked graph (``_roadmap_edges``' ``q_nodes, valid,
    A, W``; see ``roadmap``); returns ``(path (path_nodes, n), count, goal branch, connected,
    nodes, edges, path waypoints)``."""
    dt = q0.dtype
    V, B = q_nodes.shape[0], direct.q_goal.shape[0]

    def search(W):
        dist, pred = shortest_path(W)
        goal_cost = jnp.where((jnp.arange(V) >= 1) & (jnp.arange(V) <= B), dist, jnp.inf)
        t = jnp.argmin(goal_cost).astype(jnp.int32)
        return pred, t, jnp.isfinite(goal_cost[t])

    if view.scene is not None:
        # A sight line's shadow is narrow: an edge's coarse check can step over it, and the path's
        # final check then refuses the whole path. So the path's edges are checked again at the
        # pair check's density, those that fail leave the graph, and the search runs again.
        # The rounds are a loop, not unrolled: the scene's kernel is the program's largest part,
        # and each unrolled round was a copy of it (and of the search) to compile.
        S = max(cfg.samples // PAIR_DIV, cfg.roadmap.edge_samples)

        def lazy_round(_, W):
            pred, t, _ = search(W)
            walk = [t]
            for _ in range(LAZY_EDGES):
                walk.append(jnp.where(walk[-1] > 0, pred[walk[-1]], 0))
            b, a = jnp.stack(walk[:-1]), jnp.stack(walk[1:])  # edges a -> b, goal first
            ok = _segments_check(robot, cam, view, cfg, q_nodes[a], q_nodes[b], S) | (a == b)
            W = W.at[a, b].set(jnp.where(ok, W[a, b], jnp.inf))
            return W.at[b, a].set(jnp.where(ok, W[b, a], jnp.inf))

        W = jax.lax.fori_loop(0, LAZY_ROUNDS, lazy_round, W)
        A = A & jnp.isfinite(W)
    pred, t, connected = search(W)
    # Walk back from the goal (at most V nodes), then keep ``path_nodes`` of the path's nodes,
    # evenly spaced along it, for the shortcut (their pairs are checked, not only neighbours).
    def back(v, _):
        u = jnp.where(v > 0, pred[v], 0)
        return u, u

    _, seq = jax.lax.scan(back, t, None, length=V - 1)
    seq = jnp.concatenate([t[None], seq])  # goal ... start, then the start repeated
    m = jnp.argmax(seq == 0).astype(jnp.int32) + 1  # nodes on the graph path
    P = cfg.roadmap.path_nodes
    pos = jnp.round(jnp.arange(P, dtype=dt) * ((m - 1).astype(dt) / (P - 1))).astype(jnp.int32)  # 0 .. m - 1
    path = seq[m - 1 - pos]  # start first, goal last
    count = jnp.where(connected, P, 2)
    return q_nodes[path], count, t - 1, connected, jnp.sum(valid), jnp.sum(A) // 2, jnp.where(connected, m - 2, -1)


def _roadmap_views(cam, scenario: Scenario, cfg: PlanConfig, T_base_obj):
    """The roadmap's ``2 * nodes`` sampled views of a task: ``(flange poses, the key that picks
    the nodes, which views see the whole target with the border)``."""
    rc = cfg.roadmap
    key = jax.random.fold_in(jax.random.key(jnp.asarray(rc.seed, jnp.uint32)), task_hash(scenario))
    k_views, k_pick = jax.random.split(key)
    T_cam_obj = sample_views(k_views, scenario, cfg, 2 * rc.nodes)
    seen = jax.vmap(lambda T: pose_margin(cam, T, scenario.points_obj, cfg.border_px) >= 0)(T_cam_obj)
    return jax.vmap(lambda T: se3.goal_flange_pose(T_base_obj, T, scenario.T_ee_cam))(T_cam_obj), k_pick, seen


def roadmap_graph(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig, direct: DirectResult,
                  servo_q: Array, steps_used: Array) -> tuple[Array, Array, Array]:
    """The graph the roadmap of one task searches (jittable), to inspect it or to measure
    searches on it: ``(q_nodes (V, n) rad, valid (V,), W (V, V))``. Node 0 is the start, nodes
    ``1 .. B`` the goal's IK branches; ``W`` holds the joint travel (rad) of every edge that passed
    its check and ``inf`` elsewhere. ``shortest_path(W)`` is the search the roadmap makes on it.
    """
    rc = cfg.roadmap
    q0 = jnp.asarray(scenario.q_initial)
    T_base_obj = scenario.T_base_obj(robot)
    view = cell.scenario_view(robot, scenario, T_base_obj)
    poses, k_pick, seen = _roadmap_views(cam, scenario, cfg, T_base_obj)
    sols = jax.vmap(lambda T: ik(robot, T, q_ref=q0))(poses)
    q_servo = _servo_poses(servo_q, steps_used, min(rc.nodes, SERVO_CANDIDATES))
    q_nodes, valid, _, W = _roadmap_edges(robot, cam, view, cfg, q0, direct, k_pick, seen, sols.q, sols.valid, q_servo)
    return q_nodes, valid, W


def complete(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig, direct: DirectResult,
             servo_q: Array, steps_used: Array) -> tuple:
    """The completion stages ``cfg.roadmap`` switches on, in order (branch waypoints, then the
    roadmap), as one program (jittable): a ``Completion`` each.

    Both stages' IK (the servo poses' and the sampled views') is one call, and both graph paths
    go through one shortcut and final check (``_finish`` under ``vmap`` over the stages): the
    program compiles each of them once. Each stage's result is what it gives alone.
    """
    rc = cfg.roadmap
    if not rc.any_stage:
        return ()
    q0 = jnp.asarray(scenario.q_initial)
    n = q0.shape[0]
    T_base_obj = scenario.T_base_obj(robot)
    view = cell.scenario_view(robot, scenario, T_base_obj)
    M = 2**cfg.max_depth - 1 if rc.branch_waypoints else 0  # servo poses: as many as the paper's waypoints
    poses, refs = [], []
    if rc.branch_waypoints:
        q_servo_b = _servo_poses(servo_q, steps_used, M)
        poses.append(jax.vmap(lambda q: fk(robot, q))(q_servo_b))
        refs.append(q_servo_b)  # each pose's branches nearest the servo's own values by whole turns
    if rc.roadmap:
        views, k_pick, seen = _roadmap_views(cam, scenario, cfg, T_base_obj)
        poses.append(views)
        refs.append(jnp.broadcast_to(q0, (2 * rc.nodes, n)))
    sols = jax.vmap(lambda T, r: ik(robot, T, q_ref=r))(jnp.concatenate(poses), jnp.concatenate(refs))
    sol_q, sol_valid = sols.q, sols.valid
    # Both graphs' edges in one check (one copy of the scene's kernel to compile); each stage
    # gives its edges and what makes its graph path from their check.
    edges = []
    if rc.branch_waypoints:
        edges.append(_branch_graph(robot, cam, view, cfg, q0, direct, q_servo_b, sol_q[:M], sol_valid[:M]))
    if rc.roadmap:
        q_servo_r = _servo_poses(servo_q, steps_used, min(rc.nodes, SERVO_CANDIDATES))
        qa, qb, graph = _roadmap_edge_list(robot, cam, view, cfg, q0, direct, k_pick, seen, sol_q[M:],
                                           sol_valid[M:], q_servo_r)
        edges.append((qa, qb, lambda ok: _roadmap_graph(robot, cam, view, cfg, q0, direct, *graph(ok))))
    ok = _segments_check(robot, cam, view, cfg, jnp.concatenate([e[0] for e in edges]),
                         jnp.concatenate([e[1] for e in edges]), rc.edge_samples)
    ends = list(itertools.accumulate(e[0].shape[0] for e in edges))[:-1]
    graphs = [path_of(part) for (_, _, path_of), part in zip(edges, jnp.split(ok, ends))]
    # One shortcut and final check for both paths: padded to one length with their last node
    # (the pairs past a path's count are never used).
    P = max(g[0].shape[0] for g in graphs)
    q_paths = jnp.stack([jnp.concatenate([g[0], jnp.broadcast_to(g[0][-1], (P - g[0].shape[0], n))]) for g in graphs])
    counts = jnp.stack([g[1] for g in graphs])
    S = max(cfg.samples // PAIR_DIV, rc.edge_samples)
    found, nodes, used, seg_margin, duration, travel = jax.vmap(lambda qp, c: _finish(
        robot, cam, view, cfg, qp, c, lambda a, b: _segments_check(robot, cam, view, cfg, a, b, S)))(q_paths, counts)
    return tuple(_completion(g[3] & found[i], nodes[i], used[i], g[2], seg_margin[i], duration[i], travel[i],
                             g[4], g[5], g[6]) for i, g in enumerate(graphs))


def branch_waypoints(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig, direct: DirectResult,
                     servo_q: Array, steps_used: Array) -> Completion:
    """Branch-aware waypoints on the servo path ``servo_q`` ``(steps + 1, n)`` alone (jittable).

    ``2**max_depth - 1`` camera poses at evenly spaced steps (as many as the paper's waypoints); each pose's IK branches
    (nearest the servo's own values by whole turns) form a layer; the start and the valid goal
    branches close the chain; a dynamic program over (layer, branch) picks the least-travel
    chain of passing segments, which is then shortcut.
    """
    rc = dataclasses.replace(cfg.roadmap, branch_waypoints=True, roadmap=False)
    return complete(robot, cam, scenario, dataclasses.replace(cfg, roadmap=rc), direct, servo_q, steps_used)[0]


def roadmap(robot: Robot, cam: Camera, scenario: Scenario, cfg: PlanConfig, direct: DirectResult,
            servo_q: Array, steps_used: Array) -> Completion:
    """The visibility roadmap of one task alone (jittable): see the module notes.

    ``2 * nodes`` views are drawn (``sample_views``) and solved for all their IK branches; with
    the servo path's configurations, ``nodes`` of the in-limit branches of views that see the
    target are kept at random, beside the start and the goal's IK branches. Each node is joined to
    its ``neighbors`` nearest, and the start and goal branches to ``2 * neighbors``.
    """
    rc = dataclasses.replace(cfg.roadmap, branch_waypoints=False, roadmap=True)
    return complete(robot, cam, scenario, dataclasses.replace(cfg, roadmap=rc), direct, servo_q, steps_used)[0]
