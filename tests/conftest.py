"""Shared test setup: float64 everywhere by default, one compilation cache, the hypothesis
profile, fixtures. The references the tests compare against live in ``helpers.py``."""

from __future__ import annotations

import os

import jax

jax.config.update("jax_enable_x64", True)

# One persistent compilation cache for the session, shared with the tests' subprocesses (which
# set JAX_ENABLE_X64 too, so their programs are the same): each large planner program is then
# compiled once, not once per process.
import shutil  # noqa: E402
import tempfile  # noqa: E402

_OWN_CACHE = "JAXVIS_TEST_COMPILE_CACHE" not in os.environ  # made here, not inherited or given
if _OWN_CACHE:  # (xdist's workers inherit the controller's)
    os.environ["JAXVIS_TEST_COMPILE_CACHE"] = tempfile.mkdtemp(prefix="jaxvis-jit-")
COMPILE_CACHE = os.environ["JAXVIS_TEST_COMPILE_CACHE"]
# The command line's own cache (jaxvis.batch.compile_cache), for the CLI tests run in this
# process and in subprocesses: the session's, never the user's.
os.environ["JAXVIS_COMPILE_CACHE"] = COMPILE_CACHE
jax.config.update("jax_compilation_cache_dir", COMPILE_CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)

import ctypes  # noqa: E402
import ctypes.util  # noqa: E402
import gc  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

import jaxvis as jv  # noqa: E402
from jaxvis.batch.pool import forget_built  # noqa: E402

# JIT compilation makes the first example slow, so no per-example deadline. Set
# JAXVIS_HYPOTHESIS_PROFILE=thorough to explore many more examples.
settings.register_profile(
    "fast", deadline=None, max_examples=30, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "thorough", deadline=None, max_examples=1000, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("JAXVIS_HYPOTHESIS_PROFILE", "fast"))


# --------------------------------------------------------------------------- fixtures


_LIBC_PATH = ctypes.util.find_library("c")
_LIBC = ctypes.CDLL(_LIBC_PATH) if _LIBC_PATH else None


@pytest.fixture(scope="module", autouse=True)
def _release_programs():
    """After each test file, its programs go: a worker runs a few dozen files, and the
    executables they compiled (a scene planner's are hundreds of MB, plus the compiler's freed
    arenas) otherwise stay to the end; a CI worker died late in a run with the machine's memory
    near full. A later file that needs one loads it from the session's compilation cache."""
    yield
    forget_built()
    jax.clear_caches()
    gc.collect()
    if _LIBC is not None and hasattr(_LIBC, "malloc_trim"):  # glibc: give freed arenas back
        _LIBC.malloc_trim(0)


@pytest.fixture(scope="session")
def crs():
    return jv.robots.crs_a465()


@pytest.fixture(scope="session")
def puma():
    return jv.robots.puma560()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def pytest_unconfigure(config):
    # The session's cache goes with the session: removed by the process that made it (the
    # xdist controller, or the one process), never by a worker or a caller who gave the path.
    if _OWN_CACHE and not hasattr(config, "workerinput"):
        shutil.rmtree(COMPILE_CACHE, ignore_errors=True)
