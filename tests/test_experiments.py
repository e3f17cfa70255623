"""`echinus reproduce`: the experiments of Sec. 4 in their --quick protocol."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from echinus.control.gait import GaitParams
from echinus.eval.experiments import EXPERIMENTS, reproduce
from echinus.eval.experiments import rough as rough_module
from echinus.eval.experiments.common import load_protocol, make_path, trial_closed
from echinus.model.terrain import Terrain


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("reproduce")
    results = reproduce(out, quick=True, workers=2, progress=False)
    return out, results


def _tables(report: str) -> dict[str, list[list[str]]]:
    """The markdown tables of the report, per section title number (1-10)."""
    tables: dict[str, list[list[str]]] = {}
    section = None
    for line in report.splitlines():
        m = re.match(r"## (\d+)\. ", line)
        if m:
            section = m.group(1)
            tables[section] = []
        elif section and line.startswith("| ") and not line.startswith("|---"):
            tables[section].append([c.strip() for c in line.strip("|").split("|")])
    return tables


def test_report_numbers_match_results_json(quick: tuple[Path, dict]) -> None:
    out, results = quick
    report = (out / "report.md").read_text()
    on_disk = json.loads((out / "results.json").read_text())
    tables = _tables(report)
    assert sorted(tables, key=int) == [str(k) for k in range(1, len(EXPERIMENTS) + 1)]
    for n, name in enumerate(EXPERIMENTS, start=1):
        rows = on_disk[name]["rows"]
        header, *body = tables[str(n)]
        assert header == on_disk[name]["columns"]
        assert len(body) == len(rows)
        for got, want in zip(body, rows, strict=True):
            assert got == [f"{c:g}" if isinstance(c, float) else str(c) for c in want]
        for fig in re.findall(rf"!\[{name}\]\(([^)]+)\)", report):
            assert (out / fig).read_bytes()[:4] == b"\x89PNG"
    assert on_disk["meta"]["quick"] is True
    assert results["open_loop"]["rows"] == on_disk["open_loop"]["rows"]


def test_every_trial_is_counted(quick: tuple[Path, dict]) -> None:
    _, r = quick
    proto = load_protocol(quick=True)
    rough = r["rough"]["numbers"]
    assert len(rough["trials"]) == proto["rough"]["trials"]
    assert rough["success_rate"] == pytest.approx(
        sum(t["outcome"] == "reached" for t in rough["trials"]) / proto["rough"]["trials"])
    # The laws side by side on the same trials: the first is the table's own; the paper's law has no
    # remedy for a dead point, so it reaches no more than the omni law does (measured: 3, 1 and 0 of 4).
    laws = rough["by_law"]
    assert list(laws) == proto["rough"]["laws"] and laws["default"] == sum(
        t["outcome"] == "reached" for t in rough["trials"])
    assert laws["paper (Eq. 19 only)"] <= laws["omni, no escape"] <= laws["default"]
    # The tuned law (issue 11: beside the paper's and the current law) ran with the packaged file's
    # parameters, which differ from the defaults; the other rows ran with the defaults plus their override.
    params = rough["law_params"]
    assert list(params) == list(laws)
    with open(Path(rough_module.__file__).parents[2] / "data" / "tuned.toml", "rb") as f:
        tuned = tomllib.load(f)["gait"]
    assert params["tuned (echinus tune, run 4)"] == GaitParams.from_dict(tuned).to_dict() != params["default"]
    assert params["default"] == GaitParams().to_dict()
    assert params["omni, no escape"] == {**GaitParams().to_dict(), "escape_kicks": 0}
    dist = r["disturbance"]["numbers"]
    assert dist["trials"] == proto["disturbance"]["trials"] == len(dist["runs"])
    assert dist["recovered"] == sum(run["recovered"] for run in dist["runs"])
    # Each push really pushed the robot off its path.
    assert all(run["max_deviation_m"] > 0.02 for run in dist["runs"])


def test_obstacle_is_avoided_and_path_rejoined(quick: tuple[Path, dict]) -> None:
    _, r = quick
    n = r["obstacle"]["numbers"]
    assert n["outcome"] == "reached" and n["rejoined"]
    assert n["min_clearance_m"] > 0.2  # the legs (0.2-0.4 m) never reached it: clearance from the centre


def test_closed_loop_beats_open_loop_on_the_s_path(quick: tuple[Path, dict]) -> None:
    _, r = quick
    s = r["closed_vs_open"]["numbers"]["s@0.5"]
    assert s["closed_mean_m"] < s["open_mean_m"]


def test_same_numbers_with_one_worker_as_side_by_side(quick: tuple[Path, dict], tmp_path: Path) -> None:
    # The fixture ran every experiment concurrently (2 worker processes, gaits made beforehand); one
    # worker runs them in turn in this process, making its gaits as it goes: the numbers must not depend on it.
    names = ["open_loop", "disturbance", "faults"]
    one = reproduce(tmp_path / "one", quick=True, workers=1, only=names, progress=False)
    for n in names:
        assert json.dumps(one[n], sort_keys=True) == json.dumps(quick[1][n], sort_keys=True), n


def test_terrain_trials_reproducible_and_failures_reported() -> None:
    path = make_path("line@1.0")
    boards = Terrain.boards(seed=2, max_height=0.2, count=6, area=(0.3, 1.0, -0.6, 0.6))
    a = trial_closed(path, "prototype", 2, 60.0, terrain=boards, stuck_time=30.0)
    b = trial_closed(path, "prototype", 2, 60.0, terrain=boards, stuck_time=30.0)
    assert a.score == b.score
    np.testing.assert_array_equal(a.xy, b.xy)
    # A trial that cannot succeed (2 s to cover the line) is reported as failed with its reason.
    c = trial_closed(path, "prototype", 2, 2.0)
    assert c.score["outcome"] == "timeout"


def test_push_trials_reproducible() -> None:
    path = make_path("line@1.0")
    push = {"kind": "impulse", "time": 3.0, "direction": 1.0, "size": 1.2, "duration": 0.0}
    a = trial_closed(path, "prototype", 5, 80.0, push=push)
    b = trial_closed(path, "prototype", 5, 80.0, push=push)
    assert a.score == b.score and a.extra == b.extra


def test_bad_protocol_inputs(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="experiment 'teleport' is unknown"):
        reproduce(tmp_path / "x", only=["teleport"], progress=False)
    assert not (tmp_path / "x" / "report.md").exists()
    bad = tmp_path / "p.toml"
    bad.write_text("[omni]\nheadings = 8\n[warp]\nx = 1\n")
    with pytest.raises(ValueError, match=r"p.toml: top level: unknown key\(s\) \['warp'\]"):
        load_protocol(bad)
    with pytest.raises(ValueError, match="path = 'spiral@1' is unknown"):
        make_path("spiral@1")


def _open_loop_means(results: dict, path: str) -> dict[str, float]:
    nums = results["open_loop"]["numbers"]
    return {m: nums[f"{path}/{m}"]["mean_error_m"] for m in ("proposed", "discrete", "ik")}


def test_proposed_open_loop_gait_is_best_on_the_line(quick: tuple[Path, dict]) -> None:
    _, r = quick
    e = _open_loop_means(r, "line@1.0")
    assert e["proposed"] < e["discrete"] and e["proposed"] < e["ik"]


def test_proposed_open_loop_gait_is_best_on_s_and_o(quick: tuple[Path, dict]) -> None:
    # Fig. 10's ordering, since the proposed gait's law is picked over the prototype prior (issue 26;
    # the default law generated on one model loses the S and the O to the discrete gait: "one model")
    _, r = quick
    for path in ("s@0.5", "o@0.5"):
        e = _open_loop_means(r, path)
        assert e["proposed"] < e["discrete"] and e["proposed"] < e["ik"], (path, e)


def test_open_loop_proposed_gait_is_picked_over_the_tuning_prior(quick: tuple[Path, dict]) -> None:
    """Experiment 3's proposed gait: the law of the protocol's grid with the lowest mean error over N
    prototypes of the tuning seeds (never a robot it is scored on), recorded per path."""
    p = load_protocol(quick=True)["open_loop"]
    n = quick[1]["open_loop"]["numbers"]
    grid = {(a, b) for a in p["ensemble_alphas"] for b in p["ensemble_betas"]} | {(GaitParams().alpha_deg,
                                                                                   GaitParams().beta_deg)}
    for q in p["paths"]:
        e = n["ensemble"][q]
        assert e["plants"] == p["ensemble"] and (e["alpha_deg"], e["beta_deg"]) in grid, e
        assert f"{q}/one model" in n  # the one-model gait beside it


def test_calibrated_ensemble_column(quick: tuple[Path, dict]) -> None:
    """Experiment 9 (issue 26, item 4): the gait picked over the robot's fit.json posterior beside the
    nominal and calibrated-point gaits, on the same robot and deployments, with its paired difference."""
    n = quick[1]["calibrated"]["numbers"]
    for q in ("line@1.0", "s@0.5", "o@0.5"):
        row = n[f"{q}/calibrated ensemble"]
        assert len(row["per_robot_m"]) == len(n["robots"]) and np.isfinite(row["mean_error_m"])
        d = n[f"{q}/calibrated ensemble - proposed"]["mean_m"]
        assert d == pytest.approx(row["mean_error_m"] - n[f"{q}/proposed"]["mean_error_m"])
        assert {"ensemble_lowest_of_fig10", "ensemble_below_nominal"} <= set(n["goal"][q])


def test_open_loop_accuracy_degrades_with_model_mismatch(quick: tuple[Path, dict]) -> None:
    # With no mismatch (spread 0: the nominal model itself) the proposed open-loop gait is the most
    # accurate, as the paper reports for its calibrated model; the closed loop stays accurate.
    n = quick[1]["mismatch"]["numbers"]
    assert n["proposed@0"]["mean_error_m"] < n["discrete@0"]["mean_error_m"]
    assert n["proposed@0"]["std_error_m"] == 0.0  # the same plant for every seed
    assert n["closed@1"]["mean_error_m"] < n["proposed@1"]["mean_error_m"]


def test_faults_experiment_rates_and_intervals(quick: tuple[Path, dict]) -> None:
    """The faults section: every case has its Wilson 95 % interval around its rate, the healthy robot
    reaches, and the sensor outages are scored against it."""
    from echinus.eval.experiments.faults import wilson

    assert wilson(0, 60)[0] == 0.0 and wilson(60, 60)[1] == 1.0
    lo, hi = wilson(11, 12)
    assert lo < 11 / 12 < hi and hi - lo < 0.5  # the textbook value: (0.646, 0.985)
    assert abs(lo - 0.646) < 1e-3 and abs(hi - 0.985) < 1e-3
    n = quick[1]["faults"]["numbers"]
    for key, st in n.items():
        if isinstance(st, dict):
            assert st["wilson95"][0] <= st["rate"] <= st["wilson95"][1], key
            assert st["reached"] <= st["trials"]
    assert n["healthy / line@1.0"]["reached"] == n["healthy / line@1.0"]["trials"]
    assert "camera blackout 3 s / line@1.0" in n and "one dead leg / line@1.0" in n


def test_calibrated_column_true_model_is_as_precise_as_no_mismatch(quick: tuple[Path, dict]) -> None:
    """Experiment 9: the proposed gait generated on the robot's own (drawn) parameters is as precise
    as with no mismatch (within the issue's 1.5x) and beats the discrete gait (experiment 3's, on other
    robots) on every path: Fig. 10's claim holds when the model is right. The calibration ran on a
    fresh robot from its recorded runs and wrote a model.toml that `echinus run --config` accepts."""
    from echinus.eval.runs import RunConfig

    out, r = quick
    n = r["calibrated"]["numbers"]
    for q in ("line@1.0", "s@0.5", "o@0.5"):
        assert n[f"{q}/true model"]["ratio_to_no_mismatch"] < 1.5, q
        assert n[f"{q}/true model"]["mean_error_m"] < _open_loop_means(r, q)["discrete"], q
    assert n["robots"] == [3000] and not set(n["deploy_seeds"]) & {1, 2}
    model = out / "calibrated" / "p3000" / "model.toml"
    cfg = RunConfig.from_toml(model)
    assert cfg.model is not None and cfg.model.contact.mu_s == pytest.approx(n["calibration"]["3000"]["mu_s"][1])


def test_calibrated_by_the_designed_plan_reaches_its_bound(quick: tuple[Path, dict]) -> None:
    """Experiment 9's default calibration (issue 26): the designed plan, written as `calibrate --plan`
    writes it, deployed on the robot and fitted through its rolls. Where the plan bounds a parameter
    (a finite Cramer-Rao sd in its plan.json: the legs it pushes, mu_s), the fit lands within 4 of those
    sd of the robot's drawn value (the fits of docs/calibration.md land at 0.8-2.2 x the bound, RMS),
    which for these gains (bounds 0.4 %) is closer than the nominal guess 1.0 whenever that is off by 2 %."""
    out, r = quick
    n = r["calibrated"]["numbers"]
    plan = json.loads((out / "calibrated" / "plan" / "plan.json").read_text())
    assert (out / "calibrated" / "plan" / "gait.csv").is_file()
    assert n["calibration_protocol"]["calibration"] == "plan"
    assert n["calibration_protocol"]["plan"]["duration_s"] == plan["duration_s"]
    assert plan["calibrate"]["roll_tilt_deg"] == pytest.approx(30.0)  # through the rolls
    fit = json.loads((out / "calibrated" / "p3000" / "fit.json").read_text())
    assert [Path(x).name for x in fit["runs"]] == ["p3000_plan"]
    f = n["calibration"]["3000"]
    truth, got = (np.asarray(x) for x in f["leg_gains"])
    sd = np.array([plan["cramer_rao_sd"][f"leg_gain_{i}"] or np.inf for i in range(len(truth))])
    bounded = sd < 0.005
    assert bounded.sum() >= 3, sd  # the 36 s plan pushes with at least three legs
    assert np.all(np.abs(got - truth)[bounded] < 4 * sd[bounded]), (got - truth, sd)
    mu_true, mu_fit = f["mu_s"]
    assert abs(np.log(mu_fit / mu_true)) < 4 * plan["cramer_rao_sd"]["mu_s"]


def test_calibrated_by_two_s_runs_is_one_option_away(tmp_path: Path) -> None:
    """`calibration = "s_runs"`: experiment 9 as before issue 26, the robot's two closed-loop runs
    recorded and fitted (no plan designed), on one path."""
    from echinus.eval.experiments.calibrated import exp_calibrated
    from echinus.eval.experiments.common import Context

    p = {**load_protocol(quick=True)["calibrated"], "calibration": "s_runs", "paths": ["line@1.0"],
         "methods": ["proposed", "calibrated"]}
    sec = exp_calibrated(Context(tmp_path, 1, False), p)
    n = sec.numbers
    assert n["calibration_protocol"]["calibration"] == "s_runs" and "plan" not in n["calibration_protocol"]
    assert not (tmp_path / "calibrated" / "plan").exists()
    fit = json.loads((tmp_path / "calibrated" / "p3000" / "fit.json").read_text())
    assert [Path(x).name for x in fit["runs"]] == [f"p3000_s{s}" for s in p["record_seeds"]]
    assert len(n["calibration"]["3000"]["recorded"]) == len(p["record_seeds"])
    assert np.isfinite(n["line@1.0/calibrated"]["mean_error_m"])
    assert f"deployments {', '.join(str(s) for s in p['record_seeds'])}" in sec.setup


@pytest.mark.xfail(strict=True, reason="issue 10 item 4 is not met: within 1.5x of no mismatch on the S the "
                   "open-loop gait needs the leg gains to better than 0.1 % RMS and mu_s to better than 1 % "
                   "(studies/open_loop_tolerance.py: 5 and 3 of 8 robots miss at those errors); the designed "
                   "plan fits the gains to 0.40-0.66 % RMS on robots 3000-3009 (two S runs: 1.0-2.2 %; the "
                   "quick 36 s plan leaves 8 of 12 legs at the nominal 1.0), and on 10 robots the calibrated "
                   "point gait is worse than the nominal one on the S and the O (docs/experiments.md, experiment 9)")
def test_calibrated_model_is_close_enough_for_an_open_loop_gait(quick: tuple[Path, dict]) -> None:
    # Not the goal's own check on the quick robot: that one robot's outcome is a lottery (with 4 windows
    # instead of 6 it meets the goal on all three paths, with 6 it misses the O by 4x).
    f = quick[1]["calibrated"]["numbers"]["calibration"]["3000"]
    assert f["gain_rms_error_fit"] < 0.001, f
    assert abs(f["mu_s"][1] / f["mu_s"][0] - 1) < 0.01, f
    assert abs(f["k_n"][1] / f["k_n"][0] - 1) < 0.10, f


def test_calibrated_protocol_inputs(tmp_path: Path) -> None:
    from echinus.eval.experiments.calibrated import exp_calibrated
    from echinus.eval.experiments.common import Context

    p = dict(load_protocol(quick=True)["calibrated"])
    ctx = Context(tmp_path, 1, False)
    with pytest.raises(ValueError, match=r"deploy_seeds \[2\] are also record_seeds"):
        exp_calibrated(ctx, {**p, "calibration": "s_runs", "deploy_seeds": [2, 3]})
    with pytest.raises(ValueError, match=r"deploy_seeds \[1\] are also plan_seed"):
        exp_calibrated(ctx, {**p, "deploy_seeds": [1, 3]})
    with pytest.raises(ValueError, match=r"calibrated.calibration = 'runs': allowed 'plan', 's_runs'"):
        exp_calibrated(ctx, {**p, "calibration": "runs"})
    with pytest.raises(ValueError, match=r"calibrated.plan_budget = 5.0 is outside the allowed range \[10, 600\] s"):
        exp_calibrated(ctx, {**p, "plan_budget": 5.0})
    with pytest.raises(ValueError, match=r"calibrated.plan_settle = -1.0 is outside the allowed range \[0, 5\] s"):
        exp_calibrated(ctx, {**p, "plan_settle": -1.0})
    with pytest.raises(ValueError, match=r"calibrated.plan_iterations"):
        exp_calibrated(ctx, {**p, "plan_iterations": 0})
    assert not (tmp_path / "calibrated").exists()  # refused before any work
    with pytest.raises(ValueError, match="calibrated.methods"):
        exp_calibrated(ctx, {**p, "methods": ["proposed", "discrete"]})
    with pytest.raises(ValueError, match="calibrated.methods"):
        exp_calibrated(ctx, {**p, "methods": ["proposed", "calibrated", "oracle"]})


def test_learned_experiment_controllers_side_by_side(quick: tuple[Path, dict]) -> None:
    from echinus.eval.stats import mcnemar, wilson_interval
    from echinus.util.seeds import split_of

    n = quick[1]["learned"]["numbers"]
    p = load_protocol(quick=True)["learned"]
    counts = {"boards": p["boards"], "slopes": p["slopes"], "flat": p["flat"], "dead leg": p["dead_legs"]}
    for name, k in counts.items():  # only held-out seeds, the same for every controller
        first, last = n["seeds"][name]
        assert last - first + 1 == k and split_of(first) == split_of(last) == "test"
    for c in ("paper", "law", "policy"):
        for name, k in counts.items():
            r = n[c][name]
            assert r["trials"] == k and 0.0 <= r["rate"] <= 1.0 and r["rate"] == r["successes"] / k
            assert tuple(r["wilson95"]) == wilson_interval(r["successes"], k)
            assert r["wilson95"][0] <= r["rate"] <= r["wilson95"][1]
        for name in ("boards", "slopes", "flat"):
            runs = n[c]["runs"][name]
            assert [x["seed"] for x in runs] == list(range(n["seeds"][name][0], n["seeds"][name][1] + 1))
            assert n[c][name]["successes"] == sum(x["outcome"] == "reached" for x in runs)
        assert n[c]["dead_leg_reached"] >= n[c]["dead leg"]["successes"]
        assert [x["leg"] for x in n[c]["dead_leg_per_leg"]] == list(range(p["dead_legs"]))
    # McNemar recomputed from the paired outcomes of the boards
    ok = {c: [x["outcome"] == "reached" for x in n[c]["runs"]["boards"]] for c in ("law", "policy")}
    assert tuple(n["mcnemar_policy_vs_law"]["boards"].values()) == mcnemar(ok["law"], ok["policy"])
    # Flat ground: the packaged law and the policy reach the end of every line (held-out: 30 of 30 each,
    # docs/results/README.md); the paper's law stalls at its dead point (docs/gait.md), so no such claim.
    for c in ("law", "policy"):
        assert n[c]["flat"]["successes"] == p["flat"]
    # The policy rolls faster: 89 vs 37.5 mm/s over the full protocol's 30 held-out lines (the evaluation's
    # first 30, docs/results/learning/eval.json), at least 1.13x the law on every one of them (same seed), and
    # its slowest run (45 mm/s) is 1.07x the law's fastest (42 mm/s): 1.05x holds for the means of any subset
    # of those seeds, the quick protocol's included.
    assert n["policy"]["flat_speed"]["mean_mm_s"] > 1.05 * n["law"]["flat_speed"]["mean_mm_s"]
    # Every speed is a real roll: a 3 m line at 20-200 mm/s (a 300 s timeout allows >= 10 mm/s)
    for c in ("law", "policy"):
        assert 20.0 < n[c]["flat_speed"]["mean_mm_s"] < 200.0


def test_learned_trials_are_the_training_families_draws() -> None:
    # Experiment 10 repeats the training's 'uphill' draw (eval may not import echinus.tuning): the same
    # seeds must give the same trials, compared here in one process with echinus.tuning.policy_trials.
    from echinus.eval.experiments import learned
    from echinus.tuning import policy_trials as P

    pol = learned.packaged_policy()
    diff = P.Difficulty(families=("uphill",), slope_deg=(0.0, 10.0))
    want = P.evaluate([None, pol], P.trial_list(("uphill",), "test", 2), diff, "prototype", 300.0, 30.0, 2)
    from echinus.eval.experiments.common import SPEC

    for k, (kw, rows) in enumerate(zip(({}, {"policy": pol, "gait_params": pol.gait}), want, strict=True)):
        for row in rows:
            terrain, a = learned.uphill(row["seed"], 10.0)
            assert a == row["terrain_angle_deg"]
            got = trial_closed(make_path("line@3.0"), "prototype", row["seed"], 300.0, terrain=terrain,
                               stuck_time=30.0, initial={"position": (0.0, 0.0, SPEC.rest_height())}, **kw).score
            assert (got["outcome"], got["duration_s"], got["completion"]) == (
                row["outcome"], row["duration_s"], row["completion"]), (k, row["seed"])


def test_packaged_policy_is_the_evaluated_one() -> None:
    # echinus/data/policy.toml is the policy docs/results/learning/eval.md judged
    from echinus.control.law_files import load_policy
    from echinus.eval.experiments.learned import packaged_policy

    root = Path(__file__).resolve().parents[1]
    assert packaged_policy() == load_policy(root / "docs/results/learning/policy.toml")
