"""References for the tests: plain float64 numpy written from the textbook definitions, so that
the library is checked against code that shares none of its kernels; and the environment of
the tests' subprocesses. Imported by the tests as ``from helpers import ...`` (``pythonpath``
in pyproject.toml), never from ``conftest``."""

from __future__ import annotations

import os

import jax.numpy as jnp
import numpy as np

import jaxvis as jv


def subprocess_env() -> dict:
    """The environment for a test's subprocess: float64 like the tests, and the session's
    compilation cache (set up by conftest), so each large program is compiled once."""
    cache = os.environ["JAXVIS_TEST_COMPILE_CACHE"]
    env = dict(os.environ, JAX_ENABLE_X64="1", JAX_COMPILATION_CACHE_DIR=cache,
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="1", JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    env.pop("XLA_FLAGS", None)
    return env


def np_rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def np_rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def np_trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def np_axis_rotation(axis, angle: float) -> np.ndarray:
    """``(4, 4)`` rotation by ``angle`` about the unit ``axis`` (``scipy``-free Rodrigues)."""
    k = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    K = np_skew(k)
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)
    return T


def np_dh_frames(robot: jv.Robot, q) -> np.ndarray:
    """Joint frames ``(n + 1, 4, 4)``: ``T_base``, ``T_base A_1``, ... (no tool), in every convention.

    Standard DH ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, modified ``Rx(alpha_i) Tx(a_i)
    Rz(theta_i) Tz(d_i)``, chain ``[R_joint_i | p_joint_i] Rot(axis_i, theta_i)``, with
    ``theta_i = q_i + offset_i``, multiplied out as explicit 4x4 matrices.
    """
    q = np.asarray(q, dtype=np.float64)
    off = np.asarray(robot.offset, dtype=np.float64)
    T = np.asarray(robot.T_base, dtype=np.float64)
    frames = [T]
    if robot.convention == "chain":
        p_joint = np.asarray(robot.p_joint, np.float64)
    else:
        d_all, a_all = np.asarray(robot.d, np.float64), np.asarray(robot.a, np.float64)
    for i in range(robot.n):
        th = q[i] + off[i]
        if robot.convention == "chain":
            F = np.eye(4)
            F[:3, :3] = np.reshape(robot.R_joint[i], (3, 3))
            F[:3, 3] = p_joint[i]
            A = F @ np_axis_rotation(robot.axis[i], th)
        else:
            d, a, alpha = d_all[i], a_all[i], robot.alpha[i]
            if robot.convention == "modified":
                A = np_rx(alpha) @ np_trans(a, 0, 0) @ np_rz(th) @ np_trans(0, 0, d)
            else:
                A = np_rz(th) @ np_trans(0, 0, d) @ np_trans(a, 0, 0) @ np_rx(alpha)
        T = T @ A
        frames.append(T)
    return np.stack(frames)


def np_fk(robot: jv.Robot, q) -> np.ndarray:
    """``T_base @ A_1 @ ... @ A_n @ T_tool`` in float64 numpy."""
    return np_dh_frames(robot, q)[-1] @ np.asarray(robot.T_tool, dtype=np.float64)


def np_skew(w) -> np.ndarray:
    w = np.asarray(w, dtype=np.float64)
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def np_vee(W) -> np.ndarray:
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def np_rodrigues(rotvec) -> np.ndarray:
    """``cos t I + sin t [k]x + (1 - cos t) k k^T`` with the unit axis ``k`` (identity at 0)."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    t = np.linalg.norm(rotvec)
    if t == 0:
        return np.eye(3)
    k = rotvec / t
    return np.cos(t) * np.eye(3) + np.sin(t) * np_skew(k) + (1 - np.cos(t)) * np.outer(k, k)


def np_expm(M: np.ndarray, terms: int = 40) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a truncated Taylor series."""
    M = np.asarray(M, dtype=np.float64)
    s = max(0, int(np.ceil(np.log2(max(np.abs(M).sum(axis=1).max(), 1e-300)))) + 1)
    A = M / 2.0**s
    out = np.eye(M.shape[0])
    term = np.eye(M.shape[0])
    for k in range(1, terms):
        term = term @ A / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def np_twist_matrix(xi) -> np.ndarray:
    """4x4 matrix ``[[w^, v], [0, 0]]`` of a twist ``[v; w]``."""
    xi = np.asarray(xi, dtype=np.float64)
    X = np.zeros((4, 4))
    X[:3, :3] = np_skew(xi[3:])
    X[:3, 3] = xi[:3]
    return X


