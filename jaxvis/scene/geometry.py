"""Distances between segments and the workcell's primitives: points, segments, capsules, spheres
and oriented boxes.

Pure single-instance JAX: points are ``(3,)``, radii scalars, a box its pose ``T_world_box``
``(4, 4)`` (maps box-frame points to the world) and its ``half_extents`` ``(3,)``; metres, all in
one frame (the world's). Batch with ``jax.vmap`` over any argument. The result has the inputs'
promoted float dtype. A *margin* is signed: the clearance where positive, minus an overlap depth
where negative.

All closed form: no iteration, no branching on values. Values and gradients are finite
everywhere, degenerate inputs included (zero-length, parallel and collinear segments, flat boxes).
Each distance is a minimum over the closest points' parameters; these are solved on stop-gradient
copies of the inputs and held fixed in the derivative, which by the envelope theorem is the exact
gradient wherever the distance is positive and its closest pair unique (the box's penetration
depth, a minimum at a kink, is differentiated through its minimizer instead). Where a distance is
exactly 0 (touching, crossing) its gradient is 0, a subgradient at the distance's least value.
Second derivatives leave out the closest points' motion: these kernels give gradients, not
Hessians.

Inside, a point is an ``(x, y, z)`` triple of scalars (``jaxvis._xla``'s rule 1), so that under
``vmap`` a sample's arithmetic fuses into elementwise loops; the box's candidate parameters are
Python lists of such arrays, searched by select chains.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxvis._types import Array
from jaxvis._xla import materialize, safe_sqrt

__all__ = [
    "box_box_margin",
    "box_signed_distance",
    "capsule_box_margin",
    "capsule_capsule_margin",
    "capsule_sphere_margin",
    "point_segment_distance",
    "segment_box_margin",
    "segment_capsule_margin",
    "segment_segment_distance",
    "segment_sphere_margin",
]

# --------------------------------------------------------------------------- triples


def _floats(*xs):
    """The inputs as arrays of their promoted float dtype (a Python scalar does not widen it)."""
    dtype = jnp.result_type(*xs, 0.0)
    return [jnp.asarray(x, dtype) for x in xs]


def _limits(dtype):
    """``(eps, floor)`` of a dtype: ``eps`` for the relative thresholds, and ``floor = sqrt(tiny)``,
    the smallest divisor whose ``den ** -2`` (in a quotient's derivative) is finite."""
    info = jnp.finfo(dtype)
    return float(info.eps), float(info.tiny) ** 0.5


def _xyz(v):
    return v[..., 0], v[..., 1], v[..., 2]


def _nograd(u):
    return tuple(jax.lax.stop_gradient(c) for c in u)


def _sub(u, v):
    return u[0] - v[0], u[1] - v[1], u[2] - v[2]


def _scale(k, u):
    return k * u[0], k * u[1], k * u[2]


def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _cross(u, v):
    return u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]


def _recip(x, usable):
    """``1 / x`` where ``usable``, else 0; the unused branch divides by 1, so that it has no
    infinite value or derivative for ``jnp.where`` to turn into a NaN."""
    return jnp.where(usable, 1.0 / jnp.where(usable, x, 1.0), 0.0)


def _min(xs):
    return functools.reduce(jnp.minimum, xs)


def _max(xs):
    return functools.reduce(jnp.maximum, xs)


def _sum(xs):
    return functools.reduce(lambda u, v: u + v, xs)


# --------------------------------------------------------------------------- points and segments
# The closest points' parameters come from stop-gradient copies (the envelope theorem, module
# docstring): differentiated through, the clamps and branches made the derivative's program
# compile ~4x slower for one segment pair, and run as slowly.


def _point_segment_sq(p, a, b, dtype):
    eps, _ = _limits(dtype)
    d, w = _sub(b, a), _sub(p, a)
    dn, wn = _nograd(d), _nograd(w)
    dd = _dot(dn, dn)
    # A segment shorter than eps times the problem's size is its first point: below rounding.
    long = dd > eps**2 * (dd + _dot(wn, wn))
    t = jnp.clip(_dot(wn, dn) * _recip(dd, long), 0.0, 1.0)
    v = _sub(w, _scale(t, d))
    return _dot(v, v)


