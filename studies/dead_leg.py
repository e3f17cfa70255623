"""A dead leg (issue 23): does the robot's own dead-leg detection (gait ``dead_stalls``) help the law and the
packaged policy, and where neither reaches the end, does ANY leg command sequence? (a study)

    nice python studies/dead_leg.py detect --stalls 0 1 2 3          # validation seeds: pick the detector
    nice python studies/dead_leg.py search --legs 3 11                 # any-command search, dead from t = 0
    nice python studies/dead_leg.py heldout --stalls 2                 # test seeds: the 24 trials, boards, flat
    python studies/dead_leg.py report                                  # dead_leg.md from the JSON files

Written up in docs/learning.md, "A dead leg"; every number in docs/results/dead_leg/ (``--out``), one JSON per
part, written atomically. "law" = the packaged omnidirectional law with its escape (defaults.toml), "policy" =
the packaged hybrid (echinus/data/policy.toml); the detector is the law's ``dead_stalls`` (gait.hpp on_stall,
docs/gait.md "Dead legs"), set in the law's parameters and in the policy's law underneath it. The evaluation's
rules throughout (echinus.tuning.policy_trials on the compiled loop: 300 s timeout, stuck = < 5 cm of tracker
progress in 30 s, prototype plant); the dead-leg family: leg (seed mod 12) stuck (``faults.legs`` kind "stuck")
on the 2 m line, success = reached within 3x the same controller's healthy time on the same seed.

1. ``detect``: the detector at each ``--stalls`` value (0 = off), law and policy, leg stuck at t = 15 s and
   from t = 0, on validation seeds 20000.. (``--n`` of them; leg = seed mod 12): the pick is made here.
2. ``search``: for a trial where the robot is dead from the start (test seed 30000 + l, leg l), an open-loop
   beam search over every leg's command (-v, 0, +v per leg, held for ``--phase`` s) on that trial's own plant
   (the prototype robot and start the seed draws, the leg stuck from t = 0), scored by the plant's TRUE
   distance to the line's end: whether any command sequence gets that robot to the end (within the tracker's
   5 cm), and how fast. Searched on the test trial itself on purpose (an existence question, nothing kept).
3. ``heldout``: test seeds: the 12 stuck-at-15 s and the 12 dead-from-t = 0 trials (30000-30011, leg = seed -
   30000), law and policy with the detector off and at ``--stalls``; 300 test boards (piles <= 0.2 m, 3 m
   line) on vs off, exact McNemar (a false detection at a pile would cost boards); the flat 3 m line's speed
   (100 test seeds) on vs off.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from echinus.control.gait import GaitParams
from echinus.control.law_files import load_policy
from echinus.control.policy import PolicyParams
from echinus.control.tracker import Tracker
from echinus.eval.stats import format_rate, mcnemar, wilson_interval
from echinus.model.terrain_gen import within_healthy_time
from echinus.tuning import policy_trials as P
from echinus.util import files

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "dead_leg"  # the default --out
TIMEOUT, STUCK = 300.0, 30.0
GOAL = {f.name: f.default for f in dataclasses.fields(Tracker)}["goal_tolerance"]  # [m] "reached": the tracker's
HEALTHY_AT = 1000.0  # [s] "stuck" after the timeout: the healthy run of the same trial


def packaged_policy() -> PolicyParams:
    with resources.as_file(resources.files("echinus") / "data" / "policy.toml") as p:
        return load_policy(str(p))


def controllers(stalls: int) -> dict[str, tuple[PolicyParams | None, GaitParams]]:
    """name -> (policy or None, the law's parameters) with the detector at ``stalls`` (0 = off)."""
    pol = packaged_policy()
    law = dataclasses.replace(GaitParams(), dead_stalls=stalls)
    return {"law": (None, law), "policy": (dataclasses.replace(pol, gait=dataclasses.replace(pol.gait,
                                                                                          dead_stalls=stalls)), law)}


def run(ctl: tuple[PolicyParams | None, GaitParams], trials: list[tuple[str, int]], diff: P.Difficulty,
        jobs: int) -> list[dict[str, Any]]:
    pol, law = ctl
    return P.evaluate([pol], trials, diff, "prototype", TIMEOUT, STUCK, jobs, gait=law)[0]


def _slim(r: dict[str, Any]) -> dict[str, Any]:
    return {k: x for k, x in r.items() if isinstance(x, (int, float, str, bool)) or x is None}


def _rate(ok: list[bool]) -> dict[str, Any]:
    k, n = sum(ok), len(ok)
    return {"successes": k, "trials": n, "rate": k / n if n else math.nan,
            "wilson95": list(wilson_interval(k, n)) if n else [math.nan, math.nan], "text": format_rate(k, n)}


def _uptime() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def dead_set(ctl: tuple[PolicyParams | None, GaitParams], split: str, n: int, at: float, jobs: int,
             healthy: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """The dead-leg family on ``n`` seeds of ``split`` with the leg stuck at ``at`` [s]: per trial the outcome,
    time, completion and the 3x-healthy rule (``healthy``: the same controller's healthy rows, run if None)."""
    trials = P.trial_list(("dead_leg",), split, n)
    if healthy is None:
        healthy = run(ctl, trials, P.Difficulty(families=("dead_leg",), dead_at=(HEALTHY_AT, HEALTHY_AT)), jobs)
    hurt = run(ctl, trials, P.Difficulty(families=("dead_leg",), dead_at=(at, at)), jobs)
    ok = [within_healthy_time(d, h) for h, d in zip(healthy, hurt, strict=True)]
    rows = [{"seed": d["seed"], "leg": int(d["terrain_leg"]), "outcome": d["outcome"], "time_s": d["duration_s"],
             "healthy_s": h["duration_s"], "healthy_outcome": h["outcome"], "completion": d["completion"],
             "within_3x": o} for h, d, o in zip(healthy, hurt, ok, strict=True)]
    return {"at_s": at, "within_3x": sum(ok), "trials": len(ok),
            "reached": sum(d["outcome"] == "reached" for d in hurt),
            "healthy_reached": sum(h["outcome"] == "reached" for h in healthy),
            "mean_completion": float(np.mean([d["completion"] for d in hurt])), "rows": rows, "_healthy": healthy}


# ---- 1. the detector on validation seeds -----------------------------------------------------------------------


def detect(out: Path, stalls: list[int], n: int, jobs: int) -> dict[str, Any]:
    t0, c0 = time.time(), time.process_time()
    res: dict[str, Any] = {"split": "validation", "seeds": [20000, 20000 + n - 1], "plant": "prototype",
                           "stalls": stalls, "rows": {}}
    for k in stalls:
        for name, ctl in controllers(k).items():
            cell: dict[str, Any] = {}
            healthy = None
            for at in (15.0, 0.0):
                d = dead_set(ctl, "validation", n, at, jobs, healthy)
                healthy = d.pop("_healthy")
                cell[f"at_{at:g}"] = d
            res["rows"][f"{name}/{k}"] = cell
            print(f"{name} dead_stalls = {k}: stuck at 15 s {cell['at_15']['within_3x']}/{n} within 3x "
                  f"(reached {cell['at_15']['reached']}), from t = 0 {cell['at_0']['within_3x']}/{n} (reached "
                  f"{cell['at_0']['reached']}, mean completion {cell['at_0']['mean_completion']:.2f}); healthy "
                  f"reached {cell['at_15']['healthy_reached']}/{n}", flush=True)
    res.update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0, "uptime": _uptime()})
    files.write_json(out / "detect.json", res)
    return res


