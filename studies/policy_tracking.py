"""Why does the learned policy track the paper's S path worse than the law, and which share of the law (by
the tracker's turn signal, echinus.control.policy) brings its cross-track error down to the law's without
giving up its flat-ground speed? Tuning and validation seeds only (echinus.util.seeds); written up in
docs/learning.md, "Tracking: the law's share in turns".

    python studies/policy_tracking.py diagnose --split validation --n 10     # where the error comes from
    python studies/policy_tracking.py grid --n 10 --flat 5 --omni 40         # turn_tau x dead zone x share
    python studies/policy_tracking.py grid --source route ...                # the turn signal on the route's tangent
    python studies/policy_tracking.py diagnose --policy FILE ...             # any policy.toml beside the law
    python studies/policy_tracking.py pick A.toml B.toml ...                 # validation, paired with the law

``diagnose`` runs the law and the policy (packaged, or ``--policy``) on the S path (prototype plant, 300 s
timeout, 30 s stuck rule) and splits the cross-track error by speed, by the angle between the centre's
motion and the tracker's heading, and by the half of the S (left turn, right turn; signed: + outside the
arc). ``grid`` adds the "turn" row to the packaged policy (fields zero; its share ``mix``, ``turn_tau``,
``turn_dead``; optionally an offset on the constant row's share) and scores each setting on tuning seeds:
the S path's mean cross-track error paired with the law's, the flat 3 m line's speed, the omnidirectional
starts' drift rule (studies/policy_heldout.py's omni test, tuning seeds). ``pick`` runs candidate files and
the packaged policy on validation seeds, paired with the law: the S path, the omni starts, and ``echinus
train``'s pick (echinus.tuning.train.pick: train-hybrid.toml's 60 boards, 30 uphill, 10 flat, 12 dead-leg
trials; a candidate losing to the law on a family with McNemar p < 0.2 is out). Results:
docs/results/policy_tracking/.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import os
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from echinus.control.law_files import load_policy
from echinus.control.policy import NB, PolicyParams, save_policy
from echinus.util import files

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "policy_tracking"  # the default --out
TIMEOUT, STUCK = 300.0, 30.0
R = 0.8  # [m] the S's radius (Route.s_curve)


def packaged_policy() -> PolicyParams:
    with resources.as_file(resources.files("echinus") / "data" / "policy.toml") as p:
        return load_policy(str(p))


def with_turn(p: PolicyParams, share: float, offset: float, tau: float, dead: float = 0.0,
              source: str = "heading") -> PolicyParams:
    """``p`` with the "turn" row added (fields zero; its share ``share`` per rad beyond the dead zone ``dead``
    [rad]; the turn signal on ``source``: the tracker's "heading" or the "route"'s tangent) and ``offset`` added
    to the constant row's share."""
    if "turn" in p.signals:
        raise ValueError("the policy already has a turn row")
    mix = list(p.mix)
    if "one" in p.signals:
        mix[p.signals.index("one")] += offset
    return dataclasses.replace(p, signals=(*p.signals, "turn"), a=(*p.a, *([0.0] * NB)), b=(*p.b, *([0.0] * NB)),
                               mix=(*mix, share), turn_tau=tau, turn_dead=dead,
                               turn_source=source)


def spath_runs(pol: PolicyParams | None, split: str, n: int, jobs: int) -> tuple[list[Any], list[Any]]:
    from echinus.control.loop import run_closed_loop_batch
    from echinus.eval.experiments.common import closed_spec, make_path
    from echinus.util.seeds import seeds

    specs = [closed_spec(make_path("s"), "prototype", s, TIMEOUT, stuck_time=STUCK,
                         gait_params=pol.gait if pol else None, policy=pol) for s in seeds(split, n, 0, "evaluate")]
    return specs, run_closed_loop_batch(specs, threads=jobs)


