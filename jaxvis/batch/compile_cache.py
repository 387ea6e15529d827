"""The command line's persistent compilation cache: a planner compiled once is loaded, not
compiled again, by the next ``jaxvis`` process on this machine.

Compilation takes most of a first call's time (on a 2-core 2.0 GHz machine, about 90 s of
XLA compilation for ``plan_batch``'s four programs, beside 30 s of tracing), and every
``jaxvis`` command is a new process. JAX can keep compiled executables on disk, keyed by the
program, the jaxlib version, the XLA flags and the device topology, so a loaded executable is
the one that would have been compiled, and results are bitwise the same with or without it.
With the cache, ``jaxvis demo`` went from 133 s to 44 s on that machine the second time, and
wrote the same report byte for byte.

The library itself never turns the cache on (a program that imports jaxvis keeps JAX's
settings); ``enable`` is what the command line calls, and what a script may call too.
"""

from __future__ import annotations

import importlib.util
import os
import warnings
from pathlib import Path

import jax

#: The environment variable that chooses the directory (``off`` turns the cache off).
ENV = "JAXVIS_COMPILE_CACHE"
#: Least recently used entries go once the directory passes this size (``jaxvis demo``, a
#: study and ``jaxvis plan`` left 7.4 MB; each new static setting adds its programs).
MAX_BYTES = 2 * 1024**3
_OFF = ("", "0", "off", "false", "no", "none")


def default_dir() -> Path:
    """``$XDG_CACHE_HOME/jaxvis/jit``, or ``~/.cache/jaxvis/jit``."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jaxvis" / "jit"


def enable(path: str | os.PathLike | None = None) -> Path | None:
    """Turn JAX's persistent compilation cache on for this process; returns its directory, or
    ``None`` where it stays off. Call it before the first compilation.

    The directory is ``path``, else ``$JAXVIS_COMPILE_CACHE`` (``off`` turns the cache off),
    else a directory JAX was already given (``JAX_COMPILATION_CACHE_DIR``), else
    ``default_dir()``. A directory that cannot be created gives a warning and no cache: a
    cache is never a reason for a command to fail.
    """
    if path is None:
        env = os.environ.get(ENV)
        if env is not None and env.strip().lower() in _OFF:
            return None
        if env is None and jax.config.jax_compilation_cache_dir:
            return Path(jax.config.jax_compilation_cache_dir)
        path = env or default_dir()
    path = Path(path).expanduser()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        warnings.warn(f"jaxvis: no compilation cache ({path}: {e.strerror}); every run compiles anew "
                      f"(set {ENV} to a writable directory, or to 'off')", stacklevel=2)
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    if jax.config.jax_compilation_cache_max_size < 0 and importlib.util.find_spec("filelock"):
        # JAX evicts by file locks; without the package (a dependency of jaxvis) it would
        # refuse every entry, so the directory then grows without bound instead.
        jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    return path