# ---- 2. any leg commands, a leg dead from the start ------------------------------------------------------------


def trial_world(seed: int) -> tuple[Any, int, np.ndarray]:
    """The dead-from-t = 0 trial of test seed ``seed`` as the plant the closed loop would run: the prototype robot
    the seed draws, resting at the line's start as ``run_closed_loop`` places it, the leg stuck from t = 0
    (``set_leg_fault`` factor 0, as the fault schedule does at t = 0); its leg and the line's end [m]."""
    from echinus.control.loop import _start

    sp, row = P.trial_spec(None, "dead_leg", seed, P.Difficulty(families=("dead_leg",), dead_at=(0.0, 0.0)),
                           "prototype", TIMEOUT, STUCK)
    w = sp.plant
    _start(w, sp.controller, sp.initial)
    leg = int(row["terrain_leg"])
    w.set_leg_fault(leg, 0.0, w.robot.force_limit)
    return w, leg, np.asarray(sp.controller.path.end, dtype=np.float64)


def beam(seed: int, phase: float, width: int, children: int, mutate: float, horizon: float, threads: int,
         rng_seed: int = 1, start_world: Any = None) -> dict[str, Any]:
    """Open-loop beam search (as studies/climb_limit.py's): every ``phase`` s each of ``width`` states tries
    ``children`` commands, its last one with each leg redrawn from (-v, 0, +v) with probability ``mutate`` (the
    first child keeps it); a child scores its TRUE distance to the line's end; the ``width`` nearest with
    distinct positions go on. Stops when a state is within the tracker's goal tolerance (reached) or at
    ``horizon`` s (``start_world``: from that state of the trial, ``horizon`` s more). Returns the best lineage's
    distance after each phase, its time to the end, and its commands."""
    from echinus.sim.world import BatchWorld

    w0, leg, end = trial_world(seed)
    if start_world is not None:
        w0 = start_world
    rng = np.random.default_rng([rng_seed, seed])
    n, vmax = w0.robot.n_legs, P.SPEC.leg_speed
    steps = int(round(phase / w0.dt))
    start = w0.state.position[:2].copy()
    d0 = float(np.linalg.norm(end - start))
    states, last = [w0], [rng.choice([-vmax, 0.0, vmax], size=n)]
    hist: list[list[float]] = [[]]
    cmds_of: list[list[int]] = [[]]
    reached_at = math.nan
    for k in range(int(round(horizon / phase))):
        kids = [i for i in range(len(states)) for _ in range(children)]
        prev = np.array([last[i] for i in kids])
        fresh = rng.choice([-vmax, 0.0, vmax], size=(len(kids), n))
        cmds = np.where(rng.random((len(kids), n)) < mutate, fresh, prev)
        cmds[::children] = prev[::children]  # one child of each state keeps its command
        cmds[:, leg] = 0.0  # the stuck leg does not move anyway; one command fewer to search
        bw = BatchWorld([states[i] for i in kids], threads=threads)
        bw.step(np.ascontiguousarray(cmds), steps)
        pos = bw.positions()[:, :2]
        dist = np.linalg.norm(pos - end[None, :], axis=1)
        keep: list[int] = []
        for i in np.argsort(dist):
            if all(np.linalg.norm(pos[i] - pos[j]) > 1e-4 for j in keep):
                keep.append(int(i))
            if len(keep) == width:
                break
        states = [bw.world(i) for i in keep]
        last = [cmds[i] for i in keep]
        hist = [hist[kids[i]] + [float(dist[i])] for i in keep]
        cmds_of = [cmds_of[kids[i]] + [int(np.dot(np.sign(cmds[i]) + 1, 3 ** np.arange(n)))] for i in keep]
        if dist[keep[0]] <= GOAL:
            reached_at = w0.time + (k + 1) * phase
            break
    best = hist[0]
    return {"seed": seed, "leg": leg, "start_distance_m": d0, "best_distance_m": float(min(best)),
            "completion": float(max(0.0, 1.0 - min(best) / d0)), "reached": not math.isnan(reached_at),
            "time_s": reached_at, "distance_per_phase_m": best,
            "commands": cmds_of[0], "commands_code": "per phase: sum over legs n of (sign(u_n) + 1) 3^n"}


