"""Shared benchmark plumbing: environment facts, warm-up, timed repeats, JSON output."""

from __future__ import annotations

import json
import platform
import subprocess
import time
from pathlib import Path

import jax
import numpy as np


def environment() -> dict:
    """Device kind, versions, CPU model and git revision, recorded with every result."""
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        rev = "unknown"
    import jaxlib

    dev = jax.devices()[0]
    return {
        "device": dev.device_kind,
        "platform": dev.platform,
        "device_count": jax.device_count(),
        "cpu": cpu,
        "cpu_count": __import__("os").cpu_count(),
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "git_revision": rev,
    }


def measure(fn, *args, repeats: int = 7) -> dict:
    """Compile (timed apart), warm up once, then time ``repeats`` calls to completion."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    times = np.asarray(times)
    return {
        "compile_s": compile_s,
        "median_s": float(np.median(times)),
        "min_s": float(times.min()),
        "max_s": float(times.max()),
        "repeats": repeats,
    }


def results_path(name: str, cpu_devices: int = 1) -> str:
    """``benchmarks/results/<name>.json``, or ``<name>_<N>dev.json`` for N CPU devices."""
    return f"benchmarks/results/{name}{'' if cpu_devices == 1 else f'_{cpu_devices}dev'}.json"


def write_json(path, payload: dict) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2))


def table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """Plain-text table; ``columns`` = (key, header, format)."""
    head = "  ".join(f"{h:>14}" for _, h, _ in columns)
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append("  ".join(f"{format(r[k], f) if f else r[k]:>14}" for k, _, f in columns))
    return "\n".join(lines)
