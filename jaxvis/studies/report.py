"""``jaxvis report DIR``: a study's or a sweep's summary as markdown and a PNG figure.

A sweep is drawn against the swept value: success rate (planned and direct), mean waypoint
count of the waypoint plans, and the 5th percentile and median of the minimum image margin
of the successful plans. A study gets its status counts, waypoint-count histogram and margin
histogram, and on request a gallery of example tasks drawn in 3D beside their images.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxvis.studies import gallery as studies_gallery
from jaxvis.studies import results


def _figure_sweep(s: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.array([v["value"] for v in s["values"]])
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    ax[0].plot(x, [100 * v["success_rate"] for v in s["values"]], "o-", label="planned (direct or waypoints)")
    ax[0].plot(x, [100 * v["direct_rate"] for v in s["values"]], "s--", label="direct move")
    if all("paper_success_rate" in v for v in s["values"]):
        ax[0].plot(x, [100 * v["paper_success_rate"] for v in s["values"]], "^:", label="the paper's method alone")
    ax[0].set_ylabel("scenarios (%)")
    ax[0].set_ylim(0, 100)
    ax[0].legend(loc="best", fontsize=8)
    ax[0].set_title("success rate")
    ax[1].plot(x, [v["mean_waypoints"] for v in s["values"]], "o-")
    ax[1].set_ylabel("interior waypoints")
    ax[1].set_title("mean waypoints (waypoint plans)")
    ax[2].plot(x, [v["margin_px"]["median"] for v in s["values"]], "o-", label="median")
    ax[2].plot(x, [v["margin_px"]["p5"] for v in s["values"]], "s--", label="5th percentile")
    ax[2].set_ylabel("minimum image margin (px)")
    ax[2].set_title("margin of the successful plans")
    ax[2].legend(loc="best", fontsize=8)
    for a in ax:
        a.set_xlabel(s["param"])
        a.grid(alpha=0.3)
    fig.suptitle(f"Sweep of {s['param']}: {s['n']:,} scenarios per value (seed {s['seed']})")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _figure_study(out: Path, s: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = results.read(out, ["status", "min_margin_px"])
    ok = np.isin(np.asarray(t["status"].to_numpy(zero_copy_only=False)).astype(str), results.SUCCESS)
    margin = t["min_margin_px"].to_numpy()[ok]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    names = [k for k, v in s["status_counts"].items() if v]
    ax[0].barh(names, [100 * s["status_rates"][k] for k in names])
    ax[0].invert_yaxis()
    ax[0].set_xlabel("scenarios (%)")
    ax[0].set_title("status")
    h = s["waypoint_histogram"]
    ax[1].bar(list(h), list(h.values()))
    ax[1].set_xlabel("interior waypoints")
    ax[1].set_ylabel("plans")
    ax[1].set_title("waypoint count (waypoint plans)")
    ax[2].hist(margin[np.isfinite(margin)], bins=50)
    ax[2].set_xlabel("minimum image margin (px)")
    ax[2].set_ylabel("plans")
    ax[2].set_title("margin of the successful plans")
    fig.suptitle(f"Study: {s['n']:,} scenarios (seed {s['seed']})")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(out, gallery: bool = False, progress: bool = False) -> dict:
    """Write ``DIR/report.md`` and ``DIR/report.png``; returns their paths and the summary.
    ``gallery``: a study's example tasks drawn too (``studies.gallery``: they are planned
    again), listed in the report with their figures under ``DIR/gallery/``."""
    out = Path(out)
    s = results.summarize(out)
    examples = studies_gallery.write(out, progress=progress) if gallery else []
    png, md = out / "report.png", out / "report.md"
    if s["kind"] == "sweep":
        _figure_sweep(s, png)
    else:
        _figure_study(out, s, png)
    m = results.read_manifest(out)
    text = [f"# {'Sweep' if s['kind'] == 'sweep' else 'Study'} {out.name}", "",
            results.summary_markdown(s), "", f"![summary]({png.name})", "",
            f"Configuration hash `{m['config_hash'][:16]}`; jaxvis {m['versions']['jaxvis']}, "
            f"jax {m['versions']['jax']}; {m['devices']['local_devices']} {m['devices']['platform']} device(s) "
            f"x {m['devices']['processes']} process(es); {m['units']} result files of up to {m['chunk']:,} rows."]
    if examples:
        text += ["", studies_gallery.markdown(out, examples)]
    md.write_text("\n".join(text) + "\n")
    return {"markdown": md, "figure": png, "summary": s, "gallery": examples}