# ---- 2b. the tipping model: a plan that never puts the dead leg down --------------------------------------------


def faces(dirs: np.ndarray) -> tuple[list[tuple[int, int, int]], dict[tuple[int, int], list[int]]]:
    """The support triangles of a 12-leg (icosahedral) robot: triples of mutually adjacent legs (nearest
    neighbours, 63.4 deg apart), and for each edge (a, b), a < b, the two legs that close a triangle on it."""
    c = dirs @ dirs.T
    near = c > 0.5 * float(np.max(np.where(c < 0.999, c, -1.0)))  # the nearest-neighbour shell (cos 63.4 deg)
    np.fill_diagonal(near, False)
    n = len(dirs)
    tri = [(a, b, e) for a in range(n) for b in range(a + 1, n) for e in range(b + 1, n)
           if near[a, b] and near[b, e] and near[a, e]]
    closing: dict[tuple[int, int], list[int]] = {}
    for t in tri:
        for i in range(3):
            a, b = sorted((t[i], t[(i + 1) % 3]))
            closing.setdefault((a, b), []).append(t[(i + 2) % 3])
    return tri, closing


def tip_plan(dirs: np.ndarray, start: dict[int, np.ndarray], dead: int, goal: np.ndarray, reach: float,
             radius: float = 4.0) -> list[tuple[int, int, int]] | None:
    """Breadth-first search in the tipping model (docs/gait.md "Dead legs"): the robot rests on a triangle of
    feet (a, b, c) at planar points; a tip over the edge (a, b) needs the third leg c to push and lands on
    (a, b, e), e the other leg closing (a, b), its foot at c's point mirrored across the edge. A dead leg can
    push nowhere, and a triangle with it is a trap (of its three edges only the one opposite it leads off it,
    and that one needs its push), so neither is allowed. ``start``: leg -> planar foot point of the start
    triangle. Returns the shortest list of tips (a, b, pusher) to a triangle whose centroid is within ``reach``
    of ``goal`` (None: none within ``radius`` of the start; [] : already there)."""
    _, closing = faces(dirs)
    legs = tuple(sorted(start))
    if dead in legs:
        return None
    # the feet land on the triangular lattice of the start triangle: integer coordinates (i, j) on the basis
    # e1 = P_b - P_a, e2 = P_c - P_a, where the tip's mirror image of c across (a, b) is a + b - c exactly
    pa, pb, pc = (np.asarray(start[k], dtype=np.float64) for k in legs)
    basis_m = np.column_stack([pb - pa, pc - pa])
    g = np.linalg.solve(basis_m, np.asarray(goal, dtype=np.float64) - pa)
    r2 = (reach / float(np.linalg.norm(pb - pa))) ** 2
    def far(i: float, j: float) -> float:  # squared distance in units of the edge (the lattice is equilateral)
        return i * i + j * j + i * j
    key0 = ((legs[0], 0, 0), (legs[1], 1, 0), (legs[2], 0, 1))
    prev: dict[Any, Any] = {key0: None}
    frontier = [key0]
    lim = (radius / float(np.linalg.norm(pb - pa))) ** 2
    while frontier:
        nxt = []
        for key in frontier:
            ci, cj = sum(t[1] for t in key) / 3.0, sum(t[2] for t in key) / 3.0
            if far(ci - g[0], cj - g[1]) <= r2:
                out = []
                while prev[key] is not None:
                    key, tip = prev[key]
                    out.append(tip)
                return out[::-1]
            for m in range(3):
                c, ic, jc = key[m]
                (a, ia, ja), (b, ib, jb) = sorted((key[(m + 1) % 3], key[(m + 2) % 3]))
                pair = closing[(a, b)]
                e = pair[0] if pair[0] != c else pair[1]
                if c == dead or e == dead:
                    continue
                ie, je = ia + ib - ic, ja + jb - jc
                if far((ia + ib + ie) / 3.0, (ja + jb + je) / 3.0) > lim:
                    continue
                k2 = tuple(sorted(((a, ia, ja), (b, ib, jb), (e, ie, je))))
                if k2 not in prev:
                    prev[k2] = (key, (a, b, c))
                    nxt.append(k2)
        frontier = nxt
    return None
    gx, gy = float(goal[0]), float(goal[1])
    ox, oy = (sum(float(start[k][i]) for k in legs) / 3.0 for i in (0, 1))
    key0 = tuple((k, round(float(start[k][0]), 3), round(float(start[k][1]), 3)) for k in legs)
    prev: dict[Any, Any] = {key0: None}
    frontier = [key0]
    while frontier:
        nxt = []
        for key in frontier:
            cx, cy = sum(t[1] for t in key) / 3.0, sum(t[2] for t in key) / 3.0
            if math.hypot(cx - gx, cy - gy) <= reach:
                out = []
                while prev[key] is not None:
                    key, tip = prev[key]
                    out.append(tip)
                return out[::-1]
            for j in range(3):
                c, xc, yc = key[j]
                (a, xa, ya), (b, xb, yb) = key[(j + 1) % 3], key[(j + 2) % 3]
                if a > b:
                    a, xa, ya, b, xb, yb = b, xb, yb, a, xa, ya
                e = closing[(a, b)][0] if closing[(a, b)][0] != c else closing[(a, b)][1]
                if c == dead or e == dead:
                    continue
                ux, uy = xb - xa, yb - ya
                t = ((xc - xa) * ux + (yc - ya) * uy) / (ux * ux + uy * uy)
                xe, ye = 2.0 * (xa + t * ux) - xc, 2.0 * (ya + t * uy) - yc
                if math.hypot((xa + xb + xe) / 3.0 - ox, (ya + yb + ye) / 3.0 - oy) > radius:
                    continue
                k2 = tuple(sorted(((a, round(xa, 3), round(ya, 3)), (b, round(xb, 3), round(yb, 3)),
                                   (e, round(xe, 3), round(ye, 3)))))
                if k2 not in prev:
                    prev[k2] = (key, (a, b, c))
                    nxt.append(k2)
        frontier = nxt
    return None
    key0 = tuple((k, round(float(start[k][0]), 3), round(float(start[k][1]), 3)) for k in legs)
    prev: dict[Any, Any] = {key0: None}
    frontier = [key0]
    o = np.mean([start[k] for k in legs], axis=0)
    while frontier:
        nxt = []
        for key in frontier:
            pts = {k: np.array([x, y]) for k, x, y in key}
            cen = np.mean(list(pts.values()), axis=0)
            if np.linalg.norm(cen - goal) <= reach:
                out = []
                while prev[key] is not None:
                    key, tip = prev[key]
                    out.append(tip)
                return out[::-1]
            for c in pts:
                if c == dead:
                    continue
                a, b = sorted(k for k in pts if k != c)
                e = next(x for x in closing[(a, b)] if x != c)
                if e == dead:
                    continue
                pa, pb, pc = pts[a], pts[b], pts[c]
                u = (pb - pa) / np.linalg.norm(pb - pa)
                q = pa + u * float(np.dot(pc - pa, u))
                pe = 2.0 * q - pc
                if np.linalg.norm(pe - o) > radius:
                    continue
                new = {a: pa, b: pb, e: pe}
                k2 = tuple((k, round(float(new[k][0]), 3), round(float(new[k][1]), 3)) for k in sorted(new))
                if k2 not in prev:
                    prev[k2] = (key, (a, b, c))
                    nxt.append(k2)
        frontier = nxt
    return None


