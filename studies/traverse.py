"""Does the law's traverse (docs/gait.md "Traverse") get the law and the packaged policy up routes straight up
slopes of up to 10 deg, and does it cost them anything on boards and flat ground? (docs/learning.md, "Slopes: a
traverse")

    python studies/traverse.py --pick                       # validation seeds: the grid below, ~5 min on 2 cores
    python studies/traverse.py --test --law-grade 3 --law-rate 10 --policy-grade 4 --policy-rate 10

``--pick``: every (traverse_grade_deg, traverse_rate_deg) of the grid, for the packaged law and for the packaged
policy (echinus/data/policy.toml, its own [gait] with the traverse added), on VALIDATION seeds (echinus.util.seeds
20000..): ``--pick-slopes`` routes straight up U(0, 10) deg and ``--pick-boards`` boards (the traverse must not
fire on a board's tilt: the pick refuses a setting that loses boards, McNemar p < 0.2 against it off).
``--test``: the chosen settings against the same controllers without the traverse on TEST seeds (30000..),
paired: routes straight up U(0, 10) deg, boards (piles <= 0.2 m) and the flat 3 m line (reached and mean
speed); Wilson 95 % intervals, exact McNemar, the steepest slope climbed and the counts by angle.
The trials are the terrain benchmark's (echinus.tuning.policy_trials: the families "uphill", "boards",
"flat"), with its rules: success = the tracker's end reached, stuck = < 5 cm of progress in 30 s, 300 s
timeout. Writes docs/results/traverse/{pick,test}.json and test.md (atomically).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from echinus.control.gait import GaitParams
from echinus.eval.experiments.learned import packaged_policy
from echinus.eval.stats import format_rate, mcnemar, wilson_interval
from echinus.tuning import policy_trials as P
from echinus.util import files

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "traverse"
TIMEOUT, STUCK = 300.0, 30.0
FILTER, SWITCH = 6.0, 100.0  # [s], [deg]: set by a pilot on tuning seeds 10000-10039 (docs/learning.md)
GRID = [(g, r) for g in (2.0, 3.0, 4.0, 5.0) for r in (10.0, 30.0)]
DIFF = P.Difficulty(families=("uphill",), boards_max_height=0.2, slope_deg=(0.0, 10.0))


def controller(kind: str, grade: float, rate: float) -> tuple[Any, GaitParams | None]:
    """(policy or None, law gait params) for ``kind`` "law" / "policy" with the traverse at grade (0 = off)."""
    extra = {} if grade <= 0.0 else {"traverse_grade_deg": grade, "traverse_rate_deg": rate,
                                     "traverse_filter": FILTER, "traverse_switch_deg": SWITCH}
    if kind == "law":
        return None, GaitParams(**extra)
    pol = packaged_policy()
    return dataclasses.replace(pol, gait=dataclasses.replace(pol.gait, **extra)), None


def rows(kind: str, grade: float, rate: float, family: str, split: str, n: int, jobs: int) -> list[dict[str, Any]]:
    pol, gait = controller(kind, grade, rate)
    trials = P.trial_list((family,), split, n, 0, purpose="tune" if split != "test" else "evaluate")
    return P.evaluate([pol], trials, DIFF, "prototype", TIMEOUT, STUCK, jobs, gait=gait)[0]


def ok(rs: list[dict[str, Any]]) -> list[bool]:
    return [r["outcome"] == "reached" for r in rs]


def rate_of(rs: list[dict[str, Any]]) -> dict[str, Any]:
    k, n = sum(ok(rs)), len(rs)
    return {"successes": k, "trials": n, "rate": k / n, "wilson95": list(wilson_interval(k, n)),
            "text": format_rate(k, n)}


def paired(base: list[dict[str, Any]], new: list[dict[str, Any]]) -> dict[str, Any]:
    g, lost, p = mcnemar(ok(base), ok(new))
    return {"gained": g, "lost": lost, "p": p, "text": f"{g} / {lost}, p = {p:.3g}"}


def steepest(rs: list[dict[str, Any]]) -> float | None:
    won = [r["terrain_angle_deg"] for r in rs if r["outcome"] == "reached"]
    return max(won) if won else None


def by_angle(rs: list[dict[str, Any]], edges: tuple[float, ...] = (0.0, 2.5, 5.0, 7.5, 10.0)) -> list[str]:
    out = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = [r for r in rs if lo <= r["terrain_angle_deg"] < hi]
        out.append(f"{sum(ok(sel))}/{len(sel)}")
    return out


def speed(rs: list[dict[str, Any]]) -> dict[str, Any]:
    sp = [3.0 / r["duration_s"] for r in rs if r["outcome"] == "reached" and r["duration_s"] > 0]
    if len(sp) < 2:
        return {"mean_mm_s": math.nan, "ci95_mm_s": [math.nan, math.nan], "n": len(sp)}
    m, h = float(np.mean(sp)), 1.96 * float(np.std(sp, ddof=1)) / math.sqrt(len(sp))
    return {"mean_mm_s": 1000 * m, "ci95_mm_s": [1000 * (m - h), 1000 * (m + h)], "n": len(sp)}


def slim(rs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    keep = ("seed", "outcome", "completion", "duration_s", "terrain_angle_deg")
    return [{k: r[k] for k in keep if k in r} for r in rs]


def pick(a: argparse.Namespace) -> dict[str, Any]:
    res: dict[str, Any] = {"split": "validation", "slopes": a.pick_slopes, "boards": a.pick_boards,
                           "filter_s": FILTER, "switch_deg": SWITCH, "kinds": {}}
    for kind in ("law", "policy"):
        t0 = time.time()
        up0 = rows(kind, 0.0, 0.0, "uphill", "validation", a.pick_slopes, a.jobs)
        b0 = rows(kind, 0.0, 0.0, "boards", "validation", a.pick_boards, a.jobs)
        cells = []
        for g, r in GRID:
            up = rows(kind, g, r, "uphill", "validation", a.pick_slopes, a.jobs)
            b = rows(kind, g, r, "boards", "validation", a.pick_boards, a.jobs)
            mb = paired(b0, b)
            cells.append({"grade_deg": g, "rate_deg_s": r, "uphill": sum(ok(up)), "boards": sum(ok(b)),
                          "uphill_mcnemar": paired(up0, up)["text"], "boards_mcnemar": mb["text"],
                          "refused": mb["lost"] > mb["gained"] and mb["p"] < 0.2, "steepest_deg": steepest(up)})
            print(kind, g, r, f"uphill {sum(ok(up))}/{len(up)} (off {sum(ok(up0))})",
                  f"boards {sum(ok(b))}/{len(b)} (off {sum(ok(b0))}) {mb['text']}", flush=True)
        fine = [c for c in cells if not c["refused"]]
        best = max(fine, key=lambda c: (c["uphill"], c["boards"], -c["grade_deg"])) if fine else None
        res["kinds"][kind] = {"off": {"uphill": sum(ok(up0)), "boards": sum(ok(b0))}, "cells": cells,
                              "chosen": best, "wall_s": time.time() - t0}
        print(kind, "chosen", best, f"({time.time() - t0:.0f} s)", flush=True)
    files.write_text(RESULTS / "pick.json", json.dumps(res, indent=1) + "\n")
    return res


def test(a: argparse.Namespace) -> dict[str, Any]:
    chosen = {"law": (a.law_grade, a.law_rate), "policy": (a.policy_grade, a.policy_rate)}
    res: dict[str, Any] = {"split": "test", "filter_s": FILTER, "switch_deg": SWITCH, "timeout_s": TIMEOUT,
                           "stuck_s": STUCK, "settings": {k: {"traverse_grade_deg": g, "traverse_rate_deg": r,
                                                              "traverse_filter": FILTER,
                                                              "traverse_switch_deg": SWITCH}
                                                          for k, (g, r) in chosen.items()}, "sets": {}}
    for family, n in (("uphill", a.slopes), ("boards", a.boards), ("flat", a.flat)):
        t0, c0 = time.time(), time.process_time()
        cell: dict[str, Any] = {}
        for kind, (g, r) in chosen.items():
            off, on = rows(kind, 0.0, 0.0, family, "test", n, a.jobs), rows(kind, g, r, family, "test", n, a.jobs)
            c = {"off": rate_of(off), "on": rate_of(on), "mcnemar": paired(off, on), "rows_off": slim(off),
                 "rows_on": slim(on)}
            if family == "uphill":
                c.update(steepest_off=steepest(off), steepest_on=steepest(on), by_angle_off=by_angle(off),
                         by_angle_on=by_angle(on))
            if family == "flat":
                c.update(speed_off=speed(off), speed_on=speed(on))
            cell[kind] = c
            print(family, kind, "off", c["off"]["text"], "on", c["on"]["text"], c["mcnemar"]["text"], flush=True)
        cell["seeds"] = [30000, 30000 + n - 1]
        cell["wall_s"], cell["cpu_s"] = time.time() - t0, time.process_time() - c0
        res["sets"][family] = cell
    res["load"] = os.getloadavg()
    files.write_text(RESULTS / "test.json", json.dumps(res, indent=1) + "\n")
    files.write_text(RESULTS / "test.md", markdown(res))
    return res


def markdown(res: dict[str, Any]) -> str:
    s = res["sets"]
    lines = ["| set (prototype plant, test seeds) | law | law + traverse | McNemar | policy | policy + traverse "
             "| McNemar |", "|---|---|---|---|---|---|---|"]
    names = {"uphill": "straight up U(0, 10) deg", "boards": "boards (piles <= 0.2 m, 3 m line)",
             "flat": "flat 3 m line: reached"}
    for fam, label in names.items():
        if fam not in s:
            continue
        c = s[fam]
        lines.append(f"| {label}, {c['seeds'][0]}-{c['seeds'][1]} | " + " | ".join(
            f"{c[k]['off']['text']} | {c[k]['on']['text']} | {c[k]['mcnemar']['text']}" for k in ("law", "policy"))
            + " |")
    if "uphill" in s:
        u = s["uphill"]

        def deg(x: float | None) -> str:
            return "none" if x is None else f"{x:.1f} deg"
        lines.append("| steepest climbed | " + " | ".join(f"{deg(u[k]['steepest_off'])} | {deg(u[k]['steepest_on'])} |"
                                                         for k in ("law", "policy")) + " |")
        for i, band in enumerate(("0-2.5", "2.5-5", "5-7.5", "7.5-10")):
            lines.append(f"| {band} deg | " + " | ".join(f"{u[k]['by_angle_off'][i]} | {u[k]['by_angle_on'][i]} |"
                                                         for k in ("law", "policy")) + " |")
    if "flat" in s:
        f = s["flat"]

        def sp(x: dict[str, Any]) -> str:
            return f"{x['mean_mm_s']:.1f} mm/s ({x['ci95_mm_s'][0]:.1f}-{x['ci95_mm_s'][1]:.1f})"
        cells = [f"{sp(f[k]['speed_off'])} | {sp(f[k]['speed_on'])} |" for k in ("law", "policy")]
        lines.append("| flat: mean speed (95 % CI) | " + " | ".join(cells) + " |")
    st = res["settings"]
    lines += ["", "Settings: law " + ", ".join(f"{k} = {x:g}" for k, x in st["law"].items()) + "; policy "
              + ", ".join(f"{k} = {x:g}" for k, x in st["policy"].items()) + ". Wilson 95 % intervals; exact "
              "McNemar of the controller with the traverse against the same controller without it (gained / lost)."]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pick", action="store_true")
    ap.add_argument("--test", action="store_true")
    ap.add_argument("--pick-slopes", type=int, default=60)
    ap.add_argument("--pick-boards", type=int, default=60)
    ap.add_argument("--slopes", type=int, default=100)
    ap.add_argument("--boards", type=int, default=300)
    ap.add_argument("--flat", type=int, default=100)
    ap.add_argument("--law-grade", type=float, default=3.0)
    ap.add_argument("--law-rate", type=float, default=10.0)
    ap.add_argument("--policy-grade", type=float, default=4.0)
    ap.add_argument("--policy-rate", type=float, default=10.0)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    if a.pick:
        pick(a)
    if a.test:
        test(a)


if __name__ == "__main__":
    main()