def _segment_segment_sq(p0, p1, q0, q1, dtype):
    """Squared distance between segments ``p0 + s (p1 - p0)`` and ``q0 + t (q1 - q0)``: the
    minimum of a convex quadratic over the unit square in ``(s, t)``, by the clamped closed form
    (lines' closest points, clamp ``s``, best ``t`` for it, clamp ``t``, best ``s`` for that)."""
    eps, floor = _limits(dtype)
    d1, d2, r = _sub(p1, p0), _sub(q1, q0), _sub(p0, q0)
    n1, n2, nr = _nograd(d1), _nograd(d2), _nograd(r)
    # (s, t) do not change when all three vectors are scaled: solved at unit size, where each
    # threshold below is relative to the problem (and no product under- or overflows).
    k = 1.0 / jnp.sqrt(jnp.maximum(_dot(n1, n1) + _dot(n2, n2) + _dot(nr, nr), floor**2))
    u1, u2, ur = _scale(k, n1), _scale(k, n2), _scale(k, nr)
    a, e, b = _dot(u1, u1), _dot(u2, u2), _dot(u1, u2)
    c, f = _dot(u1, ur), _dot(u2, ur)
    n = _cross(u1, u2)
    nn = _dot(n, n)  # = a e - b^2, without its cancellation for nearly parallel segments
    p_point = a <= eps**2
    q_point = e <= eps**2
    # Parallel to working precision: every s is as good up to rounding, so s = 0 (then t, then s).
    parallel = nn <= eps**2 * a * e
    inv_a, inv_e = _recip(a, ~p_point), _recip(e, ~q_point)
    s_lines = jnp.clip(_dot(n, _cross(u2, ur)) * _recip(nn, ~parallel), 0.0, 1.0)
    s0 = jnp.where(p_point | q_point | parallel, 0.0, s_lines)
    t_free = (b * s0 + f) * inv_e
    t = jnp.clip(t_free, 0.0, 1.0)
    # Where t was clamped (or Q is a point, t = 0), the best s for that t; else s0 stands.
    s = jnp.where(q_point | (t != t_free), jnp.clip((b * t - c) * inv_a, 0.0, 1.0), s0)
    w = _sub(r, _sub(_scale(t, d2), _scale(s, d1)))
    return _dot(w, w)


def point_segment_distance(p: Array, a: Array, b: Array) -> Array:
    """Distance (m) from point ``p`` to segment ``[a, b]`` (all ``(3,)``, one frame).

    A segment with ``a == b`` (or shorter than the dtype's eps times the problem's size) is the
    point ``a``: finite value and gradient. Gradient 0 where ``p`` lies on the segment.
    """
    p, a, b = _floats(p, a, b)
    return safe_sqrt(_point_segment_sq(_xyz(p), _xyz(a), _xyz(b), p.dtype))


def segment_segment_distance(p0: Array, p1: Array, q0: Array, q1: Array) -> Array:
    """Shortest distance (m) between segments ``[p0, p1]`` and ``[q0, q1]`` (all ``(3,)``).

    Robust for parallel and collinear segments and for zero-length segments on either side or
    both (then the point-segment or point-point distance). Gradient exact at positive distance
    where the closest pair is unique (parallel overlapping segments, where it is not, are a kink:
    the gradient is that of one closest pair); 0 where the segments touch or cross.
    """
    p0, p1, q0, q1 = _floats(p0, p1, q0, q1)
    return safe_sqrt(_segment_segment_sq(_xyz(p0), _xyz(p1), _xyz(q0), _xyz(q1), p0.dtype))


def segment_capsule_margin(p0: Array, p1: Array, c0: Array, c1: Array, radius) -> Array:
    """``segment_segment_distance(p0, p1, c0, c1) - radius`` (m): the clearance between segment
    ``[p0, p1]`` and the capsule of axis ``[c0, c1]``; negative where the segment enters it
    (``-radius`` where it crosses the axis). A zero-length axis is a sphere."""
    p0, p1, c0, c1, radius = _floats(p0, p1, c0, c1, radius)
    return segment_segment_distance(p0, p1, c0, c1) - radius


def segment_sphere_margin(p0: Array, p1: Array, centre: Array, radius) -> Array:
    """``point_segment_distance(centre, p0, p1) - radius`` (m); negative inside the sphere."""
    p0, p1, centre, radius = _floats(p0, p1, centre, radius)
    return point_segment_distance(centre, p0, p1) - radius


