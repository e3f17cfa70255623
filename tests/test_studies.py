"""The research scripts in studies/ (studies/README.md) are not imported by the package, so nothing else
would notice a moved or renamed name breaking one: every study loads, answers ``--help`` in-process,
says its question, command and write-up, writes under docs/results/<study>/ by default, finds packaged data
through package resources, and the cheap modes run."""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path
from types import ModuleType

import pytest

from study_loader import load_study

ROOT = Path(__file__).resolve().parents[1]
STUDIES = sorted((ROOT / "studies").glob("*.py"))


def _load(path: Path) -> ModuleType:
    return load_study(path)


def _run(path: Path, args: list[str], monkeypatch: pytest.MonkeyPatch) -> None:
    mod = _load(path)
    monkeypatch.setattr(sys, "argv", [str(path), *args])
    mod.main()


def test_the_studies_are_the_readmes_rows() -> None:
    assert STUDIES, "studies/ holds no study"
    rows = re.findall(r"^\| `([a-z_]+\.py)` \|", (ROOT / "studies" / "README.md").read_text(), flags=re.M)
    assert sorted(rows) == [p.name for p in STUDIES]
    # benchmarks/ keeps speed measurements only: no study was left there or copied back
    assert not {p.name for p in STUDIES} & {p.name for p in (ROOT / "benchmarks").glob("*.py")}


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_study_loads_answers_help_and_says_where_it_writes(path: Path, monkeypatch: pytest.MonkeyPatch,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    mod = _load(path)
    doc = mod.__doc__ or ""
    assert "?" in doc.split("\n\n")[0], f"{path.name}: the docstring's first paragraph asks its question"
    assert f"python studies/{path.name}" in doc, f"{path.name}: the docstring says how to run it"
    assert re.search(r"docs/[a-z_-]+\.md", doc), f"{path.name}: the docstring names where it is written up"
    assert mod.RESULTS == ROOT / "docs" / "results" / path.stem  # the default output folder
    text = path.read_text()
    # packaged data through package resources, never a path into the source tree or the working folder
    assert not re.search(r"""["']src/echinus|"src", "echinus\"""", text), path.name
    assert "open(" not in text.replace("json.load(open(", ""), f"{path.name}: write through echinus.util.files"
    monkeypatch.setattr(sys, "argv", [str(path), "--help"])
    with pytest.raises(SystemExit) as e:
        mod.main()
    assert e.value.code == 0
    assert capsys.readouterr().out.startswith("usage:")


def test_climb_limit_static_bounds_are_the_documented_ones() -> None:
    # The static half of ``--static`` (2-3 s CPU; its stance-and-tip half takes ~30 s and is left out):
    # docs/tuning.md's table gives the best tip past an edge as 6.8 deg for a face (63/63/63) and 20.3 deg
    # for 63/63/117 on the 21^3 grid; 0.05 deg = the table's rounding.
    from echinus.model.robot import RobotSpec

    mod = _load(ROOT / "studies" / "climb_limit.py")
    spec = RobotSpec.paper12()
    st = mod.static_margins(spec, n_grid=21)
    assert len(st) == 220 and [b for _, b, _ in st] == sorted((b for _, b, _ in st), reverse=True)  # C(12, 3)
    best = {k: max(b for t, b, _ in st if mod.triple_kind(spec, t) == k) for k in ("63/63/63", "63/63/117")}
    assert best["63/63/63"] == pytest.approx(6.8, abs=0.05)
    assert best["63/63/117"] == pytest.approx(20.3, abs=0.05)


def test_yaw_align_study_cheap_run_writes_its_rows(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # One closed-loop run (the line, the IMU 30 deg off, the estimator on): the JSON row it writes.
    out = tmp_path / "yaw.json"
    _run(ROOT / "studies" / "yaw_align_study.py", ["--paths", "line", "--angles", "30", "--seeds", "1", "--only", "on",
                                                   "--threads", "1", "--json", str(out)], monkeypatch)
    rows = json.loads(out.read_text())["rows"]
    assert [(r["path"], r["angle_deg"], r["estimator"], r["trials"]) for r in rows] == [("line", 30.0, "on", 1)]
    assert len(rows[0]["mean_cross_track_cm"]) == 1 and len(rows[0]["final_error_deg"]) == 1


def test_ik_statics_trace_writes_what_it_prints(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    _run(ROOT / "studies" / "ik_statics.py", ["trace", "--every", "5", "--out", str(tmp_path)], monkeypatch)
    printed = capsys.readouterr().out
    assert printed.startswith("start yaw ") and (tmp_path / "trace.txt").read_text() == printed


def test_slope_probe_on_one_seed_counts_every_setting(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # 14 settings x (5 straight-up slopes + 1 validation seed) on the compiled loop: a few seconds.
    mod = _load(ROOT / "studies" / "slope_probe.py")
    monkeypatch.setattr(sys, "argv", ["slope_probe.py", "1", "--out", str(tmp_path)])
    mod.main()
    res = json.loads((tmp_path / "slope_probe.json").read_text())["reached_completion"]
    assert list(res) == list(mod.SETTINGS)
    for kinds in res.values():
        assert sum(len(x) for x in kinds.values()) == 6 and {f"up {a}" for a in (5, 6, 7, 8, 10)} <= set(kinds)


def test_policy_heldout_omni_on_two_test_starts_pairs_law_and_policy(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    # Two omnidirectional starts (test seeds 30000, 30001; headings 0 and 45 deg) for the law and the packaged
    # policy on the compiled loop (~1 s), then the md table from the JSON.
    path = ROOT / "studies" / "policy_heldout.py"
    _run(path, ["omni", "--n", "2", "--jobs", "1", "--out", str(tmp_path)], monkeypatch)
    res = json.loads((tmp_path / "omni_prototype.json").read_text())
    for name in ("law", "policy"):
        rows = res["rows"][name]
        assert [(r["seed"], r["heading_deg"]) for r in rows] == [(30000, 0.0), (30001, 45.0)]
        for r in rows:  # the omni test's rule: 1 m along the heading, the drift under 15 % of it
            assert r["success"] == (r["one_metre"] and r["lateral_ratio"] < 0.15)
        assert res[name]["successes"] == sum(r["success"] for r in rows)
    _run(path, ["report", "--out", str(tmp_path)], monkeypatch)
    assert "2 omnidirectional starts" in (tmp_path / "policy_heldout.md").read_text()


def test_policy_heldout_start_row_on_tuning_starts_and_its_saved_file(tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    # The start grid on two tuning starts a plant (seeds 10000, 10001) and one flat line: the packaged policy
    # and one setting; then --save writes that setting as a policy file the loader reads back.
    from echinus.control.law_files import load_policy

    path = ROOT / "studies" / "policy_heldout.py"
    before = str(ROOT / "docs" / "results" / "policy_start" / "policy_before.toml")  # the packaged one has a start row
    _run(path, ["start", "--n", "2", "--flat", "1", "--share", "3", "--window", "20", "--dead", "0.1", "--jobs", "1",
                "--policy", before, "--out", str(tmp_path)], monkeypatch)
    res = json.loads((tmp_path / "start_grid.json").read_text())
    assert res["split"] == "tuning" and len(res["settings"]) == 2
    assert res["settings"][1]["start_time"] == 20.0 and res["settings"][1]["share"] == 3.0
    for row in res["settings"]:
        assert row["prototype"]["successes"] + len(row["prototype"]["failed_seeds"]) == 2
        assert set(row["prototype"]["failed_seeds"]) <= {10000, 10001}
    _run(path, ["start", "--share", "3", "--window", "20", "--dead", "0.1", "--policy", before,
                "--save", str(tmp_path / "s.toml")], monkeypatch)
    pol = load_policy(tmp_path / "s.toml")
    assert pol.signals[-1] == "start" and pol.mix[-1] == 3.0 and (pol.start_time, pol.start_dead) == (20.0, 0.1)
    assert pol.a[-16:] == (0.0,) * 16 and pol.b[-16:] == (0.0,) * 16


def test_policy_heldout_paired_reruns_stored_rows_and_puts_the_detour_on(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    # Two omni starts stored by `omni`; `paired omni` reruns both (the check) and the same policy again: the
    # same rows, McNemar 0 / 0. Then the leg stuck at 15 s (seed 30000) with --detour against the stored
    # eval.json: its seed reproduces without the detour, and the settings on the row are board_detour.py's pick.
    path = ROOT / "studies" / "policy_heldout.py"
    _run(path, ["omni", "--n", "2", "--jobs", "1", "--out", str(tmp_path)], monkeypatch)
    _run(path, ["paired", "omni", "--n", "2", "--check", "2", "--jobs", "1", "--against",
                str(tmp_path / "omni_prototype.json"), "--label", "same", "--out", str(tmp_path)], monkeypatch)
    res = json.loads((tmp_path / "same.json").read_text())
    stored = json.loads((tmp_path / "omni_prototype.json").read_text())["rows"]["policy"]
    assert res["checked"] == [{"seed": 30000, "reproduced": True}, {"seed": 30001, "reproduced": True}]
    assert res["detour"] is None and res["mcnemar"] == {"gained": 0, "lost": 0, "p": 1.0}
    assert [r["lateral_ratio"] for r in res["rows"]] == [r["lateral_ratio"] for r in stored]
    evaluated = ROOT / "docs" / "results" / "policy_start" / "heldout" / "eval.json"
    before = ROOT / "docs" / "results" / "policy_start" / "policy_before.toml"  # eval.json's "other" (packaged then)
    _run(path, ["paired", "stuck", "--n", "1", "--check", "1", "--jobs", "1", "--detour", "--key", "other",
                "--policy", str(before), "--against", str(evaluated), "--label", "stuck", "--out", str(tmp_path)],
         monkeypatch)
    res = json.loads((tmp_path / "stuck.json").read_text())
    pick = _load(ROOT / "studies" / "board_detour.py").VARIANTS["pick"]
    assert res["checked"] == [{"seed": 30000, "reproduced": True}]
    assert all(res["detour"][k] == x for k, x in pick.items()) and res["detour"]["time"] > 0
    row = res["rows"][0]
    assert row["ok"] == (row["outcome"] == "reached" and row["duration_s"] <= 3 * row["healthy_s"])


def test_dead_leg_tipping_model_is_the_icosahedron_and_its_plans_never_use_the_dead_leg() -> None:
    import numpy as np

    import echinus as ec

    mod = _load(ROOT / "studies" / "dead_leg.py")
    dirs = ec.RobotSpec.paper12().leg_directions
    tri, closing = mod.faces(dirs)
    assert len(tri) == 20 and len(closing) == 30 and all(len(c) == 2 for c in closing.values())  # 20 faces, 30 edges
    # an equilateral start triangle of edge 1 on legs (0, 2, 6) (a face), the goal 3 edges further along its x
    a, b, c = tri[0]
    h = math.sqrt(3.0) / 2
    start = {a: np.array([0.0, 0.0]), b: np.array([1.0, 0.0]), c: np.array([0.5, h])}
    goal = np.array([3.5, h / 3])  # the centroid of a triangle of the strip along x: 6 tips away, no fewer
    free = mod.tip_plan(dirs, start, -1, goal, 0.01)
    assert free is not None and len(free) == 6
    for dead in range(12):
        plan = mod.tip_plan(dirs, start, dead, goal, 0.01)
        if dead in start:
            assert plan is None  # a dead leg under the robot is a trap in the model
            continue
        assert plan is not None and len(plan) >= 6
        face = {a, b, c}
        for x, y, pusher in plan:  # replay: each tip leaves the triangle the robot is on, pushed by its third leg
            assert face == {x, y, pusher} and pusher != dead
            face = {x, y, next(e for e in closing[tuple(sorted((x, y)))] if e != pusher)}
            assert dead not in face


def test_dead_leg_plan_gets_the_robot_to_the_end_without_the_dead_leg(tmp_path: Path) -> None:
    # Test seed 30011 (leg 11 stuck from t = 0, where the law, the policy and the beam search stay stuck): the
    # tipping plan, followed on the plant, ends within the tracker's 5 cm of the line's end (~1 s CPU).
    import numpy as np

    mod = _load(ROOT / "studies" / "dead_leg.py")
    r = mod.follow_plan(30011, 240.0)
    w = r.pop("world")
    assert r["leg"] == 11 and r["replans"] == 0 and r["tips"] == len(r["plan"] or []) > 16
    assert r["distance_m"] <= mod.GOAL
    assert w.state.leg_lengths[11] == w.robot.leg_length_min  # it never moved
    assert np.all(np.isfinite(r["position"]))


def test_board_detour_guard_variants_and_the_packaged_policys_mujoco_rows() -> None:
    # board_detour.py guard's variants are the pick with a slope guard (valid DetourParams); the packaged policy's
    # stored MuJoCo rows without the detour (the pairs of `mujoco --base start`) are test seeds 30000.. in order.
    from echinus.control.detour import DetourParams

    mod = _load(ROOT / "studies" / "board_detour.py")
    for grid in mod.GUARD_GRIDS.values():
        for name in grid:
            d = DetourParams(**mod.VARIANTS[name])
            assert d.guarded and d.slope_filter > 0.0
            assert {k: getattr(d, k) for k in mod.VARIANTS["pick"]} == mod.VARIANTS["pick"]
    rows = mod.start_mujoco_rows()
    assert [r["seed"] for r in rows] == list(range(30000, 30000 + len(rows))) and len(rows) >= 50


def test_dead_leg_on_the_dead_foot_no_neighbour_reaches_the_ground_and_no_move_leaves_it() -> None:
    # Validation seed 20006: leg 2 stuck from t = 0 at its shortest, under the robot (the start triangle 0, 2, 6,
    # a trap in the tipping model). The study's reach measurement: the two healthy support legs and the dead
    # leg's five neighbours driven to the end of their stroke, no neighbour foot comes within 1 cm of the
    # ground and the dead foot stays the lowest; a short role beam finds no move off it (~2 s CPU).
    import numpy as np

    mod = _load(ROOT / "studies" / "dead_leg.py")
    w, leg, end = mod.trial_world(20006)
    w.step(np.full(12, -mod.P.SPEC.leg_speed), int(round(1.0 / w.dt)))  # settle on the start triangle
    low = sorted(int(k) for k in np.argsort(mod._feet(w)[:, 2])[:3])
    assert leg == 2 and 2 in low
    r = mod._reach(w, leg, low, end)
    assert r["side+wing+back"]["neighbour_gap_m"] > 0.01 and r["wing+back"]["neighbour_gap_m"] > 0.05
    assert r["side+wing+back"]["dead_lift_m"] <= 0.0 and r["wing+back"]["dead_lift_m"] <= 0.0
    b = mod._beam(w, leg, low, end, np.random.default_rng(0), 1.0, 3, 4, 0.3, 4.0, 1.0, False)
    assert b["found"] is None and b["best_lift_m"] <= 0.0
