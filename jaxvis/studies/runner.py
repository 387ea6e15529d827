"""Studies on disk: many random tasks planned in chunks, one Parquet file per chunk, resumable.

Layout of a study directory ``DIR``::

    DIR/_manifest.json              what the study is (configuration, its hash), versions,
                                    devices, processes, which chunks are complete
    DIR/results/chunk-000000.parquet   one row per scenario (``COLUMNS``)
    DIR/results/v003-chunk-000000.parquet   (a sweep: value 3 of the swept parameter)

``pandas.read_parquet(DIR / "results")`` (or ``pyarrow.parquet.read_table``) reads the whole
study: names starting with ``.`` or ``_`` (temporary files, the manifest) are skipped.

Guarantees:

* Results depend only on the configuration, ``n`` and ``seed``: scenarios are generated
  and planned in calls of fixed shapes (``scenarios.GEN_BLOCK``, ``COMPUTE_BLOCK``) that every
  device runs with the same program, so the rows are bitwise identical whatever ``chunk``, the
  device count or the process count (tests/studies/test_runner.py checks all three).
* Every file is written to a temporary name in the same directory and renamed when complete
  (``os.replace``, atomic), so an interrupted or killed run, or a full disk, leaves complete
  files only; a rerun with ``resume=True`` skips the chunks whose file exists and redoes
  the rest, so no row is lost or duplicated. The files are the record; the manifest's list is
  refreshed after every chunk.
* Several processes (``jax.distributed``) share a study: process ``p`` of ``P`` takes chunks
  ``k`` with ``k % P == p`` and writes its own files into the same directory.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import platform
import socket
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis.analysis.refine import RefineConfig
from jaxvis.batch.certify import certify_batch
from jaxvis.batch.check import check_batch
from jaxvis.batch.plan import plan_batch
from jaxvis.batch.refine import refine_batch
from jaxvis.planning.problem import validate
from jaxvis.studies import clutter, scenarios
from jaxvis.studies import config as studyconfig
from jaxvis.studies.config import ConfigError
from jaxvis.studies.results import MANIFEST, RESULTS, StudyError, completed, read_manifest, summarize
from jaxvis.studies.rows import CERTIFY_COLUMNS, COLUMNS, REFINE_COLUMNS, SCENE_COLUMNS, table

FORMAT = "jaxvis-study/1"
#: ``plan_batch`` block used by studies: fixed, so results do not depend on ``chunk``.
COMPUTE_BLOCK = 256

@dataclasses.dataclass(frozen=True)
class Sweep:
    """Vary one configuration value over ``values`` on the same scenarios (``SWEEPABLE``)."""

    param: str
    values: tuple

    def __post_init__(self):
        if self.param not in studyconfig.SWEEPABLE:
            raise ConfigError(f"sweep: cannot sweep {self.param!r}; sweepable values: {list(studyconfig.SWEEPABLE)}")
        vals = tuple(float(v) for v in self.values)
        if not vals:
            raise ConfigError("sweep: needs at least one value")
        if not all(np.isfinite(vals)) and self.param != "blend":
            raise ConfigError(f"sweep: {self.param} values must be finite, got {list(vals)}")
        if self.param in studyconfig.STATIC_PLAN and not all(v == int(v) and v >= 1 for v in vals):
            raise ConfigError(f"sweep: {self.param} takes whole numbers >= 1, got {list(vals)}")
        object.__setattr__(self, "values", vals)


def study_tasks(out, ids) -> tuple:
    """Tasks ``ids`` of the study in ``out`` as it ran them: ``(robot, camera, plan config,
    Scenario with a leading axis len(ids))``, from its manifest's configuration and seed (a
    task is the same draw whatever else is drawn with it). ``StudyError`` for ids outside it."""
    m = read_manifest(out)
    ids = [int(i) for i in ids]
    bad = [i for i in ids if not 0 <= i < m["n"]]
    if bad:
        raise StudyError(f"{out}: task id(s) {bad} outside the study's [0, {m['n']})")
    models = studyconfig.build(m["config"])
    parts = [scenarios.random(models.robot, models.camera, 1, m["seed"], i, **models.scenario_options) for i in ids]
    scs = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *parts)
    return models.robot, models.camera, models.plan, clutter.with_clutter(models.robot, scs, ids, m["seed"], models.scene)


def parse_values(text: str) -> tuple:
    """``"0,5,10"`` (a list) or ``"0:40:9"`` (``start:stop:count``, both ends included)."""
    try:
        if ":" in text:
            a, b, c = text.split(":")
            count = int(c)
            if count < 1:
                raise ValueError
            return tuple(float(x) for x in np.linspace(float(a), float(b), count))
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"sweep: --values must be 'a,b,c' or 'start:stop:count', got {text!r}") from None


def _versions() -> dict:
    from importlib.metadata import version

    import jax
    import jaxlib
    import pyarrow

    return {"jaxvis": version("jaxvis"), "jax": jax.__version__, "jaxlib": jaxlib.__version__, "numpy": np.__version__,
            "pyarrow": pyarrow.__version__, "python": platform.python_version()}


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _write_atomic(path: Path, write) -> None:
    """``write(tmp_path)`` then rename onto ``path``; on any failure the temporary file goes."""
    tmp = path.with_name(f".{path.name}.{socket.gethostname()}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _write_json(path: Path, obj) -> None:
    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=1, sort_keys=True)
            f.flush()
            os.fsync(f.fileno())

    _write_atomic(path, write)


def unit_name(chunk_index: int, value_index: int | None) -> str:
    stem = f"chunk-{chunk_index:06d}.parquet"
    return stem if value_index is None else f"v{value_index:03d}-{stem}"


def _identity(n: int, seed: int, resolved: dict, sweep: Sweep | None, refine, certify: bool) -> dict:
    ident = {
        "format": FORMAT, "kind": "sweep" if sweep else "study", "n": int(n), "seed": int(seed), "config": resolved,
        "sweep": None if sweep is None else {"param": sweep.param, "values": list(sweep.values)},
    }
    if refine is not None or certify:  # absent otherwise: plain studies keep their identity
        ident["postprocess"] = {"refine": None if refine is None else dataclasses.asdict(refine),
                                "certify": bool(certify)}
    return ident


def _differences(a, b, prefix="") -> list:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _differences(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b or (a != a and b != b) else [f"{prefix[:-1]}: {a!r} -> {b!r}"]


def _prepare_dir(out: Path, ident: dict, digest: str, chunk, resume: bool, process_index: int) -> int:
    """Create or check the study directory; returns the chunk size to use."""
    mpath = out / MANIFEST
    if mpath.exists():
        m = json.loads(mpath.read_text())
        old = {k: m.get(k) for k in set(ident) | ({"postprocess"} & set(m))}
        if m.get("config_hash") != digest:
            diffs = _differences(old, ident)
            raise StudyError(
                f"{out} holds a different study (config hash {str(m.get('config_hash'))[:12]}, this one {digest[:12]}); "
                f"it differs in: {'; '.join(diffs[:6]) or 'format'}. Choose another --out (or remove that directory)."
            )
        if not resume and process_index == 0 and (m.get("completed") or completed(out)):
            raise StudyError(
                f"{out} already holds this study ({len(completed(out))} of {m['units']} files done); "
                "pass --resume to continue it, or choose another --out"
            )
        if chunk is not None and int(chunk) != m["chunk"]:
            raise StudyError(f"--resume: {out} was started with --chunk {m['chunk']}; resume with the same chunk (or omit it)")
        return int(m["chunk"])
    if resume:
        raise StudyError(f"--resume: {out} holds no study (no {MANIFEST}); start it without --resume")
    if completed(out):
        raise StudyError(f"{out}/{RESULTS} holds result files but no {MANIFEST}; choose another --out")
    return 10_000 if chunk is None else int(chunk)


def _variant(models: studyconfig.Models, resolved: dict, sweep: Sweep | None, j: int | None):
    """Camera and PlanConfig for sweep value ``j`` (a traced leaf reuses the compiled planner; a
    ``STATIC_PLAN`` value compiles its own, once)."""
    cam, cfg = models.camera, models.plan
    if sweep is None:
        return cam, cfg
    v = sweep.values[j]
    if sweep.param in ("fov_scale", "focal_mm"):
        return studyconfig.camera(resolved, **{sweep.param: v}), cfg
    if sweep.param in studyconfig.COEFFICIENTS:
        return studyconfig.camera(resolved, coefficient=(sweep.param, v)), cfg
    return cam, studyconfig.with_value(cfg, sweep.param, v)


def _process() -> tuple[int, int]:
    import jax

    return jax.process_index(), jax.process_count()


def run(out, n: int, seed: int = 0, chunk: int | None = None, config=None, resume: bool = False,
        progress: bool = True, sweep: Sweep | None = None, devices=None, log=print, refine=None,
        certify: bool = False) -> dict | None:
    """Run (or resume) a study of ``n`` random tasks from ``seed`` into directory ``out``.

    ``config``: a resolved dict, a dict of overrides, a TOML path, or None (defaults; see
    ``jaxvis.studies.config``). ``chunk``: scenarios per result file (default 10,000; a resumed
    study keeps its own). ``sweep``: plan the same tasks once per value of a traced setting.
    ``devices``: the local devices to use (default: all; results do not depend on it).
    ``refine``: a ``jaxvis.RefineConfig``: every plan is also refined (``REFINE_COLUMNS``);
    ``certify``: the final plans are certified between samples (``CERTIFY_COLUMNS``). Both are
    part of the study's identity.
    Returns the summary (``summarize``) when every chunk is complete, else None (other
    processes still working). Raises ``ConfigError`` / ``StudyError`` before any computation.
    """
    if refine is not None and not isinstance(refine, RefineConfig):
        raise ConfigError(f"study: refine must be a jaxvis.RefineConfig or None, got {refine!r}")

    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ConfigError(f"study: n must be an int >= 1, got {n!r}")
    if not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**32:
        raise ConfigError(f"study: seed must be an int in [0, 2**32), got {seed!r}")
    if chunk is not None and (not isinstance(chunk, (int, np.integer)) or chunk < 1):
        raise ConfigError(f"study: chunk must be an int >= 1, got {chunk!r}")
    if isinstance(config, (str, os.PathLike)):
        resolved = studyconfig.load(config)
    else:
        resolved = studyconfig.resolve(config)
    models = studyconfig.build(resolved)
    ident = _identity(n, seed, resolved, sweep, refine, certify)
    digest = studyconfig.digest(ident)
    out = Path(out)
    p, P = _process()
    if p == 0:
        out.mkdir(parents=True, exist_ok=True)
        chunk = _prepare_dir(out, ident, digest, chunk, resume, p)
    else:
        chunk = _wait_for_manifest(out, digest, chunk)
    n_chunks = -(-n // chunk)
    values = [None] if sweep is None else list(range(len(sweep.values)))
    units = n_chunks * len(values)
    (out / RESULTS).mkdir(parents=True, exist_ok=True)
    import jax

    manifest = {
        **ident, "config_hash": digest, "chunk": chunk, "chunks": n_chunks, "units": units,
        "columns": {**COLUMNS, **(REFINE_COLUMNS if refine is not None else {}),
                    **(CERTIFY_COLUMNS if certify else {}), **(SCENE_COLUMNS if models.scene is not None else {})}, "versions": _versions(),
        "devices": {"platform": jax.devices()[0].platform,
                    "local_devices": jax.local_device_count() if devices is None else len(list(devices)),
                    "processes": P},
        "created": _now(),
    }
    mpath = out / MANIFEST
    if mpath.exists():
        manifest["created"] = json.loads(mpath.read_text()).get("created", manifest["created"])

    def refresh():
        done = completed(out)
        _write_json(mpath, {**manifest, "completed": done, "complete": len(done) == units, "updated": _now()})

    if p == 0:
        refresh()
    mine = [k for k in range(n_chunks) if k % P == p]
    _remove_stale(out, set(mine))
    # Validate every variant once before any long computation (host edge, names the field).
    shape = scenarios.template(models.robot, **models.scenario_options)
    variants = {j: _variant(models, resolved, sweep, j) for j in values}  # built once (a lens: host work)
    for cam_j, cfg_j in variants.values():
        validate(models.robot, cam_j, shape, cfg_j)
    done = set(completed(out))
    rows_of = {k: min(n, (k + 1) * chunk) - k * chunk for k in mine}
    todo_rows = sum(rows_of[k] for k in mine) * len(values)
    done_rows = sum(rows_of[k] for k in mine for j in values if unit_name(k, j) in done)
    bar = _bar(todo_rows, done_rows, progress, f"{'sweep' if sweep else 'study'}" + (f" [{p}/{P}]" if P > 1 else ""))
    bar.set_postfix_str("first chunk compiles the planner (about a minute)")
    try:
        for k in mine:
            todo = [j for j in values if unit_name(k, j) not in done]
            if not todo:
                continue
            lo, hi = k * chunk, min(n, (k + 1) * chunk)
            smp = scenarios.sample(models.robot, models.camera, hi - lo, seed, lo, devices, **models.scenario_options)
            smp = type(smp)(*jax.tree_util.tree_map(np.asarray, tuple(smp)))
            smp = smp._replace(scenario=clutter.with_clutter(models.robot, smp.scenario, np.arange(lo, hi), seed,
                                                             models.scene))
            for j in todo:
                cam_j, cfg_j = variants[j]
                plans = plan_batch(models.robot, cam_j, smp.scenario, cfg_j, chunk=COMPUTE_BLOCK, devices=devices)
                refined = certs = None
                if refine is not None:
                    refined = refine_batch(models.robot, cam_j, smp.scenario, plans, cfg_j, refine,
                                           chunk=COMPUTE_BLOCK, devices=devices)
                if certify:
                    certs = certify_batch(models.robot, cam_j, smp.scenario, plans if refined is None else refined.plan,
                                          cfg_j, chunk=COMPUTE_BLOCK, devices=devices)
                checks = None
                if models.scene is not None:  # the scene's margins and the failures' causes
                    checks = check_batch(models.robot, cam_j, smp.scenario, plans, cfg_j, chunk=COMPUTE_BLOCK, devices=devices)
                swept = None if sweep is None else (j, sweep.param, sweep.values[j])
                rows = table(np.arange(lo, hi), plans, smp, cfg_j, refined, certs, swept, checks)
                _write_parquet(out / RESULTS / unit_name(k, j), rows)
                refresh()
                bar.set_postfix_str("")
                bar.update(hi - lo)
    finally:
        bar.close()
    refresh()
    if len(completed(out)) < units:
        log(f"{out}: {len(completed(out))} of {units} result files complete (other processes still running); "
            f"`jaxvis report {out}` once they finish")
        return None
    return summarize(out)


def _remove_stale(out: Path, mine: set) -> None:
    """Temporary files of this process's chunks left by a killed run (nobody else writes them)."""
    for tmp in (out / RESULTS).glob(".*.tmp"):
        try:
            k = int(tmp.name.split("chunk-", 1)[1][:6])
        except (IndexError, ValueError):
            continue
        if k in mine:
            tmp.unlink(missing_ok=True)