def np_random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform random rotation (QR of a Gaussian matrix, sign-fixed, det +1)."""
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    if np.linalg.det(Q) < 0:
        Q[:, 0] = -Q[:, 0]
    return Q


def np_random_transform(rng: np.random.Generator, scale: float = 0.5) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np_random_rotation(rng)
    T[:3, 3] = rng.uniform(-scale, scale, size=3)
    return T


def np_rotation_angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)))


def random_q(rng: np.random.Generator, robot: jv.Robot, margin: float = 1e-3) -> np.ndarray:
    """Uniform random configuration strictly inside the joint limits."""
    lo, hi = np.asarray(robot.qlim, dtype=np.float64).T
    return rng.uniform(lo + margin, hi - margin)


# --------------------------------------------------------------------------- tasks


P_OBJ = np.array([0.45, 0.0, 0.0])


def overhead_task(eye_offset, roll, focal_mm=3.0):
    """Overhead start 0.4 m above a 20 cm cube; goal camera at ``P_OBJ + eye_offset``."""
    robot = jv.robots.crs_a465()
    cam = jv.cameras.xc_hr70(focal_mm=focal_mm)
    T_base_obj = np.eye(4)
    T_base_obj[:3, 3] = P_OBJ
    T_ee_cam = np.eye(4)
    T_ee_cam[0, 3] = 0.05
    T0 = np.asarray(jv.se3.look_at(P_OBJ + [0.0, 0.0, 0.4], P_OBJ, up=(1, 0, 0)))
    T1 = np.asarray(jv.se3.look_at(P_OBJ + np.asarray(eye_offset), P_OBJ, up=(1, 0, 0), roll=roll))
    start = jv.ik(robot, jnp.asarray(T0 @ np.linalg.inv(T_ee_cam)))
    lo, hi = np.asarray(robot.qlim).T
    q = np.asarray(start.q)
    room = np.min(np.minimum(q - lo, hi - q), axis=1)
    q0 = q[int(np.argmax(np.where(np.asarray(start.valid), room, -np.inf)))]
    sc = jv.Scenario(
        q_initial=q0,
        T_cam_obj_initial=np.linalg.inv(T0) @ T_base_obj,
        T_cam_obj_goal=np.linalg.inv(T1) @ T_base_obj,
        T_ee_cam=T_ee_cam,
        points_obj=np.asarray(jv.target.paper_cube()),
    )
    return robot, cam, sc


#: Goal-camera offsets and rolls of ``overhead_task`` (found by a seeded search).
WAYPOINT_CASE = ([-0.001, -0.262, 0.374], -1.677)  # needs 1 waypoint
DIRECT_CASE = ([0.0, 0.15, 0.33], -0.5)  # a direct move


def np_fk_batch(robot: jv.Robot, qs) -> np.ndarray:
    """``np_fk`` of many configurations ``(S, n)`` -> ``(S, 4, 4)`` (the same DH products, batched;
    a chain one configuration at a time)."""
    qs = np.asarray(qs, dtype=np.float64)
    if robot.convention == "chain":
        return np.stack([np_fk(robot, q) for q in qs])
    d, a = np.asarray(robot.d, np.float64), np.asarray(robot.a, np.float64)
    off = np.asarray(robot.offset, np.float64)
    T = np.broadcast_to(np.asarray(robot.T_base, np.float64), (qs.shape[0], 4, 4))
    for i, alpha in enumerate(robot.alpha):
        th = qs[:, i] + off[i]
        c, s = np.cos(th), np.sin(th)
        ca, sa = np.cos(alpha), np.sin(alpha)
        A = np.zeros((qs.shape[0], 4, 4))
        if robot.convention == "modified":  # Rx(alpha) Tx(a) Rz(theta) Tz(d), multiplied out
            A[:, 0] = np.stack([c, -s, np.zeros_like(c), np.full_like(c, a[i])], -1)
            A[:, 1] = np.stack([s * ca, c * ca, np.full_like(c, -sa), np.full_like(c, -sa * d[i])], -1)
            A[:, 2] = np.stack([s * sa, c * sa, np.full_like(c, ca), np.full_like(c, ca * d[i])], -1)
        else:
            A[:, 0] = np.stack([c, -s * ca, s * sa, a[i] * c], -1)
            A[:, 1] = np.stack([s, c * ca, -c * sa, a[i] * s], -1)
            A[:, 2] = [0.0, sa, ca, d[i]]
        A[:, 3] = [0.0, 0.0, 0.0, 1.0]
        T = T @ A
    return T @ np.asarray(robot.T_tool, np.float64)


def np_plan_check(robot: jv.Robot, cam, sc, waypoints, n_segments: int, samples: int, border_px: float):
    """A plan's joint-linear segments in float64 numpy at ``samples`` per segment: ``(least margin
    px from the border, every sample within the joint limits)``. The camera's projection of the
    target points (``np_project_distorted`` for a distorted lens, a point beyond its valid
    radius never visible), ``-inf`` where one is within 1 cm of the camera plane or behind it."""
    wp = np.asarray(waypoints, np.float64)[: n_segments + 1]
    s = np.linspace(0.0, 1.0, samples)[:, None]
    qs = np.concatenate([wp[k] + s * (wp[k + 1] - wp[k]) for k in range(n_segments)])
    lo, hi = np.asarray(robot.qlim, np.float64).T
    limits = bool(((qs >= lo - 1e-12) & (qs <= hi + 1e-12)).all())
    T_ee_cam = np.asarray(sc.T_ee_cam, np.float64)
    T_base_obj = np_fk(robot, sc.q_initial) @ T_ee_cam @ np.asarray(sc.T_cam_obj_initial, np.float64)
    T_cam_obj = np.linalg.inv(np_fk_batch(robot, qs) @ T_ee_cam) @ T_base_obj
    pts = np.asarray(sc.points_obj, np.float64)
    p = np.einsum("sij,nj->sni", T_cam_obj[:, :3, :3], pts) + T_cam_obj[:, None, :3, 3]
    z = p[..., 2]
    if cam.distortion == "none":
        u = float(cam.fx) * p[..., 0] / z + float(cam.cx)
        v = float(cam.fy) * p[..., 1] / z + float(cam.cy)
        beyond = np.zeros(z.shape, bool)
    else:
        K = np.array([[float(cam.fx), 0, float(cam.cx)], [0, float(cam.fy), float(cam.cy)], [0, 0, 1]])
        uv = np_project_distorted(cam.distortion, np.asarray(cam.coeffs, float), K, p.reshape(-1, 3))
        u, v = uv[:, 0].reshape(z.shape), uv[:, 1].reshape(z.shape)
        beyond = np.hypot(p[..., 0], p[..., 1]) / np.abs(z) > float(cam.valid_radius)
    b, W, H = float(border_px), float(cam.width), float(cam.height)
    m = np.minimum.reduce([u - b, W - b - u, v - b, H - b - v])
    return float(np.where((z > 0.01) & ~beyond, m, -np.inf).min()), limits


# --------------------------------------------------------------------------- URDF files from DH tables


def _urdf_joint(name, parent, child, T, kind="revolute", lim=None, vel=None) -> str:
    """One URDF ``<joint>`` whose ``<origin>`` is the rigid transform ``T`` (rpy = Rz Ry Rx)."""
    R = T[:3, :3]
    pitch = np.arcsin(-np.clip(R[2, 0], -1, 1))
    roll, yaw = np.arctan2(R[2, 1], R[2, 2]), np.arctan2(R[1, 0], R[0, 0])
    def num(x):  # shortest round-trip text; rounding residue (< 1e-15) written as 0
        x = float(x)
        return "0" if abs(x) < 1e-15 else repr(x)

    xyz = " ".join(num(x) for x in T[:3, 3])
    rpy = " ".join(num(x) for x in (roll, pitch, yaw))
    out = [f'  <joint name="{name}" type="{kind}">', f'    <origin xyz="{xyz}" rpy="{rpy}"/>',
           f'    <parent link="{parent}"/>', f'    <child link="{child}"/>']
    if kind != "fixed":
        out.append('    <axis xyz="0 0 1"/>')
        out.append(f'    <limit lower="{num(lim[0])}" upper="{num(lim[1])}" velocity="{num(vel)}" effort="1"/>')
    return "\n".join(out + ["  </joint>"])


def dh_to_urdf(robot: jv.Robot) -> str:
    """The URDF of a DH arm, built from its table alone (independently of ``jaxvis.kinematics.urdf``):
    joint i's ``<origin>`` is the fixed part of link i-1 (standard: ``Rz(offset) Tz(d) Tx(a) Rx(alpha)``
    of the previous row; modified: this row's ``Rx(alpha) Tx(a) Tz(d) Rz(offset)``), axis z; a fixed
    joint to the ``flange`` link carries the last fixed part and ``T_tool``. ``T_base`` is left out."""
    n = robot.n
    d, a, off = (np.asarray(x, np.float64) for x in (robot.d, robot.a, robot.offset))
    lim, vel = np.asarray(robot.qlim, np.float64), np.asarray(robot.qd_max, np.float64)
    links = ["base_link"] + [f"link{i + 1}" for i in range(n)] + ["flange"]
    joints, prev = [], np.eye(4)
    for i in range(n):
        if robot.convention == "modified":
            origin = np_rx(robot.alpha[i]) @ np_trans(a[i], 0, 0) @ np_trans(0, 0, d[i]) @ np_rz(off[i])
        else:
            origin = prev
            prev = np_rz(off[i]) @ np_trans(0, 0, d[i]) @ np_trans(a[i], 0, 0) @ np_rx(robot.alpha[i])
        joints.append(_urdf_joint(f"joint{i + 1}", links[i], links[i + 1], origin, lim=lim[i], vel=vel[i]))
    tail = (np.eye(4) if robot.convention == "modified" else prev) @ np.asarray(robot.T_tool, np.float64)
    joints.append(_urdf_joint("flange_joint", links[n], "flange", tail, kind="fixed"))
    body = "\n".join([f'  <link name="{ln}"/>' for ln in links] + joints)
    return f'<?xml version="1.0"?>\n<robot name="{robot.name}">\n{body}\n</robot>\n'


# --------------------------------------------------------------------------- studies

#: A small study configuration: short shapes keep compilation short. (tests/planning/test_planner.py's
#: ``CFG`` is the same plan configuration.)
STUDY_SMALL = {"dtype": "float64", "plan": {"samples": 64, "max_frames": 0, "servo": {"steps": 300}}}


def assert_same_rows(a, b) -> None:
    """Two study tables hold the same rows: the same columns, floats bitwise (not approximately)."""
    assert a.column_names == b.column_names
    for name in a.column_names:
        x, y = a[name].to_numpy(zero_copy_only=False), b[name].to_numpy(zero_copy_only=False)
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), name
        else:
            assert (x == y).all(), name


def np_project_distorted(model: str, coeffs, K, P) -> np.ndarray:
    """Pixels ``(N, 2)`` of camera-frame points ``P`` ``(N, 3)`` through OpenCV's distortion
    models, written from OpenCV's documented formulas in powers of r (float64, independent of
    ``jaxvis.vision.camera``'s nested form)."""
    P = np.asarray(P, float)
    a, b = P[:, 0] / P[:, 2], P[:, 1] / P[:, 2]
    r2 = a**2 + b**2
    c = list(map(float, coeffs))
    if model == "equidistant":
        r = np.sqrt(r2)
        theta = np.arctan(r)
        theta_d = theta + c[0] * theta**3 + c[1] * theta**5 + c[2] * theta**7 + c[3] * theta**9
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(r > 0, theta_d / r, 1.0)
        xd, yd = a * scale, b * scale
    else:
        c = c + [0.0] * (8 - len(c))
        k1, k2, p1, p2, k3, k4, k5, k6 = c
        radial = (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3) / (1 + k4 * r2 + k5 * r2**2 + k6 * r2**3)
        xd = a * radial + 2 * p1 * a * b + p2 * (r2 + 2 * a**2)
        yd = b * radial + p1 * (r2 + 2 * b**2) + 2 * p2 * a * b
    K = np.asarray(K, float)
    return np.stack([K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]], axis=-1)