def _feet(w: Any) -> np.ndarray:
    from echinus.util.quat import quat_to_matrix

    st = w.state
    world_dirs = (quat_to_matrix(st.orientation) @ w.robot.leg_directions.T).T
    return st.position[None, :] + world_dirs * st.leg_lengths[:, None]


def follow_plan(seed: int, horizon: float, tick: float = 0.02, tip_timeout: float = 10.0,
                reach: float = 0.13, settle: float = 0.1, wait: bool = False) -> dict[str, Any]:
    """Drive the dead-from-t = 0 trial of ``seed`` by the tipping model's plan (``tip_plan``), with feedback
    from the plant's true state: for the next tip (a, b, c) the pusher c extends and every other leg retracts
    until the three lowest feet are (a, b, e); then every leg retracts for ``settle`` s (with ``wait``, also
    until the pusher is back at its stop; without, it retracts during the next tip); a tip that lands
    elsewhere, or does not happen in ``tip_timeout`` s, re-plans from the triangle the robot is on. Returns
    the time and the true distance to the end when the plan is done (or at ``horizon``), the tips made and the
    re-plans."""
    w, dead, end = trial_world(seed)
    n, vmax, dirs = w.robot.n_legs, P.SPEC.leg_speed, P.SPEC.leg_directions
    steps = int(round(tick / w.dt))
    tips, replans, plan_lengths = 0, 0, []
    def lowest() -> tuple[set[int], dict[int, np.ndarray]]:
        f = _feet(w)
        low = [int(k) for k in np.argsort(f[:, 2])[:3]]
        return set(low), {k: f[k, :2] for k in low}
    w.step(np.full(n, -vmax), int(round(1.0 / w.dt)))  # settle on the start triangle
    plan: list[tuple[int, int, int]] | None = None
    while w.time < horizon:
        tri, pts = lowest()
        plan = tip_plan(dirs, pts, dead, end, reach)
        if plan is None or not plan:
            break
        plan_lengths.append(len(plan))
        for a, b, c in plan:
            if lowest()[0] != {a, b, c}:
                replans += 1
                break
            e = next(x for x in faces(dirs)[1][tuple(sorted((a, b)))] if x != c)
            u = np.full(n, -vmax)
            u[c] = vmax
            t0 = w.time
            while w.time - t0 < tip_timeout and lowest()[0] == {a, b, c}:
                w.step(u, steps)
            landed = lowest()[0]
            back = w.time + (wait * (w.state.leg_lengths[c] - w.robot.leg_length_min) / vmax) + settle
            while w.time < back:
                w.step(np.full(n, -vmax), steps)
            if landed != {a, b, e}:
                replans += 1
                break
            tips += 1
            if w.time >= horizon:
                break
        else:
            break
    d = float(np.linalg.norm(w.state.position[:2] - end))
    return {"seed": seed, "leg": dead, "plan": None if plan is None else [list(t) for t in plan],
            "plan_lengths": plan_lengths, "tips": tips, "replans": replans, "time_s": w.time, "distance_m": d,
            "position": w.state.position.tolist(), "world": w}


