"""The numeric IK's start table: for any pose, starts near each of its branches, looked up.

Turning joint 1 by ``phi`` turns the whole arm, flange included, about joint 1's axis line;
turning the last joint by ``psi`` turns the flange about the last axis. So the solutions of a
pose, less joint 1's share and the last joint's, depend on four numbers (``canonical``):

* ``rho``, ``h`` (m): the distance of the wrist point (the last axis's point nearest the
  flange origin, fixed in the flange frame) from joint 1's axis, and its height along it;
* ``cos_u``, ``alpha_u``: the direction of the last axis, as its cosine with joint 1's axis and
  its azimuth about that axis measured from the wrist point's radial direction;

and the other two, the wrist point's azimuth ``phi`` about joint 1's axis and the flange's roll
``psi`` about the last axis (from a reference direction built from the radial direction and the
last axis, so the turn of joint 1 leaves it alone), add to q1 and q_n exactly. Every
configuration solves its own pose, so sampling configurations (FK only, no IK) and binning them
by those four coordinates collects, cell by cell, the branches seen there; ``SeedTable`` keeps
up to ``slots`` distinct ones a cell (``build_seed_table``). A pose looks up its cell and starts
the Levenberg-Marquardt chain from each entry, turned by its own ``phi`` and ``psi``: near one
branch each, so most settle in a few steps (``NumericIK.for_robot``).

It holds for any serial revolute arm; what differs between arms is only how many entries a cell
needs (a UR5e shows up to 8 branches a pose, spread over a cell's width).
"""

from __future__ import annotations

import dataclasses
import hashlib

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis._xla import atan2, safe_sqrt, wrap_angle
from jaxvis.kinematics import se3
from jaxvis.kinematics.robot import Robot, fk_rt, joint_axes
from jaxvis.kinematics.se3 import Rt

#: Rows of ``SeedTable.frame``: joint 1's axis (a point, the unit direction) and two unit
#: directions across it, in the base frame; the last axis (direction, a point) and a unit
#: direction across it, in the flange frame.
FRAME_ROWS = ("o1", "z1", "x1", "y1", "u_flange", "w_flange", "f_flange")


@dataclasses.dataclass(frozen=True, eq=False)
class SeedTable:
    """Starts for the numeric IK by cell of the four canonical coordinates (``canonical``).

    ``q`` ``(cells, slots, n)`` rad: joint values less the cell pose's ``phi`` (q1) and ``psi``
    (q_n); a slot no sample filled holds a quasi-random start in the limits (``filled``
    False). ``bins``: cells along ``(rho, h, cos_u, alpha_u)``, within ``lo``..``hi``.
    ``frame`` ``(7, 3)``: the axes the coordinates are measured from (``FRAME_ROWS``).
    A host value, compared and hashed by its numbers' digest (it is a static setting of
    ``NumericIK``: its arrays enter the jitted solve as constants).
    """

    q: np.ndarray
    filled: np.ndarray
    frame: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    bins: tuple
    digest: str = ""

    def __post_init__(self):
        h = hashlib.sha1()
        for a in (self.q, self.filled, self.frame, self.lo, self.hi, np.asarray(self.bins)):
            h.update(np.ascontiguousarray(a).tobytes())
        object.__setattr__(self, "digest", h.hexdigest())

    def __hash__(self):
        return hash(self.digest)

    def __eq__(self, other):
        return isinstance(other, SeedTable) and other.digest == self.digest

    @property
    def slots(self) -> int:
        return self.q.shape[1]

    @property
    def n(self) -> int:
        return self.q.shape[2]


def axis_frame(robot: Robot) -> np.ndarray:
    """``SeedTable.frame`` of ``robot`` (host, float64): read at q = 0, the same at every q."""
    axes, origins, _ = joint_axes(robot, jnp.zeros(robot.n, robot.qlim.dtype))
    axes, origins = np.asarray(axes, np.float64), np.asarray(origins, np.float64)
    T0 = np.asarray(se3.rt_to_matrix(fk_rt(robot, jnp.zeros(robot.n, robot.qlim.dtype))), np.float64)
    z1, o1 = axes[0], origins[0]
    R0, p0 = T0[:3, :3], T0[:3, 3]
    un, on = axes[-1], origins[-1]
    # The last axis's point nearest the flange origin: the wrist point, fixed in the flange.
    w = on + un * np.dot(p0 - on, un)
    u_f, w_f = R0.T @ un, R0.T @ (w - p0)
    x1 = _across(z1)
    f_f = _across(u_f)
    return np.stack([o1, z1, x1, np.cross(z1, x1), u_f, w_f, f_f])