# --------------------------------------------------------------------------- distances (NumPy)
# A segment's distance to a convex set, sampled densely along its parameter and refined by
# ternary search (the function is convex there); point-segment and point-box distances written
# another way than the kernels (perpendicular foot; clamping in the frame of ``inv(T)``).


def ref_point_segment(p, a, b):
    """Distance from ``p`` to ``[a, b]`` (broadcast over leading axes): the perpendicular distance
    where the foot falls inside, else the nearer endpoint's."""
    d = b - a
    length = np.linalg.norm(d, axis=-1)
    u = d / np.where(length > 0, length, 1.0)[..., None]
    along = np.sum((p - a) * u, axis=-1)
    perp = np.linalg.norm(np.cross(p - a, u), axis=-1)
    ends = np.minimum(np.linalg.norm(p - a, axis=-1), np.linalg.norm(p - b, axis=-1))
    return np.where((length > 0) & (along > 0) & (along < length), perp, ends)


def ref_to_box(x, T):
    """World points to the box frame by ``inv(T)`` in homogeneous coordinates."""
    xh = np.concatenate([x, np.ones(x.shape[:-1] + (1,))], axis=-1)
    return np.einsum("...ij,...j->...i", np.linalg.inv(T), xh)[..., :3]


def ref_box_sd_local(y, h):
    """Signed distance of box-frame points: outside, the distance to the clamped point; inside,
    minus the distance to the nearest face."""
    # (Per coordinate, not reductions over an axis of 3: numpy is ~4x faster so.)
    ys, hs = [y[..., i] for i in range(3)], [h[..., i] for i in range(3)]
    off = [yi - np.clip(yi, -hi, hi) for yi, hi in zip(ys, hs)]
    outside = np.sqrt(off[0] ** 2 + off[1] ** 2 + off[2] ** 2)
    room = [hi - np.abs(yi) for yi, hi in zip(ys, hs)]  # to the faces of each slab
    inside = (room[0] >= 0) & (room[1] >= 0) & (room[2] >= 0)
    return np.where(inside, -np.minimum(np.minimum(room[0], room[1]), room[2]), outside)