def search(out: Path, legs: list[int], phase: float, width: int, children: int, mutate: float, horizon: float,
           threads: int, plan_only: bool = False) -> dict[str, Any]:
    """The beam search and the tipping plan on test seed 30000 + l for each leg l (``plan_only``: the plan
    again, the beam's rows kept from the JSON); the JSON is rewritten after each leg."""
    from echinus.util.seeds import seeds

    path = out / "search.json"
    res: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {"legs": {}}
    res["method"] = {"beam": {"kind": "open-loop beam search", "phase_s": phase, "width": width,
                              "children": children, "mutate": mutate, "horizon_s": horizon, "goal_m": GOAL,
                              "levels": "-v, 0, +v per leg"},
                     "plan": {"kind": "tipping-model plan (tip_plan), followed with the pusher's feedback "
                                      "(follow_plan), then <= 30 s of the beam", "reach_m": 0.13, "settle_s": 0.1,
                                      "wait_for_retract": False}}
    for lg in legs:
        seed = seeds("test", 1, lg, "evaluate")[0]
        t0, c0 = time.time(), time.process_time()
        if plan_only:
            r: dict[str, Any] = res["legs"][str(lg)]
        else:
            r = {"beam": beam(seed, phase, width, children, mutate, horizon, threads)}
            r["beam"].update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0})
        t0, c0 = time.time(), time.process_time()
        f = follow_plan(seed, horizon)
        w = f.pop("world")
        f["refine"] = None
        if f["plan"] is not None and f["distance_m"] > GOAL:  # the lattice's last 0-0.13 m: a short beam
            f["refine"] = beam(seed, phase, width, children, mutate, 30.0, threads, start_world=w)
            f["refine"].pop("commands")
        f["reached"] = f["distance_m"] <= GOAL or bool(f["refine"] and f["refine"]["reached"])
        f["reached_at_s"] = (f["time_s"] if f["distance_m"] <= GOAL else f["refine"]["time_s"] if f["reached"]
                             else math.nan)
        f.update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0})
        r["plan"] = f
        r["uptime"] = _uptime()
        res["legs"][str(lg)] = r
        files.write_json(path, res)
        b = r["beam"]
        got = f"reached in {b['time_s']:.1f} s" if b["reached"] else "not reached"
        print(f"leg {lg} (seed {seed}): beam {got}"
              f", best {b['best_distance_m']:.3f} m from the end (completion {b['completion']:.2f}, {b['cpu_s']:.0f} s "
              f"CPU); plan " + ("none (the leg is on the start triangle)" if f["plan"] is None else
                                f"{f['tips']} tips, {f['replans']} re-plans, {f['distance_m']:.3f} m from the end at "
                                f"{f['time_s']:.0f} s, reached {f['reached']} at {f['reached_at_s']:.1f} s")
              + f" ({f['cpu_s']:.1f} s CPU); load {r['uptime']}", flush=True)
    return res