def spath_rows(specs: list[Any], runs: list[Any]) -> list[dict[str, Any]]:
    """Per run: the score, the signed radial error in each half (+ outside), the speed-weighted angle of the
    motion off the heading (+ left), and the error split by speed and by that angle (1 s chords)."""
    from echinus.eval.experiments.common import closed_result, make_path

    path = make_path("s")
    rows = []
    for sp, r in zip(specs, runs, strict=True):
        sc = closed_result(sp, r).score
        xy = np.asarray(r.position)[:, :2]
        ct = path.cross_track(xy)
        first = xy[:, 1] < 2 * R
        c = np.where(first[:, None], np.array([0.0, R]), np.array([0.0, 3 * R]))
        rad = np.linalg.norm(xy - c, axis=1) - R
        w = max(1, int(round(1.0 / r.tick_period)))
        vel = (xy[w:] - xy[:-w]) / (w * r.tick_period)
        spd = np.linalg.norm(vel, axis=1)
        hd = np.asarray(r.heading)[w // 2: w // 2 + len(vel)]
        ang = np.remainder(np.arctan2(vel[:, 1], vel[:, 0]) - hd + math.pi, 2 * math.pi) - math.pi
        mid = ct[w // 2: w // 2 + len(vel)]
        mv = spd > 0.01
        rows.append({"seed": sp.seed, "outcome": sc["outcome"], "duration_s": sc["duration_s"],
                     "mean_cross_track_cm": 100 * sc["mean_cross_track_m"],
                     "max_cross_track_cm": 100 * sc["max_cross_track_m"],
                     "radial_left_turn_cm": 100 * float(rad[first].mean()) if first.any() else math.nan,
                     "radial_right_turn_cm": 100 * float(rad[~first].mean()) if (~first).any() else math.nan,
                     "radial_sd_cm": 100 * float(np.std(rad)),
                     "motion_off_heading_deg": math.degrees(float(np.average(ang[mv], weights=spd[mv]))),
                     "bins": {"speed": _bins(spd * 1000, mid, (0, 30, 60, 90, 120, 1e9)),
                              "off_heading": _bins(np.degrees(np.abs(ang)), mid, (0, 10, 20, 40, 90, 181))}})
    return rows


def _bins(x: np.ndarray, ct: np.ndarray, edges: tuple[float, ...]) -> list[list[float]]:
    """[lo, hi, share of the time, sum of the error [cm], ticks] per bin (summed over runs by ``_pool``)."""
    out = []
    for lo, hi in itertools.pairwise(edges):
        m = (x >= lo) & (x < hi)
        out.append([lo, hi, int(m.sum()), 100 * float(ct[m].sum())])
    return out


def _pool(rows: list[dict[str, Any]], key: str) -> list[dict[str, float]]:
    tot = sum(b[2] for b in rows[0]["bins"][key]) and sum(sum(b[2] for b in r["bins"][key]) for r in rows)
    out = []
    for i, (lo, hi, _, _) in enumerate(rows[0]["bins"][key]):
        k = sum(r["bins"][key][i][2] for r in rows)
        s = sum(r["bins"][key][i][3] for r in rows)
        out.append({"lo": lo, "hi": hi, "time_share": k / tot if tot else math.nan,
                    "mean_cross_track_cm": s / k if k else math.nan})
    return out


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def mean(k: str) -> float:
        return float(np.mean([r[k] for r in rows]))

    return {"robots": len(rows), "reached": sum(r["outcome"] == "reached" for r in rows),
            **{k: mean(k) for k in ("mean_cross_track_cm", "duration_s", "radial_left_turn_cm",
                                    "radial_right_turn_cm", "radial_sd_cm", "motion_off_heading_deg")},
            "by_speed_mm_s": _pool(rows, "speed"), "by_off_heading_deg": _pool(rows, "off_heading")}


def diagnose(out: Path, pol: PolicyParams, split: str, n: int, jobs: int) -> dict[str, Any]:
    t0, c0 = time.time(), time.process_time()
    res: dict[str, Any] = {"split": split, "robots": n}
    for name, p in (("law", None), ("policy", pol)):
        rows = spath_rows(*spath_runs(p, split, n, jobs))
        res[name] = summary(rows)
        res.setdefault("rows", {})[name] = [{k: x for k, x in r.items() if k != "bins"} for r in rows]
        s = res[name]
        print(f"{name}: cross-track {s['mean_cross_track_cm']:.2f} cm, {s['duration_s']:.0f} s; radial (+ outside) "
              f"left turn {s['radial_left_turn_cm']:+.2f}, right turn {s['radial_right_turn_cm']:+.2f} cm, sd "
              f"{s['radial_sd_cm']:.2f} cm; motion off the heading {s['motion_off_heading_deg']:+.1f} deg", flush=True)
        for key in ("by_speed_mm_s", "by_off_heading_deg"):
            print(f"  {key}: " + ", ".join(f"{b['lo']:g}-{b['hi']:g}: {100 * b['time_share']:.0f} % of the time at "
                                          f"{b['mean_cross_track_cm']:.2f} cm" for b in s[key]
                                          if b["time_share"] > 0), flush=True)
    res.update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0, "uptime": _uptime()})
    files.write_json(out / f"diagnose_{split}.json", res)
    return res