def capsule_capsule_margin(a0: Array, a1: Array, ra, b0: Array, b1: Array, rb) -> Array:
    """Clearance (m) between capsules ``(axis [a0, a1], radius ra)`` and ``([b0, b1], rb)``:
    ``segment_segment_distance - ra - rb``; negative where they overlap."""
    a0, a1, ra, b0, b1, rb = _floats(a0, a1, ra, b0, b1, rb)
    return segment_segment_distance(a0, a1, b0, b1) - ra - rb


def capsule_sphere_margin(a0: Array, a1: Array, ra, centre: Array, rb) -> Array:
    """Clearance (m) between the capsule ``([a0, a1], ra)`` and the sphere ``(centre, rb)``:
    ``point_segment_distance(centre, a0, a1) - ra - rb``."""
    a0, a1, ra, centre, rb = _floats(a0, a1, ra, centre, rb)
    return point_segment_distance(centre, a0, a1) - ra - rb


# --------------------------------------------------------------------------- boxes


def _to_box(x, T):
    """World point ``(3,)`` to the box frame (a triple): ``R^T (x - t)`` with ``R, t`` read from
    ``T``. Array-wise, not 12 scalar entries: the derivative's program then has 3 slices of the
    pose to transpose, not 12 (its compile time fell by a third)."""
    y = jnp.sum(T[..., :3, :3] * (x - T[..., :3, 3])[..., :, None], axis=-2)
    return _xyz(y)


def _box_outside_sq(y, h):
    """Squared distance from a box-frame point to the box (0 inside)."""
    out = [jnp.maximum(jnp.abs(y[i]) - h[i], 0.0) for i in range(3)]
    return _dot(out, out)


def _box_depth_lines(y, h):
    """``max_i |y_i| - h_i``: minus the distance to the nearest face for a point inside."""
    return _max([jnp.abs(y[i]) - h[i] for i in range(3)])


def box_signed_distance(x: Array, T_world_box: Array, half_extents: Array) -> Array:
    """Signed distance (m) from world point ``x`` ``(3,)`` to the box ``(T_world_box,
    half_extents)``: outside, the Euclidean distance to the box; inside, minus the distance to
    the nearest face. Continuous and convex in ``x``; 0 on the surface.

    The gradient in ``T_world_box`` is that of the formula ``R^T (x - t)`` in the matrix's
    entries (project it onto SE(3)'s tangent space for a pose derivative).
    """
    x, T, h = _floats(x, T_world_box, half_extents)
    y, hh = _to_box(x, T), _xyz(h)
    return safe_sqrt(_box_outside_sq(y, hh)) + jnp.minimum(_box_depth_lines(y, hh), 0.0)


# The six faces (axis i, sign s): the signed plane distance of a box-frame point y is s y_i - h_i.
_FACES = [(i, s) for i in range(3) for s in (1.0, -1.0)]

# The candidate searches below are select chains over Python lists of candidates, each an
# array of the inputs' shape: elementwise loops that vectorize. (A last axis of candidates
# with ``argmin`` and a gather was a reduction running the candidates as scalar code, ~5x
# slower: ``jaxvis._xla`` rule 10.)


def _depth_at(y0, d, h, t):
    return _max([jnp.abs(y0[k] + d[k] * t) - h[k] for k in range(3)])


