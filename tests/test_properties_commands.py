"""Property-based tests of the newer file formats and command options (issue 24): sweep and tune files,
[faults] tables, calibrate's --hold and run folders, UDP datagrams, checkpoints and results files cut
short, worker counts and Gymnasium actions. Each input is either accepted (and then within its checked
range) or a clear ConfigError / ValueError naming it, never another exception."""

from __future__ import annotations

import os
import pickle
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from echinus.util import cores, files
from echinus.util.validation import ConfigError

SETTINGS = settings(max_examples=int(os.environ.get("ECHINUS_HYPOTHESIS_EXAMPLES", 60)), deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                    st.sampled_from([0, 1, 2, 12, 0.5, 30.0, 1e9, "grid", "random", "stuck", "slow", "tuning",
                                     "gait.alpha_deg", "terrain.kind", "boards", ""]),
                    st.text(max_size=6))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                        st.dictionaries(st.text(max_size=5), inner, max_size=3)),
                      max_leaves=8)


def table_of(keys: list[str]) -> st.SearchStrategy[dict[str, Any]]:
    """Tables of real keys (so the draws reach the value checks) and now and then a wrong one."""
    return st.dictionaries(st.one_of(st.sampled_from(keys), st.text(max_size=5)), values, max_size=4)


# ---------------------------------------------------------------- sweep files
grid_axes = st.dictionaries(st.sampled_from(["gait.alpha_deg", "gait.beta_deg", "gait.alpah_deg", "contact.mu_s",
                                             "terrain.kind", "run.plant", "alpha"]),
                            st.one_of(st.lists(scalars, max_size=3), scalars), max_size=3)


@SETTINGS
@given(sweep=table_of(["mode", "seeds", "draws", "random_seed", "stuck_time", "grid", "random"]), grid=grid_axes,
       plot=table_of(["x", "y"]))
def test_any_sweep_file_is_a_spec_or_a_config_error(sweep: dict[str, Any], grid: dict[str, Any],
                                                    plot: dict[str, Any]) -> None:
    pytest.importorskip("pyarrow")
    from echinus.tuning import sweep as sw

    data = {"base": {"run": {"plant": "nominal", "timeout": 5.0}}, "sweep": {**sweep, "grid": grid}, "plot": plot}
    try:
        spec = sw.SweepSpec.from_dict(data, "s.toml")
        trials = sw.expand(spec)
        sw.check_keys(spec, trials)
    except ConfigError as e:
        assert str(e)
        return
    assert spec.mode in ("grid", "random") and all(isinstance(s, int) and s >= 0 for s in spec.seeds)
    assert all("." in k for k in spec.axes)
    assert not any("alpah" in k for k in spec.axes)  # a typo never passes check_keys


# ---------------------------------------------------------------- tune files
@SETTINGS
@given(tune=table_of(["seed", "generations", "population", "sigma0", "trials", "families", "flat_check"]),
       params=st.dictionaries(st.sampled_from(["alpha_deg", "beta_deg", "stall_time", "drift_gain", "x"]),
                              st.one_of(st.lists(st.floats(-100, 200), min_size=0, max_size=3), scalars),
                              max_size=3),
       trials=table_of(["length", "timeout", "stuck_time", "slope_deg", "plant"]))
def test_any_tune_file_is_a_config_or_a_config_error(tune: dict[str, Any], params: dict[str, Any],
                                                     trials: dict[str, Any]) -> None:
    from echinus.tuning.tune import LIMITS, TuneConfig

    try:
        cfg = TuneConfig({"tune": tune, "params": params, "trials": trials}, "t.toml")
    except ConfigError as e:
        assert str(e).startswith("t.toml")
        return
    assert len(cfg.ranges) >= 2
    for k, (lo, hi) in cfg.ranges.items():
        assert LIMITS[k][0] <= lo < hi <= LIMITS[k][1]


# ---------------------------------------------------------------- [faults]
fault_rows = st.lists(table_of(["leg", "kind", "at", "gain", "force", "period", "duty"]), max_size=3)


@SETTINGS
@given(legs=fault_rows, yaw=st.one_of(scalars, st.floats(-400, 400)), legs_n=st.sampled_from(["paper12",
                                                                                                  "nozaki32"]))
def test_any_faults_table_is_checked_against_the_robot_in_use(legs: list[dict[str, Any]], yaw: Any,
                                                               legs_n: str) -> None:
    from echinus.eval.runs import RunConfig

    data: dict[str, Any] = {"robot": {"preset": legs_n}, "faults": {"legs": legs, "yaw_misalignment_deg": yaw}}
    try:
        cfg = RunConfig.from_dict(data, "f.toml")
    except ConfigError as e:
        assert str(e).startswith("f.toml")
        if "leg = " in str(e) and "allowed range" in str(e):
            assert f"[0, {cfg_legs(legs_n) - 1}]" in str(e)  # the robot's range, never a fixed one
        return
    assert all(0 <= f.leg < cfg.robot.n_legs for f in cfg.faults.legs)
    assert -np.pi <= cfg.faults.yaw_offset <= np.pi


