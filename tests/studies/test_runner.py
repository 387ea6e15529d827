"""Studies on disk (``studies.runner``): identical rows across chunkings / devices / processes,
resume after kill -9, refusals, a full disk, sweeps without recompiling, reports, refinement and
certification columns, ``jaxvis plan`` on a study's task."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import STUDY_SMALL
from helpers import assert_same_rows as _assert_same_rows

from jaxvis import RefineConfig
from jaxvis import studies as study
from jaxvis.cli.main import main
from jaxvis.studies import StudyError, report

pytestmark = pytest.mark.slow  # end to end: the full suite's, not the quick tier's

# The session's compilation cache (conftest) lets this module's subprocesses reuse the programs
# compiled here.
SMALL = STUDY_SMALL
SMALL_TOML = 'dtype = "float64"\n[plan]\nsamples = 64\nmax_frames = 0\n[plan.servo]\nsteps = 300\n'

N, SEED = 1000, 5


@pytest.fixture(scope="module")
def small_toml(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "small.toml"
    p.write_text(SMALL_TOML)
    return p


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The study in one chunk, in this process (one device)."""
    out = tmp_path_factory.mktemp("ref") / "study"
    s = study.run(out, N, SEED, chunk=N, config=SMALL, progress=False)
    return out, s, study.read(out)


@pytest.fixture(scope="module")
def jax_cache():
    """Subprocess environment: the session's compilation cache and x64 as in this process."""
    from helpers import subprocess_env

    return subprocess_env()


def _cli(*args):
    return [sys.executable, "-m", "jaxvis.cli", *map(str, args)]


# --------------------------------------------------------------------------- one process


def test_study_rows_summary_and_identity_across_chunks(reference, tmp_path):
    out, s, ref = reference
    assert ref.num_rows == N and list(ref["scenario_id"].to_numpy()) == list(range(N))
    names = set(ref["status"].to_numpy(zero_copy_only=False))
    assert {"DIRECT", "WAYPOINTS"} <= names  # a real mix, not one outcome
    assert sum(s["status_counts"].values()) == N
    st = ref["status"].to_numpy(zero_copy_only=False)
    assert s["status_counts"]["DIRECT"] == int((st == "DIRECT").sum())
    wp = ref["n_waypoints"].to_numpy()[st == "WAYPOINTS"]
    assert s["waypoint_histogram"] == {int(k): int((wp == k).sum()) for k in np.unique(wp)}
    assert (wp >= 1).all() and (ref["n_waypoints"].to_numpy()[st == "DIRECT"] == 0).all()
    ok = np.isin(st, ["DIRECT", "WAYPOINTS"])
    margin = ref["min_margin_px"].to_numpy()
    assert (margin[ok] >= 0).all() and s["margin_px"]["min"] == pytest.approx(margin[ok].min())
    assert np.isnan(margin[st == "SERVO_FAILED"]).all()
    # Which stage planned each row; the paper's own verdict beside it.
    method = ref["method"].to_numpy(zero_copy_only=False)
    paper = ref["paper_status"].to_numpy(zero_copy_only=False)
    assert sum(s["method_counts"].values()) == int(ok.sum())
    assert set(method[ok]) <= {"direct", "waypoints", "branch_waypoints", "roadmap"}
    assert (method[st == "DIRECT"] == "direct").all() and (paper[st == "DIRECT"] == "DIRECT").all()
    later = np.isin(method, ["branch_waypoints", "roadmap"])
    assert np.isin(paper[later], ["WAYPOINTS_EXHAUSTED", "SERVO_FAILED"]).all()
    assert (ref["roadmap_nodes"].to_numpy()[~np.isin(paper, ["WAYPOINTS_EXHAUSTED", "SERVO_FAILED"])] == 0).all()
    m = study.read_manifest(out)
    assert m["complete"] and m["completed"] == ["chunk-000000.parquet"] and m["config_hash"]
    assert {"jaxvis", "jax", "pyarrow"} <= set(m["versions"]) and m["devices"]["processes"] == 1
    import pandas

    df = pandas.read_parquet(out / "results")
    assert len(df) == N and df["scenario_id"].is_unique
    # Other chunkings give the same rows, bitwise.
    s2 = study.run(tmp_path / "c250", N, SEED, chunk=250, config=SMALL, progress=False)
    assert len(study.completed(tmp_path / "c250")) == 4
    _assert_same_rows(ref, study.read(tmp_path / "c250"))
    assert s2["status_counts"] == s["status_counts"]