def _depth_t(y0, d, h, eps, floor):
    """Where ``t -> max_i |y_i(t)| - h_i`` is least on ``[0, 1]`` (box frame).

    Each ``f_i = |y_i(t)| - h_i`` is a V: a rising arm ``s_i y_i - h_i`` and a falling one
    ``-s_i y_i - h_i`` (``s_i`` the sign of ``d_i``, + for 0), meeting at ``y_i = 0``. Their
    maximum is convex and piecewise linear, so it is least at 0, at 1, or where its slope turns
    from falling to rising: a V's vertex, or where one V's rising arm crosses another's falling
    arm (with a flat V, where its own line meets one that falls to it): 11 candidates, searched
    on stop-gradient values. Returns the winner's ``t`` with its gradient: a crossing's
    ``num / den`` (which moves with the inputs), or the end 0 or 1."""
    ny0, nd, nh = _nograd(y0), _nograd(d), _nograd(h)
    zero = 0.0 * ny0[0]
    best, t_best = _depth_at(ny0, nd, nh, zero), zero
    val = _depth_at(ny0, nd, nh, zero + 1.0)
    take = val < best
    best, t_best = jnp.where(take, val, best), jnp.where(take, 1.0, t_best)
    num_w, den_w, crossing = 0.0 * y0[0], 1.0 + 0.0 * d[0], jnp.zeros(jnp.shape(zero), bool)
    size = jnp.abs(nd[0]) + jnp.abs(nd[1]) + jnp.abs(nd[2])
    thresh = jnp.maximum(eps * size, floor)
    sgn = [jnp.where(nd[k] >= 0, 1.0, -1.0) for k in range(3)]
    cands = [(-y0[i], d[i]) for i in range(3)]  # the vertex of V i: y_i = 0
    for i in range(3):  # V i's rising arm meets V j's falling arm
        for j in range(3):
            if i != j:
                cands.append((h[i] - h[j] - sgn[i] * y0[i] - sgn[j] * y0[j], sgn[i] * d[i] + sgn[j] * d[j]))
    for num, den in cands:
        n, e = jax.lax.stop_gradient(num), jax.lax.stop_gradient(den)
        # Arms of (nearly) equal slope have no crossing worth keeping: where it would be the
        # least, the function is flat to within eps |d| there and a neighbouring candidate has it.
        ok = jnp.abs(e) > thresh
        # Only crossings within [0, 1] count; the others become t = 0, which t = 0 wins ties with.
        within = ok & (n * e >= 0.0) & (jnp.abs(n) <= jnp.abs(e))
        t = jnp.where(within, n, 0.0) / jnp.where(ok, e, 1.0)
        val = _depth_at(ny0, nd, nh, t)
        take = val < best
        best, t_best = jnp.where(take, val, best), jnp.where(take, t, t_best)
        num_w, den_w = jnp.where(take, num, num_w), jnp.where(take, den, den_w)
        crossing = jnp.where(take, within, crossing)
    # A winning crossing has |den| > floor: its quotient's derivative is finite.
    return jnp.where(crossing, num_w / jnp.where(crossing, den_w, 1.0), t_best)


def _outside_t(y0, d, h, eps):
    """Where the squared distance ``g(t)`` of ``y0 + t d`` to the box is least on ``[0, 1]`` (box
    frame, no gradient). ``g = sum_i max(|y_i(t)| - h_i, 0)^2`` is convex, and a quadratic between
    the breakpoints (the ends and the six kinks where a coordinate crosses a face plane). So the
    least point lies between the two breakpoints next to the best one, on one of the two
    quadratics there: ``g`` at the 8 breakpoints, then at the clamped stationary point of each
    neighbouring piece (its sign pattern read at the piece's midpoint), and the least taken. No
    derivative's sign is tested (one of those, at a kink, flipped by rounding in float32).
    """
    size = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    tiny = eps**2 * size
    zero = 0.0 * y0[0]
    cands = [zero, zero + 1.0]
    for i, s in _FACES:
        ok = d[i] * d[i] > tiny
        cands.append(jnp.clip(jnp.where(ok, s * h[i] - y0[i], 0.0) / jnp.where(ok, d[i], 1.0), 0.0, 1.0))

    def g(t):
        return _box_outside_sq(_along(y0, d, t), h)

    best_t, best = cands[0], g(cands[0])
    for t in cands[1:]:
        val = g(t)
        take = val < best
        best_t, best = jnp.where(take, t, best_t), jnp.where(take, val, best)
    nxt = _min([jnp.where(t > best_t, t, 1.0) for t in cands[2:]] + [zero + 1.0])
    prv = _max([jnp.where(t < best_t, t, 0.0) for t in cands[2:]] + [zero])
    out_t, out = best_t, best
    for lo, hi in ((best_t, nxt), (prv, best_t)):
        y = _along(y0, d, 0.5 * (lo + hi))
        active = [jnp.abs(y[k]) > h[k] for k in range(3)]
        side = [jnp.where(y[k] > 0, h[k], -h[k]) for k in range(3)]
        num = -_sum([jnp.where(active[k], d[k] * (y0[k] - side[k]), 0.0) for k in range(3)])
        den = _sum([jnp.where(active[k], d[k] * d[k], 0.0) for k in range(3)])
        ok = den > tiny
        t = jnp.clip(jnp.where(ok, num, lo * den) / jnp.where(ok, den, 1.0), lo, hi)
        t = jnp.where(ok, t, lo)
        val = g(t)
        take = val < out
        out_t, out = jnp.where(take, t, out_t), jnp.where(take, val, out)
    return out_t


