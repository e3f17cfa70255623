"""Does a detour round the pile raise the board rate? The study of docs/tuning.md, "A detour round the pile".

    python studies/board_detour.py dev --n 100 --jobs 2 [--grid NAME]      # validation seeds: pick a variant
    python studies/board_detour.py heldout --variant NAME --n 300 --jobs 2  # test seeds, once, after the pick
    python studies/board_detour.py mujoco --variant NAME --n 50 --who policy   # MuJoCo boards, test seeds
    python studies/board_detour.py guard --n 200 --climbs 100 --jobs 2     # validation: pick the slope guard
    python studies/board_detour.py readings                                # what the guard's estimate reads

The detour (echinus.control.detour, C++ detour.hpp; off by default) is the controller's, so the law and the
learned policy both get it. Every trial is one of ``echinus.tuning.policy_trials.trial_spec`` (the 3 m line,
boards <= 0.2 m, the evaluation's rules: 300 s timeout, stuck = < 5 cm of the tracker's progress along the
route in 30 s, reached = within the tracker's goal tolerance of the route's end), with the controller's
``detour`` set, on the compiled loop, scored by ``closed_result``. "law": the packaged omnidirectional law
with its escape (defaults.toml), "policy": the packaged policy (data/policy.toml). Each variant is paired
(exact McNemar) with the same controller without the detour on the same seeds, and with the other
controller. ``dev`` uses validation seeds 20000.. only; ``heldout`` and ``mujoco`` the test seeds 30000..,
plus (heldout) the flat 3 m line x ``--flat`` (the mean speed and the outcomes, with and without).
Results: JSON under docs/results/board_detour/ (``--out``).

``guard`` picks the detour's slope guard (DetourParams.slope / slope_filter: no detour starts while the
policy's own ground estimate reads steeper) for the packaged policy on validation seeds: boards, straight
uphill and any-direction slopes U(0, 10) deg. A guarded run is the unguarded one bit for bit until the guard
first holds back a detour, so a run of the unguarded pick that starts no detour is every variant's run too:
the pick runs on every trial, "off" and the guard variants only on the trials where the pick started one
(the others' rows are the pick's, marked ``copied``; tests/test_detour.py checks the premise).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from echinus.control.detour import DetourParams
from echinus.control.law_files import load_policy
from echinus.control.loop import run_closed_loop_batch
from echinus.eval.experiments.common import closed_result
from echinus.eval.stats import paired_summary, rate_summary
from echinus.tuning import evaluate as E
from echinus.tuning import policy_trials as P
from echinus.util import files

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "board_detour"
HELDOUT = RESULTS.parent / "policy_heldout"  # policy_heldout.py's stored MuJoCo rows (the pairs without the detour)
# the packaged policy's (the start row's) MuJoCo boards without the detour, in chunks of 10 (policy_heldout.py paired)
START_MUJOCO = RESULTS.parent / "policy_candidate"
TIMEOUT, STUCK = 300.0, 30.0
KEEP = ("duration_s", "completion", "mean_speed_mm_s", "mean_cross_track_m")  # the score fields kept per row
DIFF = P.Difficulty(families=("boards",), boards_max_height=0.2, slope_deg=(0.0, 10.0))  # evaluate's difficulty

# Variants (DetourParams overrides); "off" is the controller as packaged.
VARIANTS: dict[str, dict[str, float]] = {
    "off": {},
    "t10": {"time": 10.0},
    "t8": {"time": 8.0},
    "t12": {"time": 12.0},
    "t10_o3": {"time": 10.0, "offset": 0.3},
    "t10_o5": {"time": 10.0, "offset": 0.5},
    "t10_a2": {"time": 10.0, "ahead": 0.2, "rejoin": 0.5},
    "t10_a4": {"time": 10.0, "ahead": 0.4, "rejoin": 0.8},
    "t10_g0": {"time": 10.0, "grow": 0.0},
    "t10_g1": {"time": 10.0, "grow": 1.0},
    # the pick (validation seeds 20000-20199, docs/tuning.md "A detour round the pile"): 15 s stalled,
    # abandoned after 8 s (the next at once, the other side), the same offset every try
    "pick": {"time": 15.0, "limit": 8.0, "grow": 0.0},
}
# the slope guard on the pick (`guard`, validation seeds): gDfF = no detour while the ground estimate,
# low-passed over F s, is steeper than D deg (one reading alone jumps by 10-15 deg on flat ground)
# (first grid: 3-5 deg; the second, after it found the estimate reading about 3 deg on 4.5-6 deg: 1.5-2.5 deg)
GUARD_GRIDS = {"first": [f"g{d:g}f{f}" for f in (5, 10) for d in (3, 4, 5)],
               "low": [f"g{d:g}f{f}" for f in (5, 10) for d in (1.5, 2, 2.5)]}
for _d in (1.5, 2, 2.5, 3, 4, 5):
    for _f in (5, 10):
        VARIANTS[f"g{_d:g}f{_f}"] = {**VARIANTS["pick"], "slope": float(_d), "slope_filter": float(_f)}
# the guard held out (docs/learning.md, "The detour's slope guard": no variant of either grid kept uphill and slope
# no worse than "off" on validation; this one had the most successes over the three families, 261 against 257)
VARIANTS["guard"] = VARIANTS["g2.5f5"]
CLIMBS = ("uphill", "slope")
GRIDS = {"first": ["off", "t10", "t8", "t12"], "shape": ["off", "t10_o3", "t10_o5", "t10_a2", "t10_a4"],
         "grow": ["off", "t10_g0", "t10_g1"]}


def packaged_policy() -> Any:
    with resources.as_file(resources.files("echinus") / "data" / "policy.toml") as p:
        return load_policy(str(p))


def _chunk(job: tuple[str, dict[str, float], list[tuple[str, int]], str]) -> list[dict[str, Any]]:
    """One worker's trials: (controller, detour overrides, (family, seed) trials, plant) -> score rows."""
    who, det, trials, plant = job
    pol = packaged_policy() if who == "policy" else None
    specs = []
    for family, seed in trials:
        sp, _ = P.trial_spec(pol, family, seed, DIFF, plant, TIMEOUT, STUCK)
        sp.records = "score"
        sp.controller = dataclasses.replace(sp.controller, detour=DetourParams(**det))
        specs.append(sp)
    rows = []
    for sp, r, (family, seed) in zip(specs, run_closed_loop_batch(specs, threads=1), trials, strict=True):
        sc = closed_result(sp, r).score
        rows.append({"family": family, "seed": seed, "outcome": sc["outcome"], "detours": sp.controller.detours,
                     "guarded": sp.controller.detour_state.guarded, **{k: sc[k] for k in KEEP if k in sc}})
    return rows


