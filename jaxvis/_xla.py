"""The XLA-CPU rules the hot paths rely on, each stated once with the measurement behind it.

Every kernel that is ``vmap``ped over millions of samples (FK, projection, margins, IK, the
servo step) is written to these rules; ``tests/test_xla.py`` pins the ones a reader could
undo without noticing (it fails when a kept value, a polynomial or a fused loop is lost).
Figures: the 2-core development machine, float32, ``jaxvis bench``.

1. **Scalar algebra, not tiny matrices.** Under ``vmap`` a ``3x3`` ``@`` becomes a batched
   ``dot_general`` and a ``jnp.stack`` of entries a scatter of strided writes; written as
   elementwise scalar arithmetic (``se3.Rt``: 9 + 3 scalars; a point as an ``(x, y, z)``
   triple) XLA fuses a whole sample into one loop. One FK + projection + margin sample: 26-61 M
   samples/s written elementwise, 0.3 M with small matmuls and stacks. Keep the target's
   points as a Python list of triples too (a loop over the static point count): an ``(N,)``
   vector makes the fused loop recompute the FK once per point.
2. **One flat stack, then reshape.** Where a matrix must be built (``se3.rt_to_matrix``), stack
   its 16 entries once along the last axis and reshape: nested stacks ran ~30x slower.
3. **Materialize a value with many users: ``keep``.** XLA CPU emits one loop per output and
   re-evaluates the whole elementwise chain behind every output it fuses, so a value read by
   many later ones is recomputed in each, and through FK -> Jacobian -> ``J J^T`` -> Cholesky
   the recomputation grows combinatorially. XLA never duplicates a divide that has several
   users, so ``keep(x) = x / one``, with ``one`` a runtime 1 (exact), materializes ``x`` once.
   ``jax.lax.optimization_barrier`` does not do this on CPU (XLA removes it before fusing; it
   does stop constant folding, rule 9). The servo step
   keeps ~300 values; see ``tests/test_xla.py`` for the counts that are pinned.
4. **Multiply by a reciprocal where a quotient has two users**: ``a * (1 / b)``, not ``a / b``,
   when the result feeds several expressions; by rule 3 a divide would otherwise become a
   loop and a buffer of its own in every caller (``atan2``'s ``min/max`` ratio).
5. **Polynomial trigonometry in float32.** ``sincos`` is ~5x faster than XLA's separate
   ``sin`` and ``cos`` (trigonometry is most of an FK's cost); ``atan2`` ~10x (the IK evaluates
   19 per pose). float64, the references and tests, uses ``jnp`` unchanged.
6. **Unrolled small solves.** The servo's 6x6 normal equations by an unrolled Cholesky on
   scalars (``chol``/``chol_solve`` below; the servo's DLS in ``planning.ibvs.dls``): ``jnp.linalg.solve`` on ``6x6`` under ``vmap`` was ~20x slower.
7. **Structural zeros fold at trace time.** Static DH ``alpha`` gives ``cos``/``sin`` of exactly
   0 or +-1; ``fold_mul``/``fold_add``/``madd`` drop those terms (``None`` is a structural
   zero), so no flops are spent on them. Tracing ``alpha`` instead halved FK throughput.
8. **A small block per sample: build it batch-last, transpose once.** Under ``vmap`` a stack of
   per-sample scalars into an ``(8, 6)`` block is one batch-first loop that computes every
   operand element by element (scalar code); built batch-last (the fusion of ``out_axes=-1``,
   the same bits) and transposed in a loop of its own it vectorizes. ``vmap(lambda T:
   ik(robot, T).q)`` at 10^6 poses: 1.7 -> 4.0-5.0 M poses/s (10^5: 6.4 M), against 8.5-9.5 M
   for the unstacked ``IKSolution`` (``kinematics.ik._stack_q_fast``; float64 is left alone,
   its scalar loop is as fast as the extra pass).
9. **Keep a constant's numbers runtime values.** A robot closed over as a constant lets XLA fold
   its numbers into the solve, which then fuses worse (IK 5.5 -> 7.8 M poses/s with
   ``lax.optimization_barrier`` on the robot) and folds ``keep``'s runtime one away.
10. **Materialize what a reduction reads: ``materialize``.** XLA CPU fuses a reduction's
    producer into the reduction's loop, and that loop runs the whole per-sample kernel as
    scalar code; given a second user, the producer becomes a loop of its own that vectorizes,
    and the reduction reads its buffer. The roadmap's edge check (FK + 8 projections per
    sample, min over 16 samples a segment, 64 tasks x 1476 edges): 3.1 -> 0.6 ms a task. ``keep``
    does not do it: its divide has one user, the reduction, and fuses into it.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

# --------------------------------------------------------------------------- rule 3: keep


def keeper(like):
    """``keep(x) = x / one`` with ``one = 1 + 0 * like`` a runtime 1 (rule 3); ``None`` passes
    through (a structural zero). ``like``: any traced scalar of the computation's dtype."""
    one = 1.0 + 0.0 * like

    def keep(x):
        return None if x is None else x / one

    return keep