def ref_box_sd(x, T, h):
    return ref_box_sd_local(ref_to_box(x, T), h)


def _ternary(f, lo, hi, iters=100):
    """Least value of ``f`` (convex in ``t``; vectorized over cases) on ``[lo, hi]``."""
    for _ in range(iters):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        left = f(m1) <= f(m2)
        lo, hi = np.where(left, lo, m1), np.where(left, m2, hi)
    return f((lo + hi) / 2)


def ref_min_along(f_pts, p0, p1, samples):
    """``min over t of f(p0 + t (p1 - p0))`` for ``f`` convex: ``(grid, refined)``, the least of
    ``samples`` evenly spaced values and that refined by ternary search around it. ``f_pts(pts,
    grid)`` takes ``(n, samples, 3)`` points where ``grid``, else ``(n, 3)``."""
    t = np.linspace(0.0, 1.0, samples)
    grid_vals = f_pts(p0[:, None] + t[None, :, None] * (p1 - p0)[:, None], True)
    k = np.argmin(grid_vals, axis=1)
    lo, hi = t[np.maximum(k - 1, 0)], t[np.minimum(k + 1, samples - 1)]
    refined = _ternary(lambda s: f_pts(p0 + s[:, None] * (p1 - p0), False), lo, hi)
    return grid_vals.min(axis=1), refined