def _wait_for_manifest(out: Path, digest: str, chunk, timeout_s: float = 300.0) -> int:
    """Processes other than 0 wait for process 0 to create (or check) the manifest."""
    import time

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        try:
            m = json.loads((out / MANIFEST).read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            time.sleep(0.2)
            continue
        if m.get("config_hash") != digest:
            raise StudyError(f"{out} holds a different study (config hash {str(m.get('config_hash'))[:12]})")
        return int(m["chunk"])
    raise StudyError(f"{out}: process 0 did not create {MANIFEST} within {timeout_s:.0f} s")


def _write_parquet(path: Path, rows) -> None:
    import pyarrow.parquet as pq

    def write(tmp):
        pq.write_table(rows, tmp, compression="zstd")
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())

    try:
        _write_atomic(path, write)
    except OSError as e:
        raise StudyError(f"writing {path.name} failed ({e}); the complete files are kept: rerun with --resume") from e


def _bar(total: int, initial: int, enabled: bool, desc: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="scen", unit_scale=True, smoothing=0.1,
                dynamic_ncols=True, disable=not enabled)


def sweep(out, param: str, values, n: int, seed: int = 0, **kwargs) -> dict | None:
    """``run`` with ``Sweep(param, values)``: the same tasks planned once per value."""
    return run(out, n, seed, sweep=Sweep(param, tuple(values)), **kwargs)