def test_refusals(reference, tmp_path):
    out, s, _ = reference
    with pytest.raises(StudyError, match="already holds this study.*--resume"):
        study.run(out, N, SEED, config=SMALL, progress=False)
    with pytest.raises(StudyError, match=r"different study.*seed: 5 -> 6"):
        study.run(out, N, 6, config=SMALL, progress=False, resume=True)
    with pytest.raises(StudyError, match=r"different study.*config\.plan\.border_px: 10\.0 -> 12\.0"):
        study.run(out, N, SEED, config={"plan": {**SMALL["plan"], "border_px": 12}}, progress=False, resume=True)
    with pytest.raises(StudyError, match="started with --chunk 1000"):
        study.run(out, N, SEED, chunk=100, config=SMALL, progress=False, resume=True)
    with pytest.raises(StudyError, match="holds no study"):
        study.run(tmp_path / "empty", N, SEED, config=SMALL, progress=False, resume=True)
    t0 = time.perf_counter()
    assert study.run(out, N, SEED, config=SMALL, progress=False, resume=True) == s  # done: nothing to redo
    assert time.perf_counter() - t0 < 20


def test_full_disk_leaves_complete_files_and_resume_finishes(reference, tmp_path, monkeypatch):
    out = tmp_path / "disk"
    real = pq.write_table
    calls = {"n": 0}

    def failing(table, where, **kw):
        calls["n"] += 1
        if calls["n"] == 3:  # the third chunk: half a file, then the disk is full
            with open(where, "wb") as f:
                f.write(b"PAR1 partial")
            raise OSError(28, "No space left on device")
        return real(table, where, **kw)

    monkeypatch.setattr(pq, "write_table", failing)
    with pytest.raises(StudyError, match=r"chunk-000002\.parquet failed.*No space left.*--resume"):
        study.run(out, N, SEED, chunk=256, config=SMALL, progress=False)
    assert sorted(os.listdir(out / "results")) == ["chunk-000000.parquet", "chunk-000001.parquet"]
    monkeypatch.setattr(pq, "write_table", real)
    study.run(out, N, SEED, chunk=256, config=SMALL, progress=False, resume=True)
    _assert_same_rows(reference[2], study.read(out))


# --------------------------------------------------------------------------- several processes


