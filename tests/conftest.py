"""Shared test setup: float64 everywhere by default, hypothesis profile, numpy references.

Every reference here is plain float64 numpy written from the textbook definitions, so that the
library is checked against code that shares none of its kernels.
"""

from __future__ import annotations

import os

import jax

jax.config.update("jax_enable_x64", True)

# One persistent compilation cache for the session, shared with the tests' subprocesses (which
# set JAX_ENABLE_X64 too, so their programs are the same): each large planner program is then
# compiled once, not once per process.
import tempfile  # noqa: E402

COMPILE_CACHE = os.environ.setdefault("JAXVIS_TEST_COMPILE_CACHE", tempfile.mkdtemp(prefix="jaxvis-jit-"))
jax.config.update("jax_compilation_cache_dir", COMPILE_CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
SUBPROCESS_ENV = dict(os.environ, JAX_ENABLE_X64="1", JAX_COMPILATION_CACHE_DIR=COMPILE_CACHE,
                      JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="1", JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
SUBPROCESS_ENV.pop("XLA_FLAGS", None)

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

import jaxvis as jv  # noqa: E402

# JIT compilation makes the first example slow, so no per-example deadline. Set
# JAXVIS_HYPOTHESIS_PROFILE=thorough to explore many more examples.
settings.register_profile(
    "fast", deadline=None, max_examples=30, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "thorough", deadline=None, max_examples=1000, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("JAXVIS_HYPOTHESIS_PROFILE", "fast"))


# --------------------------------------------------------------------------- numpy references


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


def np_dh_frames(robot: jv.Robot, q) -> np.ndarray:
    """Standard DH frames ``(n + 1, 4, 4)``: ``T_base``, ``T_base A_1``, ... (no tool).

    ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with ``theta_i = q_i + offset_i``,
    multiplied out as four explicit 4x4 matrices.
    """
    q = np.asarray(q, dtype=np.float64)
    d = np.asarray(robot.d, dtype=np.float64)
    a = np.asarray(robot.a, dtype=np.float64)
    off = np.asarray(robot.offset, dtype=np.float64)
    T = np.asarray(robot.T_base, dtype=np.float64)
    frames = [T]
    for i, alpha in enumerate(robot.alpha):
        A = np_rz(q[i] + off[i]) @ np_trans(0, 0, d[i]) @ np_trans(a[i], 0, 0) @ np_rx(alpha)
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


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="session")
def crs():
    return jv.robots.crs_a465()


@pytest.fixture(scope="session")
def puma():
    return jv.robots.puma560()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
