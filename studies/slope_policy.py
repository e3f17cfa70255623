"""Does a policy trained with the law's traverse on climb routes straight up slopes of up to 10 deg, without
losing boards, flat ground or the stuck leg? (docs/learning.md, "Slopes: a traverse", "A field for the
traverse")

    nice echinus train examples/train-slope.toml --out out/train-slope --jobs 2     # tuning seeds
    python studies/slope_policy.py pick --train out/train-slope                     # validation seeds
    python studies/slope_policy.py curve --train out/train-slope                    # the start per generation
    python studies/slope_policy.py test                                             # test seeds, once
    python studies/policy_heldout.py omni --policy docs/results/slope_policy/policy.toml --out DIR   # omni, S

``pick``: the candidates of the training (train.json's validation list: the start, the CMA mean, the best
and the mean of its last generations) run on VALIDATION seeds (echinus.util.seeds 20000..), paired against
the packaged policy (echinus/data/policy.toml) on the same trials: routes straight up U(0, 10) deg, boards
(piles <= 0.2 m), the flat 3 m line and the dead-leg family; ``echinus.tuning.train.pick`` chooses (a
candidate losing a family to the packaged policy with McNemar p < 0.2 is out; of the rest the best mean
objective). Writes docs/results/slope_policy/pick.json and the chosen policy.toml.
``curve``: the training's start on every generation's own tuning trials: how many candidates beat it there.
``test``: the chosen policy, the packaged policy and the packaged law (with its escape; defaults.toml) on
TEST seeds (30000..), paired: straight up U(0, 10) deg (100), any direction U(0, 10) deg (100), boards
(300), the flat 3 m line (100, with the mean speed), a leg stuck at 15 s on the 2 m line (12, one per leg,
studies/dead_leg.py's 3x-healthy rule), and the steepest slope climbed on ``--steep`` routes straight up
U(10, 14) deg (the climb study's limit is about 12 deg on a traverse). Wilson 95 % intervals, exact McNemar.
``mujoco``: straight up U(0, 10) deg on the MuJoCo plant (never used in training or the pick), test seeds.
The trials are the terrain benchmark's (echinus.tuning.policy_trials) with its rules: the tracker's end
reached, stuck = < 5 cm of progress in 30 s, 300 s timeout.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import time
from pathlib import Path
from typing import Any

from echinus.control.gait import GaitParams
from echinus.control.law_files import load_policy
from echinus.control.policy import PolicyParams, save_policy
from echinus.eval.experiments.learned import packaged_policy
from echinus.eval.stats import mcnemar
from echinus.tuning import policy_trials as P
from echinus.tuning.train import TrainConfig, objectives
from echinus.tuning.train import pick as train_pick
from echinus.util import files

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "slope_policy"
TIMEOUT, STUCK, TIME_WEIGHT, GUARD_P = 300.0, 30.0, 0.5, 0.2
DIFF = P.Difficulty(families=("uphill", "slope", "boards", "flat", "dead_leg"), boards_max_height=0.2,
                    slope_deg=(0.0, 10.0), dead_at=(5.0, 30.0))  # examples/train-hybrid.toml's validation stage
STEEP = (10.0, 14.0)
STUCK_AT = 15.0  # [s] the stuck-leg goal


def _study(name: str) -> Any:
    """Another study's module (a study is a script: loaded from its file)."""
    spec = importlib.util.spec_from_file_location(f"_study_{name}", Path(__file__).with_name(f"{name}.py"))
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_T = _study("traverse")  # the traverse study's summaries, one copy: reached, rates, steepest, by angle, speed
ok, rate_of, steepest, by_angle, speed = _T.ok, _T.rate_of, _T.steepest, _T.by_angle, _T.speed


def paired(base: list[bool], new: list[bool]) -> dict[str, Any]:
    g, lost, p = mcnemar(base, new)
    return {"gained": g, "lost": lost, "p": p, "text": f"{g} / {lost}, p = {p:.3g}"}


