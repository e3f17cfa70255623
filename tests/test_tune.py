"""echinus tune: a tiny tune end to end (determinism, resume after an interruption, gait.toml accepted by
run --config, reproduce --gait and the firmware's defaults generator), the seed split, config errors,
and the Wilson interval."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

from echinus.control.gait import GaitParams
from echinus.control.law_files import load_gait
from echinus.eval.runs import RunConfig
from echinus.eval.stats import format_rate, paired_summary, rate_summary, wilson_interval
from echinus.tuning import tune_trials as T
from echinus.tuning.tune import TuneConfig, tune
from echinus.util.seeds import seeds
from echinus.util.validation import ConfigError

ROOT = Path(__file__).resolve().parents[1]

# Two generations of three candidates on one board layout and one slope each, 1 m routes: ~3 s a tune.
TINY = {
    "tune": {"seed": 5, "generations": 2, "population": 3, "trials": 1, "validation": 1, "candidates": 1,
             "flat_check": False},
    "trials": {"length": 1.0, "timeout": 40.0, "stuck_time": 10.0},
    "params": {"alpha_deg": [5.0, 30.0], "beta_deg": [55.0, 88.0], "kick_angle_deg": [10.0, 90.0]},
}


def _tune(out: Path, data: dict = TINY) -> dict:
    return tune(TuneConfig(json.loads(json.dumps(data)), "tiny"), out, jobs=2, progress=False)


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("tune") / "a"
    return out, _tune(out)


def test_tune_writes_outputs_and_gait_toml_loads(tuned: tuple[Path, dict]) -> None:
    out, r = tuned
    for name in ("gait.toml", "tune.json", "objective.png", "tune.toml", "checkpoint.pkl"):
        assert (out / name).is_file(), name
    assert [h["generation"] for h in r["history"]] == [0, 1]
    assert all(len(h["objectives"]) == 3 for h in r["history"])
    # The objective: reached = 1 + bonus in [1, 1.1], else completion in [0, 1].
    assert all(0.0 <= f <= 1.1 for h in r["history"] for f in h["objectives"])
    # Tuning seeds only, a fresh one per generation; validation seeds for the pick.
    assert [h["seeds"] for h in r["history"]] == [[10_000, 10_000], [10_001, 10_001]]
    assert r["validation"]["seeds"] == [20_000, 20_000]
    names = [c["name"] for c in r["validation"]["candidates"]]
    assert names == ["start", "cma mean", "best of generation 1"]
    assert r["validation"]["objective"] == max(c["objective"] for c in r["validation"]["candidates"])
    g = load_gait(out / "gait.toml")
    assert g.to_dict() == r["gait"] == GaitParams.from_dict(r["validation"]["params"]).to_dict()
    # Untuned parameters keep the start's values; tuned ones stay in their ranges.
    assert g.stall_time == GaitParams().stall_time
    for k, (lo, hi) in TINY["params"].items():
        assert lo <= getattr(g, k) <= hi
    assert RunConfig.from_toml(out / "gait.toml").gait == g  # echinus run --config gait.toml


def test_tune_is_deterministic_and_resumes(tuned: tuple[Path, dict], tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    out, r = tuned
    # Interrupted in generation 1 (after generation 0's checkpoint), then the same call again.
    calls = {"n": 0}
    real = T.evaluate

    def flaky(*a: object, **kw: object) -> object:
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*a, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(T, "evaluate", flaky)
    with pytest.raises(KeyboardInterrupt):
        _tune(tmp_path / "b")
    assert not (tmp_path / "b" / "gait.toml").exists()
    monkeypatch.setattr(T, "evaluate", real)
    r2 = _tune(tmp_path / "b")
    assert r2["history"] == r["history"]
    assert (tmp_path / "b" / "gait.toml").read_text() == (out / "gait.toml").read_text()
    # Another config in the same folder is refused, not mixed in.
    other = json.loads(json.dumps(TINY))
    other["tune"]["seed"] = 6
    with pytest.raises(ConfigError, match="another config"):
        _tune(tmp_path / "b", other)


def test_gait_toml_accepted_by_reproduce_and_firmware_generator(tuned: tuple[Path, dict], tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    out, r = tuned
    from echinus.eval.experiments import common

    seen: list = []
    monkeypatch.setattr(common, "run_jobs", lambda jobs, workers, bar=None: seen.extend(jobs) or [None] * len(jobs))
    ctx = common.Context(tmp_path, 1, False, load_gait(out / "gait.toml"))
    path = common.make_path("line@1")
    ctx.run([(common.trial_closed, (path, "nominal", 0), {}), (common.trial_replay, (None, path, "nominal", 0), {})],
            "x")
    assert seen[0][2]["gait_params"].to_dict() == r["gait"]  # closed loops get the tuned law
    assert "gait_params" not in seen[1][2]  # an open-loop replay has no law to tune

    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import gen_defaults
    finally:
        sys.path.remove(str(ROOT / "tools"))
    assert gen_defaults.main(["--gait", str(out / "gait.toml"), "--out", str(tmp_path / "gen")]) == 0
    hpp = (tmp_path / "gen" / "cpp/include/echinus/defaults.hpp").read_text()
    assert f"constexpr double gait_alpha = {gen_defaults.num(math.radians(r['gait']['alpha_deg']))};" in hpp
    bad = tmp_path / "bad.toml"
    bad.write_text("[gait]\nstall_time = 7.95\n")  # the firmware's Q3.12 times stay below 7.9 s
    assert gen_defaults.main(["--gait", str(bad), "--out", str(tmp_path / "gen2")]) == 2
    (tmp_path / "run.toml").write_text("[run]\nseed = 1\n")
    with pytest.raises(ConfigError, match="no \\[gait\\] table"):
        load_gait(tmp_path / "run.toml")


def test_held_out_uses_test_seeds(tuned: tuple[Path, dict]) -> None:
    out, r = tuned
    from echinus.tuning.tune import held_out

    res = held_out(out, TuneConfig(json.loads(json.dumps(TINY)), "tiny"), 1, ("nominal",), 2, progress=False)
    d = json.loads((out / "test-nominal.json").read_text())
    assert d["seeds"] == [30_000, 30_000] == res["nominal"]["seeds"]
    assert [row["seed"] for row in d["tuned"]["rows"]] == [30_000, 30_000]
    assert d["tuned"]["gait"] == r["gait"] and d["start"]["gait"] == GaitParams().to_dict()
    md = (out / "test.md").read_text()
    # start and tuned x (boards, slope, slope climbing or descending, all)
    assert md.count("| nominal |") == 8


def test_cli_continues_a_finished_tune(tuned: tuple[Path, dict], tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    import tomli_w

    from echinus.cli import main

    out, r = tuned
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(tomli_w.dumps(TINY))
    before = (out / "tune.json").read_text()
    assert main(["tune", str(cfg), "--out", str(out), "--quiet"]) == 0  # the same config: nothing recomputed
    assert "chosen on 2 validation trials" in capsys.readouterr().out
    assert json.loads((out / "tune.json").read_text())["history"] == json.loads(before)["history"]
    assert main(["tune", str(cfg), "--out", str(out), "--quiet", "--test", "1", "--test-plants", "sil"]) == 2
    assert "--test-plants: 'sil' is unknown" in capsys.readouterr().err
    assert main(["reproduce", "--gait", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "r")]) == 2
    assert "nope.toml: no such gait file" in capsys.readouterr().err
    cfg.write_text("[tune]\npopulation = 0\n")
    assert main(["tune", str(cfg), "--out", str(tmp_path / "x")]) == 2
    assert "tune.population" in capsys.readouterr().err


def test_flat_check_vetoes_and_a_new_pick_keeps_the_generations(tuned: tuple[Path, dict], tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import shutil

    from echinus.tuning import tune as tune_mod

    out, r = tuned
    shutil.copytree(out, tmp_path / "c")
    data = json.loads(json.dumps(TINY))
    data["tune"]["flat_check"] = True
    # Every candidate but the start loses one of the 400 flat-ground starts: the start must win.
    monkeypatch.setattr(tune_mod, "_flat_successes", lambda g: 400 if g == GaitParams() else 399)
    monkeypatch.setattr(T, "evaluate", _counting(T.evaluate, calls := []))
    r2 = _tune(tmp_path / "c", data)
    assert len(calls) == 1  # the validation only: the generations were reused
    assert r2["history"] == r["history"]
    assert r2["validation"]["chosen"] == "start" and r2["gait"] == GaitParams().to_dict()
    assert [c["flat_successes"] for c in r2["validation"]["candidates"]] == [400, 399, 399]


def test_flat_penalty() -> None:
    from echinus.tuning.tune import _flat_penalty

    data = json.loads(json.dumps(TINY))
    data["tune"].update({"flat_attitudes": 2, "flat_weight": 3.0})
    cfg = TuneConfig(data, "t")
    assert _flat_penalty(GaitParams(), 0, cfg) == 0.0  # the default law: every flat start (docs/gait.md)
    # The paper's law stalls in about half of the starts (docs/gait.md): a penalty of weight x failed fraction.
    pen = _flat_penalty(GaitParams(law="paper"), 0, cfg)
    assert pen in {3.0 * k / 16 for k in range(1, 17)}


def _counting(fn: object, calls: list) -> object:
    def wrapped(*a: object, **kw: object) -> object:
        calls.append(1)
        return fn(*a, **kw)  # type: ignore[operator]

    return wrapped


def test_slope_draws() -> None:
    # Slopes: the angle inside the configured range, the same draw for the same seed.
    setup = T.TrialSetup(slope_deg=(5.0, 20.0))
    angles = [T.terrain("slope", s, setup)[1]["angle_deg"] for s in seeds("test", 50)]
    assert all(5.0 <= a <= 20.0 for a in angles) and max(angles) - min(angles) > 10.0
    assert T.terrain("slope", 30_001, setup)[1] == T.terrain("slope", 30_001, setup)[1]


def test_slopes_rise_uphill_and_the_start_is_clear() -> None:
    from echinus.eval.experiments.common import SPEC
    from echinus.sim.plants import make_plant
    from echinus.util.quat import quat_to_matrix

    setup = T.TrialSetup(slope_deg=(20.0, 20.0))
    for s in seeds("test", 8):
        t, d = T.terrain("slope", s, setup)
        up = math.radians(d["uphill_deg"])
        rise = t.ground_height(math.cos(up), math.sin(up)) - t.ground_height(0.0, 0.0)
        assert rise == pytest.approx(math.tan(math.radians(20.0)), abs=1e-5)  # 1 m uphill: tan(20 deg) higher
        # The level resting pose touches nothing (make_plant resets there; a foot in the slope is refused).
        p = make_plant("prototype", SPEC, terrain=t, seed=s)
        p.reset(position=(0.0, 0.0, SPEC.rest_height()))
        st = p.state
        feet = st.position + (st.leg_lengths[:, None] * SPEC.leg_directions) @ quat_to_matrix(st.orientation).T
        assert min(t.signed_distance(feet)[0]) >= SPEC.foot_radius - 1e-9  # every foot sphere above the plane


def test_trial_objective_orders_success_before_speed() -> None:
    f = T.trial_objective
    assert f({"outcome": "reached", "duration_s": 300.0}, 300.0, 0.1) == 1.0
    assert f({"outcome": "reached", "duration_s": 60.0}, 300.0, 0.1) == pytest.approx(1.08)
    assert f({"outcome": "stuck", "completion": 0.99}, 300.0, 0.1) == 0.99
    assert f({"outcome": "diverged", "completion": float("nan")}, 300.0, 0.1) == 0.0


@pytest.mark.parametrize(("patch", "match"), [
    ({"tune": {"bogus": 1}}, "bogus"),
    ({"tune": {"population": 1}}, "tune.population"),
    ({"params": {"alpha_deg": [5.0, 70.0]}}, "params.alpha_deg"),
    ({"params": {"alpha_deg": [20.0, 40.0]}}, "does not contain the start"),
    ({"params": {"alpha_deg": [5.0, 50.0], "beta_deg": [45.0, 88.0]}}, "alpha < beta"),
    ({"params": {"stall_time": [1.0, 9.0]}}, "params.stall_time"),
    ({"trials": {"plant": "sil"}}, "plant"),
    ({"trials": {"slope_deg": [20.0, 5.0]}}, "slope_deg"),
    ({"tune": {"families": ["stairs"]}}, "tune.families"),
])
def test_config_errors_name_the_key(patch: dict, match: str) -> None:
    data = json.loads(json.dumps(TINY))
    for k, table in patch.items():
        data.setdefault(k, {}).update(table)
    with pytest.raises(ConfigError, match=match):
        TuneConfig(data, "t.toml")


def test_example_tunes_parse() -> None:
    for name in ("tune-quick.toml", "tune-boards-slopes.toml", "tune-boards-slopes-flat.toml", "tune-boards-flat.toml",
                 "tune-escape-flat.toml", "tune-escape-long.toml"):
        cfg = TuneConfig.from_toml(ROOT / "examples" / name)
        assert cfg.encode(cfg.start) == pytest.approx(cfg.encode(cfg.decode(cfg.encode(cfg.start))), abs=1e-6)


def test_wilson_interval() -> None:
    # Reference values (Wilson 1927; e.g. Brown, Cai & DasGupta 2001): 5/10 -> 0.2366-0.7634, 0/10 -> 0-0.2775.
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    assert wilson_interval(0, 10) == (0.0, pytest.approx(0.2775, abs=1e-4))
    assert wilson_interval(10, 10) == (pytest.approx(0.7225, abs=1e-4), 1.0)
    assert format_rate(90, 100) == "90/100 = 90 % (95 % CI 83-94 %)"
    with pytest.raises(ConfigError):
        wilson_interval(11, 10)


def test_rate_and_paired_summaries_are_the_studies_rows() -> None:
    # The one JSON form of a rate and a paired comparison that the studies store (studies/*.py).
    r = rate_summary([True] * 5 + [False] * 5)
    assert (r["successes"], r["trials"], r["rate"]) == (5, 10, 0.5) and r["text"] == format_rate(5, 10)
    assert r["wilson95"] == list(wilson_interval(5, 10))
    e = rate_summary([])
    assert e["trials"] == 0 and math.isnan(e["rate"]) and e["text"] == "0/0"
    # b gains trials 0-2 over a and loses trial 3: exact two-sided p = 2 (1 + 4) / 16 = 0.625
    assert paired_summary([False, False, False, True, True], [True, True, True, False, True]) == {
        "gained": 3, "lost": 1, "p": 0.625}


def test_packaged_tuned_law_is_a_valid_firmware_law(tmp_path: Path) -> None:
    # echinus/data/tuned.toml (experiment 5's "tuned" row) is run 4's pick: a point inside the ranges of the
    # config that tuned it, whose start is the defaults with the escape on; the firmware generator (its
    # fixed-point limits) accepts it.
    file = ROOT / "src/echinus/data/tuned.toml"
    law = load_gait(file)
    cfg = TuneConfig.from_toml(ROOT / "examples" / "tune-escape-flat.toml")
    assert cfg.start == GaitParams() and cfg.start.escape_kicks > 0
    assert {"escape_gain", "escape_angle_deg", "escape_duration"} <= set(cfg.ranges)
    for k, (lo, hi) in cfg.ranges.items():
        assert lo <= getattr(law, k) <= hi, k
    assert law != cfg.start
    untuned = {k: x for k, x in law.to_dict().items() if k not in cfg.ranges}
    assert untuned == {k: x for k, x in cfg.start.to_dict().items() if k not in cfg.ranges}
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import gen_defaults
    finally:
        sys.path.remove(str(ROOT / "tools"))
    assert gen_defaults.main(["--gait", str(file), "--out", str(tmp_path / "gen")]) == 0


def test_mujoco_trials_in_forked_workers_give_the_in_process_rows() -> None:
    """On MuJoCo (which holds the GIL) jobs > 1 runs the chunks in a LocalExecutor's forked workers: the rows
    are those of jobs = 1, in the same order."""
    pytest.importorskip("mujoco", reason="the mujoco plant: pip install 'echinus[mujoco]'")
    setup = T.TrialSetup(plant="mujoco", length=0.5, timeout=3.0, stuck_time=2.0)
    trials = T.trial_list(["boards", "slope"], "validation", 1)
    gaits = [GaitParams(), GaitParams(alpha_deg=20.0)]
    one = T.evaluate(gaits, trials, setup, jobs=1)
    two = T.evaluate(gaits, trials, setup, jobs=2)
    assert [len(r) for r in one] == [2, 2]
    assert json.dumps(two) == json.dumps(one)  # NaN-safe, leaf for leaf