# ---- 3. held out: test seeds ------------------------------------------------------------------------------------


def heldout(out: Path, stalls: int, boards: int, flat: int, jobs: int) -> dict[str, Any]:
    """The 12 + 12 dead-leg test trials (30000-30011), law and policy, detector off and at ``stalls``; ``boards``
    test boards and ``flat`` flat 3 m lines on vs off (paired: McNemar, speed). Each part's JSON is rewritten as
    it finishes."""
    from echinus.tuning.evaluate import _speed

    path = out / "heldout.json"
    res: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {}
    res.update({"split": "test", "stalls": stalls, "plant": "prototype"})
    t0, c0 = time.time(), time.process_time()
    nl = P.SPEC.n_legs
    ctls = {0: controllers(0), stalls: controllers(stalls)}
    dead: dict[str, Any] = {}
    for name in ("law", "policy"):
        for k in (0, stalls):
            cell: dict[str, Any] = {}
            healthy = None
            for at in (15.0, 0.0):
                d = dead_set(ctls[k][name], "test", nl, at, jobs, healthy)
                healthy = d.pop("_healthy")
                cell[f"at_{at:g}"] = d
            dead[f"{name}/{k}"] = cell
            print(f"test, {name} dead_stalls = {k}: stuck at 15 s {cell['at_15']['within_3x']}/{nl} within 3x, "
                  f"from t = 0 {cell['at_0']['within_3x']}/{nl} (completion "
                  + " ".join(f"{r['completion']:.2f}" for r in cell["at_0"]["rows"]) + ")", flush=True)
    res["dead_leg"] = dead
    files.write_json(path, res)
    for fam, n in (("boards", boards), ("flat", flat)):
        if n <= 0:
            continue
        trials = P.trial_list((fam,), "test", n)
        diff = P.Difficulty(families=(fam,), boards_max_height=0.2)
        part: dict[str, Any] = {"seeds": [30000, 30000 + n - 1]}
        for name in ("law", "policy"):
            rows = {k: run(ctls[k][name], trials, diff, jobs) for k in (0, stalls)}
            ok = {k: [r["outcome"] == "reached" for r in rows[k]] for k in rows}
            gained, lost, p = mcnemar(ok[0], ok[stalls])
            part[name] = {"off": _rate(ok[0]), "on": _rate(ok[stalls]),
                          "mcnemar_on_vs_off": {"gained": gained, "lost": lost, "p": p},
                          "identical_outcomes": sum(a["outcome"] == b["outcome"] and a["duration_s"] == b["duration_s"]
                                                    for a, b in zip(rows[0], rows[stalls], strict=True)),
                          "rows": {("off" if k == 0 else "on"): [_slim(r) for r in rows[k]] for k in rows}}
            if fam == "flat":
                part[name]["speed_off"] = _speed(rows[0], 3.0)
                part[name]["speed_on"] = _speed(rows[stalls], 3.0)
            print(f"test {fam}, {name}: off {part[name]['off']['text']}, on {part[name]['on']['text']}, McNemar "
                  f"{gained} / {lost}, p = {p:.3g}; identical runs {part[name]['identical_outcomes']}/{n}"
                  + (f"; speed off {part[name]['speed_off']['mean_mm_s']:.1f}, on "
                     f"{part[name]['speed_on']['mean_mm_s']:.1f} mm/s" if fam == "flat" else ""), flush=True)
        res[fam] = part
        files.write_json(path, res)
    res.setdefault("timing", []).append({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0,
                                         "uptime": _uptime()})
    files.write_json(path, res)
    return res


