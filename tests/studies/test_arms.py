"""Studies of other arms end to end (``studies.runner`` with ``[robot]``): a Universal Robots
arm with its closed form, and a Panda read from a URDF (its modified DH found by
``prefer_closed_form``: the free-q7 closed form, 64 branches; the null-space limit task)."""

from __future__ import annotations

import pathlib

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import STUDY_SMALL, assert_same_rows

from jaxvis import studies as study
from jaxvis.studies import StudyError

pytestmark = pytest.mark.slow  # end to end: the full suite's, not the quick tier's


PANDA_URDF = str(pathlib.Path(__file__).resolve().parents[1] / "data" / "panda.urdf")


@pytest.mark.parametrize("arm, n", [({"model": "ur5e"}, 192), ({"urdf": PANDA_URDF}, 96)], ids=["ur5e", "panda_urdf"])
def test_another_arms_study_resumes_and_is_bitwise_the_same_across_chunks(arm, n, tmp_path, monkeypatch):
    """A Universal Robots arm (its own closed-form IK) and a Panda read from a URDF (a chain
    turned into its modified DH table, the free-q7 closed form at 8 values of q7, the
    null-space joint-limit task) through the whole pipeline: a real mix of
    outcomes, the same rows in one chunk or two (each generated and planned in its own fixed-shape
    blocks), and after an interrupted run."""
    cfg = {**STUDY_SMALL, "robot": arm}
    one = study.run(tmp_path / "one", n, 7, chunk=n, config=cfg, progress=False)
    ref = study.read(tmp_path / "one")
    st = ref["status"].to_numpy(zero_copy_only=False)
    print(f"{arm}: {dict(zip(*np.unique(st, return_counts=True)))}")
    assert {"DIRECT", "WAYPOINTS"} <= set(st) and np.isin(st, ["DIRECT", "WAYPOINTS"]).mean() > 0.85
    assert set(arm.items()) <= set(study.read_manifest(tmp_path / "one")["config"]["robot"].items())
    real = pq.write_table
    calls = {"n": 0}

    def failing(table, where, **kw):  # the second chunk's write fails: the run stops there
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(28, "No space left on device")
        return real(table, where, **kw)

    monkeypatch.setattr(pq, "write_table", failing)
    with pytest.raises(StudyError, match="No space left"):
        study.run(tmp_path / "two", n, 7, chunk=n // 2, config=cfg, progress=False)
    monkeypatch.setattr(pq, "write_table", real)
    two = study.run(tmp_path / "two", n, 7, chunk=n // 2, config=cfg, progress=False, resume=True)
    assert len(study.completed(tmp_path / "two")) == 2
    assert_same_rows(ref, study.read(tmp_path / "two"))
    assert two["status_counts"] == one["status_counts"]
