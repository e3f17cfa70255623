"""A dead leg (issue 23): does the robot's own dead-leg detection (gait ``dead_stalls``) help the law and the
packaged policy, and where neither reaches the end, does ANY leg command sequence? (a study)

    nice python studies/dead_leg.py detect --stalls 0 1 2 3          # validation seeds: pick the detector
    nice python studies/dead_leg.py search --legs 3 11                 # any-command search, dead from t = 0
    nice python studies/dead_leg.py heldout --stalls 2                 # test seeds: the 24 trials, boards, flat
    nice python studies/dead_leg.py control --n 12                     # the host-side controller, validation
    nice python studies/dead_leg.py control-heldout                    # ... test seeds, once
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
4. ``control``: the host-side dead-leg controller (echinus.control.dead_leg: a push test names the leg, then the
   tipping plan, ``tip_plan``, drives) around the law and the policy, on the Python loop (run_closed_loop(...,
   fast=False); the compiled loop has no such controller), validation seeds 20000.. (``--n``): healthy, stuck
   at 15 s, dead from t = 0, within 3x of the same controller's healthy time (also on the Python loop).
   ``control-heldout``: the same on test seeds 30000-30011 once; and boards / flat test trials on the compiled
   loop without it, the detector replayed on each run's records (attitude, commands): where it names no leg the
   run with the controller is that run bit for bit; where it names one, the trial is run again with it on the
   Python loop (McNemar on vs off).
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

from echinus.control.dead_leg import DeadLegDetector, DeadLegParams, faces, tip_plan
from echinus.control.gait import GaitParams
from echinus.control.law_files import load_policy
from echinus.control.policy import PolicyParams
from echinus.control.tracker import Tracker
from echinus.eval.stats import mcnemar, rate_summary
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


def _cpu() -> float:
    """[s] CPU of this process and its finished workers."""
    import resource

    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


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


# ---- 2b. the tipping model: a plan that never puts the dead leg down (echinus.control.dead_leg) ------------------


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
            part[name] = {"off": rate_summary(ok[0]), "on": rate_summary(ok[stalls]),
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


# ---- 4. the host-side dead-leg controller (echinus.control.dead_leg) -------------------------------------------


def host_trial(job: tuple[Any, ...]) -> dict[str, Any]:
    """One trial (name, family, seed, at, kw[, plant]) of the packaged ``name`` ("law" / "policy") on the Python
    loop with the dead-leg controller (``kw``: DeadLegParams fields; None = off): the family's trial of ``seed``
    (dead_leg: the leg stuck at ``at`` s), the evaluation's rules, on ``plant`` (default the prototype); its score
    row and what the controller decided."""
    from echinus.control.loop import run_closed_loop
    from echinus.eval.experiments.common import closed_result

    name, family, seed, at, kw = job[:5]
    plant = job[5] if len(job) > 5 else "prototype"
    pol, law = controllers(0)[name]
    diff = P.Difficulty(families=(family,), dead_at=(at, at), boards_max_height=0.2)
    sp, row = P.trial_spec(pol, family, seed, diff, plant, TIMEOUT, STUCK, gait=law)
    sp.controller = dataclasses.replace(sp.controller, dead_leg=DeadLegParams(**kw) if kw is not None else None)
    r = run_closed_loop(sp.plant, sp.controller, sp.sensors, sp.timeout, sp.seed, fast=False, initial=sp.initial,
                        events=sp.events, faults=sp.faults)
    law_ = sp.controller.law
    det = getattr(law_, "detector", None)
    return {**row, **_slim(closed_result(sp, r).score), "named": None if det is None else det.dead,
            "named_at_s": None if det is None else det.dead_at,
            "log": [[round(t, 2), ev, str(x)] for t, ev, x in getattr(law_, "log", [])][:60]}


def _pool(jobs: int) -> Any:
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max(1, jobs))


def host_set(ex: Any, name: str, split: str, n: int, kw: dict[str, Any] | None, plant: str = "prototype",
             ats: tuple[float, ...] = (15.0, 0.0)) -> dict[str, Any]:
    """The dead-leg family on ``n`` seeds of ``split`` (leg = seed mod 12) on the Python loop with the controller
    ``kw``, on ``plant``: healthy, and the leg stuck at each of ``ats`` [s]; within 3x of the same controller's
    healthy time."""
    from echinus.util.seeds import seeds

    ss = seeds(split, n, 0, "evaluate")
    healthy = list(ex.map(host_trial, [(name, "dead_leg", s, HEALTHY_AT, kw, plant) for s in ss]))
    out: dict[str, Any] = {"healthy_reached": sum(h["outcome"] == "reached" for h in healthy),
                           "healthy_named": sum(h["named"] is not None for h in healthy)}
    for at in ats:
        hurt = list(ex.map(host_trial, [(name, "dead_leg", s, at, kw, plant) for s in ss]))
        ok = [within_healthy_time(d, h) for h, d in zip(healthy, hurt, strict=True)]
        out[f"at_{at:g}"] = {
            "within_3x": sum(ok), "trials": n, "reached": sum(d["outcome"] == "reached" for d in hurt),
            "named_right": sum(d["named"] == int(d["terrain_leg"]) for d in hurt),
            "named_wrong": sum(d["named"] is not None and d["named"] != int(d["terrain_leg"]) for d in hurt),
            "rows": [{"seed": d["seed"], "leg": int(d["terrain_leg"]), "outcome": d["outcome"],
                      "time_s": d["duration_s"], "healthy_s": h["duration_s"], "completion": d["completion"],
                      "within_3x": o, "named": d["named"], "named_at_s": d["named_at_s"], "log": d["log"]}
                     for h, d, o in zip(healthy, hurt, ok, strict=True)]}
    return out


GRID = {"pushes 1": {"enabled": True}, "pushes 2": {"enabled": True, "pushes": 2}}  # the defaults + pushes


def control(out: Path, n: int, jobs: int, grid: list[str]) -> dict[str, Any]:
    """Validation seeds 20000..: each setting of GRID, law and policy (the pick is made here)."""
    t0, c0 = time.time(), _cpu()
    res: dict[str, Any] = {"split": "validation", "seeds": [20000, 20000 + n - 1], "loop": "python (host side)",
                           "rows": {}}
    with _pool(jobs) as ex:
        for key in grid:
            for name in ("law", "policy"):
                d = host_set(ex, name, "validation", n, GRID[key])
                res["rows"][f"{name}/{key}"] = {"params": GRID[key], **d}
                print(f"validation, {name}, {key}: stuck at 15 s {d['at_15']['within_3x']}/{n} within 3x (named right "
                      f"{d['at_15']['named_right']}, wrong {d['at_15']['named_wrong']}); from t = 0 "
                      f"{d['at_0']['within_3x']}/{n} (named right {d['at_0']['named_right']}); healthy named "
                      f"{d['healthy_named']}/{n}", flush=True)
                files.write_json(out / "control_validation.json", res)
    res.update({"wall_s": time.time() - t0, "cpu_s": _cpu() - c0, "uptime": _uptime()})
    files.write_json(out / "control_validation.json", res)
    return res


def replay_family(ex: Any, name: str, family: str, n: int, kw: dict[str, Any]) -> dict[str, Any]:
    """``n`` test trials of ``family`` on the compiled loop without the controller, the detector replayed on each
    run's records (the attitude the law saw, the commands applied): where it never names a leg the run with the
    controller is this run bit for bit; where it does, that trial is run again on the Python loop with it.
    Paired: reached off vs on (McNemar), identical runs, and the flat line's speed."""
    trials = P.trial_list((family,), "test", n)
    parts = [trials[i::max(1, jobs_of(ex))] for i in range(max(1, jobs_of(ex)))]
    rows_fired: list[tuple[dict[str, Any], Any]] = []
    for part in ex.map(_replay_chunk, [(name, family, p, kw) for p in parts if p]):
        rows_fired += part
    rows_fired.sort(key=lambda x: x[0]["seed"])
    off = [r for r, _ in rows_fired]
    fired = [(r, f) for r, f in rows_fired if f is not None]
    again = {r["seed"]: x for (r, _), x in zip(fired, ex.map(host_trial, [(name, family, r["seed"], HEALTHY_AT, kw)
                                                                     for r, _ in fired]), strict=True)}
    on = [again.get(r["seed"], r) for r in off]
    ok_off, ok_on = [r["outcome"] == "reached" for r in off], [r["outcome"] == "reached" for r in on]
    gained, lost, p = mcnemar(ok_off, ok_on)
    part: dict[str, Any] = {"seeds": [trials[0][1], trials[-1][1]], "off": rate_summary(ok_off),
                            "on": rate_summary(ok_on),
                            "mcnemar_on_vs_off": {"gained": gained, "lost": lost, "p": p},
                            "fired": [{"seed": r["seed"], "leg": f[0], "tick": f[1], "off": r["outcome"],
                                       "on": again[r["seed"]]["outcome"], "off_s": r["duration_s"],
                                       "on_s": again[r["seed"]]["duration_s"]} for r, f in fired],
                            "identical_runs": n - len(fired)}
    if family == "flat":
        from echinus.tuning.evaluate import _speed

        part["speed_off"], part["speed_on"] = _speed(off, 3.0), _speed(on, 3.0)
    return part


