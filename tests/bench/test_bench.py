"""The benchmark harness (jaxvis.bench): flop counter, peak formula, timing, reports, peers gate."""

from __future__ import annotations

import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxvis as jv
from jaxvis.bench import flops as bench_flops
from jaxvis.bench import peers as bench_peers
from jaxvis.bench import report as bench_report
from jaxvis.bench import timing, workloads
from jaxvis.cli.main import main as cli_main


def test_flop_count_of_elementwise_dot_and_scan():
    f = lambda x, y: x * y + jnp.sin(x)  # 3 mul + 3 add; 3 sin
    c = bench_flops.count_flops(f, jnp.ones(3), jnp.ones(3))
    assert (c["flops"], c["transcendentals"], c["while_loops"]) == (6, 3, 0)
    assert bench_flops.count_flops(jnp.dot, jnp.ones((2, 3)), jnp.ones((3, 4)))["flops"] == 2 * 2 * 4 * 3

    def loop(x):  # 4 steps x (2 adds + 2 muls), plus a jitted inner call and a sum of 2 -> 1
        body = lambda c, _: (jax.jit(lambda c: c * 2.0)(c + 1.0), None)
        return jnp.sum(jax.lax.scan(body, x, None, length=4)[0])

    assert bench_flops.count_flops(loop, jnp.ones(2))["flops"] == 4 * 4 + 1
    # integer data and comparisons are not flops
    assert bench_flops.count_flops(lambda i, x: (i + 1, x > 0), jnp.ones(5, int), jnp.ones(5))["flops"] == 0


def test_cpu_peak_formula():
    info = "processor : 0\ncpu MHz : 2600.000\nflags : fpu sse avx2 fma avx512f\n"
    p = bench_flops.cpu_peak(info, cores=2)
    assert p["float32_gflops"] == pytest.approx(2 * 2.6 * 16 * 2 * 2)
    assert p["float64_gflops"] == pytest.approx(p["float32_gflops"] / 2)
    assert bench_flops.cpu_peak("cpu MHz : 1000\nflags : sse2\n", cores=1)["float32_gflops"] == pytest.approx(8.0)


def test_measure_reports_compile_apart_and_repeats():
    m = timing.measure(lambda x: x * 2.0, jnp.ones(4), repeats=5)
    assert m["repeats"] == 5 and m["min_s"] <= m["median_s"] <= m["max_s"] and m["compile_s"] > 0


def _fake_result():
    env = timing.environment()
    rows = [{"workload": "visibility", "dtype": dt, "n": 10, "devices": 1, "work": 10, "unit": workloads.UNITS["visibility"],
             "rate": r, "rate_min": r / 2, "rate_max": r * 2, "median_s": 10 / r, "min_s": 5 / r, "max_s": 20 / r,
             "compile_s": 0.5, "repeats": 5, "flops_per_unit": 1000.0, "transcendentals_per_unit": 12.0,
             "xla_flops_per_unit": None, "gflops": r * 1e-6, "peak_fraction": 0.1}
            for dt, r in (("float32", 1e8), ("float64", 2e7))]
    scale = [{"workload": "visibility", "n": 1, "work": 1, "rate": 1e4, "rate_min": 1e4, "rate_max": 1e4,
              "median_s": 1e-4, "compile_s": 0.1},
             {"workload": "visibility", "n": 100, "skipped": "predicted 99 s per call"}]
    return {"mode": "quick", "environment": env, "config": {"repeats": 5}, "results": rows, "scaling": scale,
            "peers": {"available": False, "message": bench_peers.PEERS_HINT}, "targets": workloads.targets(rows)}


def test_markdown_and_files(tmp_path):
    res = _fake_result()
    md = bench_report.to_markdown(res)
    assert "| visibility | configurations/s | 1 | 10/10 | 1e+08 (5e+07–2e+08) | 0.5 s | 2e+07" in md
    assert "skipped" in md and "visibility 1e+08 on 1 device(s) vs 5e+07 (met)" in md and "(quick mode:" in md and 'pip install -e ".[bench]"' in md
    paths = bench_report.write(res, tmp_path / "b.json", tmp_path / "b.md")
    assert [p.name for p in paths] == ["b.json", "b.md", "b_scaling.png"]
    assert json.loads(paths[0].read_text())["results"][0]["rate"] == 1e8
    assert paths[2].stat().st_size > 1000


def test_peers_absent_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "roboticstoolbox", None)  # import raises ImportError
    msg = bench_peers.missing()
    assert msg.startswith(bench_peers.PEERS_HINT)
    assert bench_peers.run([], "quick", log=lambda *_: None) == {"available": False, "message": msg}


def test_cli_rejects_too_few_repeats(capsys):
    assert cli_main(["bench", "--repeats", "3"]) == 2
    assert "--repeats: at least 5" in capsys.readouterr().err