def _along(y0, d, t):
    """The box-frame point ``y0 + t d`` (triples)."""
    return tuple(y0[k] + d[k] * t for k in range(3))


def segment_box_margin(p0: Array, p1: Array, T_world_box: Array, half_extents: Array) -> Array:
    """Signed margin (m) between segment ``[p0, p1]`` and the oriented box ``(T_world_box,
    half_extents)``: ``min over t in [0, 1] of box_signed_distance(p0 + t (p1 - p0))``.

    So: where the segment misses the box, their Euclidean distance; where it passes through,
    minus the penetration depth, the largest over the segment's points of the distance from the
    point to the box's surface. Continuous across 0, convex in the segment's points, and more
    negative the deeper the segment goes. ``p0 == p1`` gives ``box_signed_distance(p0)``.

    Exact, not iterated (both minima over ``t`` are found among finitely many candidates, see
    ``_depth_t`` and ``_outside_t``): against a dense-sampling reference refined to ~1e-15 m,
    within 4e-15 m over 2048 random cases at unit scale in float64 (the tests check 1e-13 m), and
    float32 within 3e-7 m of float64 (``tests/scene/test_geometry.py``).
    The gradient is exact away from kinks: the outside distance's by the envelope theorem (its
    ``t`` held fixed), the depth's through the crossing's ``t``, which moves with the inputs.
    Gradient in ``T_world_box`` as for ``box_signed_distance``.
    """
    p0, p1, T, h = _floats(p0, p1, T_world_box, half_extents)
    return _segment_box_local(_to_box(p0, T), _to_box(p1, T), _xyz(h), p0.dtype)


def _segment_box_local(y0, y1, hh, dtype):
    """``segment_box_margin`` of the segment ``y0 -> y1`` given in the box's frame (triples of
    any broadcasting shape) against the box of half-extents ``hh``."""
    eps, floor = _limits(dtype)
    d = _sub(y1, y0)
    n0, nd, nh = _nograd(y0), _nograd(d), _nograd(hh)

    # Inside: the depth at its least point, whose t (a crossing) moves with the inputs: at a
    # crossing the least point is a kink in t, where holding t fixed would give a wrong gradient.
    t_in = _depth_t(y0, d, hh, eps, floor)
    y = _along(y0, d, t_in)
    depth = _max([jnp.abs(y[k]) - hh[k] for k in range(3)])

    # Outside: the Euclidean distance at its least point, held fixed in the derivative.
    y = _along(y0, d, _outside_t(n0, nd, nh, eps))
    # depth < 0 exactly where the segment enters the box's interior; elsewhere the least signed
    # distance is the Euclidean one (both are 0 where the segment touches the surface).
    return jnp.where(depth < 0.0, depth, safe_sqrt(_box_outside_sq(y, hh)))


def capsule_box_margin(a0: Array, a1: Array, ra, T_world_box: Array, half_extents: Array) -> Array:
    """``segment_box_margin(a0, a1, T_world_box, half_extents) - ra`` (m): the clearance between
    the capsule ``([a0, a1], ra)`` and the box; negative where they overlap."""
    a0, a1, ra, T, h = _floats(a0, a1, ra, T_world_box, half_extents)
    return segment_box_margin(a0, a1, T, h) - ra


def box_box_margin(T_world_a: Array, half_a: Array, T_world_b: Array, half_b: Array) -> Array:
    """Signed margin (m) between the oriented boxes ``(T_world_a, half_a)`` and ``(T_world_b,
    half_b)``: their Euclidean distance where apart, minus the penetration depth (the shortest
    translation that separates them) where they overlap. Exact both ways (``box_box_margin3``).
    Gradient in the poses as for ``box_signed_distance``."""
    Ta, ha, Tb, hb = _floats(T_world_a, half_a, T_world_b, half_b)

    def rt(T):
        return tuple(T[..., i, j] for i in range(3) for j in range(3)), tuple(T[..., i, 3] for i in range(3))

    Ra, ta = rt(Ta)
    Rb, tb = rt(Tb)
    return box_box_margin3(Ra, ta, _xyz(ha), Rb, tb, _xyz(hb))