def jobs_of(ex: Any) -> int:
    return int(getattr(ex, "_max_workers", 1))


def _replay_chunk(job: tuple[str, str, list[tuple[str, int]], dict[str, Any]]
                  ) -> list[tuple[dict[str, Any], tuple[int, int] | None]]:
    from echinus.control.engine import tick_steps
    from echinus.control.loop import run_closed_loop_batch
    from echinus.eval.experiments.common import closed_result

    name, family, trials, kw = job
    pol, law = controllers(0)[name]
    diff = P.Difficulty(families=(family,), boards_max_height=0.2)
    det = DeadLegDetector(P.SPEC, DeadLegParams(**kw))
    out = []
    for fam, seed in trials:
        sp, row = P.trial_spec(pol, fam, seed, diff, "prototype", TIMEOUT, STUCK, gait=law)
        r = run_closed_loop_batch([sp], threads=1)[0]
        tick, steps = tick_steps(sp.sensors, sp.plant.dt)
        out.append(({**row, **_slim(closed_result(sp, r).score)}, det.replay(r.imu, r.commands, steps * sp.plant.dt)))
    return out


def control_heldout(out: Path, key: str, boards: int, flat: int, jobs: int, names: tuple[str, ...] = ("law", "policy"),
                    file: str = "control_heldout.json", mujoco: bool = False) -> dict[str, Any]:
    """Test seeds, once: the 12 + 12 dead-leg trials (30000-30011) with the controller ``key`` of GRID, each of
    ``names`` (law, policy), on the Python loop; boards and flat by the replay (``replay_family``). Parts already
    in ``file`` are kept (a rerun goes on where it stopped). ``mujoco``: the 12 stuck-at-15 s trials on the MuJoCo
    plant too (the second physics; its servo honours the stuck fault), after boards and flat."""
    path = out / file
    res: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {}
    res.update({"split": "test", "setting": key, "params": GRID[key], "loop": "python (host side)"})
    t0, c0 = time.time(), _cpu()
    nl = P.SPEC.n_legs
    with _pool(jobs) as ex:
        for name in names:
            if f"dead_leg/{name}" not in res:
                d = host_set(ex, name, "test", nl, GRID[key])
                res[f"dead_leg/{name}"] = d
                files.write_json(path, res)
                print(f"test, {name} + dead-leg controller: stuck at 15 s {d['at_15']['within_3x']}/{nl} within 3x, "
                      f"from t = 0 {d['at_0']['within_3x']}/{nl}; healthy named {d['healthy_named']}", flush=True)
        for fam, n in (("flat", flat), ("boards", boards)):
            for name in names:
                if n <= 0 or f"{fam}/{name}" in res:
                    continue
                part = replay_family(ex, name, fam, n, GRID[key])
                res[f"{fam}/{name}"] = part
                files.write_json(path, res)
                m = part["mcnemar_on_vs_off"]
                print(f"test {fam}, {name}: off {part['off']['text']}, on {part['on']['text']}, McNemar {m['gained']} "
                      f"/ {m['lost']}, p = {m['p']:.3g}; fired on {len(part['fired'])}/{n}", flush=True)
        for name in names if mujoco else ():
            if f"mujoco/dead_leg/{name}" not in res:
                d = host_set(ex, name, "test", nl, GRID[key], "mujoco", (15.0,))
                res[f"mujoco/dead_leg/{name}"] = d
                files.write_json(path, res)
                a15 = d["at_15"]
                print(f"test, MuJoCo, {name} + dead-leg controller: stuck at 15 s {a15['within_3x']}/{nl} within 3x "
                      f"(named right {a15['named_right']}, wrong {a15['named_wrong']}); healthy reached "
                      f"{d['healthy_reached']}/{nl}, named {d['healthy_named']}", flush=True)
    res.setdefault("timing", []).append({"wall_s": time.time() - t0, "cpu_s": _cpu() - c0,
                                         "uptime": _uptime()})
    files.write_json(path, res)
    return res


