"""Unrolled 6x6 linear algebra for the servo: Cholesky solves and damped least squares.

Matrices are dicts of scalars ``{(i, j): x}`` (lower triangle) and vectors lists of scalars, so
under ``vmap`` each entry is one batched array and XLA fuses the arithmetic; ``jnp.linalg`` on
6x6 blocks under vmap was ~20x slower. ``keep`` (see ``_keeper``) materializes entries that
many later ones read, which stops XLA from re-evaluating the chain behind them.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

Array = jnp.ndarray

#: Inverse power iterations per step for the smallest singular value of ``J_cam``: one is
#: enough warm-started from the previous step (the eigenvector moves little in one step; the
#: tests compare the estimate with an SVD along servo paths), and each more costs ~10% speed.
SIGMA_ITERS = 1

# --------------------------------------------------------------------------- small kernels


def _ident(x):
    return x


def _keeper(like):
    """``keep(x) = x / one`` with ``one`` a runtime 1 (exact): XLA CPU never duplicates a divide
    with several users, so a kept value is materialized once instead of its whole chain of
    cheap elementwise ops being re-evaluated inside every consumer's loop fusion (which,
    through FK -> Jacobian -> J J^T -> Cholesky -> solves, grows combinatorially).
    ``jax.lax.optimization_barrier`` does not do this on CPU (XLA removes it)."""
    one = 1.0 + 0.0 * like

    def keep(x):
        return None if x is None else x / one

    return keep


def _keep_all(keep, xs):
    return [keep(x) for x in xs]


def _madd(acc, a, b):
    """``acc + a * b`` where ``None`` means a structural zero."""
    if a is None or b is None:
        return acc
    return a * b if acc is None else acc + a * b


def _gram(vectors, dim: int) -> dict:
    """``sum_k v_k v_k^T`` as a dict ``{(i, j): scalar}`` for ``i >= j`` (``None`` = zero)."""
    A = {}
    for i in range(dim):
        for j in range(i + 1):
            acc = None
            for v in vectors:
                acc = _madd(acc, v[i], v[j])
            A[(i, j)] = acc
    return A


def _zero_like(x):
    return jnp.zeros_like(x)


def _fill(A: dict, like) -> dict:
    z = _zero_like(like)
    return {k: (z if v is None else v) for k, v in A.items()}


def _trace(A: dict, dim: int):
    out = A[(0, 0)]
    for i in range(1, dim):
        out = out + A[(i, i)]
    return out


def _add_diag(A: dict, dim: int, t) -> dict:
    B = dict(A)
    for i in range(dim):
        B[(i, i)] = A[(i, i)] + t
    return B


#: Smallest pivot the Cholesky accepts (keeps a singular matrix finite; representable in float32).
_PIVOT_MIN = 1e-30


def _chol(A: dict, dim: int, keep=_ident):
    """Unrolled Cholesky ``A = G G^T`` of a symmetric ``{(i, j): scalar}`` (``i >= j``).

    Returns ``(G, inv_diag)``; pivots are clamped to ``_PIVOT_MIN`` so the result is finite.
    """
    G, inv = {}, []
    for j in range(dim):
        d = A[(j, j)]
        for k in range(j):
            d = d - G[(j, k)] * G[(j, k)]
        r = jnp.sqrt(jnp.maximum(d, _PIVOT_MIN))
        G[(j, j)] = r
        inv.append(1.0 / r)  # a divide: XLA CPU materializes it once anyway
        for i in range(j + 1, dim):
            s = A[(i, j)]
            for k in range(j):
                s = s - G[(i, k)] * G[(j, k)]
            G[(i, j)] = keep(s * inv[j])
    return G, inv


def _chol_solve(fac, b, dim: int, keep=_ident) -> list:
    """Solve ``G G^T x = b`` with a factor from ``_chol``; ``b`` a list of ``dim`` scalars."""
    G, inv = fac
    y = []
    for i in range(dim):
        s = b[i]
        for k in range(i):
            s = s - G[(i, k)] * y[k]
        y.append(keep(s * inv[i]))
    x = [None] * dim
    for i in reversed(range(dim)):
        s = y[i]
        for k in range(i + 1, dim):
            s = s - G[(k, i)] * x[k]
        x[i] = keep(s * inv[i])
    return x


def _sym_apply(A: dict, x, dim: int) -> list:
    out = []
    for i in range(dim):
        acc = None
        for j in range(dim):
            acc = _madd(acc, A[(i, j)] if i >= j else A[(j, i)], x[j])
        out.append(acc)
    return out


def _dot(a, b):
    acc = None
    for x, y in zip(a, b):
        acc = _madd(acc, x, y)
    return acc


def _smallest_eig(M: dict, fac, x0: list, dim: int, iters: int, keep=_ident):
    """Inverse power iteration on ``M`` with its factor: ``(Rayleigh quotient, unit vector)``."""
    x = x0
    for _ in range(iters):
        y = _chol_solve(fac, x, dim, keep)
        n = jnp.sqrt(jnp.maximum(_dot(y, y), _PIVOT_MIN))
        x = [yi / n for yi in y]  # divides: materialized once anyway
    lam = _dot(x, _sym_apply(M, x, dim))
    return jnp.maximum(lam, 0.0), x


def _tikhonov(A: dict, dim: int):
    return jnp.finfo(A[(0, 0)].dtype).eps * _trace(A, dim)


def _dls_weights(M: dict, x0, damping_max, damping_eps, dim: int = 6, keep=_ident):
    """DLS of ``M = J J^T``: ``(factor of M + (mu^2 + t) I, mu^2, sigma_min, eigvec)``."""
    t = keep(_tikhonov(M, dim))
    fac0 = _chol(_add_diag(M, dim, t), dim, keep)
    lam, x = _smallest_eig(M, fac0, x0, dim, SIGMA_ITERS, keep)
    sigma = jnp.sqrt(lam)
    ratio = sigma / damping_eps
    mu2 = keep(jnp.where(sigma < damping_eps, (1.0 - ratio * ratio) * (damping_max * damping_max), 0.0))
    fac = _chol(_add_diag(M, dim, mu2 + t), dim, keep)
    return fac, mu2, sigma, x


def _initial_vector(like, dim: int = 6) -> list:
    """A fixed generic unit vector to start the inverse iteration (not aligned with axes)."""
    v = [1.0, -0.8, 0.6, 0.9, -0.7, 0.5][:dim]
    n = sum(c * c for c in v) ** 0.5
    return [jnp.full_like(like, c / n) for c in v]


# --------------------------------------------------------------------------- public kernels


def cholesky_solve(A: Array, b: Array) -> Array:
    """Solve ``A x = b`` for a symmetric positive definite ``(d, d)`` ``A`` (unrolled Cholesky).

    ``b`` ``(d,)``. The same kernel the servo uses; pivots below ``1e-30`` are clamped.
    """
    A = jnp.asarray(A)
    b = jnp.asarray(b, A.dtype)
    d = A.shape[0]
    fac = _chol({(i, j): A[i, j] for i in range(d) for j in range(i + 1)}, d)
    return jnp.stack(_chol_solve(fac, [b[i] for i in range(d)], d))


class DampedInverse(NamedTuple):
    """``J_pinv`` ``(n, 6)`` = ``J^T (J J^T + mu^2 I)^-1``; ``mu2``; ``sigma_min`` estimate."""

    J_pinv: Array
    mu2: Array
    sigma_min: Array


def damped_inverse(J: Array, damping_max, damping_eps, iters: int = 8) -> DampedInverse:
    """The servo's damped least-squares inverse of a ``(6, n)`` Jacobian, as a matrix.

    ``iters`` inverse power iterations from the fixed start vector (the servo does
    ``SIGMA_ITERS`` per step warm-started from the previous step instead).
    """
    J = jnp.asarray(J)
    n = J.shape[1]
    cols = [[J[r, c] for r in range(6)] for c in range(n)]
    M = _gram(cols, 6)
    M = _fill(M, J[0, 0])
    t = _tikhonov(M, 6)
    fac0 = _chol(_add_diag(M, 6, t), 6)
    lam, _ = _smallest_eig(M, fac0, _initial_vector(J[0, 0]), 6, iters)
    sigma = jnp.sqrt(lam)
    ratio = sigma / damping_eps
    mu2 = jnp.where(sigma < damping_eps, (1.0 - ratio * ratio) * (damping_max * damping_max), 0.0)
    fac = _chol(_add_diag(M, 6, mu2 + t), 6)
    zero, one = jnp.zeros_like(J[0, 0]), jnp.ones_like(J[0, 0])
    rows = []  # rows of (M + mu^2 I)^-1 (symmetric, so columns too)
    for k in range(6):
        rows.append(_chol_solve(fac, [one if i == k else zero for i in range(6)], 6))
    Minv = jnp.stack([jnp.stack(r) for r in rows])
    return DampedInverse(J.T @ Minv, mu2, sigma)


