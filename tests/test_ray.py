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

from echinus.tuning import sweep as sw  # noqa: E402
from echinus.tuning.tune import TuneConfig, tune  # noqa: E402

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


def test_a_ray_that_a_run_starts_is_shut_down_with_it() -> None:
    """With no Ray running, a tune's or a training's executor starts one and shuts it down at the end (this
    test runs before the module's instance starts)."""
    from echinus.tuning.tune_trials import held_executor

    assert not ray.is_initialized()
    with held_executor("ray") as ex:
        assert ray.is_initialized()
        assert sorted(ex.imap_unordered(json.dumps, [1, 2])) == [(0, "1"), (1, "2")]
    assert not ray.is_initialized()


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


def test_ray_policy_trials_give_the_local_rows(local_ray: None) -> None:
    """The learned policy's trials on Ray (several chunks) give the local rows, the law's trials (policy None)
    with the ``gait`` given, as locally."""
    from echinus.control.gait import GaitParams
    from echinus.control.policy import PolicyParams
    from echinus.tuning import policy_trials as P

    diff = P.Difficulty(families=("flat", "dead_leg"), dead_at=(1.0, 2.0))
    trials = P.trial_list(diff.families, "validation", 2)
    args = ([PolicyParams(("one",), 1.0), None], trials, diff, "prototype", 8.0, 4.0)
    law = GaitParams(alpha_deg=8.0, beta_deg=60.0)  # its rows differ from the default law's
    local = P.evaluate(*args, jobs=2, gait=law)
    remote = P.evaluate(*args, jobs=2, executor="ray", gait=law)
    assert [len(r) for r in local] == [4, 4]
    assert json.dumps(local[1]) != json.dumps(P.evaluate(*args, jobs=2)[1])
    assert json.dumps(remote) == json.dumps(local)  # NaN-safe, leaf for leaf