# ---- 5. a move off the dead foot, from the state where the controller names the leg (tuning seeds) -------------


LEVELS = (-1.0, 0.0, 1.0)  # a role's command in units of the leg speed


def _named_world(name: str, seed: int, at: float, kw: dict[str, Any]) -> dict[str, Any] | None:
    """The trial of ``seed`` (the leg stuck at ``at`` s) on the Python loop with the controller ``kw`` (the move
    off), stopped at the first camera tick after the detector names a leg: the plant there (a copy), the leg,
    the triangle the robot rests on by its own estimate and by the plant's truth, the line's end. None: it
    never named a leg (the trial's own outcome then)."""
    from echinus.control.loop import run_closed_loop

    pol, law = controllers(0)[name]
    diff = P.Difficulty(families=("dead_leg",), dead_at=(at, at))
    sp, row = P.trial_spec(pol, "dead_leg", seed, diff, "prototype", TIMEOUT, STUCK, gait=law)
    sp.controller = dataclasses.replace(sp.controller, dead_leg=DeadLegParams(**kw))
    ctl = sp.controller
    snap: dict[str, Any] = {}

    def catch(plant: Any, t: float) -> str | None:
        det = ctl.law.detector
        if det.dead is None:
            return None
        q = plant.state.orientation
        snap.update(world=plant.copy(), t=t, leg=int(det.dead), est=sorted(det.lowest(q)),
                    true=sorted(int(k) for k in np.argsort(_feet(plant)[:, 2])[:3]))
        return "named"

    r = run_closed_loop(sp.plant, ctl, sp.sensors, sp.timeout, sp.seed, fast=False, initial=sp.initial,
                        events=sp.events, faults=sp.faults, disturbance=catch)
    if not snap:
        return None
    snap.update(seed=seed, stuck_leg=int(row["terrain_leg"]), end=np.asarray(ctl.path.end, dtype=np.float64),
                outcome=r.outcome)
    return snap