# --------------------------------------------------------------------------- triples of arrays
# The batched entry points (``scene.margins``' kernels): every point an ``(x, y, z)`` triple of
# arrays that broadcast together, so that one call measures every pair of, say, N sight lines
# (shape ``(N, 1)``) and K links (shape ``(K,)``) as ``(N, K)`` elementwise loops: no stack of
# points, no inner ``vmap`` (``jaxvis._xla`` rule 1; with both, the workcell's margins ran ~10x
# slower).


def _dtype3(*triples):
    return jnp.result_type(*(c for u in triples for c in u), 0.0)


def segment_distance3(p0, p1, q0, q1) -> Array:
    """``segment_segment_distance`` on triples (section notes)."""
    return safe_sqrt(_segment_segment_sq(p0, p1, q0, q1, _dtype3(p0, q0)))


def point_segment_distance3(p, a, b) -> Array:
    """``point_segment_distance`` on triples (section notes)."""
    return safe_sqrt(_point_segment_sq(p, a, b, _dtype3(p, a)))


def box_frame3(x, R, t):
    """World point ``x`` (a triple) in a box's frame: ``R^T (x - t)``, with ``R`` the box's
    rotation as 9 entries row by row and ``t`` its centre (a triple)."""
    w = _sub(x, t)
    return tuple(R[j] * w[0] + R[3 + j] * w[1] + R[6 + j] * w[2] for j in range(3))


def box_signed_distance3(x, R, t, h) -> Array:
    """``box_signed_distance`` on triples: the point ``x``, the box as in ``segment_box_margin3``."""
    y = box_frame3(x, R, t)
    return safe_sqrt(_box_outside_sq(y, h)) + jnp.minimum(_box_depth_lines(y, h), 0.0)


def segment_box_margin3(p0, p1, R, t, h) -> Array:
    """``segment_box_margin`` on triples: the box as ``box_frame3``'s ``R``, ``t`` and its
    half-extents ``h`` (a triple)."""
    return _segment_box_local(box_frame3(p0, R, t), box_frame3(p1, R, t), h, _dtype3(p0, t, h))


def dot3(u, v) -> Array:
    """``u . v`` of two triples."""
    return _dot(u, v)


def _edge_table():
    start = [[0.0] * 12 for _ in range(3)]
    run = [[0.0] * 12 for _ in range(3)]
    k = 0
    for i in range(3):
        for sj in (1.0, -1.0):
            for sk in (1.0, -1.0):
                start[i][k], start[(i + 1) % 3][k], start[(i + 2) % 3][k] = -1.0, sj, sk
                run[i][k] = 2.0
                k += 1
    return tuple(map(tuple, start)), tuple(map(tuple, run))


#: A box's 12 edges as coefficients of its half-axes: edge k starts at ``sum_l start[l][k] e_l``
#: and runs ``sum_l run[l][k] e_l``; and its 8 corners, ``sum_l corner[l][k] e_l``.
_EDGE_START, _EDGE_RUN = _edge_table()
_CORNER = tuple(tuple(1.0 if (k >> (2 - j)) & 1 else -1.0 for k in range(8)) for j in range(3))


def _box_sat(c, tA, ha, hb, dtype):
    """The separating-axis value of two boxes: the largest, over the 15 candidate axes (the 3 + 3
    face normals and the 9 edge cross products), of the gap between their projections (m).
    ``c[i][j] = A_i . B_j`` (the axes' cosines), ``tA`` the centre offset ``b - a`` in ``a``'s
    frame. Positive exactly where the boxes are apart (then a lower bound on their distance); where
    they overlap, minus the penetration depth, which for two boxes lies along one of these axes."""
    eps, _ = _limits(dtype)
    ac = [[jnp.abs(c[i][j]) for j in range(3)] for i in range(3)]
    tB = [_sum([c[i][j] * tA[i] for i in range(3)]) for j in range(3)]
    gaps = [jnp.abs(tA[i]) - ha[i] - _sum([hb[j] * ac[i][j] for j in range(3)]) for i in range(3)]
    gaps += [jnp.abs(tB[j]) - hb[j] - _sum([ha[i] * ac[i][j] for i in range(3)]) for j in range(3)]
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            # |A_i x B_j|^2 = 1 - c_ij^2, read as the sum of B_j's other two components in a's
            # frame (no cancellation). The cosines carry an error ~eps, which the normalization
            # divides by |A_i x B_j|; edges within sqrt(eps) rad of parallel get no axis of their
            # own, which costs at most ~sqrt(eps) times the boxes' size, as the error would.
            nn = c[i1][j] * c[i1][j] + c[i2][j] * c[i2][j]
            ok = nn > eps
            inv = jax.lax.rsqrt(jnp.where(ok, nn, 1.0))
            gap = (jnp.abs(tA[i2] * c[i1][j] - tA[i1] * c[i2][j])
                   - ha[i1] * ac[i2][j] - ha[i2] * ac[i1][j] - hb[j1] * ac[i][j2] - hb[j2] * ac[i][j1])
            gaps.append(jnp.where(ok, gap * inv, -jnp.inf))
    return _max(gaps)