def test_kill_9_then_resume_on_other_devices(reference, small_toml, jax_cache, tmp_path):
    out = tmp_path / "killed"
    # chunks of 250: whole compute blocks of 256 (smaller chunks pad every one to a block)
    args = ["study", "--n", N, "--seed", SEED, "--chunk", 250, "--config", small_toml, "--out", out, "--no-progress"]
    proc = subprocess.Popen(_cli(*args, "--cpu-devices", 2), env=jax_cache, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    try:
        t0 = time.monotonic()
        while not len(study.completed(out)) >= 2 and proc.poll() is None and time.monotonic() - t0 < 300:
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    done = study.completed(out)
    assert 2 <= len(done) and proc.returncode == -signal.SIGKILL, proc.stderr.read()[-2000:]
    for f in done:  # what is there is complete
        assert pq.read_table(out / "results" / f).num_rows == 250
    # ... and was planned on two devices by every stage: the bitwise comparison below covers the
    # completion stages' device-count independence too.
    methods = {m for f in done for m in pq.read_table(out / "results" / f, columns=["method"])["method"].to_pylist()}
    assert {"direct", "waypoints", "branch_waypoints", "roadmap"} <= methods, methods
    before = {f: os.stat(out / "results" / f).st_mtime_ns for f in done}
    r = subprocess.run(_cli(*args, "--cpu-devices", 1, "--resume"), env=jax_cache, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "DIRECT" in r.stdout and len(study.completed(out)) == 4
    assert all(os.stat(out / "results" / f).st_mtime_ns == t for f, t in before.items())  # not redone
    assert not [p for p in os.listdir(out / "results") if p.endswith(".tmp")]
    _assert_same_rows(reference[2], study.read(out))
    m = study.read_manifest(out)
    assert m["complete"] and m["devices"]["local_devices"] == 1


def test_two_processes_share_a_study(reference, small_toml, jax_cache, tmp_path):
    out = tmp_path / "mp"
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    args = ["study", "--n", N, "--seed", SEED, "--chunk", 250, "--config", small_toml, "--out", out, "--no-progress",
            "--cpu-devices", 1, "--coordinator", f"127.0.0.1:{port}", "--num-processes", 2]
    procs = [subprocess.Popen(_cli(*args, "--process-id", i), env=jax_cache, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1][-2000:] for o in outs]
    assert len(study.completed(out)) == 4
    _assert_same_rows(reference[2], study.read(out))
    assert study.read_manifest(out)["devices"]["processes"] == 2


# --------------------------------------------------------------------------- sweeps and reports


def test_sweep_reuses_one_executable_and_reports(reference, tmp_path):
    import jax

    compiles = []
    jax.monitoring.register_event_duration_secs_listener(
        lambda name, secs, **kw: compiles.append(name) if "backend_compile" in name else None)
    vals = (0.0, 10.0, 25.0)
    s = study.sweep(tmp_path / "warm", "border_px", vals[:1], 256, SEED, config=SMALL, progress=False)
    n_warm = len(compiles)
    s = study.sweep(tmp_path / "sw", "border_px", vals, 256, SEED, chunk=128, config=SMALL, progress=False)
    assert len(compiles) == n_warm  # three more values, no compilation
    t = study.read(tmp_path / "sw")
    assert t.num_rows == 3 * 256 and set(t["border_px"].to_numpy()) == set(vals)
    # The same scenarios at every value; border 10 is the study's own configuration.
    ref = reference[2].slice(0, 256)
    import pyarrow.compute as pc

    at10 = t.filter(pc.equal(t["sweep_index"], 1))
    for name in ("scenario_id", "status", "n_waypoints", "min_margin_px", "goal_tilt_deg"):
        x, y = at10[name].to_numpy(zero_copy_only=False), ref[name].to_numpy(zero_copy_only=False)
        assert np.array_equal(x, y, equal_nan=True) if x.dtype.kind == "f" else (x == y).all(), name
    rates = [v["success_rate"] for v in s["values"]]
    assert rates[0] >= rates[2]  # a wider forbidden border cannot make more plans succeed here
    r = report.write(tmp_path / "sw")
    md = r["markdown"].read_text()
    assert "| border_px |" in md and "report.png" in md and r["figure"].stat().st_size > 10_000
    r2 = report.write(reference[0])
    assert "| DIRECT |" in r2["markdown"].read_text()


def test_the_report_gallery_draws_example_tasks_as_their_rows(reference):
    out, _, rows = reference
    r = report.write(out, gallery=True)
    entries = r["gallery"]
    ids = rows["scenario_id"].to_numpy()
    status = np.asarray(rows["status"].to_numpy(zero_copy_only=False)).astype(str)
    method = np.asarray(rows["method"].to_numpy(zero_copy_only=False), dtype=object)
    margin = rows["min_margin_px"].to_numpy()
    groups = {(e["group"], e["example"]) for e in entries}
    for m in set(method[np.isin(status, ["DIRECT", "WAYPOINTS"])]) - {None}:
        sel = (method == m) & np.isin(status, ["DIRECT", "WAYPOINTS"])
        least = next(e for e in entries if e["group"] == m and e["example"] == "least margin")
        assert least["min_margin_px"] == pytest.approx(np.nanmin(margin[sel]))
    for s in set(status) - {"DIRECT", "WAYPOINTS"}:
        assert (s, "a failure") in groups
    md = r["markdown"].read_text()
    for e in entries:  # each drawn, listed, and the row it claims to be
        i = int(np.nonzero(ids == e["id"])[0][0])
        assert e["status"] == status[i] and e["min_margin_px"] == pytest.approx(float(margin[i]), nan_ok=True)
        assert Path(e["figure"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"| {e['id']} | {e['status']} |" in md and f"gallery/task_{e['id']}.png" in md
    assert f"jaxvis plan --study {out} --id K --animate" in md


def test_a_k1_sweep_compiles_once_and_changes_margins(tmp_path):
    """``jaxvis sweep --param k1``: the pinhole camera becomes plumb_bob; after one value has
    compiled the distorted planner, more values compile nothing; the same tasks, other margins."""
    import jax

    compiles = []  # programs that take over a second to compile: the planner's stages, not eager host ops
    jax.monitoring.register_event_duration_secs_listener(
        lambda name, secs, **kw: compiles.append(name) if "backend_compile" in name and secs > 1.0 else None)
    study.sweep(tmp_path / "warm", "k1", (-0.1,), 64, SEED, config=SMALL, progress=False)
    n_warm = len(compiles)
    s = study.sweep(tmp_path / "k1py", "k1", (-0.15, -0.05, 0.05), 64, SEED, config=SMALL, progress=False)
    assert len(compiles) == n_warm  # three more values, no planner compiled
    t = study.read(tmp_path / "k1py")
    assert t.num_rows == 3 * 64 and sorted(set(t["k1"].to_numpy())) == [-0.15, -0.05, 0.05]
    import pyarrow.compute as pc

    m = [t.filter(pc.equal(t["sweep_index"], j))["min_margin_px"].to_numpy() for j in range(3)]
    assert not np.allclose(m[0], m[2], equal_nan=True)
    assert len(s["values"]) == 3


def test_refine_and_certify_add_columns_and_summary(reference, tmp_path):
    _, _, ref_rows = reference
    out = tmp_path / "post"
    # tests/test_refine.py's settings: its refinement program serves here too
    s = study.run(out, 256, SEED, chunk=256, config=SMALL, progress=False, refine=RefineConfig(rescue=True), certify=True)
    t = study.read(out)
    base = ref_rows.slice(0, 256)
    _assert_same_rows(t.select(base.column_names), base)  # the planner's columns are untouched
    assert set(study.rows.REFINE_COLUMNS) | set(study.rows.CERTIFY_COLUMNS) <= set(t.column_names)
    col = lambda c: np.asarray(t[c].to_numpy(zero_copy_only=False))  # noqa: E731
    status, after = col("status").astype(str), col("refined_status").astype(str)
    wp = status == "WAYPOINTS"
    assert wp.sum() >= 10
    assert (col("refined_min_margin_px")[wp] >= col("min_margin_px")[wp]).all()
    assert (col("refined_min_margin_px")[wp] <= col("margin_ceiling_px")[wp] + 1e-3).all()
    changed = status != after
    assert set(zip(status[changed], after[changed])) <= {("WAYPOINTS", "DIRECT"), ("WAYPOINTS_EXHAUSTED", "WAYPOINTS"),
                                                         ("NO_PATH_FOUND", "WAYPOINTS")}
    has = np.isin(after, ["DIRECT", "WAYPOINTS"])
    assert not col("certified")[~has].any()
    no_path = np.isin(after, ["NO_IK", "NOT_VISIBLE_AT_ENDS", "INVALID", "SERVO_FAILED"])
    assert np.isnan(col("certified_lower_bound_px")[no_path]).all()
    lb = col("certified_lower_bound_px")[has & col("certified")]
    assert (lb >= 0).all() and (lb <= col("refined_min_margin_px")[has & col("certified")] + 1e-3).all()
    assert s["refine"]["waypoint_plans"] == wp.sum() and s["refine"]["rescued"] == int(np.sum(changed & (after == "WAYPOINTS")))
    assert s["certified"]["plans"] == has.sum() and 0.5 < s["certified"]["fraction"] <= 1.0
    md = study.summary_markdown(s)
    assert "refinement of the" in md and "certified visible between samples" in md
    # Part of the study's identity: without them it is another study.
    with pytest.raises(StudyError, match="postprocess"):
        study.run(out, 256, SEED, chunk=256, config=SMALL, progress=False, resume=True)


def test_jaxvis_plan_on_a_study_task_refines_and_certifies(reference, tmp_path, capsys):
    out, _, rows = reference
    status = np.asarray(rows["status"].to_numpy(zero_copy_only=False)).astype(str)
    k = int(rows["scenario_id"].to_numpy()[np.nonzero(status == "WAYPOINTS")[0][0]])
    j, png, gif = tmp_path / "plan.json", tmp_path / "plan.png", tmp_path / "film" / "plan.gif"
    assert main(["plan", "--study", str(out), "--id", str(k), "--refine", "--certify", "--json", str(j),
                 "--figure", str(png), "--animate", str(gif), "--speed", "0.5"]) == 0
    text = capsys.readouterr().out
    assert f"scenario {k} of the study" in text and "refined:" in text and "certified visible" in text
    d = json.loads(j.read_text())
    assert d["plan"]["status"] == "WAYPOINTS"
    # Through the study's programs: its row, bitwise (the row stores the margin as float32).
    assert np.float32(d["plan"]["min_margin_px"]) == rows["min_margin_px"].to_numpy()[k]
    assert d["plan"]["waypoints"] == int(rows["n_waypoints"].to_numpy()[k])
    assert d["refined"]["margin_after_px"] >= d["refined"]["margin_before_px"] == pytest.approx(d["plan"]["min_margin_px"])
    assert len(d["refined"]["q"]) == d["refined"]["waypoints"] + 2
    assert len(d["certified"]["segments"]) == d["refined"]["waypoints"] + 1
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from PIL import Image

    with Image.open(gif) as im:  # the refined plan moving, at half speed
        assert im.n_frames == d["animation"]["frames"] > 2 and d["animation"]["played_at"] == pytest.approx(0.5)
    assert f"animation ({'refined' if d['refined']['changed'] else 'planned'} plan): {gif}" in text
    assert main(["plan", "--study", str(out)]) == 2  # no --id
    assert "--id" in capsys.readouterr().err
