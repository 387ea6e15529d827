"""Shared benchmark plumbing: environment facts, warm-up, timed repeats, JSON output."""

from __future__ import annotations

import json
from pathlib import Path


def environment() -> dict:
    """Device kind, versions, CPU model and git revision, recorded with every result (``jaxvis.bench``)."""
    from jaxvis.bench import environment as env

    return env()


def measure(fn, *args, repeats: int = 7) -> dict:
    """Compile (timed apart), warm up once, then time ``repeats`` calls to completion (``jaxvis.bench``)."""
    from jaxvis.bench import measure as m

    out = m(fn, *args, repeats=repeats)
    out.pop("_compiled")
    return out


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