def box_box_margin3(Ra, ta, ha, Rb, tb, hb) -> Array:
    """``box_box_margin`` on triples: each box as ``box_frame3``'s rotation ``R`` (9 entries row
    by row), centre ``t`` and half-extents ``h`` (triples; any broadcasting shapes).

    Apart, the closest pair of points can be taken on an edge of ``a`` or at a vertex of ``b``
    (two faces' interiors are closest only when parallel, and then an edge or a vertex is as
    close), so the distance is the least of ``a``'s 12 edges' distances to ``b`` (the outside
    search of ``segment_box_margin``) and ``b``'s 8 vertices' to ``a``: exact, at 6.5k flops a
    pair (XLA's count) against 23k for the 24 edge-box margins. Whether they are apart, and the penetration depth where
    not, come from the separating-axis test, which is exact for both (``_box_sat``).
    """
    dtype = _dtype3(Ra, ta, ha, Rb, tb, hb)
    eps, _ = _limits(dtype)
    A = [(Ra[i], Ra[3 + i], Ra[6 + i]) for i in range(3)]  # a's axes (the columns of Ra)
    B = [(Rb[j], Rb[3 + j], Rb[6 + j]) for j in range(3)]
    c = [[_dot(A[i], B[j]) for j in range(3)] for i in range(3)]
    T = _sub(tb, ta)
    tA = tuple(_dot(A[i], T) for i in range(3))  # b's centre in a's frame
    sat = _box_sat(c, tA, ha, hb, dtype)

    # a's 12 edges in b's frame, on a trailing axis (one copy of the outside search in the
    # program, not 12: the gradient's program compiled in minutes): an edge along a's axis i
    # starts at the corner y0 - e_i + s_j e_j + s_k e_k and runs 2 e_i, with e_l = ha_l A_l
    # seen from b.
    y0 = tuple(-_sum([c[i][j] * tA[i] for i in range(3)]) for j in range(3))
    e = [tuple(ha[i] * c[i][j] for j in range(3)) for i in range(3)]
    start, run, corner = ([jnp.asarray(x, dtype) for x in table] for table in (_EDGE_START, _EDGE_RUN, _CORNER))
    p = tuple(y0[m][..., None] + _sum([start[i] * e[i][m][..., None] for i in range(3)]) for m in range(3))
    d = tuple(_sum([run[i] * e[i][m][..., None] for i in range(3)]) for m in range(3))
    hb_ = tuple(jnp.asarray(x)[..., None] for x in hb)
    t = _outside_t(_nograd(p), _nograd(d), _nograd(hb_), eps)
    # Each search materialized before its min: with the min fused into it, XLA copied the edge
    # search once per obstacle past four boxes (23k flops a pair instead of 6.4k; rule 3).
    edges = jnp.min(materialize(_box_outside_sq(_along(p, d, t), hb_)), axis=-1)
    # b's 8 vertices in a's frame: tA + sum_j +-hb_j B_j seen from a.
    f = [tuple(hb[j] * c[i][j] for i in range(3)) for j in range(3)]
    z = tuple(tA[m][..., None] + _sum([corner[j] * f[j][m][..., None] for j in range(3)]) for m in range(3))
    verts = jnp.min(materialize(_box_outside_sq(z, tuple(jnp.asarray(x)[..., None] for x in ha))), axis=-1)
    sq = [edges, verts]
    return jnp.where(sat > 0.0, safe_sqrt(_min(sq)), sat)