@pytest.mark.skipif(bench_peers.missing() is not None, reason="peers not installed (pip install -e '.[bench]')")
@pytest.mark.slow
def test_peer_gate_on_a_tiny_subsample(monkeypatch):
    monkeypatch.setitem(bench_peers.SUB, "quick", dict(bench_peers.SUB["quick"], gate=2))
    monkeypatch.setattr(bench_peers, "IBVS_STEPS", 40)
    g = bench_peers.gate("quick")
    assert all(v["ok"] for v in g.values()), g
    assert g["ik_sets"]["unmatched"] == 0 and g["ik_sets"]["toolbox_solutions_mean"] == 8
    assert np.isfinite(g["fk_puma560"]["max_abs"])


def test_targets_take_the_faster_layout_and_name_it():
    row = lambda d, r: {"workload": "robot_servo", "dtype": "float32", "devices": d, "rate": r}
    rows = [row(1, 3e6), row(2, 6e6), {**row(2, 9e9), "dtype": "float64"}]
    assert workloads.best(rows, "robot_servo", "float32")["devices"] == 2
    assert workloads.best(rows, "ik", "float32") is None
    (t,) = workloads.targets(rows)
    assert (t["measured"], t["devices"], t["one_device"], t["met"]) == (6e6, 2, 3e6, True)
    assert workloads.layouts("quick") == (1,)
    # The planner's first call: a ceiling on its cold compilation, read from the one-device row.
    plan = lambda d, c: {"workload": "plan", "dtype": "float32", "devices": d, "rate": 2e3, "compile_s": c}
    t = [x for x in workloads.targets([plan(1, 61.0), plan(2, 5.0)]) if x.get("ceiling")]
    assert [(x["measured"], x["target"], x["met"]) for x in t] == [(61.0, 60.0, False)]
    assert [x["met"] for x in workloads.targets([plan(1, 40.0)]) if x.get("ceiling")] == [True]
    assert workloads.layouts("full") == ((1,) if jax.local_device_count() == 1 else (1, jax.local_device_count()))


def test_a_real_workload_row_counts_its_work():
    r = workloads.run_jitted("visibility", 16, jnp.float64, "quick", 5, flops=True)
    assert (r["n"], r["work"], r["devices"], r["dtype"]) == (16, 16, 1, "float64")
    assert r["rate"] == pytest.approx(16 / r["median_s"]) and r["rate_min"] <= r["rate"] <= r["rate_max"]
    assert 400 < r["flops_per_unit"] < 1000  # FK + hand-eye + 8 projections + margin: hundreds, not thousands


@pytest.mark.slow
def test_the_numeric_ik_rows():
    """The numeric IK forced on the UR5e reports how many closed-form branches it finds; the
    Panda's row runs its closed form at 8 values of q7 (64 branches)."""
    r = workloads.run_jitted("ik_numeric_ur5e", 32, jnp.float32, "quick", 1)
    assert r["unit"] == "poses/s" and r["rate"] > 0 and 0.95 <= r["branch_recall"] <= 1.0
    fn, args, _ = workloads.build("ik_panda", 4, jnp.float32, "quick")
    assert args[0].n == 7 and jv.ik_solver(args[0]) == "free_q7" and fn(*args).q.shape == (4, 64, 7)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["visibility_ur5e", "visibility_chain", "visibility_panda", "visibility_plumb_bob",
                                  "ik_ur5e"])
def test_the_other_arms_rows(name):
    """The UR5e (DH and as a general chain), the Panda and the UR closed form run as workloads;
    the chain's kernel computes the DH one's margins."""
    r = workloads.run_jitted(name, 16, jnp.float64, "quick", 3)
    assert (r["n"], r["work"], r["unit"]) == (16, 16, workloads.UNITS[name]) and r["rate"] > 0
    if name == "visibility_chain":
        fn, args, _ = workloads.build("visibility_chain", 16, jnp.float64, "quick")
        fn_dh, args_dh, _ = workloads.build("visibility_ur5e", 16, jnp.float64, "quick")
        assert args[0][0].convention == "chain" and args_dh[0][0].convention == "standard"
        np.testing.assert_allclose(np.asarray(fn(*args)), np.asarray(fn_dh(*args_dh)), atol=1e-9)
    if name == "visibility_plumb_bob":  # the same configurations as the pinhole row, other margins
        fn, args, _ = workloads.build(name, 16, jnp.float64, "quick")
        fn0, args0, _ = workloads.build("visibility", 16, jnp.float64, "quick")
        assert args[0][1].distortion == "plumb_bob" and args0[0][1].distortion == "none"
        np.testing.assert_array_equal(np.asarray(args[1]), np.asarray(args0[1]))
        assert not np.allclose(np.asarray(fn(*args)), np.asarray(fn0(*args0)))
        t = workloads.targets([dict(r, dtype="float32", rate=60.0), dict(r, dtype="float32", workload="visibility", rate=100.0)])
        rel = [x for x in t if x["workload"] == name][0]
        assert rel["target"] == pytest.approx(60.0) and rel["met"] and rel["relative_to"] == "0.6x visibility"
