"""Can a leg move get the robot over or off a pile? The study of docs/learning.md, "A move off the pile".

    python studies/board_escape.py diagnose --n 200 --jobs 2      # tuning boards: the failures' state at the stall
    python studies/board_escape.py search --n 60 --gens 10 --pop 8 --jobs 2  # CMA-ES over the move, tuning failures
    python studies/board_escape.py bound --jobs 2                 # the search's union against the chaos control
    python studies/board_escape.py dev --n 200 --candidates s1,s2,s3,s4,null --no-detour  # validation: the pick
    python studies/board_escape.py heldout --n 300 --pick NAME    # test boards, once, after the pick
    python studies/board_escape.py mujoco --n 50 --jobs 2         # MuJoCo test boards (paired with stored rows)
    python studies/board_escape.py family --family uphill --n 100 # uphill 0-10 deg (and --family flat), test seeds
    python studies/board_escape.py flatsets --n 400 --pick s1     # omni starts x 400 and the S path x 20, test seeds

The pile move (echinus.control.pile_move, C++ pile_move.hpp; off by default) is the controller's. Every trial is
one of ``echinus.tuning.policy_trials.trial_spec`` with the packaged policy (data/policy.toml) driving: the 3 m line,
boards <= 0.2 m, the evaluation's rules (300 s timeout, stuck = < 5 cm of the tracker's progress along the route
in 30 s, reached = within the tracker's goal tolerance of the route's end), on the compiled loop, scored by
``closed_result``; the search scores a candidate by ``tune_trials.trial_objective`` (time weight 0.5, as
``train``). Seeds (echinus.util.seeds): ``diagnose`` and ``search`` tuning seeds 10000.., ``dev`` validation
20000.., ``heldout`` and ``mujoco`` test 30000... Each variant is paired (exact McNemar) with the packaged policy
and with the policy + the pile detour (board_detour.py's pick) on the same seeds. Results: JSON under
docs/results/board_escape/ (``--out``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from echinus.control.detour import DetourParams
from echinus.control.law_files import load_policy
from echinus.control.loop import run_closed_loop_batch
from echinus.control.pile_move import PileMoveParams
from echinus.eval.experiments.common import SPEC, closed_result
from echinus.eval.stats import format_rate, paired_summary, rate_summary
from echinus.tuning import policy_trials as P
from echinus.tuning import tune_trials as TT
from echinus.util import files
from echinus.util.quat import quat_to_matrix

sys.path.insert(0, str(Path(__file__).resolve().parent))
from board_detour import VARIANTS as DETOURS  # noqa: E402  (one copy of the detour's pick)

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "board_escape"
TIMEOUT, STUCK, TIME_WEIGHT = 300.0, 30.0, 0.5
KEEP = ("duration_s", "completion", "mean_speed_mm_s")
PHASES = 3  # the searched move: 3 phases x (bias, down, ahead, side) + the phase length + the stall time

# Candidates (PileMoveParams); the search's best ones are added here by hand from search.json (docs/learning.md).
CANDIDATES: dict[str, dict[str, Any]] = {
    # a hand-made start: push the feet under the body out (lift the body), then the rear ones (roll forward)
    "hand": {"time": 12.0, "phase": 1.5, "moves": [[0.0, 1.0, 0.0, 0.0], [0.0, 1.0, -1.0, 0.0], [-1.0, 0.0, 0.0, 0.0]]},
    # the search's best (search.json, tuning seeds): by objective (s1, s2, s3) and with the fewest successes lost (s4)
    "s1": {"time": 6.6335, "phase": 0.4349, "moves": [
        [1.9662, 2.0773, 0.7023, -0.8089], [-0.44, 1.3564, -1.2097, 0.0937], [1.6498, 0.7066, -1.0572, -1.6135]]},
    "s2": {"time": 10.1092, "phase": 0.8231, "moves": [
        [1.2243, 1.3713, 0.9447, -1.2237], [0.953, 0.7097, -2.3429, 1.871], [-0.8956, -1.456, -2.9696, 0.622]]},
    "s3": {"time": 8.6144, "phase": 0.5717, "moves": [
        [2.8827, 2.5701, 1.2464, -0.3783], [-1.6357, 0.1022, -1.7425, 1.3579], [0.9722, 1.1994, -2.4961, 1.3438]]},
    "s4": {"time": 16.4451, "phase": 0.7014, "moves": [
        [2.5283, 2.9757, -1.0316, -1.0858], [2.7222, 2.8684, -0.2758, 2.0428], [0.8543, -0.9603, -0.5653, -0.9398]]},
    # the search on every diagnosed tuning board (search_full.json, from s1): its two best
    "f1": {"time": 7.5151, "phase": 0.6016, "moves": [
        [1.902, 2.0364, 1.6391, -0.8935], [-0.8188, 0.8596, -1.3187, 0.2648], [2.1107, 0.825, -1.3557, -2.9607]]},
    "f2": {"time": 6.2638, "phase": 0.3358, "moves": [
        [2.3638, 2.9644, -0.952, -1.6538], [-0.6217, 2.2973, -0.7253, 0.8246], [1.8668, -0.1507, -1.1798, -0.4729]]},
    # the chaos control: every leg stopped for 0.05 s at each stall, the smallest change a move can make (what
    # a failure's outcome does when anything at all changes, board_failures.py --probe)
    "null": {"time": 12.0, "phase": 0.05, "moves": [[0.0, 0.0, 0.0, 0.0]]},
}


def packaged_policy() -> Any:
    with resources.as_file(resources.files("echinus") / "data" / "policy.toml") as p:
        return load_policy(str(p))


def _diff(family: str) -> Any:
    return P.Difficulty(families=(family,), boards_max_height=0.2, slope_deg=(0.0, 10.0))


def _spec(pol: Any, family: str, seed: int, plant: str, esc: dict[str, Any] | None, detour: bool,
          records: str = "score") -> Any:
    sp, _ = P.trial_spec(pol, family, seed, _diff(family), plant, TIMEOUT, STUCK)
    sp.records = records
    kw: dict[str, Any] = {}
    if esc:
        kw["pile_move"] = PileMoveParams.from_dict(esc)
    if detour:
        kw["detour"] = DetourParams(**DETOURS["pick"])
    if kw:
        sp.controller = dataclasses.replace(sp.controller, **kw)
    return sp


def _chunk(job: tuple[dict[str, Any] | None, bool, list[tuple[str, int]], str]) -> list[dict[str, Any]]:
    """One worker's trials: (escape settings or None, detour on, (family, seed) trials, plant) -> score rows."""
    esc, det, trials, plant = job
    pol = packaged_policy()
    specs = [_spec(pol, f, s, plant, esc, det) for f, s in trials]
    rows = []
    for sp, r, (family, seed) in zip(specs, run_closed_loop_batch(specs, threads=1), trials, strict=True):
        sc = closed_result(sp, r).score
        rows.append({"family": family, "seed": seed, "outcome": sc["outcome"], "pile_moves": sp.controller.pile_moves,
                     "detours": sp.controller.detours, **{k: sc[k] for k in KEEP if k in sc}})
    return rows