def _across(z: np.ndarray) -> np.ndarray:
    """A unit vector across unit ``z``: the base axis most across it, less its share along ``z``."""
    e = np.eye(3)[np.argmin(np.abs(z))]
    x = e - z * np.dot(e, z)
    return x / np.linalg.norm(x)


def canonical(frame, T: Rt) -> tuple:
    """``((rho, h, cos_u, alpha_u), phi, psi)`` of flange pose ``T`` (scalars; see the module).

    Elementwise (``jaxvis._xla`` rule 1): the 3-vectors as scalar triples. ``phi`` is 0 where
    the wrist point is on joint 1's axis and ``psi`` 0 where the last axis is radial (the
    reference direction vanishes): any value is exact there, only the table's cell is coarser.
    """
    f = [tuple(frame[i, k] for k in range(3)) for i in range(7)]
    o1, z1, x1, y1, u_f, w_f, f_f = f
    R, p = T.R, T.p
    w = tuple(p[i] + R[3 * i] * w_f[0] + R[3 * i + 1] * w_f[1] + R[3 * i + 2] * w_f[2] for i in range(3))
    u = se3.rot_apply(R, *u_f)
    fl = se3.rot_apply(R, *f_f)
    d = (w[0] - o1[0], w[1] - o1[1], w[2] - o1[2])
    h = _dot(d, z1)
    dx, dy = _dot(d, x1), _dot(d, y1)
    rho = safe_sqrt(dx * dx + dy * dy)
    phi = atan2(dy, dx)
    inv = 1.0 / jnp.where(rho > 0, rho, 1.0)
    c, s = jnp.where(rho > 0, dx * inv, 1.0), dy * inv
    radial = tuple(c * x1[i] + s * y1[i] for i in range(3))
    tangential = tuple(c * y1[i] - s * x1[i] for i in range(3))
    cos_u = _dot(u, z1)
    alpha_u = atan2(_dot(u, tangential), _dot(u, radial))
    # psi from e1 = radial x u and e2 = u x e1 (both scaled alike by |radial x u|: atan2 reads
    # the ratio, so neither is normalized).
    e1 = _cross(radial, u)
    e2 = _cross(u, e1)
    psi = atan2(_dot(fl, e2), _dot(fl, e1))
    return (rho, h, cos_u, alpha_u), phi, psi


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def cell_index(table: SeedTable, coords: tuple, dtype):
    """The flat cell of canonical ``coords`` (clipped into the table's box)."""
    flat = jnp.zeros(jnp.shape(coords[0]), jnp.int32)
    for k, b in enumerate(table.bins):
        scale = b / (table.hi[k] - table.lo[k])
        i = jnp.floor((coords[k] - jnp.asarray(table.lo[k], dtype)) * jnp.asarray(scale, dtype))
        flat = flat * b + jnp.clip(i, 0, b - 1).astype(jnp.int32)
    return flat


def table_starts(table: SeedTable, T: Rt) -> jax.Array:
    """``(slots, n)`` starts for flange pose ``T``: its cell's entries turned by its ``phi``
    (q1) and ``psi`` (q_n), wrapped to ``(-pi, pi]`` (the caller moves them into the limits)."""
    dtype = T.p[0].dtype
    coords, phi, psi = canonical(jnp.asarray(table.frame, dtype), T)
    q = jnp.asarray(table.q, dtype)[cell_index(table, coords, dtype)]  # (slots, n)
    n = table.n
    shift = jnp.zeros((n,), dtype).at[0].set(phi).at[n - 1].add(psi)
    return wrap_angle(q + shift)


def _primes(k: int) -> list[int]:
    out, c = [], 2
    while len(out) < k:
        if all(c % p for p in out):
            out.append(c)
        c += 1
    return out


def halton(n_points: int, dim: int) -> np.ndarray:
    """The first ``n_points`` of the Halton sequence in ``[0, 1)^dim`` (index 1 onwards, so no
    point sits on a corner): well spread starts, the same on every call."""
    out = np.empty((n_points, dim))
    for j, base in enumerate(_primes(dim)):
        for i in range(n_points):
            f, r, k = 1.0, 0.0, i + 1
            while k:
                f /= base
                r += f * (k % base)
                k //= base
            out[i, j] = r
    return out


def halton_starts(qlim, count: int, dtype) -> jax.Array:
    """``(count, n)`` quasi-random starts spread over the limits ``qlim`` ``(n, 2)`` (one turn at
    most a joint, centred): the untabled solver's starts, the same for every pose."""
    lo, hi = qlim[:, 0], qlim[:, 1]
    width = jnp.minimum(hi - lo, 2 * np.pi)
    return 0.5 * (lo + hi) + jnp.asarray(halton(count, qlim.shape[0]) - 0.5, dtype) * width


