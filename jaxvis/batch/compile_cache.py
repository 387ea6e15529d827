"""The command line's persistent caches: a planner traced and compiled once is loaded, not
traced and compiled again, by the next ``jaxvis`` process on this machine.

Compilation takes most of a first call's time (on a 2-core 2.0 GHz machine, about 90 s of
XLA compilation for ``plan_batch``'s four programs, beside 30 s of tracing), and every
``jaxvis`` command is a new process. JAX can keep compiled executables on disk, keyed by the
program, the jaxlib version, the XLA flags and the device topology, so a loaded executable is
the one that would have been compiled, and results are bitwise the same with or without it.
With the cache, ``jaxvis demo`` went from 133 s to 44 s on that machine the second time, and
wrote the same report byte for byte.

Compilation is only half of a second run's cost: JAX traces every program in Python before it
can look a compiled one up (the planner's servo stage alone takes 12 s to trace here, the
whole ``jaxvis plan`` 17 s of tracing and lowering against 5 s of loading its executables). So
beside JAX's cache, ``enable`` keeps each batch and command-line program's traced form
(``jax.export``: StableHLO, serialized) under ``DIR/traced``, keyed by the program's name, its
arguments' tree (static settings included) and types, the jaxvis sources, the JAX version and
the platform. A later process deserializes it instead of tracing (milliseconds), and JAX's
cache then gives the executable; the results are bitwise those of ``jax.jit`` (a test holds
them to it). The paper's ``jaxvis plan`` went from 26 s to 8 s the second time.

The library itself never turns the caches on (a program that imports jaxvis keeps JAX's
settings and traces as usual); ``enable`` is what the command line calls, and what a script
may call too.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import os
import pickle
import threading
import warnings
from pathlib import Path

import jax

#: The environment variable that chooses the directory (``off`` turns the cache off).
ENV = "JAXVIS_COMPILE_CACHE"
#: Least recently used entries go once the directory passes this size (``jaxvis demo``, a
#: study and ``jaxvis plan`` left 7.4 MB; each new static setting adds its programs).
MAX_BYTES = 2 * 1024**3
_OFF = ("", "0", "off", "false", "no", "none")
#: Traced programs kept (``DIR/traced``), oldest first out past this size (the paper's planner
#: is 0.65 MB, a study's four stages about 3 MB).
TRACED_MAX_BYTES = 512 * 1024**2
#: Where traced programs are kept in this process (``None``: off, every program traces).
_traced_dir: Path | None = None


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
    global _traced_dir
    _traced_dir = path / "traced" if importlib.util.find_spec("flatbuffers") else None  # jax.export's format
    if jax.config.jax_compilation_cache_max_size < 0 and importlib.util.find_spec("filelock"):
        # JAX evicts by file locks; without the package (a dependency of jaxvis) it would
        # refuse every entry, so the directory then grows without bound instead.
        jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    return path


def disable_traced() -> None:
    """Trace every program again in this process (the compiled ones stay cached)."""
    global _traced_dir
    _traced_dir = None


_SOURCES: list = []


def _sources_digest() -> str:
    """A digest of the installed jaxvis sources: a traced program is only reused by the code
    that traced it."""
    if not _SOURCES:
        root = Path(__file__).resolve().parents[1]
        h = hashlib.sha256()
        for f in sorted(root.rglob("*")):
            if f.suffix in (".py", ".json") and f.is_file():
                h.update(str(f.relative_to(root)).encode())
                h.update(f.read_bytes())
        _SOURCES.append(h.hexdigest())
    return _SOURCES[0]


def _spec(x) -> jax.ShapeDtypeStruct:
    t = jax.typeof(x)
    return jax.ShapeDtypeStruct(t.shape, t.dtype, weak_type=t.weak_type)


class Program:
    """``jax.jit(fn)`` whose traced form is kept on disk while ``enable`` is on: a call with
    new argument types loads ``DIR/traced/<key>`` (or traces, exports and stores it), then
    runs it jitted; with the cache off it is ``jax.jit(fn)``. ``name`` must tell apart every
    function it is given (closed-over settings included). Safe across threads and processes:
    files are written whole, then renamed; an unreadable one is traced anew."""

    def __init__(self, name: str, fn):
        self.name, self.fn = name, fn
        self.jitted = jax.jit(fn)
        self._loaded: dict = {}
        self._lock = threading.Lock()

    def __call__(self, *args):
        folder = _traced_dir
        if folder is None:
            return self.jitted(*args)
        leaves, tree = jax.tree_util.tree_flatten(args)
        specs = tuple(_spec(x) for x in leaves)
        key = (tree, specs)
        hit = self._loaded.get(key)
        if hit is None:
            with self._lock:
                hit = self._loaded.get(key)
                if hit is None:
                    hit = self._loaded[key] = self._load(folder, tree, specs)
        call, out_tree = hit
        if call is None:  # this program could not be exported: traced as usual
            return self.jitted(*args)
        return jax.tree_util.tree_unflatten(out_tree, call(*leaves))

    def _digest(self, tree, specs) -> str:
        h = hashlib.sha256()
        for part in (self.name, _sources_digest(), jax.__version__, importlib.metadata.version("jaxlib"),
                     str(jax.config.jax_enable_x64), jax.default_backend(), os.environ.get("XLA_FLAGS", ""),
                     str(tree), repr([(s.shape, str(s.dtype), s.weak_type) for s in specs])):
            h.update(str(part).encode())
            h.update(b"\0")
        return h.hexdigest()

    def _load(self, folder: Path, tree, specs):
        path = folder / f"{self.name.split('(')[0][:40].strip().replace(' ', '_')}-{self._digest(tree, specs)}.bin"
        try:
            blob, out_tree = pickle.loads(path.read_bytes())
            exported = jax.export.deserialize(bytearray(blob))
            os.utime(path)  # recently used: kept longest
            return jax.jit(exported.call), out_tree
        except FileNotFoundError:
            pass
        except Exception:  # a partial or stale file: trace anew and replace it
            pass
        box = {}

        def flat(*leaves):
            out = self.fn(*jax.tree_util.tree_unflatten(tree, leaves))
            out_leaves, box["tree"] = jax.tree_util.tree_flatten(out)
            return out_leaves

        try:
            exported = jax.export.export(jax.jit(flat))(*specs)
            blob = exported.serialize()
        except Exception as e:  # a program JAX cannot export (a host callback, say): no traced cache
            warnings.warn(f"jaxvis: {self.name} is traced anew each run ({type(e).__name__}: {e})", stacklevel=3)
            return None, None
        try:
            folder.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f"{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
            tmp.write_bytes(pickle.dumps((bytes(blob), box["tree"])))
            os.replace(tmp, path)
            _evict(folder)
        except OSError:
            pass  # a read-only cache still serves what it holds
        return jax.jit(exported.call), box["tree"]


def _evict(folder: Path, max_bytes: int = TRACED_MAX_BYTES) -> None:
    """Least recently used traced programs go once ``folder`` passes ``max_bytes``."""
    files = []
    for f in folder.glob("*.bin"):
        try:
            st = f.stat()
            files.append((st.st_mtime, st.st_size, f))
        except OSError:
            continue
    total = sum(size for _, size, _ in files)
    for _, size, f in sorted(files, key=lambda e: e[0]):
        if total <= max_bytes:
            break
        try:
            f.unlink()
            total -= size
        except OSError:
            pass