def _move_commands(dirs: Any, tri: list[int], dead: int, levels: tuple[float, ...], v: float) -> np.ndarray:
    """The escape move's leg speeds: each role of ``roles`` at its level x v (the dead leg 0)."""
    from echinus.control.dead_leg import ROLES, roles

    u = np.zeros(len(dirs))
    for role, lv in zip(ROLES, levels, strict=True):
        for k in roles(dirs, tri, dead)[role]:
            u[k] = lv * v
    return u


def _off_dead_foot(w: Any, dead: int, end: np.ndarray) -> dict[str, Any]:
    """Where a move left the plant: its three lowest feet (truth), whether the dead foot is among them, whether
    the tipping plan leaves from there (``tip_plan``, the controller's reach), how high the dead foot is above
    the third-lowest, the distance to the end."""
    from echinus.control.dead_leg import DeadLegParams as DP

    f = _feet(w)
    order = np.argsort(f[:, 2])
    low = sorted(int(k) for k in order[:3])
    dirs = P.SPEC.leg_directions
    plan = None if dead in low else tip_plan(dirs, {k: f[k, :2] for k in low}, dead, end, DP().reach, through=True)
    return {"low": low, "off": dead not in low, "plan": plan is not None, "plan_tips": None if plan is None else
            len(plan), "lift_m": float(f[dead, 2] - f[order[2], 2]),
            "distance_m": float(np.linalg.norm(w.state.position[:2] - end))}