def run(esc: dict[str, Any] | None, det: bool, trials: list[tuple[str, int]], plant: str, jobs: int,
        pool: ProcessPoolExecutor | None = None) -> list[dict[str, Any]]:
    """Every trial in ``jobs`` processes (seeded trials: the rows do not depend on ``jobs``)."""
    k = max(1, math.ceil(len(trials) / (3 * max(1, jobs))))
    parts = [(esc, det, trials[i:i + k], plant) for i in range(0, len(trials), k)]
    if pool is not None:
        return [r for rs in pool.map(_chunk, parts) for r in rs]
    if jobs <= 1:
        return [r for p in parts for r in _chunk(p)]
    with ProcessPoolExecutor(jobs) as ex:
        return [r for rs in ex.map(_chunk, parts) for r in rs]


def _meta(t0: float) -> dict[str, Any]:
    return {"wall_s": round(time.time() - t0, 1), "load": [round(x, 2) for x in os.getloadavg()],
            "cpu": "AMD EPYC (Zen 2), 2 vCPUs, no AVX-512"}


def _ok(rows: list[dict[str, Any]]) -> list[bool]:
    return [r["outcome"] == "reached" for r in rows]


# ---------------------------------------------------------------- 1. the failures' state at the stall

def stall_state(seed: int, pol: Any) -> dict[str, Any]:
    """The failed trial again with every record: the state over its stuck window (the last 30 s)."""
    sp = _spec(pol, "boards", seed, "prototype", None, False, records="all")
    r = run_closed_loop_batch([sp], threads=1)[0]
    sc = closed_result(sp, r).score
    terrain, tm, p = sp.plant.terrain, r.time, r.position
    end = float(r.extra.get("stuck_at", tm[-1]))
    win = np.flatnonzero(tm >= end - STUCK)[::25]  # every 0.25 s of the stuck window
    m = quat_to_matrix(r.orientation[win])  # (W, 3, 3)
    d = SPEC.leg_directions
    L = r.leg_lengths[win]  # (W, N)
    feet = p[win, None, :] + L[:, :, None] * np.einsum("wij,nj->wni", m, d)  # (W, N, 3)
    under = np.vectorize(terrain.ground_height)(feet[..., 0], feet[..., 1])
    rest = feet[..., 2] - under < 0.01  # a foot within 1 cm of the surface under it: resting
    on_box = rest & (under >= 0.01)
    tilt = np.degrees(np.arccos(np.clip(m[:, 2, 2], -1.0, 1.0)))
    centre_ground = np.vectorize(terrain.ground_height)(p[win, 0], p[win, 1])
    ahead = [terrain.ground_height(p[win[-1], 0] + a, p[win[-1], 1]) for a in (0.1, 0.2, 0.3)]
    ext = L > SPEC.leg_length_min + 0.5 * SPEC.stroke
    down = feet[..., 2] < p[win, None, 2]
    return {"seed": seed, "outcome": sc["outcome"], "completion": round(float(sc["completion"]), 3),
            "x": round(float(p[-1, 0]), 3), "y": round(float(p[-1, 1]), 3),
            "tilt_deg_mean": round(float(np.mean(tilt)), 1), "tilt_deg_max": round(float(np.max(tilt)), 1),
            "resting_feet": round(float(np.mean(rest.sum(1))), 2),
            "feet_on_boards": round(float(np.mean(on_box.sum(1))), 2),
            "feet_on_floor": round(float(np.mean((rest & ~on_box).sum(1))), 2),
            "centre_over_board_m": round(float(np.mean(centre_ground)), 3),
            "board_ahead_m": round(float(max(ahead) - terrain.ground_height(p[win[-1], 0], p[win[-1], 1])), 3),
            "legs_extended_down": round(float(np.mean((ext & down).sum(1))), 2),
            "centre_height_m": round(float(np.mean(p[win, 2] - centre_ground)), 3),
            "window_path_m": round(float(np.sum(np.linalg.norm(np.diff(p[win, :2], axis=0), axis=1))), 3),
            "window_spread_m": round(float(np.max(np.linalg.norm(p[win, :2] - p[win[-1], :2], axis=1))), 3)}


