"""The batch host edge: validation, fixed-shape blocks sent round-robin to the local devices,
and the one cache of jitted batch programs (``plan_batch``, ``refine_batch``, ``certify_batch``,
``scenarios.sample``, ``sensitivity.analyze``, the paper's and the CLI's programs).

Every device runs the same single-device executable on the same block shape, so an item's
result is bitwise the same whatever the device count, the batch or its neighbours in it (a
program partitioned over several devices is compiled differently and rounds differently).
"""

from __future__ import annotations

import collections

import jax
import numpy as np

from jaxvis.planning.problem import validate

#: Items per call are a multiple of this (a multiple of every CPU/GPU vector width).
BLOCK = 64


def block_size(chunk, who: str) -> int:
    """``chunk`` rounded up to a whole number of ``BLOCK``s (``ValueError`` naming ``who``)."""
    if not isinstance(chunk, (int, np.integer)) or isinstance(chunk, bool) or chunk < 1:
        raise ValueError(f"{who}: chunk must be an int >= 1, got {chunk!r}")
    return -(-int(chunk) // BLOCK) * BLOCK


def local_devices(devices, who: str) -> list:
    """``devices`` as a list (default: every local device); ``ValueError`` naming ``who`` if empty."""
    devs = list(jax.local_devices() if devices is None else devices)
    if not devs:
        raise ValueError(f"{who}: devices is empty")
    return devs


def prepare(robot, cam, scenarios, cfg, chunk, who: str):
    """What every batch entry point does first: ``validate`` (a ``ValueError`` naming the field,
    before any tracing), the block size, and the scenarios as numpy in the robot's dtype.
    Returns ``(chunk, scenarios, dtype)``."""
    validate(robot, cam, scenarios, cfg)
    chunk = block_size(chunk, who)
    dt = robot.dtype
    return chunk, jax.tree_util.tree_map(lambda x: np.asarray(x, dtype=dt), scenarios), dt


def take(tree, idx):
    """Rows ``idx`` of every leaf, as numpy."""
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[idx], tree)


def pad(tree, size: int):
    """Pad the leading axis to ``size`` by repeating the first row (results are discarded)."""
    def one(x):
        x = np.asarray(x)
        if x.shape[0] == size:
            return x
        return np.concatenate([x, np.repeat(x[:1], size - x.shape[0], axis=0)])
    return jax.tree_util.tree_map(one, tree)


def unpad(tree, n: int):
    """The first ``n`` rows of every leaf, as numpy (waits for a device result)."""
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[:n], tree)


def concat(trees):
    """Leaves of ``trees`` concatenated along the leading axis (numpy)."""
    return jax.tree_util.tree_map(lambda *x: np.concatenate(x), *trees)


def _in_dtype(tree, dt):
    """Floating leaves (and Python floats) in ``dt``: a Python float would otherwise become a
    strong float64 array under ``jax_enable_x64`` and promote a float32 computation in places."""
    def one(x):
        a = np.asarray(x)
        return a.astype(dt) if np.issubdtype(a.dtype, np.floating) else a
    return jax.tree_util.tree_map(one, tree)


#: Programs kept by ``built_once``: each holds its executables (a scene planner's are hundreds
#: of MB), so a long session sweeping static settings (schemes, samples, scene sizes) keeps the
#: most recently used ones, not all it ever built.
BUILT_MAX = 16
_BUILT: collections.OrderedDict = collections.OrderedDict()


def built_once(key, build):
    """``build()`` the first time ``key`` is asked for, the same object after: the one cache of
    jitted programs. Batch programs are keyed by the tree structure of their static settings
    (``jax.tree_util.tree_structure``), so repeated calls, and sweeps of traced numbers, reuse
    the functions and so their executables. The ``BUILT_MAX`` most recently used are kept; an
    older one is built again when asked for (its executables then come from the compilation
    cache where one is on, ``batch.compile_cache``)."""
    hit = _BUILT.get(key)
    if hit is None:
        hit = _BUILT[key] = build()
        while len(_BUILT) > BUILT_MAX:
            _BUILT.popitem(last=False)
    else:
        _BUILT.move_to_end(key)
    return hit


def forget_built() -> None:
    """Drop every program ``built_once`` keeps (and so their executables, once nothing else
    holds them)."""
    _BUILT.clear()


class Pool:
    """One host thread per device, each issuing that device's calls, so the first call's
    compilation (one per device) runs in parallel too; the calls return at once (async
    dispatch). ``robot, cam, cfg`` and any ``extra`` constants are placed on every device once.
    """

    def __init__(self, devs, robot, cam, cfg, *extra):
        from concurrent.futures import ThreadPoolExecutor

        self.devs, self.turn = devs, 0
        dt = robot.dtype
        consts = (robot, cam, _in_dtype(cfg, dt), *_in_dtype(extra, dt))
        self.consts = [jax.device_put(consts, d) for d in devs]
        self.threads = [ThreadPoolExecutor(1, thread_name_prefix=f"jaxvis-{d}") for d in devs]

    def next(self) -> int:
        self.turn += 1
        return (self.turn - 1) % len(self.devs)

    def submit(self, i: int, work, *args):
        """``work(call, *args)`` on device ``i``'s thread; ``call(fn, sc, *rest)`` runs
        ``fn(robot, cam, sc, cfg, *rest, *extra)`` there."""
        robot, cam, cfg, *extra = self.consts[i]

        def run():
            placed = jax.device_put(args, self.devs[i])
            return work(lambda fn, sc, *rest: fn(robot, cam, sc, cfg, *rest, *extra), *placed)

        return self.threads[i].submit(run)

    def map_rows(self, fn, rows, chunk: int, *trees) -> list:
        """``fn`` on ``rows`` of ``trees`` in blocks of ``chunk`` (the last one padded), round-robin
        over the devices; returns ``[(block rows, result)]`` with each result as numpy, unpadded
        (waiting for it)."""
        pending = []
        for lo in range(0, len(rows), chunk):
            sl = rows[lo:lo + chunk]
            args = [pad(take(t, sl), chunk) for t in trees]
            pending.append((sl, self.submit(self.next(), lambda call, *b: call(fn, *b), *args)))
        return [(sl, unpad(f.result(), len(sl))) for sl, f in pending]

    def close(self):
        for t in self.threads:
            t.shutdown()