def _score_settled(worlds: list[Any], dead: int, end: np.ndarray, settle: float) -> list[dict[str, Any]]:
    """Each world after ``settle`` s of every leg retracting (on copies): ``_off_dead_foot`` there."""
    from echinus.sim.world import BatchWorld

    bw = BatchWorld(worlds, threads=1)
    vmax = P.SPEC.leg_speed
    bw.step(np.ascontiguousarray(np.full((len(worlds), P.SPEC.n_legs), -vmax)), int(round(settle / worlds[0].dt)))
    return [_off_dead_foot(bw.world(i), dead, end) for i in range(len(worlds))]


def _beam(w0: Any, dead: int, tri: list[int], end: np.ndarray, rng: Any, phase: float, width: int, children: int,
          mutate: float, horizon: float, settle: float, any_leg: bool) -> dict[str, Any]:
    """A beam search from ``w0`` over role moves (``roles``: side, far, wing, back, rest, each at -v, 0, +v held
    for ``phase`` s; ``any_leg``: every healthy leg on its own level instead, the existence question): ``width``
    states x ``children``, each level of a child redrawn with probability ``mutate`` (the first child keeps its
    parent's). Every child is scored after ``settle`` s of every leg retracting: onto a triangle without the
    dead foot that the plan leaves (found: the search stops), else by how high the dead foot is above the
    third-lowest foot then and now, and (a tie-break) how near the end."""
    from echinus.sim.world import BatchWorld

    dirs, vmax = P.SPEC.leg_directions, P.SPEC.leg_speed
    m = P.SPEC.n_legs if any_leg else 5
    states: list[Any] = [w0]
    seqs: list[list[tuple[float, ...]]] = [[]]
    last = [tuple(float(x) for x in rng.choice(LEVELS, size=m))]
    found, best_lift = None, -1.0
    for k in range(int(round(horizon / phase))):
        kids = [i for i in range(len(states)) for _ in range(children)]
        lv = []
        for j, i in enumerate(kids):
            new = np.asarray(last[i]) if j % children == 0 else np.where(
                rng.random(m) < mutate, rng.choice(LEVELS, size=m), np.asarray(last[i]))
            lv.append(tuple(float(x) for x in new))
        cmds = (np.array([np.asarray(x) * vmax for x in lv]) if any_leg else
                np.array([_move_commands(dirs, tri, dead, x, vmax) for x in lv]))
        cmds[:, dead] = 0.0
        bw = BatchWorld([states[i] for i in kids], threads=1)
        bw.step(np.ascontiguousarray(cmds), int(round(phase / w0.dt)))
        worlds = [bw.world(i) for i in range(len(kids))]
        now = [_off_dead_foot(x, dead, end) for x in worlds]
        after = _score_settled(worlds, dead, end, settle)
        for j in range(len(kids)):
            best_lift = max(best_lift, after[j]["lift_m"], now[j]["lift_m"])
            if after[j]["plan"]:
                found = {"phases": k + 1, "time_s": (k + 1) * phase + settle, "levels": seqs[kids[j]] + [lv[j]],
                         **after[j]}
                break
        if found:
            break
        score = [min(x["lift_m"], 0.05) + 0.5 * min(y["lift_m"], 0.05) - 0.01 * y["distance_m"]
                 for x, y in zip(after, now, strict=True)]
        keep: list[int] = []
        for j in np.argsort(score)[::-1]:
            if all(seqs[kids[j]] + [lv[j]] != seqs[kids[i]] + [lv[i]] for i in keep):
                keep.append(int(j))
            if len(keep) == width:
                break
        states = [worlds[j] for j in keep]
        seqs = [seqs[kids[j]] + [lv[j]] for j in keep]
        last = [lv[j] for j in keep]
    return {"found": found, "best_lift_m": best_lift,
            "distance_m": found["distance_m"] if found else float(np.linalg.norm(states[0].state.position[:2] - end))}


