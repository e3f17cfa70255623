"""Sweeps and tunes on a local Ray instance give what the local executor gives (every trial is seeded).

Ray is an optional extra (`pip install '.[ray]'`); CI installs it (.ci/run), and there a missing Ray is a
failure, not a skip, so a broken install cannot hide these tests."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

if os.environ.get("CI") != "true":
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'echinus[ray]'")
import ray  # noqa: E402

pq = pytest.importorskip("pyarrow.parquet", reason="the sweep writes parquet: pip install 'echinus[sweep]'")

from echinus.eval import sweep as sw  # noqa: E402
from echinus.eval.tune import TuneConfig, tune  # noqa: E402

pytestmark = pytest.mark.xdist_group("ray")  # one xdist worker, one Ray instance (make pytest: --dist loadgroup)


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    # One instance for the module: starting Ray costs seconds on 2 cores.
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield
    finally:
        ray.shutdown()


def _rows(out: Path) -> dict[str, dict[str, Any]]:
    t = pq.read_table(out / "results.parquet").to_pylist()
    return {r["trial_id"]: r for r in t}


SWEEP = {
    "base": {"run": {"plant": "nominal", "timeout": 12.0}, "path": {"points": [[0.0, 0.0], [0.25, 0.0]]}},
    "sweep": {"mode": "grid", "seeds": [0], "stuck_time": 5.0, "grid": {"gait.alpha_deg": [15.0, 25.0]}},
}

TUNE = {
    "tune": {"seed": 5, "generations": 2, "population": 3, "trials": 1, "validation": 1, "candidates": 1,
             "flat_check": False},
    "trials": {"length": 1.0, "timeout": 40.0, "stuck_time": 10.0},
    "params": {"alpha_deg": [5.0, 30.0], "beta_deg": [55.0, 88.0]},
}


def test_ray_sweep_gives_the_local_rows(tmp_path: Path, local_ray: None) -> None:
    spec = sw.SweepSpec.from_dict(json.loads(json.dumps(SWEEP)))
    local = sw.run_sweep(spec, tmp_path / "local", jobs=1, progress=False)
    st = sw.run_sweep(spec, tmp_path / "ray", executor="ray", progress=False)
    assert st.complete and st.computed == local.computed == 2
    assert ray.is_initialized()  # the sweep joined the running instance and left it running
    keep = ("outcome", "completion", "duration_s", "mean_cross_track_m", "seed", "gait.alpha_deg")
    a, b = _rows(tmp_path / "local"), _rows(tmp_path / "ray")
    assert a.keys() == b.keys()
    for tid in a:
        assert {k: a[tid][k] for k in keep} == {k: b[tid][k] for k in keep}


def test_ray_tune_gives_the_local_tune(tmp_path: Path, local_ray: None) -> None:
    cfg = TuneConfig(json.loads(json.dumps(TUNE)), "tiny")
    local = tune(cfg, tmp_path / "local", jobs=1, progress=False)
    remote = tune(cfg, tmp_path / "ray", executor="ray", progress=False)
    assert remote["history"] == local["history"]
    assert remote["gait"] == local["gait"]
    assert (tmp_path / "ray" / "gait.toml").read_text() == (tmp_path / "local" / "gait.toml").read_text()
