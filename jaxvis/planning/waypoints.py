"""Sparse waypoints from a servo path (paper section V-D), in fixed-shape arrays.

The virtual IBVS path ``q_path`` ``(P, n)`` keeps the target in view but is far too dense for a
point-to-point controller. Splitting is recursive and breadth first: every segment between
consecutive waypoints is checked with the controller's interpolation; each failing segment
``a -> b`` gets one more waypoint on the path, chosen by ``criterion``:

* ``"half_distance"`` (eq. 13): searching backwards from ``b``, the first path index whose joint
  distance from ``q_a`` is at most half of ``||q_b - q_a||``. On a convoluted path this lands
  nearer the end, where the servo's linearization is most reliable (the paper's remark).
* ``"min_jacobian"``: the index between ``a`` and ``b`` of least Jacobian norm.

After ``max_depth`` levels there are at most ``2**max_depth - 1`` waypoints.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxvis._types import Array

CRITERIA = ("half_distance", "min_jacobian")


def half_distance_index(q_path: Array, a, b) -> Array:
    """Eq. (13): the largest index ``i`` in ``(a, b)`` with ``||q_i - q_a|| <= ||q_b - q_a|| / 2``.

    Falls back to the middle index when no sample qualifies (it always does for ``b - a > 1``
    on a continuous path); returns ``a`` when ``b - a <= 1`` (nothing to split).
    """
    P = q_path.shape[0]
    idx = jnp.arange(P)
    d = jnp.linalg.norm(q_path - q_path[a], axis=-1)
    # A few ulps of slack so an exact half (a straight path) is not lost to rounding.
    half = 0.5 * d[b] * (1 + 16 * jnp.finfo(d.dtype).eps)
    ok = (idx > a) & (idx < b) & (d <= half)
    best = jnp.max(jnp.where(ok, idx, -1))
    mid = (a + b) // 2
    return jnp.where(b - a <= 1, a, jnp.where(best >= 0, best, mid)).astype(jnp.int32)


def min_jacobian_index(jac_norm: Array, a, b) -> Array:
    """The index in ``(a, b)`` of least ``jac_norm`` ``(P,)``; ``a`` when ``b - a <= 1``."""
    P = jac_norm.shape[0]
    idx = jnp.arange(P)
    inside = (idx > a) & (idx < b)
    best = jnp.argmin(jnp.where(inside, jac_norm, jnp.inf))
    return jnp.where(b - a <= 1, a, best).astype(jnp.int32)


class WaypointResult(NamedTuple):
    """Fixed-capacity result: ``nodes`` ``(2**max_depth + 1,)`` path indices, start first, end
    last, sorted, with repeats where a segment needed no split (``keep`` marks the first of each
    run); ``segment_ok`` ``(2**max_depth,)`` the final check of each node-to-node segment
    (zero-length ones pass); ``all_ok`` (); ``n_waypoints`` () interior waypoints used;
    ``depth_used`` () levels that split something. (``segment_ok`` and ``all_ok`` are ``None``
    where ``split_recursively`` was asked for no final check.)
    """

    nodes: Array
    keep: Array
    segment_ok: Array
    all_ok: Array
    n_waypoints: Array
    depth_used: Array


def split_recursively(q_path: Array, segment_visible, max_depth: int = 3, criterion: str = "half_distance",
                      jac_norm: Array | None = None, final_check: bool = True) -> WaypointResult:
    """Breadth-first recursive splitting of the path ``q_path`` ``(P, n)``.

    ``segment_visible(qa, qb) -> ()`` bool is the controller's check of one segment (it is
    vmapped over segments). ``max_depth`` is static. Segments that pass are carried as repeated
    nodes, so every level has a fixed shape: ``2**L + 1`` nodes at level ``L``, among the
    ``2**(max_depth - 1) + 1`` every level checks (one loop body, one copy of the check).
    ``final_check=False`` leaves out the check of the last level's segments (``segment_ok`` and
    ``all_ok`` are ``None``): for a caller that evaluates the final segments anyway, each copy of
    the check being a large part of the program.
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion: expected one of {CRITERIA}, got {criterion!r}")
    if criterion == "min_jacobian" and jac_norm is None:
        raise ValueError("jac_norm: the min_jacobian criterion needs the Jacobian norm along the path")
    P = q_path.shape[0]
    check = jax.vmap(lambda a, b: (a == b) | segment_visible(q_path[a], q_path[b]))
    pick = (
        (lambda a, b: half_distance_index(q_path, a, b))
        if criterion == "half_distance"
        else (lambda a, b: min_jacobian_index(jac_norm, a, b))
    )
    if max_depth == 0:
        nodes, depth_used = jnp.array([0, P - 1], jnp.int32), jnp.int32(0)
    else:
        # Every level is one body of a loop, so the check is traced and compiled once, not
        # once per level (it is most of the program): level L's 2**L + 1 nodes are the first
        # of W + 1, the rest repeating the path's end, and its W segments are checked (the
        # repeated ones are zero-length and pass). The real nodes and splits are those of
        # levels of their own sizes; the check runs W per level where 2**L are needed.
        W = 2 ** (max_depth - 1)

        def level(_, carry):
            nodes, depth_used = carry
            a, b = nodes[:W], nodes[1 : W + 1]
            ok = check(a, b)
            m = jax.vmap(pick)(a, b)
            split = ~ok & (m > a)
            mid = jnp.where(split, m, a)
            nodes = jnp.concatenate([jnp.stack([a, mid], axis=1).reshape(-1), nodes[W : W + 1]])
            return nodes, depth_used + jnp.any(split).astype(jnp.int32)

        start = jnp.full((2 * W + 1,), P - 1, jnp.int32).at[0].set(0)
        nodes, depth_used = jax.lax.fori_loop(0, max_depth, level, (start, jnp.int32(0)))
    keep = jnp.concatenate([jnp.array([True]), nodes[1:] != nodes[:-1]])
    n_wp = jnp.sum(keep.astype(jnp.int32)) - 2
    if not final_check:
        return WaypointResult(nodes, keep, None, None, n_wp, depth_used)
    ok = check(nodes[:-1], nodes[1:])
    return WaypointResult(nodes, keep, ok, jnp.all(ok), n_wp, depth_used)


def compact(values: Array, keep: Array) -> tuple[Array, Array]:
    """Move the kept rows of ``values`` ``(K, ...)`` to the front (order kept); returns
    ``(values, count)`` with the tail repeating the last kept row."""
    K = keep.shape[0]
    order = jnp.argsort(jnp.where(keep, jnp.arange(K), K + jnp.arange(K)))
    count = jnp.sum(keep.astype(jnp.int32))
    out = values[order]
    last = out[jnp.maximum(count - 1, 0)]
    fill = jnp.arange(K) >= count
    out = jnp.where(fill.reshape((K,) + (1,) * (values.ndim - 1)), last, out)
    return out, count