def run(who: str, det: dict[str, float], trials: list[tuple[str, int]], plant: str, jobs: int) -> list[dict[str, Any]]:
    """Every trial, in ``jobs`` processes (seeded trials: the rows do not depend on ``jobs``)."""
    k = max(1, math.ceil(len(trials) / (4 * max(1, jobs))))
    parts = [(who, det, trials[i:i + k], plant) for i in range(0, len(trials), k)]
    if jobs <= 1:
        return [r for p in parts for r in _chunk(p)]
    with ProcessPoolExecutor(jobs) as ex:
        return [r for rs in ex.map(_chunk, parts) for r in rs]


def _meta(t0: float, c0: float) -> dict[str, Any]:
    return {"wall_s": round(time.time() - t0, 1), "cpu_s_parent": round(time.process_time() - c0, 1),
            "load": [round(x, 2) for x in os.getloadavg()],
            "cpu": "AMD EPYC (Zen 2), 2 vCPUs, no AVX-512"}


def compare(names: list[str], trials: list[tuple[str, int]], plant: str, jobs: int,
            who_list: tuple[str, ...] = ("law", "policy")) -> dict[str, Any]:
    """Each controller x each variant on ``trials``; rates and pairings against the same controller's "off"."""
    out: dict[str, Any] = {"plant": plant, "trials": len(trials), "seeds": [trials[0][1], trials[-1][1]],
                           "variants": {n: VARIANTS[n] for n in names}, "rows": {}, "summary": {}}
    ok: dict[str, list[bool]] = {}
    for who in who_list:
        for name in names:
            t0, c0 = time.time(), time.process_time()
            rows = run(who, VARIANTS[name], trials, plant, jobs)
            key = f"{who}/{name}"
            out["rows"][key] = rows
            ok[key] = [r["outcome"] == "reached" for r in rows]
            s: dict[str, Any] = {**rate_summary(ok[key]), **_meta(t0, c0),
                                 "outcomes": {o: sum(r["outcome"] == o for r in rows)
                                              for o in sorted({r["outcome"] for r in rows})},
                                 "detours_mean": sum(r["detours"] for r in rows) / len(rows)}
            if name != "off" and f"{who}/off" in ok:
                s["vs_off"] = paired_summary(ok[f"{who}/off"], ok[key])
            if who != "law" and f"law/{name}" in ok:
                s["vs_law_same"] = paired_summary(ok[f"law/{name}"], ok[key])
            if "law/off" in ok and key != "law/off":
                s["vs_law_off"] = paired_summary(ok["law/off"], ok[key])
            if who != "policy" and "policy/off" in ok:
                s["vs_policy_off"] = paired_summary(ok["policy/off"], ok[key])
            out["summary"][key] = s
            print(f"{key:16s} {s['text']}  " + "  ".join(f"{c} {s[c]['gained']}/{s[c]['lost']} p={s[c]['p']:.3g}"
                                                          for c in ("vs_off", "vs_law_off", "vs_policy_off")
                                                          if c in s)
                  + f"  detours/trial {s['detours_mean']:.2f}  ({s['wall_s']:.0f} s wall, load {s['load'][0]})",
                  flush=True)
    return out