def ref_segment_segment(p0, p1, q0, q1, samples=2001):
    def f(pts, grid):
        return ref_point_segment(pts, q0[:, None] if grid else q0, q1[:, None] if grid else q1)

    return ref_min_along(f, p0, p1, samples)


def ref_segment_box(p0, p1, T, h, samples=20001):
    # In the box frame, where the segment is still a segment (the map is affine).
    y0, y1 = ref_to_box(p0, T), ref_to_box(p1, T)

    def f(pts, grid):
        return ref_box_sd_local(pts, h[:, None] if grid else h)

    return ref_min_along(f, y0, y1, samples)


def ref_box_edges(T, h):
    """The 12 edges ``(12, 2, 3)`` of the box ``(T (4, 4), half-extents h (3,))``."""
    s = np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)], float)
    corners = (s * np.asarray(h, float)) @ np.asarray(T, float)[:3, :3].T + np.asarray(T, float)[:3, 3]
    pairs = [(i, j) for i in range(8) for j in range(i + 1, 8) if np.sum(s[i] != s[j]) == 1]
    return np.asarray([[corners[i], corners[j]] for i, j in pairs])


def ref_box_box(Ta, ha, Tb, hb, samples=20001):
    """Signed margin between two boxes: apart, the least of all 24 edges' dense distances to the
    other box; overlapping, minus the least overlap of their projections on every axis that can
    separate two boxes (the 6 face normals and the 9 edge cross products, by ``np.cross``)."""
    Ta, Tb = np.asarray(Ta, float), np.asarray(Tb, float)
    Ea, Eb = ref_box_edges(Ta, ha), ref_box_edges(Tb, hb)
    corners_a, corners_b = Ea.reshape(-1, 3), Eb.reshape(-1, 3)
    axes = [Ta[:3, i] for i in range(3)] + [Tb[:3, j] for j in range(3)]
    axes += [np.cross(Ta[:3, i], Tb[:3, j]) for i in range(3) for j in range(3)]
    gaps = []
    for u in axes:
        if np.linalg.norm(u) < 1e-9:
            continue
        u = u / np.linalg.norm(u)
        pa, pb = corners_a @ u, corners_b @ u
        gaps.append(max(pb.min() - pa.max(), pa.min() - pb.max()))
    sat = max(gaps)
    if sat <= 0:
        return sat
    d_a = ref_segment_box(Ea[:, 0], Ea[:, 1], np.broadcast_to(Tb, (12, 4, 4)), np.broadcast_to(hb, (12, 3)), samples)[1]
    d_b = ref_segment_box(Eb[:, 0], Eb[:, 1], np.broadcast_to(Ta, (12, 4, 4)), np.broadcast_to(ha, (12, 3)), samples)[1]
    return float(min(d_a.min(), d_b.min()))