def cfg_legs(preset: str) -> int:
    return {"paper12": 12, "nozaki32": 32}[preset]


# ---------------------------------------------------------------- calibrate --hold, worker counts
@SETTINGS
@given(text=st.text(alphabet="abcdefgimnoprstuwy_=,.0123456789-+e", max_size=30))
def test_any_hold_text_is_finite_values_or_a_config_error(text: str) -> None:
    from echinus.calibration.fit import parse_hold

    try:
        out = parse_hold(text)
    except ConfigError as e:
        assert "--hold" in str(e)
        return
    assert all(np.isfinite(x) for x in out.values())


@SETTINGS
@given(jobs=st.one_of(scalars, st.integers(-10, 10**9)))
def test_any_worker_count_is_bounded_or_refused(jobs: Any) -> None:
    try:
        n = cores.jobs(jobs)
    except ConfigError as e:
        assert "--jobs" in str(e)
        return
    assert 1 <= n <= cores.MAX_PER_CORE * cores.available()


# ---------------------------------------------------------------- UDP datagrams
@SETTINGS
@given(grams=st.lists(st.one_of(st.binary(max_size=40), st.builds(
    lambda t, x, y: f"{t},{x},{y}".encode(), st.floats(allow_nan=True, allow_infinity=True), st.floats(-5, 5),
    st.floats(-5, 5))), max_size=8))
def test_any_datagrams_leave_accepted_fixes_finite_and_in_time_order(grams: list[bytes]) -> None:
    from echinus.hw import sources

    src = sources.UdpSource("127.0.0.1", 0)
    try:
        kept = []
        for g in grams:
            kind, r = src._check(g, "127.0.0.1")
            assert (kind == "") == (r is not None) and (kind == "" or kind in sources.DROP_KINDS)
            if r is not None:
                src._last = r
                kept.append(r)
        assert all(np.isfinite(r).all() and abs(r[0]) <= sources.MAX_FIX_TIME for r in kept)
        assert all(a[0] < b[0] for a, b in zip(kept, kept[1:], strict=False))
    finally:
        src.close()


# ---------------------------------------------------------------- files cut short, any bytes
@pytest.fixture(scope="module")
def real_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    d = tmp_path_factory.mktemp("real")
    pq.write_table(pa.table({"trial_id": ["a", "b"], "seed": [1, 2]}), d / "r.parquet")
    return {"parquet": (d / "r.parquet").read_bytes(),
            "pickle": pickle.dumps({"digest": "x", "es": None, "history": [1.0] * 50, "final": None})}


@SETTINGS
@given(cut=st.floats(0.0, 1.0))
def test_a_results_file_or_checkpoint_cut_short_is_named(real_files: dict[str, bytes], cut: float) -> None:
    with tempfile.TemporaryDirectory() as d:
        for kind, read in (("parquet", files.read_parquet), ("pickle", files.read_pickle)):
            data = real_files[kind]
            n = int(cut * (len(data) - 1))  # every prefix short of the whole file
            p = Path(d) / f"f.{kind}"
            p.write_bytes(data[:n])
            with pytest.raises(ConfigError, match=str(p)):
                read(p)


@SETTINGS
@given(data=st.binary(max_size=200))
def test_any_bytes_as_a_run_summary_are_a_run_or_a_config_error(data: bytes) -> None:
    from echinus.calibration.logs import load_run

    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "trajectory.csv").write_text("t [s],cmd_0 [m/s]\n0.01,0\n")
        (Path(d) / "summary.json").write_bytes(data)
        with pytest.raises(ConfigError):
            load_run(d)  # two rows: refused either way, but always by name


# ---------------------------------------------------------------- Gymnasium actions
@pytest.fixture(scope="module")
def env() -> Any:
    pytest.importorskip("gymnasium")
    from echinus.envs import EchinusEnv

    e = EchinusEnv(action_mode="law", settle=0.0, action_period=0.01)
    e.reset(seed=0)
    return e


@SETTINGS
@given(shape=st.lists(st.integers(0, 3), max_size=3), fill=st.floats(allow_nan=True, allow_infinity=True))
def test_any_action_is_stepped_or_refused_by_shape_and_value(env: Any, shape: list[int], fill: float) -> None:
    a = np.full(shape, fill)
    ok = tuple(shape) == (2,) and np.isfinite(fill)
    if ok:
        env.step(a)
        return
    with pytest.raises(ValueError, match=r"expects shape \(2,\)|must be finite"):
        env.step(a)
