"""Serial revolute arms: the ``Robot`` pytree (standard DH, modified DH, general chains), FK and Jacobian.

Three conventions, one per joint transform ``A_i(theta_i)`` with ``theta_i = q_i + offset_i``:

* ``"standard"`` DH: ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` (joint i turns about
  z of frame i-1).
* ``"modified"`` DH (Craig): ``A_i = Rx(alpha_i) Tx(a_i) Rz(theta_i) Tz(d_i)``, where row i holds
  Craig's ``alpha_{i-1}, a_{i-1}, d_i, theta_i`` (the layout of published modified tables, e.g.
  the Panda's, and of the Robotics Toolbox's ``RevoluteMDH``).
* ``"chain"``: ``A_i = [R_joint_i | p_joint_i] Rot(axis_i, theta_i)``, a URDF joint: a fixed
  origin (rotation, translation) in the previous joint's frame, then a turn about a unit axis.

Structure is static: ``alpha``, a chain's fixed rotations ``R_joint`` and its axes, so their
cosines, sines and entries fold to 0/+-1 at trace time (``jaxvis._xla`` rule 7). Every other
number (``d``, ``a``, ``offset``, ``p_joint``, limits, the base and tool transforms) is a traced
leaf, so sweeps over link lengths, offsets, limits or the base/tool transforms reuse one
executable. The standard-DH kernels are the hot path of the paper's arms; the other two share
one generic kernel (``joint_step``) over entries that may be static.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis._types import Array
from jaxvis._xla import fold_add, fold_mul, sincos
from jaxvis.kinematics import se3, urdf
from jaxvis.kinematics.se3 import Rt

if TYPE_CHECKING:
    from jaxvis.kinematics.ik import NumericIK

CONVENTIONS = ("standard", "modified", "chain")
#: Capsule radius (m) of every link of an arm that carries none (``Robot.link_radius_m`` is
#: ``None``: a user's DH table, a URDF without collision shapes), and of a URDF body whose
#: collision shapes are meshes: the catalogue's smallest arm's; set it per link on the robot or
#: in ``Scene.create``.
LINK_RADIUS_M = 0.045


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["d", "a", "offset", "qlim", "qd_max", "qdd_max", "T_base", "T_tool", "p_joint", "link_radius_m"],
    meta_fields=["alpha", "name", "convention", "R_joint", "axis", "numeric_ik"],
)
@dataclasses.dataclass(frozen=True)
class Robot:
    """A serial revolute arm. Lengths in m, angles in rad, speeds in rad/s, accelerations in rad/s^2.

    Fields: ``offset`` ``(n,)``; ``qlim`` ``(n, 2)`` as ``[lower, upper]``; ``qd_max, qdd_max``
    ``(n,)``; ``T_base`` (world <- link-0 frame) and ``T_tool`` (flange <- tool frame),
    ``(4, 4)``; ``name``; ``convention`` (module notes). DH arms: ``d, a`` ``(n,)`` and ``alpha``
    (static tuple of n floats, rad). Chains: ``p_joint`` ``(n, 3)`` m, ``R_joint`` (static: n
    row-major 9-tuples) and ``axis`` (static: n unit 3-tuples); their ``d``, ``a`` are ``None``.
    Build with ``from_dh``, ``from_urdf``, ``from_chain`` or ``from_toolbox``.

    ``link_radius_m`` ``(n,)`` m or ``None``: the radius of the capsules that stand for each
    link's body (body ``k`` is the link joint ``k`` moves; ``jaxvis.scene.body``), from the
    catalogue, a URDF's collision shapes or the user; ``None``: ``LINK_RADIUS_M`` on every link. A
    ``Scene`` may override it.

    ``numeric_ik`` (static): ``None`` solves IK in closed form where the static structure has
    one and with the default ``jaxvis.kinematics.ik.NumericIK`` otherwise; a ``NumericIK``
    forces the numeric solver with those settings everywhere the arm's IK is solved
    (``dataclasses.replace(robot, numeric_ik=jv.NumericIK(branches=16))``).
    """

    d: Array | None
    a: Array | None
    offset: Array
    qlim: Array
    qd_max: Array
    qdd_max: Array
    T_base: Array
    T_tool: Array
    alpha: tuple = ()
    name: str = "robot"
    convention: str = "standard"
    p_joint: Array | None = None
    R_joint: tuple = ()
    axis: tuple = ()
    numeric_ik: NumericIK | None = None
    link_radius_m: Array | None = None

    @property
    def n(self) -> int:
        """Number of joints (static)."""
        return len(self.axis) if self.convention == "chain" else len(self.alpha)

    @property
    def dtype(self):
        """The dtype of the traced leaves (every one shares it)."""
        return jnp.asarray(self.qlim).dtype

    @staticmethod
    def from_dh(
        d,
        a,
        alpha,
        offset=None,
        qlim=None,
        qd_max=None,
        qdd_max=None,
        T_base=None,
        T_tool=None,
        name: str = "robot",
        dtype=None,
        convention: str = "standard",
        link_radius_m=None,
    ) -> Robot:
        """Build a robot from a DH table, validating it at the host edge.

        ``convention``: ``"standard"`` or ``"modified"`` (Craig's; row i holds ``alpha_{i-1},
        a_{i-1}, d_i`` and the offset of ``theta_i``, see the module notes). ``qlim`` defaults to
        ``[-pi, pi]`` per joint; ``qd_max``/``qdd_max`` to ``inf`` (no timing limit);
        ``link_radius_m`` (one radius or one per joint, m) to ``None`` (class notes). Raises
        ``ValueError`` naming the field on bad input.
        """
        if convention not in ("standard", "modified"):
            raise ValueError(f"convention: must be 'standard' or 'modified' for a DH table, got {convention!r}")
        alpha_np = se3.check_finite("alpha", alpha).reshape(-1)
        n = alpha_np.shape[0]
        d = _vec("d", d, n)
        a = _vec("a", a, n)
        offset = np.zeros(n) if offset is None else _vec("offset", offset, n)
        arr = _caster(dtype)
        return Robot(
            d=arr(d),
            a=arr(a),
            alpha=tuple(float(x) for x in alpha_np),
            name=name,
            convention=convention,
            **_common(n, offset, qlim, qd_max, qdd_max, T_base, T_tool, arr, link_radius_m),
        )

    @staticmethod
    def from_chain(
        T_joint,
        axis,
        offset=None,
        qlim=None,
        qd_max=None,
        qdd_max=None,
        T_base=None,
        T_tool=None,
        name: str = "robot",
        dtype=None,
        link_radius_m=None,
    ) -> Robot:
        """A general chain: ``T_joint`` ``(n, 4, 4)``, joint i's fixed origin in joint i-1's frame
        (the base frame for i = 0), and ``axis`` ``(n, 3)``, the unit axis it turns about, in its
        own frame. Defaults as ``from_dh``. The origins' rotations become static structure (entries
        within 1e-12 of 0 or +-1 snapped, so they fold); their translations are traced leaves.
        """
        T_joint = se3.check_transform("T_joint", T_joint)
        if T_joint.ndim != 3:
            raise ValueError(f"T_joint: expected shape (n, 4, 4), got {T_joint.shape}")
        n = T_joint.shape[0]
        axis = se3.check_finite("axis", axis)
        if axis.shape != (n, 3):
            raise ValueError(f"axis: expected shape ({n}, 3) (one unit axis per joint), got {axis.shape}")
        norms = np.linalg.norm(axis, axis=1)
        if (norms < 1e-9).any():
            raise ValueError(f"axis: joint {int(np.argmax(norms < 1e-9)) + 1} has a zero axis")
        axis = axis / norms[:, None]
        offset = np.zeros(n) if offset is None else _vec("offset", offset, n)
        arr = _caster(dtype)
        return Robot(
            d=None,
            a=None,
            name=name,
            convention="chain",
            p_joint=arr(T_joint[:, :3, 3]),
            R_joint=tuple(tuple(_snap(x) for x in Tj[:3, :3].reshape(-1)) for Tj in T_joint),
            axis=tuple(tuple(_snap(x) for x in ax) for ax in axis),
            **_common(n, offset, qlim, qd_max, qdd_max, T_base, T_tool, arr, link_radius_m),
        )

    @staticmethod
    def from_urdf(source, base_link: str | None = None, tip_link: str | None = None, name: str | None = None,
                  T_base=None, T_tool=None, qdd_max=None, dtype=None, link_radius_m=None) -> Robot:
        """The serial chain between two links of a URDF (a path or the XML text).

        ``base_link`` defaults to the root link, ``tip_link`` to the end of the chain from it
        (an error if the tree branches there: name the tip). Fixed joints are folded into the
        next joint's origin (those after the last moving joint into ``T_tool``, before a given
        ``T_tool``); revolute joints keep their ``<limit>`` (lower, upper, velocity), continuous
        ones get ``[-2 pi, 2 pi]`` (two turns, like a UR arm's wrists) and their velocity limit.
        URDF has no accelerations: ``qdd_max`` defaults to ``inf``. ``link_radius_m`` defaults to
        the radii of the links' ``<collision>`` cylinders, capsules, spheres and boxes
        (``urdf.collision_radius``; ``LINK_RADIUS_M`` for a body with meshes alone, ``None`` if
        no body has a primitive shape). Prismatic, planar and
        floating joints, mimic joints, a missing link or a malformed element raise
        ``ValueError`` naming the element (``jaxvis.kinematics.urdf``).
        """
        ch = urdf.read_chain(source, base_link, tip_link)
        T_tail = ch.T_tip if T_tool is None else ch.T_tip @ se3.check_transform("T_tool", T_tool)
        if link_radius_m is None and ch.link_radius_m is not None:  # the file's collision shapes
            link_radius_m = np.where(np.isnan(ch.link_radius_m), LINK_RADIUS_M, ch.link_radius_m)
        return Robot.from_chain(ch.T_joint, ch.axis, qlim=ch.qlim, qd_max=ch.qd_max, qdd_max=qdd_max,
                                T_base=T_base, T_tool=T_tail, name=name or ch.name, dtype=dtype,
                                link_radius_m=link_radius_m)

    @staticmethod
    def from_toolbox(rtb_robot, dtype=None) -> Robot:
        """A Robotics Toolbox for Python ``DHRobot`` (standard or modified links, revolute):
        its d, a, alpha, offset, qlim, base and tool. Speeds and accelerations are not in the
        toolbox's model: ``inf`` (no timing limit) unless the links carry ``qd_max``."""
        links = list(getattr(rtb_robot, "links", []))
        if not links:
            raise ValueError("rtb_robot: expected a Robotics Toolbox DHRobot with links, got none")
        mdh = {bool(getattr(link, "mdh", False)) for link in links}
        if len(mdh) != 1:
            raise ValueError("rtb_robot: mixes standard and modified DH links")
        for i, link in enumerate(links):
            if not getattr(link, "isrevolute", True):
                raise ValueError(f"rtb_robot.links[{i}]: prismatic joints are not supported (jaxvis arms are revolute)")
        field = [[float(getattr(link, k)) for link in links] for k in ("d", "a", "alpha", "offset")]
        qlim = [getattr(link, "qlim", None) for link in links]
        qlim = None if any(x is None for x in qlim) else np.asarray(qlim, float)
        base, tool = getattr(rtb_robot, "base", None), getattr(rtb_robot, "tool", None)
        return Robot.from_dh(*field[:3], offset=field[3], qlim=qlim,
                             T_base=None if base is None else se3.pose_array(base),
                             T_tool=None if tool is None else se3.pose_array(tool),
                             name=str(getattr(rtb_robot, "name", "robot")), dtype=dtype,
                             convention="modified" if mdh.pop() else "standard")

    def as_chain(self) -> Robot:
        """This arm as a general chain (what a URDF of it reads as): the same FK and Jacobian,
        the generic kernel instead of the DH one. Host call (reads the DH numbers)."""
        if self.convention == "chain":
            return self
        n, d, a = self.n, np.asarray(self.d, float), np.asarray(self.a, float)
        off = np.asarray(self.offset, float)

        def rz(t):
            return np.array([[np.cos(t), -np.sin(t), 0, 0], [np.sin(t), np.cos(t), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

        def fixed(i):  # the standard row's part after Rz(q): Rz(offset) Tz(d) Tx(a) Rx(alpha)
            ca, sa = math.cos(self.alpha[i]), math.sin(self.alpha[i])
            return rz(off[i]) @ np.array([[1, 0, 0, a[i]], [0, ca, -sa, 0], [0, sa, ca, d[i]], [0, 0, 0, 1.0]])

        if self.convention == "modified":  # Rx(alpha) Tx(a) Tz(d) Rz(offset), then Rz(q)
            T_joint, tail = [], np.eye(4)
            for i in range(n):
                ca, sa = math.cos(self.alpha[i]), math.sin(self.alpha[i])
                T_joint.append(np.array([[1, 0, 0, a[i]], [0, ca, -sa, -sa * d[i]], [0, sa, ca, ca * d[i]],
                                         [0, 0, 0, 1.0]]) @ rz(off[i]))
        else:
            T_joint = [np.eye(4)] + [fixed(i) for i in range(n - 1)]
            tail = fixed(n - 1)
        chain = Robot.from_chain(np.stack(T_joint), np.tile([0.0, 0.0, 1.0], (n, 1)), qlim=np.asarray(self.qlim),
                                 qd_max=np.asarray(self.qd_max), qdd_max=np.asarray(self.qdd_max),
                                 T_base=np.asarray(self.T_base), T_tool=tail @ np.asarray(self.T_tool, float),
                                 name=self.name, dtype=self.dtype, link_radius_m=self.link_radius_m)
        return dataclasses.replace(chain, numeric_ik=self.numeric_ik)

    def as_dh(self, snap_rad: float = 1e-6, snap_m: float = 1e-7, flip: tuple = ()) -> Robot:
        """This arm as a standard DH table (host call): the same FK at every ``q``, with the
        leftover fixed transforms in ``T_base`` and ``T_tool``. Every serial revolute chain has
        one, so a URDF arm gets the closed-form IK its structure allows (a UR arm's URDF: the
        three-parallel-axes solve; ``jaxvis.ik_solver`` says which). Frames follow the common
        normals of successive axes at ``q = 0`` (parallel axes: ``d = 0``, the normal through
        the previous origin; intersecting ones: ``a = 0``, ``x = z_prev x z``); the last frame
        is the previous one moved along its z to the flange's foot. URDF files print angles to a
        few digits (``rpy="1.5708"``), so ``alpha`` within ``snap_rad`` of a multiple of 90 deg
        and lengths below ``snap_m`` are snapped: the FK then differs from the file's by that much.
        ``flip``: the frames (0-based joint indices) whose common normal of intersecting axes is
        taken the other way, ``x = z x z_prev``: the same arm with the opposite ``alpha`` there
        (``kinematics.ik.prefer_closed_form`` tries them to meet a closed form's signs).
        """
        chain = self.as_chain()
        n = chain.n
        off = np.asarray(chain.offset, float)
        T = np.asarray(chain.T_base, float)
        z, o = [], []
        for i in range(n):  # world axes and points at q = 0 (joint angles = offsets)
            F = np.eye(4)
            F[:3, :3] = np.asarray(chain.R_joint[i], float).reshape(3, 3)
            F[:3, 3] = np.asarray(chain.p_joint[i], float)
            T = T @ F
            k = np.asarray(chain.axis[i], float)
            z.append(T[:3, :3] @ k)
            o.append(T[:3, 3].copy())
            T = T @ _np_rot(k, off[i])
        T_flange = T @ np.asarray(chain.T_tool, float)

        def normal(O_prev, z_prev, x_prev, oi, zi, flipped=False):  # (x_i, a_i, d_i, O_i) from frame i-1
            c = np.cross(z_prev, zi)
            r = oi - O_prev
            if np.linalg.norm(c) > 1e-9:
                x = c / np.linalg.norm(c)
                if flipped and abs(r @ x) < snap_m:  # intersecting axes: the normal's sign is free
                    x = -x
                a = float(r @ x)
                ts = np.linalg.lstsq(np.stack([z_prev, -zi], 1), r - a * x, rcond=None)[0]
                d = float(ts[0])
            else:
                perp = r - (r @ z_prev) * z_prev
                a = float(np.linalg.norm(perp))
                x = perp / a if a > 1e-12 else x_prev
                d = 0.0
            return x, a, d, O_prev + d * z_prev + a * x

        def perpendicular(v):
            w = np.cross(v, [1.0, 0, 0] if abs(v[0]) < 0.9 else [0, 1.0, 0])
            return w / np.linalg.norm(w)

        O, zp = o[0], z[0]
        x0 = normal(O, zp, perpendicular(zp), o[1], z[1], 0 in flip)[0] if n > 1 else perpendicular(zp)
        T_base = np.eye(4)
        T_base[:3, :3] = np.stack([x0, np.cross(zp, x0), zp], 1)
        T_base[:3, 3] = O
        xp = x0
        d, a, alpha, offset = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        for i in range(n):
            if i + 1 < n:
                x, a[i], d[i], O_next = normal(O, zp, xp, o[i + 1], z[i + 1], i in flip)
                z_next = z[i + 1]
            else:  # the flange's frame: along z to the foot of the flange origin
                d[i] = float((T_flange[:3, 3] - O) @ zp)
                x, O_next, z_next = xp, O + d[i] * zp, zp
            offset[i] = math.atan2(float(np.cross(xp, x) @ zp), float(xp @ x))
            alpha[i] = math.atan2(float(np.cross(zp, z_next) @ x), float(zp @ z_next))
            quarter = round(alpha[i] / (np.pi / 2))
            if abs(alpha[i] - quarter * np.pi / 2) < snap_rad:
                alpha[i] = quarter * np.pi / 2
            O, zp, xp = O_next, z_next, x
        d[np.abs(d) < snap_m] = 0.0
        a[np.abs(a) < snap_m] = 0.0
        F_n = np.eye(4)
        F_n[:3, :3] = np.stack([xp, np.cross(zp, xp), zp], 1)
        F_n[:3, 3] = O
        dh = Robot.from_dh(d, a, alpha, offset=offset, qlim=np.asarray(chain.qlim),
                           qd_max=np.asarray(chain.qd_max), qdd_max=np.asarray(chain.qdd_max), T_base=T_base,
                           T_tool=np.linalg.inv(F_n) @ T_flange, name=self.name, dtype=self.dtype)
        return dataclasses.replace(dh, numeric_ik=self.numeric_ik, link_radius_m=self.link_radius_m)

    def astype(self, dtype) -> Robot:
        """The same robot with every traced leaf cast to ``dtype``."""
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), self)


def _caster(dtype):
    dt = jnp.asarray(0.0).dtype if dtype is None else dtype
    return partial(jnp.asarray, dtype=dt)


def _np_rot(k, angle: float) -> np.ndarray:
    """4x4 rotation about the unit axis ``k`` (Rodrigues, float64)."""
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0.0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
    return T


def _common(n, offset, qlim, qd_max, qdd_max, T_base, T_tool, arr, link_radius_m=None) -> dict:
    """The fields every convention shares, validated (``ValueError`` naming the field)."""
    if qlim is None:
        qlim = np.tile([-np.pi, np.pi], (n, 1))
    qlim = np.asarray(qlim, dtype=float)
    if qlim.shape != (n, 2):
        raise ValueError(f"qlim: expected shape ({n}, 2) as [lower, upper] per joint, got {qlim.shape}")
    if np.isnan(qlim).any():
        raise ValueError("qlim: contains NaN")
    bad = np.nonzero(qlim[:, 0] >= qlim[:, 1])[0]
    if bad.size:
        j = int(bad[0])
        raise ValueError(
            f"qlim: joint {j + 1} limits out of order (lower {qlim[j, 0]:.6g} >= upper {qlim[j, 1]:.6g})"
        )
    qd_max = np.full(n, np.inf) if qd_max is None else _positive("qd_max", qd_max, n)
    qdd_max = np.full(n, np.inf) if qdd_max is None else _positive("qdd_max", qdd_max, n)
    T_base = np.eye(4) if T_base is None else se3.check_transform("T_base", T_base)
    T_tool = np.eye(4) if T_tool is None else se3.check_transform("T_tool", T_tool)
    if link_radius_m is not None:
        r = np.asarray(link_radius_m, dtype=float).reshape(-1)
        if r.shape not in ((1,), (n,)) or not (np.all(np.isfinite(r)) and np.all(r >= 0)):
            raise ValueError(f"link_radius_m: need one radius or {n} (one per joint), finite and >= 0 m, got {link_radius_m!r}")
        link_radius_m = arr(np.broadcast_to(r, (n,)))
    return dict(offset=arr(offset), qlim=arr(qlim), qd_max=arr(qd_max), qdd_max=arr(qdd_max),
                T_base=arr(T_base), T_tool=arr(T_tool), link_radius_m=link_radius_m)


def _snap(x: float) -> float:
    """A static entry snapped to exact 0/+-1 within 1e-12, so products with it fold."""
    x = float(x)
    for v in (0.0, 1.0, -1.0):
        if abs(x - v) < 1e-12:
            return v
    return x


def _vec(name, x, n):
    x = se3.check_finite(name, x).reshape(-1)
    if x.shape != (n,):
        raise ValueError(f"{name}: expected {n} values (one per joint, as alpha has), got {x.shape[0]}")
    return x


def _positive(name, x, n):
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.shape != (n,):
        raise ValueError(f"{name}: expected {n} values (one per joint), got {x.shape[0]}")
    if np.isnan(x).any() or (x <= 0).any():
        j = int(np.nonzero(~(x > 0))[0][0])
        raise ValueError(f"{name}: joint {j + 1} must be positive, got {x[j]}")
    return x


def _trig(alpha: float):
    """cos/sin of a static DH alpha, snapped to exact 0/+-1 so products with them fold."""
    return _snap(math.cos(alpha)), _snap(math.sin(alpha))


def link_transform(theta, d, a, alpha: float, sc=None) -> Rt:
    """Standard DH link transform as scalar kernels; ``alpha`` static; ``sc`` optional
    precomputed ``(sin, cos)`` of ``theta`` (callers that materialize them once)."""
    st, ct = sincos(theta) if sc is None else sc
    ca, sa = _trig(alpha)
    zero = jnp.zeros_like(ct)
    R = (
        ct,
        fold_mul(-st, ca),
        fold_mul(st, sa),
        st,
        fold_mul(ct, ca),
        fold_mul(-ct, sa),
        zero,
        sa,
        ca,
    )
    R = tuple(zero if r is None else r for r in R)
    return Rt(R, (a * ct, a * st, d + zero))


def compose_link(T: Rt, theta, d, a, alpha: float, sc=None) -> Rt:
    """``T @ A(theta)`` (one more DH link on the chain ``T``) exploiting the structure of ``A`` (third row ``[0, sa, ca]``)."""
    st, ct = sincos(theta) if sc is None else sc
    ca, sa = _trig(alpha)
    R, p = T
    out_R = []
    for i in range(3):
        r0, r1, r2 = R[3 * i], R[3 * i + 1], R[3 * i + 2]
        # columns of A's rotation: [ct, st, 0], [-st ca, ct ca, sa], [st sa, -ct sa, ca]
        x = r0 * ct + r1 * st  # row . [ct, st]
        y = r1 * ct - r0 * st  # row . [-st, ct]
        col0 = x
        col1 = fold_add(fold_mul(y, ca), fold_mul(r2, sa))
        col2 = fold_add(fold_mul(-y, sa), fold_mul(r2, ca))
        out_R += [col0, col1, col2]
    zero = jnp.zeros_like(ct)
    out_R = tuple(zero if r is None else r for r in out_R)
    # p' = p + R @ [a ct, a st, d]
    out_p = tuple(
        p[i] + a * (R[3 * i] * ct + R[3 * i + 1] * st) + d * R[3 * i + 2] for i in range(3)
    )
    return Rt(out_R, out_p)


# --------------------------------------------------------------------------- the generic joint kernel
# Entries of a transform in the generic kernel are ``None`` (a structural zero), a Python float
# (a static constant: a fixed rotation's entry, an axis component) or a traced array; the
# products and sums below fold the first two at trace time (``jaxvis._xla`` rule 7).


def _mul(x, y):
    if x is None or y is None:
        return None
    if isinstance(x, float) and isinstance(y, float):
        v = x * y
        return None if v == 0.0 else v
    if isinstance(y, float):
        return fold_mul(x, y)
    if isinstance(x, float):
        return fold_mul(y, x)
    return x * y


def _add(*xs):
    """Sum skipping structural zeros; static constants are summed at trace time."""
    const = sum(x for x in xs if isinstance(x, float))
    out = fold_add(*(x for x in xs if x is not None and not isinstance(x, float)))
    if const == 0.0:
        return out
    return const if out is None else out + const


def _rot_mul(A, B) -> tuple:
    return tuple(_add(*(_mul(A[3 * i + k], B[3 * k + j]) for k in range(3))) for i in range(3) for j in range(3))


def _rot_apply(R, v) -> tuple:
    return tuple(_add(*(_mul(R[3 * i + k], v[k]) for k in range(3))) for i in range(3))


def _compose(A: Rt, B: Rt) -> Rt:
    """``A @ B`` over mixed entries; ``A`` or ``B`` ``None`` is the identity."""
    if A is None:
        return B
    if B is None:
        return A
    p = _rot_apply(A.R, B.p)
    return Rt(_rot_mul(A.R, B.R), tuple(_add(x, y) for x, y in zip(p, A.p)))


def _rot_axis(k: tuple, c, s) -> tuple:
    """Rotation by (cos, sin) about the static unit axis ``k`` (Rodrigues, entrywise):
    ``R_ij = (delta_ij - k_i k_j) c + [k]x_ij s + k_i k_j``."""
    cross = ((None, -k[2], k[1]), (k[2], None, -k[0]), (-k[1], k[0], None))
    out = []
    for i in range(3):
        for j in range(3):
            kk = _snap(k[i] * k[j])
            diag = _snap((1.0 if i == j else 0.0) - kk)
            sk = cross[i][j]
            sk = None if sk is None or sk == 0.0 else _snap(sk)
            out.append(_add(_mul(c, diag or None), _mul(s, sk), kk or None))
    return tuple(out)


def _as_array(x, like):
    if x is None:
        return jnp.zeros_like(like)
    if isinstance(x, float):
        return jnp.full_like(like, x)
    return x


def _materialized(T: Rt, like) -> Rt:
    return Rt(tuple(_as_array(r, like) for r in T.R), tuple(_as_array(p, like) for p in T.p))


def _fixed_parts(robot: Robot, i: int):
    """Joint i's transform as ``F @ Rot(k, theta) @ G`` (module notes): ``(F, k, G)``, mixed entries."""
    if robot.convention == "chain":
        p = robot.p_joint[i]
        return Rt(robot.R_joint[i], (p[0], p[1], p[2])), robot.axis[i], None
    ca, sa = _trig(robot.alpha[i])
    Rx = (1.0, None, None, None, ca or None, -sa or None, None, sa or None, ca or None)
    if robot.convention == "modified":
        return Rt(Rx, (robot.a[i], None, None)), (0.0, 0.0, 1.0), Rt((1.0, None, None, None, 1.0, None, None, None, 1.0),
                                                                     (None, None, robot.d[i]))
    return None, (0.0, 0.0, 1.0), Rt(Rx, (robot.a[i], None, robot.d[i]))


def joint_step(robot: Robot, T: Rt | None, i: int, theta, sc=None) -> tuple[Rt, tuple, tuple]:
    """One joint: ``(T @ A_i(theta), z, o)`` with ``z, o`` joint i's axis and a point on it, in
    ``T``'s frame (``None`` = the link-0 frame, identity). ``sc``: a precomputed ``(sin, cos)``.

    Standard DH runs today's kernels (``link_transform``/``compose_link``); the others the
    generic one. ``z`` and ``o`` may hold static entries (``None`` = 0, floats); see
    ``axis_entries`` for arrays.
    """
    if robot.convention == "standard":
        if T is None:
            z, o = (None, None, 1.0), (None, None, None)
            return link_transform(theta, robot.d[i], robot.a[i], robot.alpha[i], sc), z, o
        return compose_link(T, theta, robot.d[i], robot.a[i], robot.alpha[i], sc), (T.R[2], T.R[5], T.R[8]), T.p
    st, ct = sincos(theta) if sc is None else sc
    F, k, G = _fixed_parts(robot, i)
    TF = _compose(T, F)  # F is never None here
    z, o = _rot_apply(TF.R, tuple(x or None for x in k)), TF.p
    out = _compose(_compose(TF, Rt(_rot_axis(k, ct, st), (None, None, None))), G)
    return _materialized(out, ct), z, o


def axis_entries(v: tuple, like) -> tuple:
    """A ``joint_step`` axis or point as three arrays shaped like ``like``."""
    return tuple(_as_array(x, like) for x in v)


def link_lengths(robot: Robot) -> Array:
    """``(n,)`` m: the distance from a point on joint i's axis (``joint_step``'s ``o``) to the
    next joint's (the flange for the last), the same in every configuration."""
    if robot.convention == "standard":
        return jnp.sqrt(robot.a**2 + robot.d**2)
    if robot.convention == "modified":  # Tz(d_i), then Rx(alpha_i+1) Tx(a_i+1): perpendicular
        a_next = jnp.concatenate([robot.a[1:], jnp.zeros_like(robot.a[:1])])
        return jnp.sqrt(robot.d**2 + a_next**2)
    return jnp.concatenate([jnp.linalg.norm(robot.p_joint[1:], axis=-1), jnp.zeros_like(robot.p_joint[:1, 0])])


def fk_links_rt(robot: Robot, q: Array) -> Rt:
    """``A_1 @ ... @ A_n`` (link-0 frame <- last link frame) as scalar kernels, no base/tool.

    The first link is built directly rather than composed with an identity, saving a 3x3
    product per sample in the hot path.
    """
    theta = q + robot.offset
    T = None
    for i in range(robot.n):
        T = joint_step(robot, T, i, theta[i])[0]
    return T


def fk_rt(robot: Robot, q: Array) -> Rt:
    """Flange (tool) pose in the world frame as scalar kernels: ``T_base @ A_1..A_n @ T_tool``."""
    T = fk_links_rt(robot, q)
    T = se3.rt_compose(se3.rt_from_matrix(robot.T_base), T)
    return se3.rt_compose(T, se3.rt_from_matrix(robot.T_tool))


def fk(robot: Robot, q: Array) -> Array:
    """``q`` ``(n,)`` rad -> ``T_base_flange`` ``(4, 4)``, including ``T_base`` and ``T_tool``."""
    return se3.rt_to_matrix(fk_rt(robot, jnp.asarray(q)))


def fk_frames(robot: Robot, q: Array) -> Array:
    """All joint frames ``(n + 1, 4, 4)``: the base (frame 0) and frames 1..n (no tool)."""
    theta = jnp.asarray(q) + robot.offset
    T = se3.rt_from_matrix(robot.T_base)
    frames = [se3.rt_to_matrix(T)]
    for i in range(robot.n):
        T = joint_step(robot, T, i, theta[i])[0]
        frames.append(se3.rt_to_matrix(T))
    return jnp.stack(frames)


def joint_axes(robot: Robot, q: Array) -> tuple[Array, Array, Rt]:
    """World-frame joint axes ``(n, 3)`` (unit), a point on each ``(n, 3)``, and the last link
    frame (``T_base @ A_1..A_n``, an ``Rt``) at ``q``."""
    theta = jnp.asarray(q) + robot.offset
    T = se3.rt_from_matrix(robot.T_base)
    axes, origins = [], []
    for i in range(robot.n):
        T, z, o = joint_step(robot, T, i, theta[i])
        axes.append(jnp.stack(axis_entries(z, theta[i])))
        origins.append(jnp.stack(axis_entries(o, theta[i])))
    return jnp.stack(axes), jnp.stack(origins), T


def jacobian(robot: Robot, q: Array) -> Array:
    """Geometric Jacobian ``(6, n)`` of the flange (tool) origin, world/base frame, rows ``[v; w]``.

    Column i: ``[z_i x (p_e - o_i); z_i]`` with ``z_i`` joint i's axis and ``o_i`` a point on it
    (for standard DH, z and the origin of frame i-1).
    """
    q = jnp.asarray(q)
    theta = q + robot.offset
    T = se3.rt_from_matrix(robot.T_base)
    axes, origins = [], []
    for i in range(robot.n):
        T, z, o = joint_step(robot, T, i, theta[i])
        axes.append(axis_entries(z, theta[i]))
        origins.append(axis_entries(o, theta[i]))
    pe = se3.rt_compose(T, se3.rt_from_matrix(robot.T_tool)).p
    cols = []
    for z, o in zip(axes, origins):
        r = (pe[0] - o[0], pe[1] - o[1], pe[2] - o[2])
        v = (z[1] * r[2] - z[2] * r[1], z[2] * r[0] - z[0] * r[2], z[0] * r[1] - z[1] * r[0])
        cols.append(jnp.stack([*v, *z]))
    return jnp.stack(cols, axis=1)


def reach_m(robot: Robot, samples: int = 4096) -> float:
    """The arm's reach (host call, m): the largest distance from a point on joint 2's axis (the
    shoulder) to the flange over ``samples`` fixed pseudo-random configurations in the limits
    (clipped to one turn). The CRS A465 gives 0.711 m, the UR5e 0.969 m, the Panda 0.858 m."""
    lo, hi = np.asarray(robot.qlim, float).T
    u = np.random.default_rng(0).random((samples, robot.n))
    q = jnp.asarray(np.maximum(lo, -np.pi) + u * (np.minimum(hi, np.pi) - np.maximum(lo, -np.pi)), robot.dtype)

    def dist(qi):
        _, o, _ = joint_axes(robot, qi)
        return jnp.linalg.norm(fk(robot, qi)[:3, 3] - o[min(1, robot.n - 1)])

    return float(jnp.max(jax.vmap(dist)(q)))


def within_limits(robot: Robot, q: Array, tol: float = 0.0) -> Array:
    """``True`` where every joint of ``q`` ``(..., n)`` lies in ``qlim`` (widened by ``tol`` rad)."""
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    return jnp.all((q >= lo - tol) & (q <= hi + tol), axis=-1)