def np_body_segments(robot: jv.Robot, q, T_ee_cam):
    """The arm's body in the world frame, from ``np_dh_frames``: ``(ends (K, 2, 3), body (K,))``
    per link segment (the ``d`` and ``a`` legs of a DH link; a chain's offset), the flange leg and
    the camera mount, and the camera pose ``(4, 4)``. The rules of ``jaxvis.scene.body``: body k
    is the link joint k moves; a modified table's ``a`` leg is on the previous link."""
    F = np_dh_frames(robot, q)
    segs, body = [], []
    for i in range(robot.n):
        o, x, z, end = F[i][:3, 3], F[i][:3, 0], F[i][:3, 2], F[i + 1][:3, 3]
        if robot.convention == "standard":
            corner = o + float(np.asarray(robot.d)[i]) * z
            segs += [(o, corner), (corner, end)]
            body += [i + 1, i + 1]
        elif robot.convention == "modified":
            joint = o + float(np.asarray(robot.a)[i]) * x
            segs += [(o, joint), (joint, end)]
            body += [max(i, 1), i + 1]
        else:
            segs.append((o, end))
            body.append(max(i, 1))
    T_flange = F[-1] @ np.asarray(robot.T_tool, float)
    T_cam = T_flange @ np.asarray(T_ee_cam, float)
    segs += [(F[-1][:3, 3], T_flange[:3, 3]), (T_flange[:3, 3], T_cam[:3, 3])]
    body += [robot.n, robot.n]
    return np.asarray(segs, float), np.asarray(body), T_cam