def flat_speed(pol: PolicyParams | None, split: str, n: int, jobs: int) -> tuple[int, float]:
    """Reached of n and the mean speed [mm/s] on the flat 3 m line (echinus train's flat family)."""
    from echinus.tuning import policy_trials as P

    rows = P.evaluate([pol], P.trial_list(("flat",), split, n, 0), P.Difficulty(families=("flat",)), "prototype",
                      TIMEOUT, STUCK, jobs)[0]
    ok = [3000.0 / r["duration_s"] for r in rows if r["outcome"] == "reached"]
    return len(ok), float(np.mean(ok)) if ok else math.nan


def omni_ok(pol: PolicyParams | None, split: str, n: int, jobs: int) -> tuple[int, float]:
    """The omni test of studies/policy_heldout.py on ``split``: successes and the worst lateral ratio."""
    from echinus.control.gait import random_quaternions
    from echinus.control.loop import run_closed_loop_batch
    from echinus.control.routes import Route
    from echinus.eval.experiments.common import SPEC, closed_spec
    from echinus.util.quat import quat_to_matrix
    from echinus.util.seeds import seeds

    specs, heads = [], []
    for i, s in enumerate(seeds(split, n, 0, "evaluate")):
        q = random_quaternions(np.random.default_rng(s), 1)[0]
        psi = 2.0 * math.pi * (i % 8) / 8
        z = SPEC.rest_height(quat_to_matrix(q)) + 0.005
        heads.append(psi)
        specs.append(closed_spec(Route.line(1.5, psi), "prototype", s, 60.0, gait_params=pol.gait if pol else None,
                                 policy=pol, initial={"position": (0.0, 0.0, z), "orientation": tuple(q)}))
    from echinus.eval.omni import judge

    ok, worst = 0, 0.0
    for psi, r in zip(heads, run_closed_loop_batch(specs, threads=jobs), strict=True):
        xy = np.asarray(r.position)[:, :2] - np.asarray(r.initial["position"][:2])[None, :]
        j = judge(xy[None], np.array([psi]))
        if j.reached[0]:
            worst = max(worst, float(j.lateral_ratio[0]))
            ok += bool(j.success[0])
    return ok, worst