# ---- the table -------------------------------------------------------------------------------------------------


def report(out: Path) -> str:
    """dead_leg.md from whichever JSON files the parts wrote."""
    def load(name: str) -> dict[str, Any] | None:
        f = out / name
        return json.loads(f.read_text()) if f.exists() else None

    lines = ["# A dead leg: the detector and the any-command search", "",
             "`python studies/dead_leg.py PART` (docs/learning.md, \"A dead leg\"). Within 3x = reached within 3x "
             "the same controller's healthy time on the same seed.", ""]
    dt = load("detect.json")
    if dt:
        n = dt["seeds"][1] - dt["seeds"][0] + 1
        lines += [f"## The detector on validation seeds {dt['seeds'][0]}-{dt['seeds'][1]} (leg = seed mod 12)", "",
                  "| controller | dead_stalls | stuck at 15 s: within 3x (reached) | from t = 0: within 3x (reached, "
                  "mean completion) |", "|---|---|---|---|"]
        for key, c in dt["rows"].items():
            name, k = key.split("/")
            a, b = c["at_15"], c["at_0"]
            lines.append(f"| {name} | {k} | {a['within_3x']}/{n} ({a['reached']}) | {b['within_3x']}/{n} "
                         f"({b['reached']}, {b['mean_completion']:.2f}) |")
        lines.append("")
    ho = load("heldout.json")
    if ho:
        k = ho["stalls"]
        lines += [f"## Held out (test seeds), detector off vs dead_stalls = {k}", "",
                  "| set | law, off | law, on | policy, off | policy, on |", "|---|---|---|---|---|"]
        dl = ho.get("dead_leg", {})
        if dl:
            for at, label in (("at_15", "leg l stuck at 15 s (30000-30011), within 3x"),
                              ("at_0", "leg l dead from t = 0 (30000-30011), within 3x")):
                cells = [f"{dl[f'{n}/{s}'][at]['within_3x']}/{dl[f'{n}/{s}'][at]['trials']}"
                         for n in ("law", "policy") for s in (0, k)]
                lines.append(f"| {label} | " + " | ".join(cells) + " |")
        for fam, label in (("boards", "boards <= 0.2 m, 3 m line"), ("flat", "flat 3 m line")):
            part = ho.get(fam)
            if not part:
                continue
            cells = []
            for n in ("law", "policy"):
                m = part[n]["mcnemar_on_vs_off"]
                for side in ("off", "on"):
                    c = part[n][side]["text"]
                    if fam == "flat":
                        c += f", {part[n][f'speed_{side}']['mean_mm_s']:.1f} mm/s"
                    if side == "on":
                        c += f" (McNemar {m['gained']} / {m['lost']}, p = {m['p']:.2g})"
                    cells.append(c)
            lines.append(f"| {label} ({part['seeds'][0]}-{part['seeds'][1]}) | " + " | ".join(cells) + " |")
        lines.append("")
    se = load("search.json")
    if se:
        healthy = {}
        if ho and ho.get("dead_leg"):
            for n in ("law", "policy"):
                for r in ho["dead_leg"][f"{n}/0"]["at_0"]["rows"]:
                    healthy.setdefault(r["leg"], {})[n] = r["healthy_s"]
        lines += ["## Any leg commands, a leg dead from t = 0 (test seed 30000 + l)", "",
                  "| leg | open-loop beam: best distance to the end (completion) | tipping plan: tips, re-plans | "
                  "plan: reached (time) | healthy time law / policy | CPU beam + plan |", "|---|---|---|---|---|---|"]
        for lg in sorted(se["legs"], key=int):
            r = se["legs"][lg]
            b, f = r["beam"], r["plan"]
            h = healthy.get(int(lg), {})
            hs = f"{h.get('law', math.nan):.0f} / {h.get('policy', math.nan):.0f} s"
            if f["plan"] is None:
                pl, reach = "none: the leg is on the start triangle (a trap in the model)", "-"
            else:
                pl = f"{f['tips']} tips, {f['replans']} re-plans"
                reach = (f"yes, {f['reached_at_s']:.0f} s" if f["reached"] else
                         f"no, {f['distance_m']:.3f} m from the end at {f['time_s']:.0f} s")
            bb = (f"reached, {b['time_s']:.0f} s" if b["reached"] else
                  f"{b['best_distance_m']:.2f} m ({b['completion']:.2f})")
            lines.append(f"| {lg} | {bb} | {pl} | {reach} | {hs} | {b['cpu_s']:.0f} + {f['cpu_s']:.1f} s |")
    text = "\n".join(lines) + "\n"
    files.write_text(out / "dead_leg.md", text)
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("detect", help="the detector on validation seeds")
    d.add_argument("--stalls", type=int, nargs="+", default=[0, 1, 2, 3])
    d.add_argument("--n", type=int, default=24)
    s = sub.add_parser("search", help="any leg commands on the dead-from-start test trials")
    s.add_argument("--legs", type=int, nargs="+", default=[3, 11, 0, 1, 2, 4, 5, 6, 7, 8, 9, 10])
    s.add_argument("--phase", type=float, default=0.5)
    s.add_argument("--width", type=int, default=8)
    s.add_argument("--children", type=int, default=16)
    s.add_argument("--mutate", type=float, default=0.25)
    s.add_argument("--horizon", type=float, default=240.0)
    s.add_argument("--plan-only", action="store_true", help="only the tipping plan again (the beam's rows kept)")
    h = sub.add_parser("heldout", help="test seeds: dead-leg trials, boards, flat, detector on vs off")
    h.add_argument("--stalls", type=int, default=2)
    h.add_argument("--boards", type=int, default=300)
    h.add_argument("--flat", type=int, default=100)
    r = sub.add_parser("report", help="dead_leg.md from the JSON files")
    for p in (d, s, h, r):
        if p is not r:
            p.add_argument("--jobs", type=int, default=2)
        p.add_argument("--out", default=str(RESULTS), help="results folder (default docs/results/dead_leg)")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.cmd == "detect":
        detect(out, a.stalls, a.n, a.jobs)
    elif a.cmd == "heldout":
        heldout(out, a.stalls, a.boards, a.flat, a.jobs)
    elif a.cmd == "search":
        search(out, a.legs, a.phase, a.width, a.children, a.mutate, a.horizon, a.jobs, a.plan_only)
    else:
        print(report(out), end="")


if __name__ == "__main__":
    main()
