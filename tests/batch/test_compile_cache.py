"""The command line's persistent compilation cache (``batch.compile_cache``): which directory
it takes, that it never makes a command fail, and that a second process loads what the first
compiled, with the same bits."""

from __future__ import annotations

import json
import subprocess
import sys

import jax
import pytest
from helpers import subprocess_env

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