def materialize(x):
    """``x`` (an array read by a reduction) computed in a loop of its own (rule 10): divided by a
    runtime 1 made from its own first element, which gives it the second user. Exact; a
    non-finite first element is read as 0 so the one stays 1."""
    x0 = jnp.ravel(x)[0]
    return x / (1.0 + 0.0 * jnp.where(jnp.isfinite(x0), x0, 0.0))


def ident(x):
    """``keep`` where nothing needs materializing (the default of the kernels that take one)."""
    return x


# --------------------------------------------------------------------------- rule 7: structural zeros


def fold_mul(x, k: float):
    """``x * k`` for a static constant, folding 0 (``None``) and +-1 so no flops are spent on them."""
    if k == 0.0:
        return None
    if k == 1.0:
        return x
    if k == -1.0:
        return -x
    return x * k


def fold_add(*terms):
    """Sum of terms, skipping the ``None`` (structurally zero) ones; ``None`` if all are."""
    terms = [t for t in terms if t is not None]
    if not terms:
        return None
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


def madd(acc, a, b):
    """``acc + a * b`` where ``None`` means a structural zero."""
    if a is None or b is None:
        return acc
    return a * b if acc is None else acc + a * b


# --------------------------------------------------------------------------- rule 6: unrolled small solves
# Matrices are dicts of scalars ``{(i, j): x}`` (lower triangle, ``None`` = a structural zero),
# vectors lists of scalars: under ``vmap`` each entry is one batched array (rule 1).


def keep_all(keep, xs):
    return [keep(x) for x in xs]


def gram(vectors, dim: int) -> dict:
    """``sum_k v_k v_k^T`` as a dict ``{(i, j): scalar}`` for ``i >= j`` (``None`` = zero)."""
    A = {}
    for i in range(dim):
        for j in range(i + 1):
            acc = None
            for v in vectors:
                acc = madd(acc, v[i], v[j])
            A[(i, j)] = acc
    return A


def zero_like(x):
    return jnp.zeros_like(x)


def fill(A: dict, like) -> dict:
    z = zero_like(like)
    return {k: (z if v is None else v) for k, v in A.items()}


def trace(A: dict, dim: int):
    out = A[(0, 0)]
    for i in range(1, dim):
        out = out + A[(i, i)]
    return out


def add_diag(A: dict, dim: int, t) -> dict:
    B = dict(A)
    for i in range(dim):
        B[(i, i)] = A[(i, i)] + t
    return B


#: Smallest pivot the Cholesky accepts (keeps a singular matrix finite; representable in float32).
PIVOT_MIN = 1e-30


def chol(A: dict, dim: int, keep=ident):
    """Unrolled Cholesky ``A = G G^T`` of a symmetric ``{(i, j): scalar}`` (``i >= j``).

    Returns ``(G, inv_diag)``; pivots are clamped to ``PIVOT_MIN`` so the result is finite.
    """
    G, inv = {}, []
    for j in range(dim):
        d = A[(j, j)]
        for k in range(j):
            d = d - G[(j, k)] * G[(j, k)]
        r = jnp.sqrt(jnp.maximum(d, PIVOT_MIN))
        G[(j, j)] = r
        inv.append(1.0 / r)  # a divide: XLA CPU materializes it once anyway
        for i in range(j + 1, dim):
            s = A[(i, j)]
            for k in range(j):
                s = s - G[(i, k)] * G[(j, k)]
            G[(i, j)] = keep(s * inv[j])
    return G, inv


def chol_solve(fac, b, dim: int, keep=ident) -> list:
    """Solve ``G G^T x = b`` with a factor from ``chol``; ``b`` a list of ``dim`` scalars."""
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


