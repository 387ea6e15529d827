"""The roadmap's graph search (``roadmap.shortest_path``) against scipy's Dijkstra on random
graphs: a quick check of the one piece of the roadmap that is pure graph theory."""

from __future__ import annotations

import jax
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from jaxvis.planning import roadmap as rm


def _graphs(rng, N=24, V=30, p=0.12):
    """Random symmetric weights (``inf``: no edge), a few graphs left without any edge at 0."""
    W = np.full((N, V, V), np.inf)
    for t in range(N):
        a = rng.random((V, V)) < p
        a = np.triu(a, 1)
        w = rng.uniform(0.05, 2.0, (V, V))
        W[t][a] = w[a]
        W[t] = np.minimum(W[t], W[t].T)
    W[:3, 0, :] = W[:3, :, 0] = np.inf  # an isolated start
    return W


def test_shortest_path_matches_scipy_dijkstra(rng):
    W = _graphs(rng)
    dist, pred = jax.jit(jax.vmap(rm.shortest_path))(W)
    dist, pred = np.asarray(dist), np.asarray(pred)
    for t in range(W.shape[0]):
        ref = dijkstra(csr_matrix(np.where(np.isfinite(W[t]), W[t], 0.0)), indices=0)
        np.testing.assert_array_equal(np.isfinite(dist[t]), np.isfinite(ref))
        fin = np.isfinite(ref)
        np.testing.assert_allclose(dist[t][fin], ref[fin], rtol=1e-12)
        # Every reached node's predecessor lies on a shortest path to it.
        for v in np.nonzero(fin)[0][1:]:
            u = pred[t, v]
            assert dist[t, u] + W[t, u, v] == dist[t, v]
    assert not np.isfinite(dist[:3, 1:]).any() and np.isfinite(dist[3:, 1:]).any()