def flat(names: list[str], n: int, jobs: int) -> dict[str, Any]:
    """The flat 3 m line x n (test seeds), each controller with and without the detour: outcomes, mean speed."""
    trials = P.trial_list(("flat",), "test", n)
    out: dict[str, Any] = {}
    for who in ("law", "policy"):
        for name in names:
            rows = run(who, VARIANTS[name], trials, "prototype", jobs)
            ok = [r["outcome"] == "reached" for r in rows]
            res = out[f"{who}/{name}"] = {**rate_summary(ok), "speed": E._speed(rows, 3.0),
                                          "detours": sum(r["detours"] for r in rows), "rows": rows}
            print(f"flat {who}/{name}: {res['text']}, {res['speed']['mean_mm_s']:.1f} mm/s, detours {res['detours']}",
                  flush=True)
    return out


def start_mujoco_rows() -> list[dict[str, Any]]:
    """The packaged policy's MuJoCo board rows without the detour, test seeds 30000.. in order (the chunks
    policy_heldout.py paired stored for the start row before it shipped)."""
    rows = [r for f in sorted(START_MUJOCO.glob("mujoco_boards_start_from*.json"))
            for r in json.loads(f.read_text())["rows"]]
    return sorted(rows, key=lambda r: r["seed"])


def mujoco(variant: str, n: int, check: int, jobs: int, who: tuple[str, ...], start: int = 0,
           base_rows: str = "heldout") -> dict[str, Any]:
    """MuJoCo boards, test seeds 30000 + start..: the variant on ``n`` of them, paired with the rows without it that
    studies/policy_heldout.py mujoco stored (the same trials of policy_trials.trial_spec; the first ``check``
    seeds are rerun without the detour and must give the stored outcome and duration). ``base_rows`` "start":
    the packaged policy's own rows (start_mujoco_rows; the default "heldout" rows are the policy before it)."""
    stored = json.loads((HELDOUT / "mujoco.json").read_text())["rows"]
    if base_rows == "start":
        if who != ("policy",):
            raise ValueError("--base start: the packaged policy's rows only (--who policy)")
        stored = {"policy": start_mujoco_rows()}
    trials = P.trial_list(("boards",), "test", n, start)
    out: dict[str, Any] = {"plant": "mujoco", "trials": n, "start": start, "variant": VARIANTS[variant],
                           "base_rows": base_rows, "summary": {}, "rows": {}}
    for w in who:
        base = stored[w][start:start + n]
        assert [r["seed"] for r in base] == [s for _, s in trials]
        t0, c0 = time.time(), time.process_time()
        again = run(w, {}, trials[:check], "mujoco", jobs)
        for r, b in zip(again, base, strict=False):
            assert (r["outcome"], r["duration_s"]) == (b["outcome"], b["duration_s"]), (r, b)
        rows = run(w, VARIANTS[variant], trials, "mujoco", jobs)
        ok0 = [r["outcome"] == "reached" for r in base]
        ok1 = [r["outcome"] == "reached" for r in rows]
        out["rows"][f"{w}/{variant}"] = rows
        out["summary"][w] = {"off": rate_summary(ok0), variant: rate_summary(ok1), "vs_off": paired_summary(ok0, ok1),
                             "checked": check, **_meta(t0, c0)}
        s = out["summary"][w]
        print(f"mujoco {w}: off {s['off']['text']}, {variant} {s[variant]['text']}, gained/lost "
              f"{s['vs_off']['gained']}/{s['vs_off']['lost']} p={s['vs_off']['p']:.3g} ({s['wall_s']:.0f} s wall)",
              flush=True)
    return out


