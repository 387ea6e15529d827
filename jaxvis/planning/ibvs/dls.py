"""The servo's damped least squares on the unrolled 6x6 Cholesky of ``jaxvis._xla`` (rule 6).

Matrices are dicts of scalars ``{(i, j): x}`` (lower triangle) and vectors lists of scalars, so
under ``vmap`` each entry is one batched array and XLA fuses the arithmetic (``jaxvis._xla``
rules 1 and 6); the kernels take a ``keep`` (rule 3) for the entries that many later ones read.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxvis._types import Array
from jaxvis._xla import PIVOT_MIN, add_diag, chol, chol_solve, dot, fill, gram, ident, sym_apply, trace

#: Inverse power iterations per step for the smallest singular value of ``J_cam``: one is
#: enough warm-started from the previous step (the eigenvector moves little in one step; the
#: tests compare the estimate with an SVD along servo paths), and each more costs ~10% speed.
SIGMA_ITERS = 1


def smallest_eig(M: dict, fac, x0: list, dim: int, iters: int, keep=ident):
    """Inverse power iteration on ``M`` with its factor: ``(Rayleigh quotient, unit vector)``."""
    x = x0
    for _ in range(iters):
        y = chol_solve(fac, x, dim, keep)
        n = jnp.sqrt(jnp.maximum(dot(y, y), PIVOT_MIN))
        x = [yi / n for yi in y]  # divides: materialized once anyway
    lam = dot(x, sym_apply(M, x, dim))
    return jnp.maximum(lam, 0.0), x


def tikhonov(A: dict, dim: int):
    return jnp.finfo(A[(0, 0)].dtype).eps * trace(A, dim)


def dls_weights(M: dict, x0, damping_max, damping_eps, dim: int = 6, keep=ident):
    """DLS of ``M = J J^T``: ``(factor of M + (mu^2 + t) I, mu^2, sigma_min, eigvec)``."""
    t = keep(tikhonov(M, dim))
    fac0 = chol(add_diag(M, dim, t), dim, keep)
    lam, x = smallest_eig(M, fac0, x0, dim, SIGMA_ITERS, keep)
    sigma = jnp.sqrt(lam)
    ratio = sigma / damping_eps
    mu2 = keep(jnp.where(sigma < damping_eps, (1.0 - ratio * ratio) * (damping_max * damping_max), 0.0))
    fac = chol(add_diag(M, dim, mu2 + t), dim, keep)
    return fac, mu2, sigma, x


def initial_vector(like, dim: int = 6) -> list:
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
    fac = chol({(i, j): A[i, j] for i in range(d) for j in range(i + 1)}, d)
    return jnp.stack(chol_solve(fac, [b[i] for i in range(d)], d))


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
    M = gram(cols, 6)
    M = fill(M, J[0, 0])
    t = tikhonov(M, 6)
    fac0 = chol(add_diag(M, 6, t), 6)
    lam, _ = smallest_eig(M, fac0, initial_vector(J[0, 0]), 6, iters)
    sigma = jnp.sqrt(lam)
    ratio = sigma / damping_eps
    mu2 = jnp.where(sigma < damping_eps, (1.0 - ratio * ratio) * (damping_max * damping_max), 0.0)
    fac = chol(add_diag(M, 6, mu2 + t), 6)
    zero, one = jnp.zeros_like(J[0, 0]), jnp.ones_like(J[0, 0])
    rows = []  # rows of (M + mu^2 I)^-1 (symmetric, so columns too)
    for k in range(6):
        rows.append(chol_solve(fac, [one if i == k else zero for i in range(6)], 6))
    Minv = jnp.stack([jnp.stack(r) for r in rows])
    return DampedInverse(J.T @ Minv, mu2, sigma)