def _reach(w0: Any, dead: int, tri: list[int], end: np.ndarray, stroke_s: float = 4.0) -> dict[str, Any]:
    """Quasi-static reach of the dead foot's neighbours: the side, wing and back legs driven to the end of their
    stroke together (the rest retracting), and the wing and back legs alone: how near the ground the lowest
    neighbour foot (wing, back) gets [m, over the third-lowest foot] and whether the dead foot lifts."""
    from echinus.control.dead_leg import roles

    r = roles(P.SPEC.leg_directions, tri, dead)
    vmax = P.SPEC.leg_speed
    out = {}
    for key, up in (("side+wing+back", r["side"] + r["wing"] + r["back"]), ("wing+back", r["wing"] + r["back"])):
        x = w0.copy()
        u = np.full(P.SPEC.n_legs, -vmax)
        u[up] = vmax
        u[dead] = 0.0
        gap, lift = math.inf, -math.inf
        for _ in range(int(round(stroke_s / 0.25))):
            x.step(u, int(round(0.25 / x.dt)))
            f = _feet(x)
            third = float(np.sort(f[:, 2])[2])
            gap = min(gap, min(float(f[k, 2]) - third for k in r["wing"] + r["back"]))
            lift = max(lift, float(f[dead, 2]) - third)
        out[key] = {"neighbour_gap_m": gap, "dead_lift_m": lift}
    return out


def _beam_job(job: tuple[str, int, float, dict[str, Any], float, int, int, float, float, float]) -> dict[str, Any]:
    """One trial: the naming state, then ``_reach`` and the two beam searches (roles, any leg) from it."""
    name, seed, at, kw, phase, width, children, mutate, horizon, settle = job
    t0, c0 = time.time(), time.process_time()
    st = _named_world(name, seed, at, kw)
    base = {"controller": name, "seed": seed, "at_s": at}
    if st is None:
        return {**base, "named": None, "cpu_s": time.process_time() - c0}
    dead, tri, w0, end = st["leg"], st["est"], st["world"], st["end"]
    out: dict[str, Any] = {**base, "named": dead, "stuck_leg": st["stuck_leg"], "named_at_s": st["t"],
                           "tri_estimate": tri, "tri_true": st["true"], "trap": dead in tri,
                           "start_distance_m": float(np.linalg.norm(w0.state.position[:2] - end)),
                           "dead_length_m": float(w0.state.leg_lengths[dead])}
    if dead not in tri:
        return {**out, "cpu_s": time.process_time() - c0}
    out["reach"] = _reach(w0, dead, tri, end)
    for mode in ("roles", "any"):
        rng = np.random.default_rng([7, seed, int(at), name == "policy", mode == "any"])
        out[mode] = _beam(w0, dead, tri, end, rng, phase, width, children, mutate, horizon, settle, mode == "any")
    out.update(wall_s=time.time() - t0, cpu_s=time.process_time() - c0)
    print(f"{name} seed {seed} at {at:g} s: named {dead} at {st['t']:.1f} s on {tri} (dead leg at "
          f"{out['dead_length_m']:.3f} m); reach: neighbour gap {out['reach']['side+wing+back']['neighbour_gap_m']:.3f}"
          f" m; " + "; ".join(f"{md}: " + (f"off onto {out[md]['found']['low']} in {out[md]['found']['time_s']:g} s"
                                            if out[md]["found"] else f"none (best lift {out[md]['best_lift_m']:.3f} m)")
                                for md in ("roles", "any")) + f" ({out['cpu_s']:.0f} s CPU)", flush=True)
    return out