def classify(f: dict[str, Any]) -> str:
    """Which feet rest on what over the stuck window (rules in this order)."""
    if f["outcome"] == "fell":
        return "fell"
    if f["outcome"] == "timeout":
        return "timeout while progressing"
    if f["feet_on_boards"] >= 0.5 and f["feet_on_floor"] >= 0.5:
        return "straddling: feet on a board and on the floor"
    if f["feet_on_boards"] >= 0.5:
        return "on the pile: every resting foot on boards"
    if f["board_ahead_m"] >= 0.02:
        return "against the pile: feet on the floor, a board ahead"
    return "on the floor, no board ahead"


def diagnose(n: int, jobs: int) -> dict[str, Any]:
    t0 = time.time()
    trials = P.trial_list(("boards",), "tuning", n, purpose="tune")
    rows = run(None, False, trials, "prototype", jobs)
    det = run(None, True, trials, "prototype", jobs)
    pol = packaged_policy()
    fails = []
    for r, dr in zip(rows, det, strict=True):
        if r["outcome"] != "reached":
            f = stall_state(r["seed"], pol)
            assert f["outcome"] == r["outcome"], (f, r)
            f["class"], f["with_detour"] = classify(f), dr["outcome"]
            fails.append(f)
    ok = _ok(rows)
    print(f"# {n} tuning boards (seeds {trials[0][1]}-{trials[-1][1]}), packaged policy: {format_rate(sum(ok), n)}; "
          f"with the detour {format_rate(sum(_ok(det)), n)}\n")
    print("| class | failures | tilt, mean deg | resting feet (on boards / floor) | legs out downwards | "
          "reached with the detour | seeds |\n|---|---|---|---|---|---|---|")
    for c, k in Counter(f["class"] for f in fails).most_common():
        fs = [f for f in fails if f["class"] == c]
        med = {key: float(np.median([f[key] for f in fs])) for key in ("feet_on_boards", "feet_on_floor")}
        print(f"| {c} | {k} | {np.median([f['tilt_deg_mean'] for f in fs]):.0f} | "
              f"{med['feet_on_boards']:.1f} / {med['feet_on_floor']:.1f} | "
              f"{np.median([f['legs_extended_down'] for f in fs]):.1f} | "
              f"{sum(f['with_detour'] == 'reached' for f in fs)} | {', '.join(str(f['seed']) for f in fs[:4])} |")
    return {"trials": n, "seeds": [trials[0][1], trials[-1][1]], "policy": rate_summary(ok),
            "detour": rate_summary(_ok(det)),
            "rows": rows, "rows_detour": det, "failures": fails, **_meta(t0)}