def slim(rs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    keep = ("seed", "outcome", "completion", "duration_s", "terrain_angle_deg", "terrain_uphill_deg")
    return [{k: r[k] for k in keep if k in r} for r in rs]


def dead_set(*args: Any) -> dict[str, Any]:
    """studies/dead_leg.py's stuck-leg set and its 3x-healthy rule."""
    out: dict[str, Any] = _study("dead_leg").dead_set(*args)
    return out


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _tag(a: argparse.Namespace) -> str:
    """The outputs' suffix: pick_TAG.json, policy_TAG.toml, test_TAG.json (one per training run)."""
    return f"_{a.tag}" if a.tag else ""


def controllers(policy: PolicyParams) -> dict[str, PolicyParams | None]:
    """name -> policy (None: the packaged law, GaitParams() = defaults.toml, as echinus.tuning.evaluate)."""
    return {"law": None, "packaged": packaged_policy(), "candidate": policy}


# ---- the pick on validation seeds -----------------------------------------------------------------------------


def pick(a: argparse.Namespace) -> dict[str, Any]:
    tr = json.loads((Path(a.train) / "train.json").read_text())
    cfg = TrainConfig(tr["config"], tr["source"])
    cands = [(c["name"], c["vector"]) for c in tr["validation"]["candidates"]]
    counts = {"uphill": a.uphill, "boards": a.boards, "flat": a.flat, "dead_leg": a.dead}
    per = {f: P.trial_list((f,), "validation", n, 0, purpose="tune") for f, n in counts.items() if n > 0}
    trials = [t for i in range(max(counts.values())) for f in per for t in per[f][i:i + 1]]
    pols: list[PolicyParams | None] = [packaged_policy(), *(cfg.start.with_vector(x) for _, x in cands)]
    t0, c0 = time.time(), time.process_time()
    rows = P.evaluate(pols, trials, DIFF, "prototype", TIMEOUT, STUCK, a.jobs)
    # train's pick with the packaged policy in the law's place: its vector is returned when every candidate is out
    res = train_pick(rows[0], [(n, list(x), rs) for (n, x), rs in zip(cands, rows[1:], strict=True)], [],
                     TIMEOUT, TIME_WEIGHT, GUARD_P)
    for c, rs in zip(res["candidates"], rows[1:], strict=True):
        c["steepest_uphill_deg"] = steepest([r for r in rs if r["family"] == "uphill"])
        print(f"{c['name']}: objective {c['objective']:.3f}, " + ", ".join(
            f"{f} {d['reached']:.2f} (packaged {d['law_reached']:.2f}; {d['gained']}/{d['lost']}, p {d['p']:.2g})"
            for f, d in c["families"].items()) + ("" if c["passed"] else "  OUT"), flush=True)
    chosen = res["chosen"] if res["chosen"] != "law" else "packaged policy"
    print(f"chosen: {chosen} (packaged policy objective {res['law']['objective']:.3f})", flush=True)
    out = {"train": str(a.train), "split": "validation", "trials": len(trials), "counts": counts,
           "seeds": [min(s for _, s in trials), max(s for _, s in trials)], "baseline": "packaged policy",
           **{k: x for k, x in res.items() if k != "vector"}, "chosen": chosen,
           "wall_s": time.time() - t0, "cpu_s": time.process_time() - c0, "load": load()}
    files.write_text(RESULTS / f"pick{_tag(a)}.json", json.dumps(out, indent=1) + "\n")
    if res["chosen"] != "law":
        won = next(c for c in res["candidates"] if c["name"] == res["chosen"])
        meta = {"source": f"echinus train {tr['source']}, then python studies/slope_policy.py pick",
                "chosen": res["chosen"], "validation_objective": won["objective"],
                "validation_reached": won["reached"], "validation_seeds": out["seeds"],
                "packaged_objective": res["law"]["objective"]}
        save_policy(RESULTS / f"policy{_tag(a)}.toml", cfg.start.with_vector(res["vector"]), meta)
    return out


def curve(a: argparse.Namespace) -> dict[str, Any]:
    """The training's start on each generation's own tuning trials (the same seeds every candidate ran): how
    many of the generation's candidates beat the start there, i.e. did the search find a direction at all."""
    tr = json.loads((Path(a.train) / "train.json").read_text())
    cfg = TrainConfig(tr["config"], tr["source"])
    t0, c0 = time.time(), time.process_time()
    rows = []
    for h in tr["history"]:
        g = h["generation"]
        diff = cfg.stage(g)
        trials = P.trial_list(diff.families, "tuning", cfg.trials, g * cfg.trials, purpose="tune")
        if [trials[0][1], trials[-1][1]] != h["seeds"]:
            raise SystemExit(f"generation {g}: its seeds {h['seeds']} are not train's rule's")
        rs = P.evaluate([cfg.start], trials, diff, cfg.plant, cfg.timeout, cfg.stuck_time, a.jobs)[0]
        f0 = objectives([rs], cfg.timeout, cfg.time_weight)[0]
        up = [r for r in rs if r["family"] == "uphill"]
        rows.append({"generation": g, "families": h["families"], "start_objective": f0,
                     "start_uphill": f"{sum(ok(up))}/{len(up)}", "best": h["objective_best"],
                     "mean": h["objective_mean"], "beat_start": sum(f > f0 for f in h["objectives"]),
                     "population": len(h["objectives"]), "sigma": h["sigma"]})
        print(g, h["families"], f"start {f0:.3f} (uphill {rows[-1]['start_uphill']}), best {h['objective_best']:.3f},"
              f" mean {h['objective_mean']:.3f}, {rows[-1]['beat_start']}/{rows[-1]['population']} beat it", flush=True)
    out = {"train": str(a.train), "rows": rows, "wall_s": time.time() - t0, "cpu_s": time.process_time() - c0,
           "load": load()}
    files.write_text(RESULTS / f"curve{_tag(a)}.json", json.dumps(out, indent=1) + "\n")
    return out


# ---- held out, once, on test seeds ------------------------------------------------------------------------------


def _set(ctls: dict[str, PolicyParams | None], family: str, n: int, diff: P.Difficulty, jobs: int,
         plant: str = "prototype") -> dict[str, Any]:
    trials = P.trial_list((family,), "test", n, 0, purpose="evaluate")
    t0, c0 = time.time(), time.process_time()
    rows = P.evaluate(list(ctls.values()), trials, diff, plant, TIMEOUT, STUCK, jobs)
    rs = dict(zip(ctls, rows, strict=True))
    cell: dict[str, Any] = {"seeds": [trials[0][1], trials[-1][1]], "plant": plant}
    for k, r in rs.items():
        cell[k] = {**rate_of(r), "rows": slim(r)}
        if family in ("uphill", "slope"):
            cell[k].update(steepest_deg=steepest(r), by_angle=by_angle(r) if diff.slope_deg == (0.0, 10.0)
                           else by_angle(r, (diff.slope_deg[0], 11.0, 12.0, 13.0, diff.slope_deg[1])))
        if family == "flat":
            cell[k]["speed"] = speed(r)
        cell[k]["objective"] = objectives([r], TIMEOUT, TIME_WEIGHT)[0]
    for base in ("law", "packaged"):
        if base in rs:
            cell[f"candidate_vs_{base}"] = paired(ok(rs[base]), ok(rs["candidate"]))
    cell.update(wall_s=time.time() - t0, cpu_s=time.process_time() - c0, load=load())
    print(family, plant, n, {k: cell[k]["text"] for k in ctls}, {k: x["text"] for k, x in cell.items()
                                                                 if k.startswith("candidate_vs_")},
          f"{cell['cpu_s']:.0f} s CPU, load {cell['load']}", flush=True)
    return cell


def test(a: argparse.Namespace) -> dict[str, Any]:
    ctls = controllers(load_policy(a.policy))
    path = RESULTS / f"test{_tag(a)}.json"
    res: dict[str, Any] = json.loads(path.read_text()) if path.exists() and a.keep else {}
    res.update({"policy": str(a.policy), "split": "test", "timeout_s": TIMEOUT, "stuck_s": STUCK})
    sets = res.setdefault("sets", {})
    plan = [("uphill", a.slopes, DIFF), ("steep", a.steep, P.Difficulty(families=("uphill",), slope_deg=STEEP)),
            ("boards", a.boards, DIFF), ("flat", a.flat, DIFF), ("slope", a.any_slopes, DIFF)]
    for name, n, diff in plan:
        if n > 0 and name not in sets:
            sets[name] = _set(ctls, "uphill" if name == "steep" else name, n, diff, a.jobs)
            files.write_text(path, json.dumps(res, indent=1) + "\n")
    if a.stuck and "stuck" not in sets:
        law = GaitParams()
        t0, c0 = time.time(), time.process_time()
        cell: dict[str, Any] = {}
        for k, pol in ctls.items():
            d = dead_set((pol, law), "test", 12, STUCK_AT, a.jobs)
            d.pop("_healthy")
            cell[k] = d
        for base in ("law", "packaged"):
            cell[f"candidate_vs_{base}"] = paired([r["within_3x"] for r in cell[base]["rows"]],
                                                  [r["within_3x"] for r in cell["candidate"]["rows"]])
        cell.update(wall_s=time.time() - t0, cpu_s=time.process_time() - c0, load=load())
        print("stuck at 15 s", {k: f"{cell[k]['within_3x']}/12" for k in ctls}, flush=True)
        sets["stuck"] = cell
        files.write_text(path, json.dumps(res, indent=1) + "\n")
    files.write_text(RESULTS / f"test{_tag(a)}.md", markdown(res))
    return res


def mujoco(a: argparse.Namespace) -> dict[str, Any]:
    ctls = {k: x for k, x in controllers(load_policy(a.policy)).items() if k in a.controllers}
    cell = _set(ctls, "uphill", a.n, DIFF, a.jobs, plant="mujoco")
    files.write_text(RESULTS / f"mujoco{_tag(a)}.json", json.dumps(cell, indent=1) + "\n")
    return cell


def markdown(res: dict[str, Any]) -> str:
    s = res["sets"]
    names = {"uphill": "straight up U(0, 10) deg", "slope": "any direction U(0, 10) deg",
             "boards": "boards (piles <= 0.2 m)", "flat": "flat 3 m line", "steep": "straight up U(10, 14) deg"}
    lines = ["| set (prototype plant, test seeds) | law | packaged policy | candidate | vs law | vs packaged |",
             "|---|---|---|---|---|---|"]
    for fam, label in names.items():
        if fam in s:
            c = s[fam]
            lines.append(f"| {label}, {c['seeds'][0]}-{c['seeds'][1]} | {c['law']['text']} | "
                         f"{c['packaged']['text']} | {c['candidate']['text']} | {c['candidate_vs_law']['text']} | "
                         f"{c['candidate_vs_packaged']['text']} |")
            if "steepest_deg" in c["law"]:
                def deg(x: float | None) -> str:
                    return "none" if x is None else f"{x:.1f} deg"
                lines.append("| ... steepest climbed; by angle | "
                             + " | ".join(f"{deg(c[k]['steepest_deg'])}; {', '.join(c[k]['by_angle'])}"
                                          for k in ("law", "packaged", "candidate")) + " | | |")
            if "speed" in c["law"]:
                lines.append("| ... mean speed [mm/s] (95 % CI) | " + " | ".join(
                    f"{c[k]['speed']['mean_mm_s']:.1f} ({c[k]['speed']['ci95_mm_s'][0]:.1f}-"
                    f"{c[k]['speed']['ci95_mm_s'][1]:.1f})" for k in ("law", "packaged", "candidate")) + " | | |")
    if "stuck" in s:
        c = s["stuck"]
        lines.append("| leg stuck at 15 s, 2 m line, within 3x healthy time (12) | " + " | ".join(
            f"{c[k]['within_3x']}/12" for k in ("law", "packaged", "candidate"))
            + f" | {c['candidate_vs_law']['text']} | {c['candidate_vs_packaged']['text']} |")
    lines += ["", "Wilson 95 % intervals; exact McNemar of the candidate against each (gained / lost). By angle: "
              "0-2.5, 2.5-5, 5-7.5, 7.5-10 deg (U(10, 14): 10-11, 11-12, 12-13, 13-14 deg)."]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("pick")
    p.add_argument("--train", default="out/train-slope")
    p.add_argument("--uphill", type=int, default=60)
    p.add_argument("--boards", type=int, default=60)
    p.add_argument("--flat", type=int, default=10)
    p.add_argument("--dead", type=int, default=12)
    c = sub.add_parser("curve")
    c.add_argument("--train", default="out/train-slope")
    t = sub.add_parser("test")
    t.add_argument("--slopes", type=int, default=100)
    t.add_argument("--any-slopes", type=int, default=100)
    t.add_argument("--boards", type=int, default=300)
    t.add_argument("--flat", type=int, default=100)
    t.add_argument("--steep", type=int, default=20)
    t.add_argument("--no-stuck", dest="stuck", action="store_false")
    t.add_argument("--keep", action="store_true", help="keep the sets already in test.json (an interrupted run)")
    m = sub.add_parser("mujoco")
    m.add_argument("--n", type=int, default=30)
    m.add_argument("--controllers", nargs="+", default=["law", "packaged", "candidate"],
                   choices=["law", "packaged", "candidate"])
    for q in (t, m):
        q.add_argument("--policy", default=str(RESULTS / "policy.toml"))
    for q in (p, c, t, m):
        q.add_argument("--jobs", type=int, default=2)
        q.add_argument("--tag", default="", help="suffix of the output files (one per training run)")
    a = ap.parse_args()
    {"pick": pick, "curve": curve, "test": test, "mujoco": mujoco}[a.cmd](a)


if __name__ == "__main__":
    main()
