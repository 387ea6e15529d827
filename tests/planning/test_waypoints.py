"""Sparse waypoint selection on synthetic paths with known answers."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxvis.planning.waypoints import compact, half_distance_index, min_jacobian_index, split_recursively


def _line(P=101, n=6, length=2.0):
    d = np.linspace(1, 2, n)
    d = d / np.linalg.norm(d) * length
    return jnp.asarray(np.linspace(0, 1, P)[:, None] * d)


def test_half_distance_on_a_straight_path_is_the_midpoint():
    q = _line(P=101)
    assert int(half_distance_index(q, 0, 100)) == 50
    assert int(half_distance_index(q, 20, 60)) == 40
    assert int(half_distance_index(q, 7, 8)) == 7  # nothing to split


def test_half_distance_on_a_convoluted_path_is_biased_towards_the_end():
    # Out to 3, back near the start, then on to 1: the backward search stops on the final
    # approach, far later along the path than its middle.
    t = np.linspace(0, 1, 301)
    x = np.interp(t, [0, 0.3, 0.6, 1.0], [0.0, 3.0, 0.2, 1.0])
    q = jnp.asarray(np.c_[x, np.zeros((301, 5))])
    i = int(half_distance_index(q, 0, 300))
    # Reference: the last index whose distance from the start is <= 0.5.
    ref = int(np.max(np.nonzero(np.abs(x[:300]) <= 0.5)[0]))
    assert i == ref
    assert t[i] > 0.6  # on the last leg, not near t = 0.5
    assert abs(x[i]) <= 0.5


def test_min_jacobian_picks_the_interior_minimum():
    jn = jnp.asarray(np.r_[0.0, np.linspace(5, 1, 40), np.linspace(1.5, 6, 59), 0.0])
    assert int(min_jacobian_index(jn, 0, 99)) == 40
    assert int(min_jacobian_index(jn, 45, 90)) == 46


@pytest.mark.parametrize("tau,levels", [(2.1, 0), (1.1, 1), (0.6, 2), (0.3, 3)])
def test_recursion_splits_until_every_segment_passes(tau, levels):
    q = _line(P=129, length=2.0)
    seg_ok = lambda qa, qb: jnp.linalg.norm(qb - qa) < tau
    r = jax.jit(lambda q: split_recursively(q, seg_ok, max_depth=3))(q)
    assert bool(r.all_ok)
    assert int(r.depth_used) == levels
    assert int(r.n_waypoints) == 2**levels - 1
    kept = np.asarray(r.nodes)[np.asarray(r.keep)]
    assert kept[0] == 0 and kept[-1] == 128 and np.all(np.diff(kept) > 0)
    # Halving a straight line: the waypoints are evenly spaced.
    np.testing.assert_array_equal(np.diff(kept), 128 // 2**levels)


@pytest.mark.slow
def test_recursion_stops_at_the_depth_limit():
    q = _line(P=129, length=2.0)
    seg_ok = lambda qa, qb: jnp.linalg.norm(qb - qa) < 0.1  # needs 5 levels
    for depth in (1, 2, 3):
        r = split_recursively(q, seg_ok, max_depth=depth)
        assert not bool(r.all_ok)
        assert int(r.n_waypoints) == 2**depth - 1
        assert r.nodes.shape == (2**depth + 1,)


@pytest.mark.slow
def test_only_failing_segments_are_split():
    # Visible everywhere except segments that cross x in (1.5, 1.7): only those split again.
    q = _line(P=129, n=1, length=2.0)
    seg_ok = lambda qa, qb: ~((jnp.minimum(qa[0], qb[0]) < 1.7) & (jnp.maximum(qa[0], qb[0]) > 1.5))
    r = split_recursively(q, seg_ok, max_depth=3)
    kept = np.asarray(r.nodes)[np.asarray(r.keep)]
    np.testing.assert_array_equal(kept, [0, 64, 96, 112, 128])
    # The final check agrees with the band test on the kept segments.
    xs = np.asarray(q[:, 0])[kept]
    crossing = [(a < 1.7) & (b > 1.5) for a, b in zip(xs[:-1], xs[1:])]
    assert bool(r.all_ok) == (not any(crossing))


def test_bad_criterion_is_a_clear_error():
    q = _line()
    with pytest.raises(ValueError, match="criterion"):
        split_recursively(q, lambda a, b: True, criterion="closest")
    with pytest.raises(ValueError, match="jac_norm"):
        split_recursively(q, lambda a, b: True, criterion="min_jacobian")


def test_compact_moves_kept_rows_first():
    v = jnp.arange(6) * 10
    out, n = compact(v, jnp.array([True, False, True, True, False, False]))
    assert int(n) == 3
    assert out.tolist() == [0, 20, 30, 30, 30, 30]


def _np_half_distance(q, a, b):
    d = np.linalg.norm(q - q[a], axis=-1)
    idx = np.arange(len(q))
    ok = (idx > a) & (idx < b) & (d <= 0.5 * d[b] * (1 + 16 * np.finfo(q.dtype).eps))
    return a if b - a <= 1 else (int(idx[ok].max()) if ok.any() else (a + b) // 2)


def _np_split(q, seg_ok, depth):
    """The paper's splitting, level by level in plain Python: each failing segment gets its
    eq. (13) waypoint, a passing one is carried as a repeated node."""
    nodes, used = [0, len(q) - 1], 0
    for _ in range(depth):
        new, split = [], False
        for a, b in zip(nodes[:-1], nodes[1:]):
            m = _np_half_distance(q, a, b)
            s = a != b and not seg_ok(q[a], q[b]) and m > a
            new += [a, m if s else a]
            split |= s
        nodes, used = new + [nodes[-1]], used + split
    return nodes, used


@pytest.mark.parametrize("depth", [0, 1, 2, 3, 4])
def test_the_split_is_the_level_by_level_reference(depth):
    # A wandering path with random forbidden bands: segments whose ends straddle one fail.
    # The split runs its levels as one loop over the widest level's segments (padded with
    # zero-length ones); its nodes and depth must be the plain level-by-level ones.
    rng = np.random.default_rng(depth)
    for trial in range(6):
        x = np.cumsum(rng.normal(0.02, 0.05, 97))
        q = np.c_[x, np.sin(np.arange(97) / 9.0)]
        lo = rng.uniform(x.min(), x.max(), 3)
        bands = np.c_[lo, lo + rng.uniform(0.02, 0.3, 3)]

        def crosses(a, b, xp, bands=bands):
            lo_, hi_ = xp.minimum(a[0], b[0]), xp.maximum(a[0], b[0])
            return xp.any((lo_ < bands[:, 1]) & (hi_ > bands[:, 0]))

        calls = []

        def seg_ok(qa, qb, calls=calls, crosses=crosses):
            calls.append(1)
            return ~crosses(qa, qb, jnp)

        r = split_recursively(jnp.asarray(q), seg_ok, max_depth=depth)
        nodes, used = _np_split(q, lambda a, b: not crosses(a, b, np), depth)
        np.testing.assert_array_equal(np.asarray(r.nodes), nodes, err_msg=f"trial {trial}")
        assert int(r.depth_used) == used
        # Traced once for the levels (whatever their number) and once for the final check.
        assert len(calls) == (1 if depth == 0 else 2)
