"""``jaxvis demo``: the paper's experiment end to end, as a table, figures and a JSON file."""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import numpy as np

from jaxvis.figures import image as figures
from jaxvis.paper import claims as paper
from jaxvis.paper import setup


def _branch_table(rep: dict) -> str:
    lin, red = rep["direct"]["linear"]["branch_margins_px"], rep["reduced_fov"]["direct"]["linear"]["branch_margins_px"]
    lines = [f"{'branch':<20}{'in limits':>10}{'travel rad':>12}{'margin px':>11}{'reduced FOV':>13}"]
    for b in rep["ik"]["branches"]:
        m = lin.get(b["label"])
        r = red.get(b["label"])
        lines.append(f"{b['label']:<20}{'yes' if b['within_limits'] else 'no':>10}{b['joint_travel']:>12.3f}"
                     f"{'-' if m is None else f'{m:.1f}':>11}{'-' if r is None else f'{r:.1f}':>13}")
    return "\n".join(lines)


def _figures(robot, cam, sc, cfg, rep, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    small = cam.with_fov_scale(setup.FOV_SCALE)
    q0 = np.asarray(sc.q_initial, float)
    inl = [b for b in rep["ik"]["branches"] if b["within_limits"]]
    written = []
    for name, c, title in (("fig3_direct.png", cam, "joint-linear moves, normal lens"),
                           ("fig4_direct_reduced_fov.png", small, "joint-linear moves, field of view -33 %")):
        fig, axes = plt.subplots(1, max(len(inl), 1), figsize=(3.2 * max(len(inl), 1), 3.2), squeeze=False)
        for ax, b in zip(axes[0], inl):
            uv, z = figures.image_path(robot, c, sc, figures.linear_path(q0, b["q"]))
            figures.draw_image(ax, c, uv, z, cfg.border_px, b["label"])
        fig.suptitle(title, fontsize=10)
        written.append(figures.save(fig, out / name))
    res = paper.servo_path(robot, small, sc, cfg)  # already compiled (and run) by report()
    n = int(res.steps_used) + 1
    q_servo = np.asarray(res.q, float)[:n]
    fig, ax = plt.subplots(figsize=(4.5, 3.6))
    uv, z = figures.image_path(robot, small, sc, q_servo)
    figures.draw_image(ax, small, uv, z, cfg.border_px, f"virtual IBVS ({n} points), reduced field of view")
    written.append(figures.save(fig, out / "fig5_ibvs.png"))
    wp = np.asarray(rep["waypoints"]["q"], float)
    q_wp, nodes = figures.waypoint_path(wp)
    fig, ax = plt.subplots(figsize=(4.5, 3.6))
    uv, z = figures.image_path(robot, small, sc, q_wp)
    figures.draw_image(ax, small, uv, z, cfg.border_px,
                       f"{rep['waypoints']['count']} waypoint(s), joint-linear segments", nodes=nodes)
    written.append(figures.save(fig, out / "fig6_waypoints.png"))
    fig, ax = plt.subplots(figsize=(6, 3.4))
    t = np.arange(n) * float(cfg.servo.dt)
    for j in range(q_servo.shape[1]):
        line, = ax.plot(t, np.degrees(q_servo[:, j]), lw=1.2, label=f"q{j + 1}")
        # where the waypoints sit on the servo path (nearest path point in joint space)
        for w in wp[1:-1]:
            k = int(np.argmin(np.linalg.norm(q_servo - w[None], axis=1)))
            ax.plot(t[k], np.degrees(w[j]), "s", mfc="none", color=line.get_color())
    ax.set_xlabel("servo time (s)")
    ax.set_ylabel("joint angle (deg)")
    ax.set_title("IBVS joint path, waypoints marked", fontsize=10)
    ax.legend(fontsize=7, ncol=6, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    written.append(figures.save(fig, out / "ibvs_joints.png"))
    return written


def run(out: str | Path = "jaxvis-demo", json_path: str | Path | None = None) -> int:
    t0 = time.perf_counter()
    out = Path(out)
    jax.config.update("jax_enable_x64", True)  # the reproduction runs in float64, as the search verified it
    robot, cam, sc, cfg = setup.load(dtype=np.float64)
    rep = paper.report(robot, cam, sc, cfg)
    rows = paper.check(rep)
    rep["claims"] = rows
    s = rep["setup"]
    print(f"{s['robot']} with a {s['camera']} ({s['fov_deg'][0]:.0f} x {s['fov_deg'][1]:.0f} deg field of view; "
          f"reduced: {rep['reduced_fov']['fov_deg'][0]:.0f} x {rep['reduced_fov']['fov_deg'][1]:.0f} deg), "
          f"20 cm cube, border {s['border_px']:g} px\n")
    print("IK branches of the goal camera pose, joint-linear moves (minimum image margin):")
    print(_branch_table(rep))
    print("\nEvery interpolation scheme (visible in-limit branches):")
    print(paper.schemes_markdown(rep))
    sv, wp = rep["servo"], rep["waypoints"]
    print(f"\nReduced field of view: virtual IBVS {'converged' if sv['converged'] else 'did not converge'} in "
          f"{sv['steps']} steps ({sv['path_points']} points), damping {'active' if sv['damping_active'] else 'off'}; "
          f"plan {wp['status']}: {wp['count']} waypoint(s), {wp['configurations_sent']} configurations, "
          f"min margin {wp['min_margin_px']:.1f} px")
    print("\nThe paper's claims:")
    print(paper.claims_markdown(rows))
    written = _figures(robot, cam, sc, cfg, rep, out)
    json_path = Path(json_path) if json_path else out / "demo.json"
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(rep, indent=1) + "\n")
    passed = sum(r["pass"] for r in rows)
    print(f"\n{passed} of {len(rows)} claims reproduced; wrote {', '.join(str(p) for p in written)} and {json_path} "
          f"({time.perf_counter() - t0:.0f} s)")
    print(f"figures in {out.resolve()}")
    return 0