def sym_apply(A: dict, x, dim: int) -> list:
    out = []
    for i in range(dim):
        acc = None
        for j in range(dim):
            acc = madd(acc, A[(i, j)] if i >= j else A[(j, i)], x[j])
        out.append(acc)
    return out


def dot(a, b):
    acc = None
    for x, y in zip(a, b):
        acc = madd(acc, x, y)
    return acc


# --------------------------------------------------------------------------- rule 5: polynomials


_TWO_PI_HI = np.float32(6.28125)  # exact in float32; 2*pi = HI + LO (Cody-Waite reduction)
_TWO_PI_LO = np.float32(2 * np.pi - 6.28125)


def sincos(x):
    """``(sin x, cos x)`` computed together; a fast polynomial in float32, exact jnp otherwise.

    float32: one reduction to ``r`` in ``[-pi, pi]``, Taylor series of the half angle to
    degree 12 (truncation < 1e-8 on ``[-pi/2, pi/2]``), then the double-angle formulas;
    absolute error ~3e-7 for ``|x| < 1e4``.
    """
    x = jnp.asarray(x)
    if x.dtype != jnp.float32:
        return jnp.sin(x), jnp.cos(x)
    k = jnp.round(x * np.float32(1 / (2 * np.pi)))
    r = (x - k * _TWO_PI_HI) - k * _TWO_PI_LO
    h = 0.5 * r
    h2 = h * h
    s = h * (1 + h2 * (-1 / 6 + h2 * (1 / 120 + h2 * (-1 / 5040 + h2 * (1 / 362880 + h2 * (-1 / 39916800))))))
    c = 1 + h2 * (
        -0.5 + h2 * (1 / 24 + h2 * (-1 / 720 + h2 * (1 / 40320 + h2 * (-1 / 3628800 + h2 * (1 / 479001600)))))
    )
    return 2 * s * c, c * c - s * s


# atan(a) = a * P(a^2) on [0, 1], least-squares near-minimax fit (max error 1.4e-8 in exact
# arithmetic, ~1e-7 once evaluated in float32).
_ATAN_COEFFS = (
    0.9999999926127447,
    -0.333331319693424,
    0.19993609042301358,
    -0.14210572128790946,
    0.1066572390788937,
    -0.0755360333008143,
    0.04324313571558112,
    -0.01639334767079152,
    0.002928141004232412,
)


def atan2(y, x):
    """``arctan2(y, x)`` in ``(-pi, pi]``; a fast polynomial in float32, ``jnp`` otherwise.

    float32: octant reduction to ``a = min/max`` in ``[0, 1]``, a degree-17 odd polynomial,
    then the octant fix-up; absolute error ~2e-7, ``atan2(0, 0) = 0``.
    """
    y = jnp.asarray(y)
    x = jnp.asarray(x)
    if jnp.result_type(y, x) != jnp.float32:
        return jnp.arctan2(y, x)
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi = jnp.maximum(ax, ay)
    lo = jnp.minimum(ax, ay)
    a = lo * (1.0 / jnp.where(hi > 0, hi, 1.0))  # rule 4: a has two users (a, a * a)
    t = a * a
    p = _ATAN_COEFFS[-1]
    for c in _ATAN_COEFFS[-2::-1]:
        p = p * t + c
    r = a * p
    r = jnp.where(ay > ax, np.float32(np.pi / 2) - r, r)
    r = jnp.where(x < 0, np.float32(np.pi) - r, r)
    return jnp.where(y < 0, -r, r)


def arccos(x):
    """``arccos(x)`` for ``x`` in ``[-1, 1]`` via ``atan2(sqrt(1 - x^2), x)`` (fast in float32)."""
    x = jnp.asarray(x)
    return atan2(jnp.sqrt(jnp.maximum(1 - x * x, 0.0)), x)


# --------------------------------------------------------------------------- safe branches


def safe_div(num, den):
    """``num / den`` where ``den > 0``, else 0 (finite values and gradients)."""
    pos = den > 0
    return jnp.where(pos, num / jnp.where(pos, den, 1.0), 0.0)


def safe_sqrt(x):
    """``sqrt(max(x, 0))`` with a finite gradient at 0."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


_TWO_PI = 2 * np.pi


def wrap_angle(angle):
    """Wrap to ``(-pi, pi]`` (multiplying by ``1 / (2 pi)``, not dividing: rule 4)."""
    return angle - _TWO_PI * jnp.ceil((angle - np.pi) * (1 / _TWO_PI))