def guard(n: int, climbs: int, names: list[str], jobs: int) -> dict[str, Any]:
    """The slope guard's pick for the packaged policy on validation seeds (module docstring): boards x n,
    uphill and slope x climbs; each variant paired with "off" (no detour) and the unguarded "pick"."""
    trials = P.trial_list(("boards",), "validation", n) + P.trial_list(CLIMBS, "validation", climbs)
    t0, c0 = time.time(), time.process_time()
    rows: dict[str, list[dict[str, Any]]] = {"pick": run("policy", VARIANTS["pick"], trials, "prototype", jobs)}
    hit = [i for i, r in enumerate(rows["pick"]) if r["detours"] > 0]
    sub = [trials[i] for i in hit]
    print(f"pick: {len(hit)} of {len(trials)} trials start a detour ({time.time() - t0:.0f} s wall)", flush=True)
    for name in ["off", *names]:
        got = dict(zip(hit, run("policy", VARIANTS[name], sub, "prototype", jobs), strict=True))
        rows[name] = [got.get(i, {**r, "copied": True}) for i, r in enumerate(rows["pick"])]
    out: dict[str, Any] = {"split": "validation", "trials": len(trials), "with_detour": len(hit),
                           "variants": {k: VARIANTS[k] for k in ["off", "pick", *names]}, "summary": {}, "rows": rows}
    fams = ("boards", *CLIMBS)
    for name, rs in rows.items():
        s: dict[str, Any] = {}
        for fam in fams:
            ix = [i for i, (f, _) in enumerate(trials) if f == fam]
            ok = [rs[i]["outcome"] == "reached" for i in ix]
            s[fam] = {**rate_summary(ok),
                      "vs_off": paired_summary([rows["off"][i]["outcome"] == "reached" for i in ix], ok),
                      "vs_pick": paired_summary([rows["pick"][i]["outcome"] == "reached" for i in ix], ok),
                      "detours": sum(rs[i]["detours"] for i in ix), "guarded": sum(rs[i]["guarded"] for i in ix)}
        s["total"] = sum(s[f]["successes"] for f in fams)
        out["summary"][name] = s
        print(f"{name:6s} " + "  ".join(f"{f} {s[f]['successes']}/{s[f]['trials']} (vs off {s[f]['vs_off']['gained']}/"
                                        f"{s[f]['vs_off']['lost']}, detours {s[f]['detours']})" for f in fams)
              + f"  total {s['total']}", flush=True)
    # the rule, fixed before the runs: the most successes over all three families among the variants no worse
    # than "off" by count on uphill and on slope; a tie goes to the earlier one in the grid
    ok_names = [k for k in names if all(out["summary"][k][f]["successes"] >= out["summary"]["off"][f]["successes"]
                                        for f in CLIMBS)]
    out["picked"] = max(ok_names, key=lambda k: (out["summary"][k]["total"], -names.index(k)), default=None)
    out.update(_meta(t0, c0))
    print(f"picked: {out['picked']}", flush=True)
    return out


READINGS = (("flat", 20003), ("boards", 20003), ("boards", 20007), ("uphill", 20002), ("uphill", 20004),
            ("slope", 20001))  # validation trials