# ---------------------------------------------------------------- 2. CMA-ES over the move

def decode(x: Any) -> dict[str, Any]:
    """The search's vector -> PileMoveParams settings: the stall time (6-20 s), the phase length (0.3-3 s) and
    PHASES rows of weights (each in [-3, 3]); x in [0, 1]^d."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    w = (-3.0 + 6.0 * x[2:]).reshape(PHASES, 4)
    return {"time": round(6.0 + 14.0 * float(x[0]), 4), "phase": round(0.3 + 2.7 * float(x[1]), 4),
            "moves": [[round(float(e), 4) for e in row] for row in w]}


def encode(c: dict[str, Any]) -> list[float]:
    w = (np.asarray(c["moves"], dtype=float).ravel() + 3.0) / 6.0
    return [(c["time"] - 6.0) / 14.0, (c["phase"] - 0.3) / 2.7, *w.tolist()]


def search(n: int, gens: int, pop: int, jobs: int, out: Path, start: str = "hand", sigma: float = 0.25,
           full: bool = False) -> dict[str, Any]:
    """CMA-ES (the ``cma`` package, seeded) from CANDIDATES[start] on the packaged policy's first ``n`` failures of
    the diagnosed tuning boards plus a third as many of its successes (so a move that breaks a success costs), or
    (``full``) on every diagnosed tuning board, by the mean trial objective; writes search.json / search_full.json."""
    import cma

    t0 = time.time()
    diag = json.loads((out / "diagnose.json").read_text())
    if full:
        fails = [r["seed"] for r in diag["rows"] if r["outcome"] != "reached"]
        goods = [r["seed"] for r in diag["rows"] if r["outcome"] == "reached"]
    else:
        fails = [r["seed"] for r in diag["rows"] if r["outcome"] != "reached"][:n]
        goods = [r["seed"] for r in diag["rows"] if r["outcome"] == "reached"][:max(1, len(fails) // 3)]
    trials = [("boards", s) for s in fails + goods]
    name = "search_full.json" if full else "search.json"
    es = cma.CMAEvolutionStrategy(encode(CANDIDATES[start]), sigma,
                                  {"popsize": pop, "bounds": [0.0, 1.0], "seed": 23, "verbose": -9})
    hist: list[dict[str, Any]] = []
    escaped: set[int] = set()
    with ProcessPoolExecutor(jobs) as ex:
        for g in range(gens):
            xs = es.ask()
            fit = []
            for x in xs:
                c = decode(x)
                rows = run(c, False, trials, "prototype", jobs, ex)
                obj = float(np.mean([TT.trial_objective(r, TIMEOUT, TIME_WEIGHT) for r in rows]))
                got = {r["seed"] for r in rows[:len(fails)] if r["outcome"] == "reached"}
                lost = sum(r["outcome"] != "reached" for r in rows[len(fails):])
                escaped |= got
                hist.append({"gen": g, "escape": c, "objective": obj, "fails_reached": len(got), "goods_lost": lost,
                             "reached": sorted(got)})
                fit.append(-obj)
            es.tell(xs, fit)
            best = max(hist, key=lambda h: h["objective"])
            print(f"gen {g}: best {best['objective']:.4f} ({best['fails_reached']}/{len(fails)} failures reached, "
                  f"{best['goods_lost']} successes lost); any candidate so far: {len(escaped)}/{len(fails)} "
                  f"({time.time() - t0:.0f} s wall, load {os.getloadavg()[0]:.1f})", flush=True)
            files.write_json(out / name, {"failures": fails, "successes": goods, "start": start, "sigma": sigma,
                                          "history": hist, "escaped_by_any": sorted(escaped), **_meta(t0)})
    return {"failures": fails, "successes": goods, "history": hist, "escaped_by_any": sorted(escaped), **_meta(t0)}


def bound(jobs: int, out: Path) -> dict[str, Any]:
    """What the search's union means: the tuning failures that at least one searched move got to the end, against
    what the chaos control (CANDIDATES["null"]) gets on the same trials."""
    t0 = time.time()
    s = json.loads((out / "search.json").read_text())
    fails, goods = s["failures"], s["successes"]
    rows = run(CANDIDATES["null"], False, [("boards", x) for x in fails + goods], "prototype", jobs)
    null = sorted(r["seed"] for r in rows[:len(fails)] if r["outcome"] == "reached")
    best = max(s["history"], key=lambda h: h["objective"])
    res = {"failures": len(fails), "candidates": len(s["history"]), "escaped_by_any": len(s["escaped_by_any"]),
           "best": {"escape": best["escape"], "fails_reached": best["fails_reached"], "goods_lost": best["goods_lost"]},
           "null_fails_reached": len(null), "null_reached": null,
           "null_goods_lost": sum(r["outcome"] != "reached" for r in rows[len(fails):]),
           "successes": len(goods), **_meta(t0)}
    print(f"of {len(fails)} tuning failures: {res['escaped_by_any']} reached under at least one of {res['candidates']} "
          f"searched moves; the best move {best['fails_reached']} (losing {best['goods_lost']} of {len(goods)} "
          f"successes); the chaos control {len(null)} (losing {res['null_goods_lost']})", flush=True)
    return res


# ---------------------------------------------------------------- 3-4. pick and judge

def compare(names: list[str], trials: list[tuple[str, int]], plant: str, jobs: int,
            detour_too: bool = True) -> dict[str, Any]:
    """The policy, the policy + detour, and each candidate (alone and with the detour), paired."""
    out: dict[str, Any] = {"plant": plant, "trials": len(trials), "seeds": [trials[0][1], trials[-1][1]],
                           "candidates": {n: CANDIDATES[n] for n in names}, "rows": {}, "summary": {}}
    ok: dict[str, list[bool]] = {}
    todo = [("policy", None, False), ("policy+detour", None, True)] if detour_too else [("policy", None, False)]
    for n in names:
        todo.append((n, CANDIDATES[n], False))
        if detour_too:
            todo.append((f"{n}+detour", CANDIDATES[n], True))
    for key, esc, det in todo:
        t0 = time.time()
        rows = run(esc, det, trials, plant, jobs)
        out["rows"][key] = rows
        ok[key] = _ok(rows)
        s: dict[str, Any] = {**rate_summary(ok[key]), **_meta(t0),
                             "escapes_mean": sum(r["pile_moves"] for r in rows) / len(rows),
                             "outcomes": dict(Counter(r["outcome"] for r in rows))}
        for base in ("policy", "policy+detour"):
            if base in ok and base != key:
                s[f"vs_{base}"] = paired_summary(ok[base], ok[key])
        out["summary"][key] = s
        print(f"{key:24s} {s['text']}  " + "  ".join(f"{c} {s[c]['gained']}/{s[c]['lost']} p={s[c]['p']:.3g}"
                                                      for c in ("vs_policy", "vs_policy+detour") if c in s)
              + f"  escapes/trial {s['escapes_mean']:.2f}  ({s['wall_s']:.0f} s wall, load {s['load'][0]})", flush=True)
    return out


STORED_MUJOCO = RESULTS.parent / "policy_candidate"  # policy_heldout.py's MuJoCo rows of the packaged policy


def mujoco(name: str, n: int, check: int, jobs: int) -> dict[str, Any]:
    """MuJoCo test boards 30000..: the candidate, paired with the packaged policy's rows that policy_heldout.py
    stored for the same trials (mujoco_boards_start_from*.json, 10 a file); its first ``check`` trials are rerun
    without the move and must reproduce the stored outcome and duration."""
    t0 = time.time()
    base: list[dict[str, Any]] = []
    for k in range(0, n, 10):
        base += json.loads((STORED_MUJOCO / f"mujoco_boards_start_from{k}.json").read_text())["rows"]
    base = base[:n]
    trials = P.trial_list(("boards",), "test", n)
    assert [r["seed"] for r in base] == [s for _, s in trials]
    again = run(None, False, trials[:check], "mujoco", jobs)
    for r, b in zip(again, base, strict=False):
        assert (r["outcome"], r["duration_s"]) == (b["outcome"], b["duration_s"]), (r, b)
    rows = run(CANDIDATES[name], False, trials, "mujoco", jobs)
    ok0, ok1 = [b["outcome"] == "reached" for b in base], _ok(rows)
    res = {"plant": "mujoco", "trials": n, "candidate": CANDIDATES[name], "checked": check, "policy": rate_summary(ok0),
           name: rate_summary(ok1), "vs_policy": paired_summary(ok0, ok1), "rows": rows, **_meta(t0)}
    print(f"mujoco: policy {res['policy']['text']}, {name} {res[name]['text']}, gained/lost "
          f"{res['vs_policy']['gained']}/{res['vs_policy']['lost']} p={res['vs_policy']['p']:.3g} "
          f"({res['wall_s']:.0f} s wall)", flush=True)
    return res


def flat_sets(name: str, n_omni: int, n_s: int, jobs: int) -> dict[str, Any]:
    """The omni starts and the S path of studies/policy_heldout.py (its specs and success rules) with and without
    the candidate on the packaged policy: rates, and how many rows differ at all (a move never started = the
    same run bit for bit, so every row that differs had a move)."""
    import policy_heldout as H

    t0 = time.time()
    move = PileMoveParams.from_dict(CANDIDATES[name])
    pol = packaged_policy()
    plain = {"omni": H.omni_rows(pol, n_omni, "prototype", jobs), "spath": H.spath_rows(pol, n_s, "prototype", jobs)}
    keep = H._with_detour
    H._with_detour = lambda sp: (setattr(sp, "controller", dataclasses.replace(sp.controller, pile_move=move)), sp)[1]
    try:
        moved = {"omni": H.omni_rows(pol, n_omni, "prototype", jobs),
                 "spath": H.spath_rows(pol, n_s, "prototype", jobs)}
    finally:
        H._with_detour = keep
    res: dict[str, Any] = {"candidate": CANDIDATES[name], **_meta(t0)}
    for key, ok in (("omni", "success"), ("spath", None)):
        a, b = plain[key], moved[key]
        oa = [bool(r[ok]) if ok else r["outcome"] == "reached" for r in a]
        ob = [bool(r[ok]) if ok else r["outcome"] == "reached" for r in b]
        res[key] = {"policy": rate_summary(oa), name: rate_summary(ob), "vs_policy": paired_summary(oa, ob),
                    "rows_differing": sum(x != y for x, y in zip(a, b, strict=True)), "rows": {"policy": a, name: b}}
        if key == "spath":
            res[key]["ct_cm"] = {"policy": 100 * float(np.mean([r["mean_cross_track_m"] for r in a])),
                                 name: 100 * float(np.mean([r["mean_cross_track_m"] for r in b]))}
        extra = f"; cross-track {res[key]['ct_cm']}" if key == "spath" else ""
        print(f"{key}: policy {res[key]['policy']['text']}, {name} {res[key][name]['text']}; rows differing "
              f"{res[key]['rows_differing']}/{len(a)}{extra}", flush=True)
    return res


def family(name: str, fam: str, n: int, jobs: int) -> dict[str, Any]:
    """One other family (uphill 0-10 deg, flat 3 m) on test seeds with and without the candidate."""
    trials = P.trial_list((fam,), "test", n)
    t0 = time.time()
    a, b = run(None, False, trials, "prototype", jobs), run(CANDIDATES[name], False, trials, "prototype", jobs)
    same = sum((x["outcome"], x.get("duration_s")) == (y["outcome"], y.get("duration_s"))
               for x, y in zip(a, b, strict=True) if y["pile_moves"] == 0)
    res = {"policy": rate_summary(_ok(a)), name: rate_summary(_ok(b)), "vs_policy": paired_summary(_ok(a), _ok(b)),
           "triggered": sum(y["pile_moves"] > 0 for y in b), "identical_untriggered": same,
           "rows": {"policy": a, name: b}, **_meta(t0)}
    print(f"{fam}: policy {res['policy']['text']}, {name} {res[name]['text']}, gained/lost "
          f"{res['vs_policy']['gained']}/{res['vs_policy']['lost']} p={res['vs_policy']['p']:.3g}; triggered in "
          f"{res['triggered']}, untriggered identical {same}/{n - res['triggered']}", flush=True)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", choices=("diagnose", "search", "bound", "dev", "heldout", "mujoco", "family",
                                     "flatsets"))
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--gens", type=int, default=8)
    ap.add_argument("--pop", type=int, default=8)
    ap.add_argument("--candidates", default="hand", help="comma-separated CANDIDATES (dev)")
    ap.add_argument("--pick", default="hand", help="the picked candidate (heldout, mujoco, family)")
    ap.add_argument("--family", default="uphill", choices=("uphill", "flat"))
    ap.add_argument("--add", default="", help="extra candidates as JSON {name: settings} (dev)")
    ap.add_argument("--no-detour", action="store_true", help="skip the rows with the detour")
    ap.add_argument("--start-from", default="hand", help="search: the candidate CMA-ES starts from")
    ap.add_argument("--sigma", type=float, default=0.25, help="search: CMA-ES's step in the unit box")
    ap.add_argument("--full", action="store_true", help="search: every diagnosed tuning board, not the failures")
    ap.add_argument("--label", default="", help="dev: write dev_LABEL.json")
    ap.add_argument("--check", type=int, default=1, help="mujoco: stored trials rerun without the move")
    ap.add_argument("--out", type=Path, default=RESULTS)
    a = ap.parse_args()
    if a.add:
        CANDIDATES.update(json.loads(a.add))
    if a.mode == "diagnose":
        files.write_json(a.out / "diagnose.json", diagnose(a.n, a.jobs))
    elif a.mode == "search":
        search(a.n, a.gens, a.pop, a.jobs, a.out, a.start_from, a.sigma, a.full)
    elif a.mode == "bound":
        files.write_json(a.out / "bound.json", bound(a.jobs, a.out))
    elif a.mode == "dev":
        res = compare(a.candidates.split(","), P.trial_list(("boards",), "validation", a.n, a.start), "prototype",
                      a.jobs, not a.no_detour)
        files.write_json(a.out / f"dev_{a.label}.json" if a.label else a.out / "dev.json", res)
    elif a.mode == "heldout":
        res = compare([a.pick], P.trial_list(("boards",), "test", a.n, a.start), "prototype", a.jobs, not a.no_detour)
        files.write_json(a.out / "heldout.json", res)
    elif a.mode == "mujoco":
        files.write_json(a.out / "mujoco.json", mujoco(a.pick, a.n, a.check, a.jobs))
    elif a.mode == "flatsets":
        files.write_json(a.out / "flatsets.json", flat_sets(a.pick, a.n, 20, a.jobs))
    else:
        files.write_json(a.out / f"{a.family}.json", family(a.pick, a.family, a.n, a.jobs))


if __name__ == "__main__":
    main()
