"""``jaxvis report``: the summary (markdown) and figure (PNG) of a study or sweep directory, and
a study's gallery of example tasks."""

from __future__ import annotations

from pathlib import Path


def add(sub) -> None:
    p = sub.add_parser("report", help="summary (markdown) and figure (PNG) of a study or sweep directory")
    p.add_argument("dir", help="study or sweep directory")
    p.add_argument("--no-gallery", action="store_true", help="leave out a study's gallery of example tasks (each "
                   "planned again and drawn: the arm, its camera and the target in 3D beside the image)")
    p.set_defaults(func=run)


def run(args) -> int:
    from jaxvis.studies import report

    r = report.write(args.dir, gallery=not args.no_gallery, progress=True)
    print(r["markdown"].read_text())
    extra = f" and {len(r['gallery'])} example figures in {Path(args.dir) / 'gallery'}" if r["gallery"] else ""
    print(f"wrote {r['markdown']}, {r['figure']}{extra}")
    return 0