def grid(out: Path, n: int, n_flat: int, n_omni: int, jobs: int, taus: list[float], shares: list[float],
         offsets: list[float], deads: list[float], source: str = "heading") -> dict[str, Any]:
    """Every (turn_tau, turn_dead, share, offset) on tuning seeds, beside the law and the packaged policy."""
    t0, c0 = time.time(), time.process_time()
    base = packaged_policy()
    law_ct = np.array([r["mean_cross_track_cm"] for r in spath_rows(*spath_runs(None, "tuning", n, jobs))])
    res: dict[str, Any] = {"split": "tuning", "robots": n, "flat": n_flat, "omni": n_omni, "turn_source": source,
                           "law": {"mean_cross_track_cm": float(law_ct.mean()),
                                   "flat": flat_speed(None, "tuning", n_flat, jobs),
                                   "omni": omni_ok(None, "tuning", n_omni, jobs)}, "settings": []}
    print(f"law: S {law_ct.mean():.2f} cm, flat {res['law']['flat']}, omni {res['law']['omni']}", flush=True)
    cands: list[tuple[dict[str, float], PolicyParams]] = [({}, base)]
    cands += [({"turn_tau": t, "turn_dead": d, "share": s, "offset": o}, with_turn(base, s, o, t, d, source))
              for t, d, s, o in itertools.product(taus, deads, shares, offsets)]
    for setting, p in cands:
        ct = np.array([r["mean_cross_track_cm"] for r in spath_rows(*spath_runs(p, "tuning", n, jobs))])
        row = {**setting, "mean_cross_track_cm": float(ct.mean()), "minus_law_cm": float((ct - law_ct).mean()),
               "lower_than_law": int(np.sum(ct < law_ct)), "flat": flat_speed(p, "tuning", n_flat, jobs),
               "omni": omni_ok(p, "tuning", n_omni, jobs)}
        res["settings"].append(row)
        print(f"{setting or 'packaged'}: S {row['mean_cross_track_cm']:.2f} cm ({row['minus_law_cm']:+.2f}, lower on "
              f"{row['lower_than_law']}/{n}), flat {row['flat'][0]}/{n_flat} at {row['flat'][1]:.1f} mm/s, omni "
              f"{row['omni'][0]}/{n_omni} (worst {row['omni'][1]:.3f})", flush=True)
        files.write_json(out / "grid.json", res)
    res.update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0, "uptime": _uptime()})
    files.write_json(out / "grid.json", res)
    return res


def pick(out: Path, paths: list[str], n: int, n_omni: int, jobs: int) -> dict[str, Any]:
    """The candidates (files) and the packaged policy on validation seeds, paired with the law."""
    from echinus.tuning import policy_trials as P
    from echinus.tuning import train as TR

    t0, c0 = time.time(), time.process_time()
    cands = [("packaged", packaged_policy())] + [(p, load_policy(p)) for p in paths]
    val = {"boards": 60, "uphill": 30, "flat": 10, "dead_leg": 12}  # examples/train-hybrid.toml's
    per = {f: P.trial_list((f,), "validation", k, 0, purpose="tune") for f, k in val.items()}
    trials = [t for i in range(max(val.values())) for f in val for t in per[f][i:i + 1]]
    diff = P.Difficulty(families=tuple(val), boards_max_height=0.2, slope_deg=(0.0, 10.0), dead_at=(5.0, 30.0))
    rows = P.evaluate([None, *(p for _, p in cands)], trials, diff, "prototype", 200.0, STUCK, jobs)
    law_vec = [float(t) for t in PolicyParams(("one",), 1.0).vector()]
    res = TR.pick(rows[0], [(name, [], rs) for (name, _), rs in zip(cands, rows[1:], strict=True)], law_vec,
                  200.0, 0.5, 0.2)
    law_ct = np.array([r["mean_cross_track_cm"] for r in spath_rows(*spath_runs(None, "validation", n, jobs))])
    law_omni = omni_ok(None, "validation", n_omni, jobs)
    res["spath"] = {"law": float(law_ct.mean()), "robots": n}
    res["omni"] = {"law": law_omni, "starts": n_omni}
    for (name, p), c in zip(cands, res["candidates"], strict=True):
        ct = np.array([r["mean_cross_track_cm"] for r in spath_rows(*spath_runs(p, "validation", n, jobs))])
        c["spath_cm"], c["spath_minus_law_cm"] = float(ct.mean()), float((ct - law_ct).mean())
        c["spath_lower"] = int(np.sum(ct < law_ct))
        c["omni"] = omni_ok(p, "validation", n_omni, jobs)
        fam = " ".join(f"{f} {d['reached']:.2f} ({d['gained']}/{d['lost']}, p {d['p']:.2g})"
                       for f, d in c["families"].items())
        print(f"{name}: objective {c['objective']:.3f} (law {res['law']['objective']:.3f}), passed {c['passed']}; "
              f"{fam}; S {c['spath_cm']:.2f} cm ({c['spath_minus_law_cm']:+.2f} vs the law's {law_ct.mean():.2f}, "
              f"lower on {c['spath_lower']}/{n}); omni {c['omni'][0]}/{n_omni} (worst {c['omni'][1]:.3f}; law "
              f"{law_omni[0]})", flush=True)
        c.pop("vector")
    res.pop("vector")
    res.update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0, "uptime": _uptime()})
    files.write_json(out / "pick.json", res)
    return res