def build_seed_table(robot: Robot, bins=(8, 8, 8, 8), slots: int = 24, samples: int = 1_000_000,
                     spread_rad=(1.0, 0.5), members: int = 1024, seed: int = 0) -> SeedTable:
    """``SeedTable`` of ``robot`` from ``samples`` configurations drawn uniformly in the limits
    (one turn at most a joint; numpy ``default_rng(seed)``: the same table on every call).

    Each cell keeps up to ``slots`` entries: a first pass over its samples (at most
    ``members``, in draw order) opens an entry for each that is farther than
    ``spread_rad[0]`` from every entry in some joint (mod 2 pi), then a second pass at
    ``spread_rad[1]`` fills what room is left, so distinct branches come first and the widest
    branches get a second start. Host call (a few seconds at the defaults); ``ValueError``
    naming the argument on bad input.
    """
    bins = tuple(bins)
    if len(bins) != 4 or not all(isinstance(b, (int, np.integer)) and b >= 1 for b in bins):
        raise ValueError(f"build_seed_table: bins must be 4 positive integers (rho, h, cos_u, alpha_u), got {bins!r}")
    for name, v in (("slots", slots), ("samples", samples), ("members", members)):
        if not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"build_seed_table: {name} must be a positive integer, got {v!r}")
    spread_rad = tuple(float(x) for x in spread_rad)
    if not spread_rad or not all(np.isfinite(x) and x > 0 for x in spread_rad):
        raise ValueError(f"build_seed_table: spread_rad must be positive numbers, got {spread_rad!r}")
    n = robot.n
    dtype = robot.qlim.dtype
    frame = axis_frame(robot)
    lo_q, hi_q = np.asarray(robot.qlim, np.float64).T
    width = np.minimum(hi_q - lo_q, 2 * np.pi)
    rng = np.random.default_rng(seed)
    q = 0.5 * (lo_q + hi_q) + (rng.random((samples, n)) - 0.5) * width

    def one(qs):
        coords, phi, psi = canonical(jnp.asarray(frame, dtype), fk_rt(robot, qs))
        return jnp.stack(coords), phi, psi

    C, phi, psi = (np.asarray(x, np.float64) for x in jax.vmap(one)(jnp.asarray(q, dtype)))
    qc = q.copy()
    qc[:, 0] = _wrap(q[:, 0] - phi)
    qc[:, -1] = _wrap(q[:, -1] - psi)
    margin = 1e-6 + 1e-3 * (C[:, :2].max(0) - C[:, :2].min(0))
    lo = np.array([0.0, C[:, 1].min() - margin[1], -1.0, -np.pi])
    hi = np.array([C[:, 0].max() + margin[0], C[:, 1].max() + margin[1], 1.0, np.pi])
    b = np.asarray(bins)
    idx = np.clip(np.floor((C - lo) * (b / (hi - lo))).astype(np.int64), 0, b - 1)
    cell = np.ravel_multi_index(idx.T, b)
    cells = int(np.prod(b))
    order = np.argsort(cell, kind="stable")
    start = np.searchsorted(cell[order], np.arange(cells))
    count = np.minimum(np.bincount(cell, minlength=cells), members)
    # Fallback starts for the slots no sample fills: the Halton points the untabled solver uses.
    fallback = 0.5 * (lo_q + hi_q) + (halton(slots, n) - 0.5) * width
    table = np.broadcast_to(fallback, (cells, slots, n)).copy()
    filled = np.zeros((cells, slots), bool)
    used = np.zeros(cells, np.int64)
    # Cells by member count, most first: pass r only visits the cells with over r members.
    by_count = np.argsort(-count, kind="stable")
    live_count = np.searchsorted(-count[by_count], -np.arange(int(count.max(initial=0))), side="left")
    for spread in spread_rad:
        for r, m in enumerate(live_count):
            c = by_count[:m]
            c = c[used[c] < slots]
            x = qc[order[start[c] + r]]  # (cells, n)
            d = np.abs(table[c] - x[:, None, :])  # under 2 pi (each joint spans a turn at most)
            d = np.minimum(d, 2 * np.pi - d).max(-1)
            add = np.where(filled[c], d, np.inf).min(-1) >= spread
            c, x = c[add], x[add]
            table[c, used[c]] = x
            filled[c, used[c]] = True
            used[c] += 1
    return SeedTable(q=table, filled=filled, frame=frame, lo=lo, hi=hi, bins=bins)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi
