"""The README's Python examples run as written, in order, as one session (docs cannot rot): in a
fresh process with a user's defaults (float32, no compilation cache), not in the test session's
float64 with its shared cache. (In CI, XLA once crashed serializing the scene planner into the
shared cache while another worker compiled beside it; a user's first run has no such cache.)"""

import gc
import os
import pathlib
import re
import subprocess
import sys

import jax
import pytest

pytestmark = pytest.mark.slow  # end to end: the full suite's, not the quick tier's

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)

RUNNER = '''
import pathlib, re, sys
blocks = re.findall(r"```python\\n(.*?)```", pathlib.Path(sys.argv[1]).read_text(), re.S)
session = {}
for i, block in enumerate(blocks):
    exec(compile(block, f"README block {i}", "exec"), session)
print("README blocks run:", len(blocks))
'''


def test_readme_examples_run_in_order(tmp_path):
    assert len(BLOCKS) >= 3
    script = tmp_path / "readme_blocks.py"
    script.write_text(RUNNER)
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("JAX_", "XLA_")) and k != "JAXVIS_TEST_COMPILE_CACHE"}
    # This worker's compiled programs (several GB by the time it gets here) are let go while the
    # README's own process builds its: in CI the two workers and this process held 95 % of 24 GB.
    jax.clear_caches()
    gc.collect()
    r = subprocess.run([sys.executable, str(script), str(README)], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=3000)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-6000:]
    assert f"README blocks run: {len(BLOCKS)}" in r.stdout