def readings(filters: tuple[float, ...] = (0.0, 2.0, 5.0, 10.0)) -> dict[str, Any]:
    """What the guard reads: the packaged policy's ground rise at each camera frame (the Python reference, a
    detour that never starts) on READINGS' trials, 40 s each, low-passed over each of ``filters`` [s] as the guard
    does; the 10th / 50th / 90th percentile of the inclination [deg] over 10-40 s."""
    from echinus.control.detour import Detour
    from echinus.control.loop import run_closed_loop

    pol, seen = packaged_policy(), []
    update = Detour.update

    def spy(self: Any, path: Any, s: float, t: float, p: Any, rise: tuple[float, float] = (0.0, 0.0)) -> Any:
        seen.append((t, rise[0], rise[1]))
        return update(self, path, s, t, p, rise)

    out: dict[str, Any] = {}
    Detour.update = spy  # type: ignore[method-assign]
    try:
        for family, seed in READINGS:
            seen.clear()
            sp, row = P.trial_spec(pol, family, seed, DIFF, "prototype", 40.0, STUCK)
            sp.controller = dataclasses.replace(sp.controller, detour=DetourParams(time=3600.0, slope=45.0))
            run_closed_loop(sp.plant, sp.controller, sp.sensors, sp.timeout, sp.seed, fast=False, events=sp.events,
                            initial=sp.initial)
            res: dict[str, Any] = {"terrain": {k: x for k, x in row.items() if k.startswith("terrain")}}
            for f in filters:
                g, mags = (seen[0][1], seen[0][2]), []
                for i, (t, x, y) in enumerate(seen):
                    if f <= 0.0 or i == 0:
                        g = (x, y)
                    else:
                        k = min((t - seen[i - 1][0]) / f, 1.0)
                        g = (g[0] + k * (x - g[0]), g[1] + k * (y - g[1]))
                    if t >= 10.0:
                        mags.append(math.degrees(math.asin(min(1.0, math.hypot(*g)))))
                res[f"filter_{f:g}s"] = [round(float(x), 2) for x in np.percentile(mags, [10, 50, 90])]
            out[f"{family}/{seed}"] = res
            print(family, seed, res, flush=True)
    finally:
        Detour.update = update  # type: ignore[method-assign]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", choices=("dev", "heldout", "mujoco", "guard", "readings"))
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--grid", default="first", choices=[*sorted(GRIDS), "cli"])
    ap.add_argument("--variant", default="pick", choices=sorted(VARIANTS))
    ap.add_argument("--variants", default="", help="extra variants 'name:key=value,key=value;name:...' (dev)")
    ap.add_argument("--flat", type=int, default=100)
    ap.add_argument("--climbs", type=int, default=100, help="guard: uphill and slope trials each")
    ap.add_argument("--guard-grid", default="first", choices=sorted(GUARD_GRIDS), help="guard: the variants")
    ap.add_argument("--check", type=int, default=4, help="mujoco: seeds rerun without the detour, to check "
                    "that they reproduce the stored rows")
    ap.add_argument("--who", default="law,policy")
    ap.add_argument("--base", default="heldout", choices=("heldout", "start"), help="mujoco: the stored rows "
                    "without the detour: policy_heldout's (the policy before the start row) or the packaged policy's")
    ap.add_argument("--out", type=Path, default=RESULTS)
    a = ap.parse_args()
    who = tuple(a.who.split(","))
    if a.variants:
        for item in a.variants.split(";"):
            name, _, kv = item.partition(":")
            VARIANTS[name] = {k: float(x) for k, x in (e.split("=") for e in kv.split(","))}
        GRIDS["cli"] = ["off", *(item.partition(":")[0] for item in a.variants.split(";"))]
    if a.mode == "dev":
        res = compare(GRIDS[a.grid], P.trial_list(("boards",), "validation", a.n, a.start), "prototype", a.jobs, who)
        files.write_json(a.out / f"dev_{a.grid}.json", res)
    elif a.mode == "guard":
        suffix = "" if a.guard_grid == "first" else f"_{a.guard_grid}"
        res = guard(a.n, a.climbs, GUARD_GRIDS[a.guard_grid], a.jobs)
        files.write_json(a.out / f"guard_validation{suffix}.json", res)
    elif a.mode == "readings":
        files.write_json(a.out / "guard_readings.json", readings())
    elif a.mode == "heldout":
        names = ["off", a.variant]
        res = compare(names, P.trial_list(("boards",), "test", a.n, a.start), "prototype", a.jobs, who)
        res["flat"] = flat(names, a.flat, a.jobs) if a.flat else {}
        files.write_json(a.out / f"heldout_{a.variant}.json", res)
    else:
        name = (f"mujoco_{a.variant}" + ("_packaged" if a.base == "start" else "")
                + (f"_from{a.start}" if a.start else ""))
        files.write_json(a.out / f"{name}.json", mujoco(a.variant, a.n, a.check, a.jobs, who, a.start, a.base))


if __name__ == "__main__":
    main()