def escape_beam(out: Path, n: int, ats: list[float], phase: float, width: int, children: int, mutate: float,
                horizon: float, settle: float, jobs: int) -> dict[str, Any]:
    """Tuning seeds 10000.. (``n``; leg = seed mod 12), law and policy, the leg stuck at each of ``ats``: from
    the naming state, a beam search over role move sequences (``_beam_job``); then each found sequence tried
    from every other trap state (the robot's own roles there), to pick one move for all."""
    from echinus.util.seeds import seeds

    t0, c0 = time.time(), _cpu()
    ss = seeds("tuning", n, 0, "tune")
    args = [(name, s, at, GRID["pushes 1"], phase, width, children, mutate, horizon, settle)
            for name in ("law", "policy") for at in ats for s in ss]
    with _pool(jobs) as ex:
        rows = list(ex.map(_beam_job, args))
    traps = [r for r in rows if r.get("trap")]
    res = {"split": "tuning", "seeds": [ss[0], ss[-1]], "at_s": ats, "phase_s": phase, "width": width,
           "children": children, "mutate": mutate, "horizon_s": horizon, "settle_s": settle,
           "roles": "side, far, wing, back, rest at -v, 0, +v (echinus.control.dead_leg.roles)",
           "named": sum(r["named"] is not None for r in rows), "trials": len(rows), "traps": len(traps),
           "found": {md: sum(r[md]["found"] is not None for r in traps) for md in ("roles", "any")},
           "legs_trapped": sorted({r["named"] for r in traps}),
           "legs_found": {md: sorted({r["named"] for r in traps if r[md]["found"] is not None})
                          for md in ("roles", "any")},
           "neighbour_gap_m": [min(r["reach"][k]["neighbour_gap_m"] for r in traps) for k in
                               ("side+wing+back", "wing+back")] if traps else None,
           "rows": rows, "wall_s": time.time() - t0, "cpu_s": _cpu() - c0, "uptime": _uptime()}
    files.write_json(out / "escape_beam.json", res)
    print(f"named {res['named']}/{len(rows)}, traps {len(traps)}, a move found on {res['found']}; legs found "
          f"{res['legs_found']} of trapped {res['legs_trapped']}; {res['cpu_s']:.0f} s CPU, load {res['uptime']}",
          flush=True)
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
    cv, chd = load("control_validation.json"), load("control_heldout.json")
    if cv or chd:
        lines += ["", "## The host-side dead-leg controller (echinus.control.dead_leg, Python loop)", "",
                  "| set | controller | stuck at 15 s: within 3x (reached; leg named right / wrong) | from t = 0: "
                  "within 3x (reached; named right) | healthy runs where it named a leg |", "|---|---|---|---|---|"]
        for lab, src, keys in (("validation 20000-", cv, list((cv or {}).get("rows", {}))),
                               ("test 30000-30011", chd, [k for k in (chd or {}) if k.startswith("dead_leg/")])):
            for key in keys:
                c = src["rows"][key] if lab.startswith("validation") else src[key]
                a, b = c["at_15"], c["at_0"]
                lines.append(f"| {lab} | {key} | {a['within_3x']}/{a['trials']} ({a['reached']}; {a['named_right']} / "
                             f"{a['named_wrong']}) | {b['within_3x']}/{b['trials']} ({b['reached']}; "
                             f"{b['named_right']}) | {c['healthy_named']}/{a['trials']} |")
        if chd:
            lines += ["", "| test family | controller | off | on | McNemar on vs off | runs where the detector named a "
                      "leg |", "|---|---|---|---|---|---|"]
            for key in [k for k in chd if k.startswith(("flat/", "boards/"))]:
                c = chd[key]
                m = c["mcnemar_on_vs_off"]
                sp = (f"; {c['speed_off']['mean_mm_s']:.1f} / {c['speed_on']['mean_mm_s']:.1f} mm/s"
                      if "speed_off" in c else "")
                lines.append(f"| {key.split('/')[0]} ({c['seeds'][0]}-{c['seeds'][1]}) | {key.split('/')[1]} | "
                             f"{c['off']['text']} | {c['on']['text']}{sp} | {m['gained']} / {m['lost']}, "
                             f"p = {m['p']:.2g} | {len(c['fired'])} |")
    ebm = load("escape_beam.json")
    if ebm:
        lines += ["", "## A move off the dead foot, from the state where the controller names the leg (tuning seeds)",
                  "", "| controller | seed | leg | named at | resting on | neighbour gap at full stroke "
                  "(side+wing+back / wing+back) | role beam | any-leg beam | CPU |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in ebm["rows"]:
            if not r.get("trap"):
                continue
            cells = [("off onto " + str(r[md]["found"]["low"]) + f", {r[md]['found']['time_s']:g} s" if r[md]["found"]
                      else f"none in {ebm['horizon_s']:g} s") for md in ("roles", "any")]
            g = r["reach"]
            lines.append(f"| {r['controller']} | {r['seed']} | {r['named']} | {r['named_at_s']:.1f} s | "
                         f"{r['tri_estimate']} | {g['side+wing+back']['neighbour_gap_m'] * 100:.1f} / "
                         f"{g['wing+back']['neighbour_gap_m'] * 100:.1f} cm | {cells[0]} | {cells[1]} | "
                         f"{r['cpu_s']:.0f} s |")
        lines += ["", f"Named {ebm['named']} of {ebm['trials']} trials, {ebm['traps']} on a trap triangle (legs "
                  f"{ebm['legs_trapped']}); a move found: roles {ebm['found']['roles']}, any leg {ebm['found']['any']} "
                  f"(beam {ebm['width']} x {ebm['children']}, {ebm['phase_s']:g} s phases, {ebm['horizon_s']:g} s, "
                  f"settle {ebm['settle_s']:g} s; {ebm['cpu_s']:.0f} s CPU, load {ebm['uptime']})."]
    st = load("control_heldout_start.json")
    if st:
        lines += ["", "## The controller around the packaged (start-row) policy, test seeds", "",
                  "| set | off | on (the controller) | McNemar on vs off | runs where it named a leg |",
                  "|---|---|---|---|---|"]
        d = st.get("dead_leg/policy")
        if d:
            for at, label in (("at_15", "stuck at 15 s, within 3x"), ("at_0", "dead from t = 0, within 3x")):
                a = d[at]
                lines.append(f"| {label} (30000-30011) | | {a['within_3x']}/{a['trials']} (reached {a['reached']}) | | "
                             f"{a['named_right'] + a['named_wrong']} (right {a['named_right']}) |")
        for fam in ("flat", "boards"):
            c = st.get(f"{fam}/policy")
            if c:
                m = c["mcnemar_on_vs_off"]
                sp = (f"; {c['speed_off']['mean_mm_s']:.1f} / {c['speed_on']['mean_mm_s']:.1f} mm/s"
                      if "speed_off" in c else "")
                lines.append(f"| {fam} ({c['seeds'][0]}-{c['seeds'][1]}) | {c['off']['text']} | {c['on']['text']}{sp} "
                             f"| {m['gained']} / {m['lost']}, p = {m['p']:.2g} | {len(c['fired'])} |")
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
    c = sub.add_parser("control", help="the host-side dead-leg controller on validation seeds")
    c.add_argument("--n", type=int, default=12)
    c.add_argument("--grid", nargs="+", default=list(GRID), choices=list(GRID))
    ch = sub.add_parser("control-heldout", help="test seeds, once: the controller on the dead-leg trials, boards, flat")
    ch.add_argument("--setting", default="pushes 1", choices=list(GRID))
    ch.add_argument("--boards", type=int, default=300)
    ch.add_argument("--flat", type=int, default=100)
    ch.add_argument("--names", nargs="+", default=["law", "policy"], choices=["law", "policy"])
    ch.add_argument("--file", default="control_heldout.json", help="the JSON under --out")
    ch.add_argument("--mujoco", action="store_true", help="also the 12 stuck-at-15 s trials on the MuJoCo plant")
    eb = sub.add_parser("escape-beam", help="tuning seeds: a beam over role moves off the dead foot")
    eb.add_argument("--n", type=int, default=12)
    eb.add_argument("--at", type=float, nargs="+", default=[15.0, 0.0])
    eb.add_argument("--phase", type=float, default=1.0)
    eb.add_argument("--width", type=int, default=6)
    eb.add_argument("--children", type=int, default=8)
    eb.add_argument("--mutate", type=float, default=0.3)
    eb.add_argument("--horizon", type=float, default=12.0)
    eb.add_argument("--settle", type=float, default=1.0)
    r = sub.add_parser("report", help="dead_leg.md from the JSON files")
    for p in (d, s, h, c, ch, eb, r):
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
    elif a.cmd == "control":
        control(out, a.n, a.jobs, a.grid)
    elif a.cmd == "control-heldout":
        control_heldout(out, a.setting, a.boards, a.flat, a.jobs, tuple(a.names), a.file, a.mujoco)
    elif a.cmd == "escape-beam":
        escape_beam(out, a.n, a.at, a.phase, a.width, a.children, a.mutate, a.horizon, a.settle, a.jobs)
    elif a.cmd == "search":
        search(out, a.legs, a.phase, a.width, a.children, a.mutate, a.horizon, a.jobs, a.plan_only)
    else:
        print(report(out), end="")


if __name__ == "__main__":
    main()
