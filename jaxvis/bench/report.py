"""Reports of a ``jaxvis bench`` run: the markdown tables, the scaling PNG, the JSON file.

Host-side formatting of the result dict ``jaxvis.bench.run`` returns (no JAX here).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from jaxvis.bench import peers as bench_peers
from jaxvis.bench.workloads import UNITS


def _g(x, fmt=".3g"):
    return "–" if x is None else format(x, fmt)


def to_markdown(res: dict) -> str:
    """The run as markdown: rates by layout, latency, flops against the peak, scaling, targets, peers."""
    env = res["environment"]
    L = [f"{env['device']} ({env['cpu']}, {env['cpu_count']} cores), jax {env['jax']}, jaxlib {env['jaxlib']}, "
         f"numpy {env['numpy']}, python {env['python']}, git {env['git_revision']}, mode {res['mode']}; "
         f"median of {res['config']['repeats']} (min–max in brackets), compile apart.", ""]
    by = {(r["workload"], r["dtype"], r.get("devices", 1)): r for r in res["results"]}
    L += ["| workload | unit | devices | n | float32 | compile | float64 | compile |",
          "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    cell = lambda r: "–" if r is None else f"{r['rate']:.3g} ({r['rate_min']:.3g}–{r['rate_max']:.3g})"
    comp = lambda r: "–" if r is None else f"{r['compile_s']:.1f} s"
    for name, unit in UNITS.items():
        for d in sorted({k[2] for k in by if k[0] == name}):
            a, b = by.get((name, "float32", d)), by.get((name, "float64", d))
            ns = "/".join(f"{r['n']:,}" for r in (a, b) if r) or "–"
            L.append(f"| {name} | {unit} | {d} | {ns} | {cell(a)} | {comp(a)} | {cell(b)} | {comp(b)} |")
    p = next((r for r in res["results"] if r["workload"] == "plan" and "single_latency_s" in r), None)
    if p:
        L += ["", f"plan: one scenario `jit(plan)` {p['single_latency_s'] * 1e3:.1f} ms (compile "
              f"{p['single_compile_s']:.1f} s); status mix {p['status_mix']}"]
    peak = env.get("cpu_peak")
    L += ["", "| workload | dtype | devices | flops/unit (jaxpr) | transcendentals/unit | XLA flops/unit | GFLOP/s "
          "| % of peak |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in res["results"]:
        if "gflops" in r:
            frac = r.get("peak_fraction")
            L.append(f"| {r['workload']} | {r['dtype']} | {r.get('devices', 1)} | {r['flops_per_unit']:.0f} "
                     f"| {r['transcendentals_per_unit']:.0f} "
                     f"| {_g(r['xla_flops_per_unit'], '.0f')} | {r['gflops']:.1f} | {_g(None if frac is None else 100 * frac, '.1f')} |")
    if peak:
        L += ["", f"Peak: {peak['formula']} = {peak['float32_gflops']:.0f} GFLOP/s float32, "
              f"{peak['float64_gflops']:.0f} float64."]
    sizes = sorted({r["n"] for r in res["scaling"]})
    L += ["", "Scaling (float32, units/s, one device, `plan_batch` on all; batch = configurations, poses or "
          "scenarios):", "",
          "| workload | " + " | ".join(f"{n:,}" for n in sizes) + " |", "| --- |" + " --- |" * len(sizes)]
    for name in UNITS:
        cells = {r["n"]: ("skipped" if "skipped" in r else f"{r['rate']:.3g}") for r in res["scaling"] if r["workload"] == name}
        L.append(f"| {name} | " + " | ".join(cells.get(n, "–") for n in sizes) + " |")
    quick = " (quick mode: small batches, one device; the targets are for the full run)" if res["mode"] == "quick" else ""
    L += ["", f"Targets (float32){quick}: " + "; ".join(
        f"{t['workload']} {t['measured']:.3g} on {t.get('devices', 1)} device(s) "
        + ("at most" if t.get("ceiling") else "vs") + f" {t['target']:.3g}"
        + (f" ({t['relative_to']})" if "relative_to" in t else "") + " "
        f"({'met' if t['met'] else 'missed'})"
        for t in res["targets"])]
    if res.get("peers"):
        L += ["", bench_peers.to_markdown(res["peers"])]
    return "\n".join(L) + "\n"


def plot_scaling(res: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for name in UNITS:
        pts = [(r["n"], r["rate"]) for r in res["scaling"] if r["workload"] == name and "rate" in r]
        if pts:
            ax.plot(*zip(*pts), marker="o", label=f"{name} ({UNITS[name]})")
    ax.set(xscale="log", yscale="log", xlabel="batch size", ylabel="throughput (units/s)",
           title=f"jaxvis scaling, float32, {res['environment']['device']}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _clean(x):
    """JSON-ready copy of a result on the host: numpy scalars to Python, ``_private`` keys dropped."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items() if not k.startswith("_")}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    return x


def write(res: dict, json_path=None, markdown_path=None) -> list:
    """Write the JSON, the markdown and the scaling PNG (next to the first of them); returns the paths."""
    out = []
    if json_path:
        p = Path(json_path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(_clean(res), indent=2))
        out.append(p)
    if markdown_path:
        p = Path(markdown_path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(to_markdown(res))
        out.append(p)
    if out:
        png = out[0].with_name(out[0].stem + "_scaling.png")
        plot_scaling(res, png)
        out.append(png)
    return out


# --------------------------------------------------------------------------- the scripts' output


def results_path(name: str, cpu_devices: int = 1) -> str:
    """``benchmarks/results/<name>.json``, or ``<name>_<N>dev.json`` for N CPU devices."""
    return f"benchmarks/results/{name}{'' if cpu_devices == 1 else f'_{cpu_devices}dev'}.json"


def write_json(path, payload: dict) -> None:
    """``payload`` as indented JSON at ``path`` (its folder created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2))


def text_table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """Plain-text table; ``columns`` = (key, header, format)."""
    head = "  ".join(f"{h:>14}" for _, h, _ in columns)
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append("  ".join(f"{format(r[k], f) if f else r[k]:>14}" for k, _, f in columns))
    return "\n".join(lines)