def _uptime() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("diagnose", help="the S path's cross-track error, split by speed, angle and half")
    d.add_argument("--split", default="validation", choices=["tuning", "validation"])
    d.add_argument("--n", type=int, default=10)
    d.add_argument("--policy", help="a policy.toml (default: the packaged policy)")
    g = sub.add_parser("grid", help="the turn row's settings on tuning seeds")
    g.add_argument("--n", type=int, default=10, help="S-path robots")
    g.add_argument("--flat", type=int, default=5, help="flat 3 m lines")
    g.add_argument("--omni", type=int, default=40, help="omnidirectional starts")
    g.add_argument("--tau", type=float, nargs="+", default=[1.0, 3.0])
    g.add_argument("--share", type=float, nargs="+", default=[3.0, 10.0])
    g.add_argument("--dead", type=float, nargs="+", default=[0.0, 0.2])
    g.add_argument("--offset", type=float, nargs="+", default=[0.0])
    g.add_argument("--source", default="heading", choices=["heading", "route"],
                   help="what the turn signal low-passes: the tracker's heading or the route's tangent")
    g.add_argument("--save", help="also write the best setting's policy.toml here (the lowest S error with the "
                   "flat speed >= 60 mm/s)")
    k = sub.add_parser("pick", help="candidate policy files on validation seeds, paired with the law")
    k.add_argument("files", nargs="*")
    k.add_argument("--n", type=int, default=20, help="S-path robots")
    k.add_argument("--omni", type=int, default=80, help="omnidirectional starts")
    for p in (d, g, k):
        p.add_argument("--jobs", type=int, default=2)
        p.add_argument("--out", default=str(RESULTS), help="results folder (default docs/results/policy_tracking)")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.cmd == "diagnose":
        diagnose(out, load_policy(a.policy) if a.policy else packaged_policy(), a.split, a.n, a.jobs)
    elif a.cmd == "pick":
        pick(out, a.files, a.n, a.omni, a.jobs)
    else:
        res = grid(out, a.n, a.flat, a.omni, a.jobs, a.tau, a.share, a.offset, a.dead, a.source)
        ok = [s for s in res["settings"] if "turn_tau" in s and s["flat"][1] >= 60.0]
        if a.save and ok:
            b = min(ok, key=lambda s: s["mean_cross_track_cm"])
            save_policy(a.save, with_turn(packaged_policy(), b["share"], b["offset"], b["turn_tau"], b["turn_dead"],
                                                a.source),
                        {"source": f"python studies/policy_tracking.py grid --source {a.source}",
                         **{k: b[k] for k in ("turn_tau", "turn_dead", "share", "offset")}})
            print(f"saved {a.save}: {b}")


if __name__ == "__main__":
    main()