def _np_least(p0, p1, scene, radius, samples):
    """Per segment ``(K, 2)`` ends the least margin (m) to the scene's obstacles minus ``radius``."""
    K = p0.shape[0]
    out = np.full(K, np.inf)
    for T, h in zip(np.asarray(scene.box_poses, float), np.asarray(scene.box_half_extents, float)):
        out = np.minimum(out, ref_segment_box(p0, p1, np.broadcast_to(T, (K, 4, 4)), np.broadcast_to(h, (K, 3)),
                                              samples)[1])
    for c, r in zip(np.asarray(scene.sphere_centres, float), np.asarray(scene.sphere_radii, float)):
        out = np.minimum(out, ref_point_segment(np.broadcast_to(c, (K, 3)), p0, p1) - r)
    for e, r in zip(np.asarray(scene.capsule_ends, float), np.asarray(scene.capsule_radii, float)):
        out = np.minimum(out, ref_segment_segment(p0, p1, np.broadcast_to(e[0], (K, 3)), np.broadcast_to(e[1], (K, 3)),
                                                  samples)[1] - r)
    return out - radius


def np_workcell_margins(robot: jv.Robot, T_ee_cam, T_base_obj, points_obj, scene, q, trim=1e-3, samples=2001):
    """``(occlusion_m, clearance_m)`` at ``q`` in float64 numpy, in the world frame, from the
    definitions in ``jaxvis.scene.margins``' notes (sight lines trimmed by ``trim`` at both ends;
    the first link not against the table)."""
    segs, body, T_cam = np_body_segments(robot, q, T_ee_cam)
    n = robot.n
    r = scene.link_radius_m if scene.link_radius_m is not None else robot.link_radius_m
    r_all = np.broadcast_to(np.asarray(0.045 if r is None else r, float), (n,))
    radius = r_all[body - 1]
    pts = np.asarray(points_obj, float) @ np.asarray(T_base_obj, float)[:3, :3].T + np.asarray(T_base_obj, float)[:3, 3]
    c = T_cam[:3, 3]
    u = (pts - c) / np.linalg.norm(pts - c, axis=1, keepdims=True)
    a, b = c + trim * u, pts - trim * u
    occ = _np_least(a, b, scene, 0.0, samples)
    if scene.self_occlusion:
        for (e0, e1), r in zip(segs[body < n], radius[body < n]):
            N = a.shape[0]
            occ = np.minimum(occ, ref_segment_segment(a, b, np.broadcast_to(e0, (N, 3)), np.broadcast_to(e1, (N, 3)),
                                                      samples)[1] - r)
    clear = _np_least(segs[:, 0], segs[:, 1], scene, radius, samples)
    table = np.minimum(segs[:, 0, 2], segs[:, 1, 2]) - float(scene.table_z) - radius
    clear = np.where(body > 1, np.minimum(clear, table), clear)
    # The camera body: a box behind the lens, its corners against the table.
    w, h, length = np.asarray(scene.camera_size_m, float)
    T_camera_box = T_cam @ np_trans(0.0, 0.0, -length / 2)
    h_cam = np.array([w, h, length]) / 2
    corners = ref_box_edges(T_camera_box, h_cam).reshape(-1, 3)
    cam = corners[:, 2].min() - float(scene.table_z)
    for T, hb in zip(np.asarray(scene.box_poses, float), np.asarray(scene.box_half_extents, float)):
        cam = min(cam, ref_box_box(T_camera_box, h_cam, T, hb, samples))
    for cen, r in zip(np.asarray(scene.sphere_centres, float), np.asarray(scene.sphere_radii, float)):
        cam = min(cam, float(ref_box_sd(cen, T_camera_box, h_cam)) - r)
    for e, r in zip(np.asarray(scene.capsule_ends, float), np.asarray(scene.capsule_radii, float)):
        cam = min(cam, float(ref_segment_box(e[:1], e[1:], T_camera_box[None], h_cam[None], samples)[1][0]) - r)
    if scene.target_is_obstacle:
        lo, hi = np.asarray(points_obj, float).min(0), np.asarray(points_obj, float).max(0)
        T_box = np.asarray(T_base_obj, float) @ np_trans(*((lo + hi) / 2))
        K = segs.shape[0]
        tb = ref_segment_box(segs[:, 0], segs[:, 1], np.broadcast_to(T_box, (K, 4, 4)),
                             np.broadcast_to((hi - lo) / 2, (K, 3)), samples)[1]
        clear = np.minimum(clear, tb - radius)
        cam = min(cam, ref_box_box(T_camera_box, h_cam, T_box, (hi - lo) / 2, samples))
    clearance = min(clear.min(), cam) - float(scene.clearance_m)
    if getattr(scene, "self_collision", False):
        qlim = np.asarray(robot.qlim, float)
        middle = qlim.mean(axis=1)
        q_ref = np.where(np.isfinite(middle), middle, np.clip(0.0, qlim[:, 0], qlim[:, 1]))
        checked = np_self_margins(robot, T_ee_cam, scene, q_ref, samples) > 0
        own = np_self_margins(robot, T_ee_cam, scene, q, samples)[checked]
        clearance = min(clearance, own.min(initial=np.inf))
    return float(occ.min()), float(clearance)


