"""The command line's persistent compilation cache (``batch.compile_cache``): which directory
it takes, that it never makes a command fail, and that a second process loads what the first
compiled, with the same bits."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest
from helpers import subprocess_env

import jaxvis as jv
from jaxvis.batch import compile_cache
from jaxvis.cli.main import main


@pytest.fixture
def jax_cache_settings():
    """Whatever a test sets in JAX's cache settings is set back (the session's cache stays)."""
    keys = ("jax_compilation_cache_dir", "jax_compilation_cache_max_size")
    before = {k: getattr(jax.config, k) for k in keys}
    yield
    for k, v in before.items():
        jax.config.update(k, v)


def test_the_directory_it_takes(tmp_path, monkeypatch, jax_cache_settings):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compile_cache.default_dir() == tmp_path / "xdg" / "jaxvis" / "jit"
    for off in ("off", "0", "", "OFF", " none "):
        monkeypatch.setenv(compile_cache.ENV, off)
        assert compile_cache.enable() is None
    monkeypatch.setenv(compile_cache.ENV, str(tmp_path / "env"))
    assert compile_cache.enable() == tmp_path / "env" and (tmp_path / "env").is_dir()
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "env")
    assert jax.config.jax_compilation_cache_max_size > 0  # bounded, least recently used go first
    # An explicit path wins over the environment.
    assert compile_cache.enable(tmp_path / "arg") == tmp_path / "arg"
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "arg")
    # Without the variable, a directory JAX was already given is kept; without one, the default.
    monkeypatch.delenv(compile_cache.ENV)
    assert compile_cache.enable() == tmp_path / "arg"
    jax.config.update("jax_compilation_cache_dir", None)
    assert compile_cache.enable() == tmp_path / "xdg" / "jaxvis" / "jit"


def test_an_unwritable_directory_warns_and_runs_without(tmp_path, monkeypatch, jax_cache_settings):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    before = jax.config.jax_compilation_cache_dir
    monkeypatch.setenv(compile_cache.ENV, str(blocker / "jit"))
    with pytest.warns(UserWarning, match=r"no compilation cache .*a-file/jit.*JAXVIS_COMPILE_CACHE"):
        assert compile_cache.enable() is None
    assert jax.config.jax_compilation_cache_dir == before


def test_the_cli_option_and_the_benchmark_without_it(capsys):
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    assert "--no-compile-cache" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    assert "--no-compile-cache" not in capsys.readouterr().out  # it times compilation


_PROCESS = """
import json, sys
import jax, numpy as np
from jaxvis.batch import compile_cache
compile_cache.enable(sys.argv[1])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
hits = []
jax.monitoring.register_event_listener(lambda e, **kw: hits.append(e) if e.endswith("cache_hits") else None)
import jaxvis as jv
robot = jv.robots.crs_a465()
q = np.linspace(-1, 1, 6 * 64).reshape(64, 6)
T = jax.jit(jax.vmap(lambda q: jv.fk(robot, q)))(q)
print(json.dumps({"hits": len(hits), "T": np.asarray(T).tolist()}))
"""


@pytest.mark.slow  # two fresh processes
def test_a_second_process_loads_what_the_first_compiled(tmp_path):
    env = subprocess_env()
    env.pop("JAX_COMPILATION_CACHE_DIR")  # this test's own directory, not the session's
    cache = tmp_path / "jit"
    runs = []
    for _ in range(2):
        r = subprocess.run([sys.executable, "-c", _PROCESS, str(cache)], env=env, capture_output=True, text=True,
                           timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        runs.append(json.loads(r.stdout.strip().splitlines()[-1]))
    assert runs[0]["hits"] == 0 and any(cache.iterdir())
    assert runs[1]["hits"] >= 1
    assert runs[0]["T"] == runs[1]["T"]  # the loaded executable is the compiled one: the same bits


@pytest.fixture
def traced_in(tmp_path, monkeypatch):
    """The traced-program cache on, in ``tmp_path`` (and off again after the test)."""
    monkeypatch.setattr(compile_cache, "_traced_dir", tmp_path / "traced")
    return tmp_path / "traced"


def _traces(counter):
    def fk_batch(robot, q):
        counter.append(1)  # runs once per trace, never when the traced program is loaded
        return jax.vmap(lambda qi: jv.fk(robot, qi))(q)

    return fk_batch


@pytest.mark.slow
def test_a_traced_program_is_stored_loaded_and_the_same_bits(traced_in):
    robot = jv.robots.crs_a465()
    q = np.linspace(-1, 1, 6 * 64).reshape(64, 6)
    ref = np.asarray(jax.jit(jax.vmap(lambda qi: jv.fk(robot, qi)))(q))
    counted = []
    first = compile_cache.Program("test.fk_batch", _traces(counted))
    np.testing.assert_array_equal(np.asarray(first(robot, q)), ref)
    assert len(counted) == 1 and len(list(traced_in.glob("test.fk_batch-*.bin"))) == 1
    first(robot, q + 0.5)  # the same types: the same program, no trace
    assert len(counted) == 1
    # A fresh program of the same name (a new process, as far as it knows) loads, not traces.
    again = compile_cache.Program("test.fk_batch", _traces(counted))
    np.testing.assert_array_equal(np.asarray(again(robot, q)), ref)
    assert len(counted) == 1
    # New types, a new static setting or a new name trace anew; so does a damaged file.
    again(robot, q[:32])
    again(jv.robots.puma560(), q)
    compile_cache.Program("test.other", _traces(counted))(robot, q)
    assert len(counted) == 4 and len(list(traced_in.glob("*.bin"))) == 4
    for f in traced_in.glob("test.fk_batch-*.bin"):
        f.write_bytes(b"damaged")
    fresh = compile_cache.Program("test.fk_batch", _traces(counted))
    np.testing.assert_array_equal(np.asarray(fresh(robot, q)), ref)
    assert len(counted) == 5
    # Off: plain jax.jit, nothing stored.
    compile_cache.disable_traced()
    assert compile_cache._traced_dir is None
    off = compile_cache.Program("test.off", _traces(counted))
    np.testing.assert_array_equal(np.asarray(off(robot, q)), ref)
    assert not list(traced_in.glob("test.off-*.bin"))


def test_the_traced_cache_keeps_to_its_size(tmp_path):
    for k in range(5):
        f = tmp_path / f"p{k}.bin"
        f.write_bytes(b"x" * 1000)
        os.utime(f, (1000 + k, 1000 + k))
    compile_cache._evict(tmp_path, max_bytes=2500)
    assert sorted(f.name for f in tmp_path.glob("*.bin")) == ["p3.bin", "p4.bin"]  # the most recently used


@pytest.mark.slow  # compiles the planner's direct stage twice
def test_plan_batch_through_the_traced_cache_is_the_same_bits(traced_in):
    robot, cam, sc, cfg = jv.scenarios.paper(dtype=np.float32)
    scs = jax.tree_util.tree_map(lambda x: np.stack([np.asarray(x)] * 3), sc)
    cfg = dataclasses.replace(cfg, roadmap=jv.RoadmapConfig(branch_waypoints=False, roadmap=False))
    cached = jv.plan_batch(robot, cam, scs, cfg, chunk=64)
    assert len(list(traced_in.glob("plan_batch.*.bin"))) >= 2
    compile_cache.disable_traced()
    plain = jv.plan_batch(robot, cam, scs, cfg, chunk=64)
    for name, a, b in zip(jv.Plan._fields, cached, plain):
        np.testing.assert_array_equal(a, b, err_msg=name)