def np_self_margins(robot: jv.Robot, T_ee_cam, scene, q, samples=2001):
    """The self-collision candidates' margins (m, both radii and the clearance taken off) at
    ``q`` in float64 numpy, by the rules of ``jaxvis.scene.margins``' notes: every pair of body
    segments on links two or more apart, then the camera box against each segment of a link
    below the last (in that order)."""
    segs, body, T_cam = np_body_segments(robot, q, T_ee_cam)
    n = robot.n
    r = scene.link_radius_m if scene.link_radius_m is not None else robot.link_radius_m
    radius = np.broadcast_to(np.asarray(0.045 if r is None else r, float), (n,))[body - 1]
    K = body.shape[0]
    pairs = np.asarray([(i, j) for j in range(K) for i in range(j) if body[j] - body[i] >= 2], int).reshape(-1, 2)
    I, J = pairs[:, 0], pairs[:, 1]
    out = ref_segment_segment(segs[I, 0], segs[I, 1], segs[J, 0], segs[J, 1], samples)[1] - radius[I] - radius[J]
    near = np.nonzero(body < n)[0]
    w, h, length = np.asarray(scene.camera_size_m, float)
    T_box = T_cam @ np_trans(0.0, 0.0, -length / 2)
    box = ref_segment_box(segs[near, 0], segs[near, 1], np.broadcast_to(T_box, (near.size, 4, 4)),
                          np.broadcast_to(np.array([w, h, length]) / 2, (near.size, 3)), samples)[1] - radius[near]
    return np.concatenate([out, box]) - float(scene.clearance_m)
