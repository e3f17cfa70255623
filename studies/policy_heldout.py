"""How does the packaged learned policy do against the packaged law on the held-out goals of issue 23 not
measured yet: 400 omnidirectional starts, the S path's cross-track error, the MuJoCo plant on 100 test
boards, a leg dead from the start? Test seeds (echinus.util.seeds, purpose "evaluate"; ``start`` and ``omni
--split`` use tuning / validation seeds to pick a setting); written up in docs/learning.md, "More held-out
measurements".

    nice python studies/policy_heldout.py mujoco --n 100 --chunk 25 --jobs 2   # ~11 min at load 5; resumes
    python studies/policy_heldout.py omni --n 400 --jobs 2                      # flat, omnidirectional starts
    python studies/policy_heldout.py spath --n 20 --jobs 2                      # the paper's S path
    python studies/policy_heldout.py deadleg --jobs 2 [--search 10]             # a leg dead from t = 0
    python studies/policy_heldout.py report                                      # the md table
    python studies/policy_heldout.py spath --policy FILE --out DIR               # another policy.toml (omni too)
    python studies/policy_heldout.py omni --split tuning|validation ...          # the same starts, for picking
    python studies/policy_heldout.py start --share 3 10 --window 20 --dead 0.1 0.3  # the start row, tuning seeds
    python studies/policy_heldout.py start --share 3 --window 20 --dead 0.1 --save FILE  # write that policy
    python studies/policy_heldout.py paired SET --n N --against STORED.json --key policy [--policy FILE] [--detour]
        [--plant mujoco] [--start K] --label NAME --out DIR   # one controller paired with stored rows (below)

"law" is what ``echinus.tuning.evaluate`` compares against: the packaged omnidirectional law with its escape
(echinus/data/defaults.toml); "policy" is the packaged policy (echinus/data/policy.toml). Both run on the
same trials (paired), on the compiled loop, with the evaluation's rules (300 s timeout, stuck = < 5 cm of
tracker progress in 30 s). Each part writes its JSON under docs/results/policy_heldout/ (``--out``);
``report`` writes ``policy_heldout.md`` from them. ``start`` adds the policy class's start row (the
heading's gap to the route, echinus.control.policy) to the packaged policy and scores each setting on tuning
seeds only (omni starts on both plants, the flat line's speed); the pick on validation seeds is ``omni --split
validation`` and studies/policy_tracking.py ``pick`` (docs/learning.md, "More held-out measurements").
``paired`` runs one controller (``--policy``, the packaged one by default; ``--detour``: studies/board_detour.py's
picked pile detour on it) on one set (boards, uphill, slope, flat, stuck = a leg stuck at 15 s, omni, spath) of
test trials and pairs it (exact McNemar; the S path: the paired cross-track CI) with another controller's rows
that a scorer stored for the same trials, after rerunning ``--check`` of them to show they reproduce
(docs/learning.md, "The start signal and the detour together"; docs/results/policy_candidate/).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from echinus.control.law_files import load_policy
from echinus.control.policy import PolicyParams
from echinus.eval.stats import mcnemar, rate_summary
from echinus.tuning import policy_trials as P
from echinus.util import files

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "policy_heldout"  # the default --out
TIMEOUT, STUCK = 300.0, 30.0
NAMES = ("law", "policy")


POLICY: str | None = None  # --policy: a policy.toml in place of the packaged one (omni, spath)
DETOUR: Any = None  # --detour: board_detour.py's pick (echinus.control.detour.DetourParams) on every controller


def _with_detour(sp: Any) -> Any:
    """The spec with the --detour settings on its controller (unchanged without --detour)."""
    if DETOUR is not None:
        import dataclasses

        sp.controller = dataclasses.replace(sp.controller, detour=DETOUR)
    return sp


def detour_pick(name: str = "pick") -> Any:
    """board_detour.py's picked DetourParams (its VARIANTS[name], "pick" by default: one copy of the settings)."""
    import sys

    from echinus.control.detour import DetourParams

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from board_detour import VARIANTS

    return DetourParams(**VARIANTS[name])


def packaged_policy() -> PolicyParams:
    if POLICY:
        return load_policy(POLICY)
    with resources.as_file(resources.files("echinus") / "data" / "policy.toml") as p:
        return load_policy(str(p))


def _paired(base: list[bool], new: list[bool]) -> dict[str, Any]:
    gained, lost, p = mcnemar(base, new)
    return {"gained": gained, "lost": lost, "p": p}


def _slim(r: dict[str, Any]) -> dict[str, Any]:
    return {k: x for k, x in r.items() if isinstance(x, (int, float, str, bool)) or x is None}


# ---- MuJoCo boards ----------------------------------------------------------------------------------------


def mujoco_boards(out: Path, n: int, chunk: int, jobs: int) -> dict[str, Any]:
    """Boards (piles <= 0.2 m, 3 m line) on the MuJoCo plant, test seeds 30000.., in chunks of ``chunk``:
    the JSON is rewritten after each chunk (partial results; a rerun continues where it stopped)."""
    path = out / "mujoco.json"
    done: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {"rows": {"law": [], "policy": []}}
    pol = packaged_policy()
    diff = P.Difficulty(families=("boards",), boards_max_height=0.2)
    while len(done["rows"]["law"]) < n:
        start = len(done["rows"]["law"])
        k = min(chunk, n - start)
        t0, c0 = time.time(), time.process_time()
        rows = P.evaluate([None, pol], P.trial_list(("boards",), "test", k, start), diff, "mujoco",
                          TIMEOUT, STUCK, jobs)
        for name, rs in zip(NAMES, rows, strict=True):
            done["rows"][name].extend(_slim(r) for r in rs)
        done.setdefault("chunks", []).append({"start": start, "n": k, "wall_s": time.time() - t0,
                                              "cpu_s": time.process_time() - c0, "uptime": _uptime()})
        _summarise_mujoco(done)
        files.write_json(path, done)
        print(f"mujoco boards {start}..{start + k - 1}: law {done['law']['text']}, policy "
              f"{done['policy']['text']}, McNemar {done['mcnemar']} ({time.time() - t0:.0f} s)", flush=True)
    return done


def _summarise_mujoco(done: dict[str, Any]) -> None:
    ok = {k: [r["outcome"] == "reached" for r in done["rows"][k]] for k in NAMES}
    seeds = [r["seed"] for r in done["rows"]["law"]]
    assert seeds == [r["seed"] for r in done["rows"]["policy"]]
    done.update({"seeds": [seeds[0], seeds[-1]], "boards": len(seeds), "plant": "mujoco",
                 **{k: rate_summary(ok[k]) for k in NAMES}, "mcnemar": _paired(ok["law"], ok["policy"]),
                 "outcomes": {k: {o: sum(r["outcome"] == o for r in done["rows"][k])
                                  for o in sorted({r["outcome"] for r in done["rows"][k]})} for k in NAMES}})


# ---- flat ground: omnidirectional starts ------------------------------------------------------------------


def omni_specs(pol: PolicyParams | None, n: int, plant: str, drop: float, duration: float,
               split: str = "test") -> list[Any]:
    """The omni test (echinus.eval.omni, docs/gait.md) in the closed loop: start i (seed i of ``split``: test
    30000 + i by default; tuning and validation for picking a policy's settings) drops
    the robot ``drop`` [m] above the floor in a uniform random attitude (drawn from the seed) onto flat ground,
    its route a 1.5 m line (the criterion is at 1 m) along heading 2 pi (i mod 8) / 8; the plant is drawn from
    the same seed."""
    from echinus.control.gait import random_quaternions
    from echinus.control.routes import Route
    from echinus.eval.experiments.common import SPEC, closed_spec
    from echinus.util.quat import quat_to_matrix
    from echinus.util.seeds import seeds

    specs = []
    for i, s in enumerate(seeds(split, n, 0, "evaluate")):
        q = random_quaternions(np.random.default_rng(s), 1)[0]
        psi = 2.0 * math.pi * (i % 8) / 8
        z = SPEC.rest_height(quat_to_matrix(q)) + drop
        specs.append(_with_detour(closed_spec(Route.line(1.5, psi), plant, s, duration,
                                              gait_params=pol.gait if pol else None, policy=pol,
                                              initial={"position": (0.0, 0.0, z), "orientation": tuple(q)})))
    return specs


def omni_rows(pol: PolicyParams | None, n: int, plant: str, jobs: int, drop: float = 0.005,
              duration: float = 60.0, split: str = "test") -> list[dict[str, Any]]:
    """One row per start of ``omni_specs``: success as in echinus.eval.omni (below)."""
    from echinus.control.loop import run_closed_loop_batch

    specs = omni_specs(pol, n, plant, drop, duration, split)
    runs = run_closed_loop_batch(specs, threads=jobs)
    from echinus.eval.omni import judge

    rows = []
    for i, (sp, r) in enumerate(zip(specs, runs, strict=True)):
        psi = 2.0 * math.pi * (i % 8) / 8
        xy = np.asarray(r.position)[:, :2] - np.asarray(r.initial["position"][:2])[None, :]
        j = judge(xy[None], np.array([psi]))
        k = int(j.index[0])
        t = float(np.asarray(r.time)[k]) if j.reached[0] else math.nan
        rows.append({"seed": sp.seed, "heading_deg": math.degrees(psi), "outcome": r.outcome,
                     "one_metre": bool(j.reached[0]), "t_1m_s": t, "lateral_ratio": float(j.lateral_ratio[0]),
                     "success": bool(j.success[0]), "detours": sp.controller.detours})
    return rows


def omni(out: Path, n: int, plant: str, jobs: int, drop: float = 0.005, duration: float = 60.0,
         split: str = "test") -> dict[str, Any]:
    """Success as in echinus.eval.omni: the centre first gets 1 m along the heading within ``duration`` with
    |lateral| < 15 % of the distance at that moment (from the plant's true positions); also the closed loop's
    own outcome (reached the route's end). ``split`` "tuning" / "validation": the same starts drawn from
    those seeds (for picking), written to omni_PLANT_SPLIT.json."""
    from echinus.util.seeds import seeds

    pol = packaged_policy()
    drawn = seeds(split, n, 0, "evaluate")
    res: dict[str, Any] = {"starts": n, "plant": plant, "drop_m": drop, "duration_s": duration, "split": split,
                           "seeds": [drawn[0], drawn[-1]], "rows": {}}
    ok: dict[str, list[bool]] = {}
    t0, c0 = time.time(), time.process_time()
    for name, p in zip(NAMES, (None, pol), strict=True):
        rows = omni_rows(p, n, plant, jobs, drop, duration, split)
        ok[name] = [r["success"] for r in rows]
        res["rows"][name] = rows
        t1m = [r["t_1m_s"] for r in rows if r["one_metre"]]
        res[name] = {**rate_summary(ok[name]), "closed_loop_reached": sum(r["outcome"] == "reached" for r in rows),
                     "median_t_1m_s": float(np.median(t1m)) if t1m else math.nan,
                     "worst_lateral_ratio": max((r["lateral_ratio"] for r in rows if r["one_metre"]), default=math.nan)}
        print(f"omni ({plant}) {name}: {res[name]['text']}, median time to 1 m {res[name]['median_t_1m_s']:.1f} s",
              flush=True)
    res["mcnemar"] = _paired(ok["law"], ok["policy"])
    res.update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0, "uptime": _uptime()})
    files.write_json(out / (f"omni_{plant}.json" if split == "test" else f"omni_{plant}_{split}.json"), res)
    return res


# ---- the start signal: its settings on tuning seeds, the pick on validation seeds -------------------------


def with_start(p: PolicyParams, share: float, window: float, dead: float) -> PolicyParams:
    """``p`` with the "start" row added (fields zero; its share ``share`` per rad of the heading's gap to the
    route beyond ``dead`` [rad], for the first ``window`` seconds)."""
    import dataclasses

    from echinus.control.policy import NB

    if "start" in p.signals:
        raise ValueError("the policy already has a start row")
    return dataclasses.replace(p, signals=(*p.signals, "start"), a=(*p.a, *([0.0] * NB)), b=(*p.b, *([0.0] * NB)),
                               mix=(*p.mix, share), start_time=window, start_dead=dead)


def _flat(pol: PolicyParams | None, split: str, n: int, jobs: int) -> dict[str, Any]:
    """The flat 3 m line (echinus train's flat family): reached of n, mean speed [mm/s]."""
    rows = P.evaluate([pol], P.trial_list(("flat",), split, n, 0), P.Difficulty(families=("flat",)), "prototype",
                      TIMEOUT, STUCK, jobs)[0]
    v = [3000.0 / r["duration_s"] for r in rows if r["outcome"] == "reached"]
    return {"reached": len(v), "trials": n, "mean_speed_mm_s": float(np.mean(v)) if v else math.nan}


def start_grid(out: Path, n: int, n_flat: int, jobs: int, shares: list[float], windows: list[float],
               deads: list[float]) -> dict[str, Any]:
    """Every (start_time, start_dead, share) on the packaged policy, tuning seeds: the omni starts on both
    plants (n each) and the flat line's speed, beside the packaged policy."""
    import itertools

    t0, c0 = time.time(), time.process_time()
    base = packaged_policy()
    res: dict[str, Any] = {"split": "tuning", "starts": n, "flat": n_flat, "settings": []}
    cands: list[tuple[dict[str, float], PolicyParams]] = [({}, base)]
    cands += [({"start_time": w, "start_dead": d, "share": s}, with_start(base, s, w, d))
              for w, d, s in itertools.product(windows, deads, shares)]
    for setting, p in cands:
        row: dict[str, Any] = dict(setting)
        for plant in ("prototype", "nominal"):
            rows = omni_rows(p, n, plant, jobs, split="tuning")
            row[plant] = {"successes": sum(r["success"] for r in rows), "failed_seeds": [r["seed"] for r in rows
                          if not r["success"]], "worst_lateral_ratio": max(r["lateral_ratio"] for r in rows),
                          "median_t_1m_s": float(np.median([r["t_1m_s"] for r in rows if r["one_metre"]]))}
        row["flat"] = _flat(p, "tuning", n_flat, jobs)
        res["settings"].append(row)
        print(f"{setting or 'packaged'}: omni prototype {row['prototype']['successes']}/{n} (worst "
              f"{row['prototype']['worst_lateral_ratio']:.3f}, median {row['prototype']['median_t_1m_s']:.1f} s), "
              f"nominal {row['nominal']['successes']}/{n} (worst {row['nominal']['worst_lateral_ratio']:.3f}); flat "
              f"{row['flat']['reached']}/{n_flat} at {row['flat']['mean_speed_mm_s']:.1f} mm/s", flush=True)
        files.write_json(out / "start_grid.json", res)
    res.update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0, "uptime": _uptime()})
    files.write_json(out / "start_grid.json", res)
    return res


# ---- the paper's S path -----------------------------------------------------------------------------------


def spath_rows(p: PolicyParams | None, n: int, plant: str, jobs: int) -> list[dict[str, Any]]:
    """One score row per robot (test seeds 30000..) on the paper's S path, closed loop."""
    from echinus.control.loop import run_closed_loop_batch
    from echinus.eval.experiments.common import closed_result, closed_spec, make_path
    from echinus.util.seeds import seeds

    specs = [_with_detour(closed_spec(make_path("s"), plant, s, TIMEOUT, stuck_time=STUCK,
                                      gait_params=p.gait if p else None, policy=p))
             for s in seeds("test", n, 0, "evaluate")]
    runs = run_closed_loop_batch(specs, threads=jobs)
    return [{"seed": sp.seed, **_slim(closed_result(sp, r).score), "detours": sp.controller.detours}
            for sp, r in zip(specs, runs, strict=True)]


def spath(out: Path, n: int, jobs: int, plant: str = "prototype") -> dict[str, Any]:
    """The paper's S path (Route.preset("s")), closed loop, prototype (or MuJoCo) plant, test seeds 30000..: the
    mean cross-track error [m] of each run (echinus.eval.scoring), paired law vs policy."""
    pol = packaged_policy()
    t0, c0 = time.time(), time.process_time()
    res: dict[str, Any] = {"robots": n, "plant": plant, "seeds": [30000, 30000 + n - 1], "rows": {}}
    ct: dict[str, Any] = {}
    for name, p in zip(NAMES, (None, pol), strict=True):
        rows = spath_rows(p, n, plant, jobs)
        res["rows"][name] = rows
        ct[name] = np.array([r["mean_cross_track_m"] for r in rows])
        res[name] = {**rate_summary([r["outcome"] == "reached" for r in rows]),
                     "mean_cross_track_cm": 100 * float(np.mean(ct[name])),
                     "max_cross_track_cm": 100 * float(np.max([r["max_cross_track_m"] for r in rows])),
                     "mean_duration_s": float(np.mean([r["duration_s"] for r in rows]))}
    d = 100 * (ct["policy"] - ct["law"])
    h = 1.96 * float(np.std(d, ddof=1)) / math.sqrt(len(d)) if len(d) > 1 else math.nan
    res["policy_minus_law_cm"] = {"mean": float(np.mean(d)), "ci95": [float(np.mean(d)) - h, float(np.mean(d)) + h],
                                  "policy_lower": int(np.sum(d < 0)), "n": len(d)}
    try:
        from scipy.stats import wilcoxon

        res["policy_minus_law_cm"]["wilcoxon_p"] = float(wilcoxon(d).pvalue)
    except ImportError:  # pragma: no cover - scipy is optional here
        pass
    res.update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0, "uptime": _uptime()})
    files.write_json(out / ("spath.json" if plant == "prototype" else f"spath_{plant}.json"), res)
    print(f"S path ({plant}): law {res['law']['mean_cross_track_cm']:.2f} cm, policy "
          f"{res['policy']['mean_cross_track_cm']:.2f} cm, policy - law {res['policy_minus_law_cm']}", flush=True)
    return res


# ---- a leg dead from the start ----------------------------------------------------------------------------


def deadleg(out: Path, jobs: int, search: int = 0, search_leg: int | None = None) -> dict[str, Any]:
    """Leg l stuck from t = 0 on the 2 m line, test seed 30000 + l (l = 0..11; the evaluation's dead-leg
    family), reached within 3 x the same seed's healthy time. ``search`` > 0: a CMA-ES search over the policy
    class on each failing leg (``_search``)."""
    from echinus.eval.experiments.common import SPEC
    from echinus.model.terrain_gen import within_healthy_time

    pol = packaged_policy()
    t0, c0 = time.time(), time.process_time()
    nl = SPEC.n_legs
    healthy = P.evaluate([None, pol], P.trial_list(("dead_leg",), "test", nl), P.Difficulty(
        families=("dead_leg",), dead_at=(1000.0, 1000.0)), "prototype", TIMEOUT, STUCK, jobs)
    hurt = P.evaluate([None, pol], P.trial_list(("dead_leg",), "test", nl), P.Difficulty(
        families=("dead_leg",), dead_at=(0.0, 0.0)), "prototype", TIMEOUT, STUCK, jobs)
    res: dict[str, Any] = {"seeds": [30000, 30000 + nl - 1], "at_s": 0.0, "plant": "prototype"}
    for k, hr, dr in zip(NAMES, healthy, hurt, strict=True):
        ok = [within_healthy_time(d, h) for h, d in zip(hr, dr, strict=True)]
        res[k] = {"within_3x": sum(ok), "legs": nl, "reached": sum(d["outcome"] == "reached" for d in dr),
                  "per_leg": [{"leg": int(d["terrain_leg"]), "outcome": d["outcome"], "time_s": d["duration_s"],
                               "healthy_s": h["duration_s"], "completion": d["completion"], "within_3x": o}
                              for h, d, o in zip(hr, dr, ok, strict=True)]}
        print(f"dead leg from t = 0: {k} {sum(ok)}/{nl} within 3x healthy; completion "
              + " ".join(f"{d['completion']:.2f}" for d in dr), flush=True)
    if search > 0:
        res["search"] = _search(pol, res, search, search_leg, jobs)
    res.update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0, "uptime": _uptime()})
    files.write_json(out / "deadleg.json", res)
    return res


def _search(pol: PolicyParams, res: dict[str, Any], gens: int, leg: int | None, jobs: int) -> dict[str, Any]:
    """CMA-ES (population 10, ``gens`` generations, sigma0 0.5) over 38 of the policy's numbers (w_law, gain,
    the "one" rows of the target and bias fields a, b, the four shares mix; the other rows stay the packaged
    policy's) on each failing leg's own trial (or only ``leg``), run as the evaluation runs it (stuck rule
    included); objective: the completion, + 1 when reached. Searched on the test trial itself on purpose: the
    question is whether ANY policy of the class gets that robot out, not a held-out score."""
    import cma

    from echinus.util.seeds import seeds

    fails = [r["leg"] for r in res["policy"]["per_leg"] if not r["within_3x"]]
    legs = fails if leg is None else [leg]
    healthy = {r["leg"]: r["healthy_s"] for r in res["policy"]["per_leg"]}
    ns = len(pol.signals) * 16
    free = np.r_[0, 1, 2:18, 2 + ns:18 + ns, 2 + 2 * ns:2 + 2 * ns + len(pol.mix)]
    x0 = pol.vector()
    diff = P.Difficulty(families=("dead_leg",), dead_at=(0.0, 0.0))
    out = []
    for lg in legs:
        seed = seeds("test", 1, lg, "evaluate")[0]
        es = cma.CMAEvolutionStrategy(x0[free], 0.5, {"popsize": 10, "seed": 1 + lg, "verbose": -9})
        best: dict[str, Any] = {"objective": -1.0}
        hist = []
        for _ in range(gens):
            xs = es.ask()
            cands = []
            for x in xs:
                v = x0.copy()
                v[free] = x
                cands.append(pol.with_vector(v))
            rows = [r[0] for r in P.evaluate(cands, [("dead_leg", seed)], diff, "prototype", TIMEOUT, STUCK, jobs)]
            f = [r["completion"] + (r["outcome"] == "reached") for r in rows]
            es.tell(xs, [-y for y in f])
            k = int(np.argmax(f))
            hist.append(float(f[k]))
            if f[k] > best["objective"]:
                best = {"objective": float(f[k]), "outcome": rows[k]["outcome"], "completion": rows[k]["completion"],
                        "time_s": rows[k]["duration_s"]}
        within = best["outcome"] == "reached" and best["time_s"] <= 3.0 * healthy[lg]
        out.append({"leg": lg, "seed": seed, "trials": 10 * gens, "best": best, "best_per_generation": hist,
                    "escaped_within_3x": bool(within)})
        print(f"search, leg {lg}: best completion {best['completion']:.2f} ({best['outcome']}, "
              f"{best['time_s']:.0f} s; healthy {healthy[lg]:.0f} s)", flush=True)
    return {"method": "CMA-ES over 38 policy numbers, population 10", "generations": gens, "legs": out}


# ---- one controller against stored rows of another (the start signal, the detour) -------------------------

SETS = ("boards", "uphill", "slope", "flat", "stuck", "omni", "spath")


def _family_rows(pol: PolicyParams | None, family: str, n: int, plant: str, jobs: int,
                 dead_at: tuple[float, float] = (15.0, 15.0), start: int = 0) -> list[dict[str, Any]]:
    """Score rows of policy_trials.trial_spec's trials on test seeds (echinus.tuning.evaluate's difficulty:
    piles <= 0.2 m, slopes 0-10 deg, the leg stuck at ``dead_at``), with --detour on the controller."""
    from echinus.control.loop import run_closed_loop_batch
    from echinus.eval.experiments.common import closed_result

    diff = P.Difficulty(families=(family,), boards_max_height=0.2, slope_deg=(0.0, 10.0), dead_at=dead_at)
    made = [P.trial_spec(pol, f, s, diff, plant, TIMEOUT, STUCK) for f, s in P.trial_list((family,), "test", n, start)]
    specs = [_with_detour(sp) for sp, _ in made]
    runs = run_closed_loop_batch(specs, threads=jobs)
    return [_slim({**row, **closed_result(sp, r).score, "detours": sp.controller.detours})
            for (sp, row), r in zip(made, runs, strict=True)]


def set_rows(pol: PolicyParams | None, name: str, n: int, plant: str, jobs: int, start: int = 0
             ) -> list[dict[str, Any]]:
    """Rows of one set with an ``ok`` (the set's success) each: the families as echinus.tuning.evaluate scores
    them (stuck: the leg stuck at 15 s, within 3x the same controller's healthy time), omni as ``omni``, the S
    path as ``spath`` (``ok``: reached; ``ct``: its mean cross-track [m])."""
    from echinus.model.terrain_gen import within_healthy_time

    if start and name in ("omni", "spath", "stuck"):
        raise ValueError(f"--start is for the terrain families, not {name}")
    if name == "omni":
        return [{**r, "ok": r["success"]} for r in omni_rows(pol, n, "prototype", jobs)]
    if name == "spath":
        return [{**r, "ok": r["outcome"] == "reached", "ct": r["mean_cross_track_m"]}
                for r in spath_rows(pol, n, plant, jobs)]
    if name == "stuck":
        healthy = _family_rows(pol, "dead_leg", n, plant, jobs, (1000.0, 1000.0))
        hurt = _family_rows(pol, "dead_leg", n, plant, jobs)
        return [{**d, "healthy_s": h["duration_s"], "healthy_outcome": h["outcome"], "ok": within_healthy_time(d, h)}
                for h, d in zip(healthy, hurt, strict=True)]
    return [{**r, "ok": r["outcome"] == "reached"} for r in _family_rows(pol, name, n, plant, jobs, start=start)]


def stored_rows(path: Path, key: str, name: str) -> list[dict[str, Any]]:
    """The same set's rows of ``key`` ("law", "policy", "other") as a scorer stored them: echinus.tuning.evaluate's
    eval.json, this script's omni / spath / mujoco JSON, or this part's own JSON (rows["new"])."""
    from echinus.model.terrain_gen import within_healthy_time

    d = json.loads(path.read_text())
    if d.get("part") == "paired":
        return list(d["rows"])
    if name == "stuck":
        if d["dead_leg"][key].get("healthy_reached", d["dead_leg"][key]["legs"]) != d["dead_leg"][key]["legs"]:
            raise ValueError(f"{path}: a healthy run of {key} did not reach the end (not stored per leg)")
        seeds = range(d["dead_leg"]["seeds"][0], d["dead_leg"]["seeds"][1] + 1)
        return [{"seed": s, "outcome": r["outcome"], "duration_s": r["time_s"], "healthy_s": r["healthy_s"],
                 "ok": within_healthy_time({"outcome": r["outcome"], "duration_s": r["time_s"]},
                                           {"outcome": "reached", "duration_s": r["healthy_s"]})}
                for s, r in zip(seeds, d["dead_leg"][key]["per_leg"], strict=True)]
    rows = d[name]["rows"][key] if isinstance(d.get(name), dict) else d["rows"][key]
    if name == "omni":
        return [{**r, "ok": r["success"]} for r in rows]
    if name == "spath":
        return [{**r, "ok": r["outcome"] == "reached", "ct": r["mean_cross_track_m"]} for r in rows]
    return [{**r, "ok": r["outcome"] == "reached"} for r in rows]


def paired(out: Path, name: str, n: int, plant: str, jobs: int, against: Path, key: str, check: int,
           base_policy: str | None, label: str, start: int = 0) -> dict[str, Any]:
    """``--policy`` (with ``--detour`` if given) on ``n`` trials of set ``name``, paired with the stored rows
    ``key`` of ``against`` (the same trials, another controller: the same policy without the detour, or the
    packaged policy); the first ``check`` trials of the stored controller (``base_policy``, no detour) are rerun
    and must reproduce the stored outcome and duration. Writes ``label``.json."""
    global DETOUR, POLICY
    t0, c0 = time.time(), time.process_time()
    base = stored_rows(against, key, name)[start:start + n]
    if len(base) < n:
        raise ValueError(f"{against}: only {len(base)} stored rows of {key}/{name}, asked for {n}")
    checked = []
    if check > 0:
        keep = DETOUR, POLICY
        DETOUR, POLICY = None, base_policy
        again = set_rows(packaged_policy(), name, check, plant, jobs, start)
        DETOUR, POLICY = keep
        for r, b in zip(again, base, strict=False):
            same = (r["seed"] == b["seed"] and r.get("outcome") == b.get("outcome")
                    and (name == "omni" or r["duration_s"] == b["duration_s"]) and r["ok"] == b["ok"])
            checked.append({"seed": r["seed"], "reproduced": bool(same)})
            if not same:
                raise AssertionError(f"stored row not reproduced: {r} vs {b}")
    rows = set_rows(packaged_policy(), name, n, plant, jobs, start)
    assert [r["seed"] for r in rows] == [b["seed"] for b in base]
    ok0, ok1 = [b["ok"] for b in base], [r["ok"] for r in rows]
    res: dict[str, Any] = {"part": "paired", "set": name, "plant": plant, "trials": n,
                           "seeds": [rows[0]["seed"], rows[-1]["seed"]], "policy": POLICY or "packaged",
                           "detour": DETOUR.to_dict() if DETOUR is not None else None,
                           "against": {"file": str(against), "key": key}, "checked": checked,
                           "stored": rate_summary(ok0), "new": rate_summary(ok1), "mcnemar": _paired(ok0, ok1),
                           "detours": sum(int(r.get("detours", 0)) for r in rows)}
    if name == "spath":
        d = 100 * (np.array([r["ct"] for r in rows]) - np.array([b["ct"] for b in base]))
        h = 1.96 * float(np.std(d, ddof=1)) / math.sqrt(len(d))
        res["ct_cm"] = {"stored": 100 * float(np.mean([b["ct"] for b in base])),
                        "new": 100 * float(np.mean([r["ct"] for r in rows])),
                        "new_minus_stored": float(np.mean(d)), "ci95": [float(np.mean(d)) - h, float(np.mean(d)) + h],
                        "new_lower": int(np.sum(d < 0)), "n": len(d)}
    if name in ("uphill", "slope"):
        res["steepest_reached_deg"] = {k: max((r["terrain_angle_deg"] for r in rs if r["ok"]), default=math.nan)
                                       for k, rs in (("stored", base), ("new", rows)) if "terrain_angle_deg" in rs[0]}
    if name == "flat":
        res["speed"] = {"stored": E_speed(base), "new": E_speed(rows)}
    res["rows"] = rows
    res.update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0, "uptime": _uptime(),
                "cpu": "AMD EPYC (Zen 2), 2 vCPUs, no AVX-512"})
    files.write_json(out / f"{label}.json", res)
    m = res["mcnemar"]
    print(f"{label}: stored {res['stored']['text']} -> new {res['new']['text']}, gained/lost {m['gained']}/{m['lost']} "
          f"p = {m['p']:.3g}" + (f", cross-track {res['ct_cm']}" if "ct_cm" in res else "")
          + f" ({res['wall_s']:.0f} s wall, {res['cpu_s']:.0f} s CPU, load {res['uptime']})", flush=True)
    return res


def E_speed(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The flat 3 m line's mean speed as echinus.tuning.evaluate reports it."""
    from echinus.tuning.evaluate import _speed

    return _speed(rows, 3.0)


# ---- the table ----------------------------------------------------------------------------------------------


def _pct(r: dict[str, Any]) -> str:
    lo, hi = r["wilson95"]
    return f"{r['successes']}/{r['trials']} = {100 * r['rate']:.2f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)"


def report(out: Path) -> str:
    """policy_heldout.md from whichever JSON files the parts wrote."""
    def load(name: str) -> dict[str, Any] | None:
        f = out / name
        return json.loads(f.read_text()) if f.exists() else None

    lines = ["# The packaged policy vs the packaged law: more held-out measurements", "",
             "Test seeds only; `python studies/policy_heldout.py PART` (docs/learning.md, "
             "\"More held-out measurements\").", "",
             "| set | seeds | law | policy | paired |", "|---|---|---|---|---|"]
    for plant in ("prototype", "nominal"):
        o = load(f"omni_{plant}.json")
        if o:
            m = o["mcnemar"]
            lines.append(f"| {o['starts']} omnidirectional starts, 1 m within {o['duration_s']:.0f} s, lateral "
                         f"< 15 % of it ({plant}) | {o['seeds'][0]}-{o['seeds'][1]} | {_pct(o['law'])}, median "
                         f"{o['law']['median_t_1m_s']:.1f} s | {_pct(o['policy'])}, median "
                         f"{o['policy']['median_t_1m_s']:.1f} s | McNemar {m['gained']} / {m['lost']}, "
                         f"p = {m['p']:.3g} |")
    sp = load("spath.json")
    if sp:
        d = sp["policy_minus_law_cm"]
        lines.append(f"| S path, mean cross-track ({sp['plant']}) | {sp['seeds'][0]}-{sp['seeds'][1]} | "
                     f"{sp['law']['mean_cross_track_cm']:.2f} cm (reached {sp['law']['successes']}/{sp['robots']}) | "
                     f"{sp['policy']['mean_cross_track_cm']:.2f} cm (reached {sp['policy']['successes']}/"
                     f"{sp['robots']}) | policy - law {d['mean']:+.2f} cm (95 % CI {d['ci95'][0]:+.2f} to "
                     f"{d['ci95'][1]:+.2f}), policy lower on {d['policy_lower']}/{d['n']}"
                     + (f", Wilcoxon p = {d['wilcoxon_p']:.2g}" if "wilcoxon_p" in d else "") + " |")
    mj = load("mujoco.json")
    if mj:
        m = mj["mcnemar"]
        lines.append(f"| boards <= 0.2 m, 3 m line (MuJoCo) | {mj['seeds'][0]}-{mj['seeds'][1]} | {_pct(mj['law'])} | "
                     f"{_pct(mj['policy'])} | McNemar {m['gained']} / {m['lost']}, p = {m['p']:.3g} |")
    dl = load("deadleg.json")
    if dl:
        lines.append(f"| a leg dead from t = 0, 2 m line, within 3x healthy | {dl['seeds'][0]}-{dl['seeds'][1]} | "
                     f"{dl['law']['within_3x']}/{dl['law']['legs']} (reached {dl['law']['reached']}) | "
                     f"{dl['policy']['within_3x']}/{dl['policy']['legs']} (reached {dl['policy']['reached']}) | |")
        lines += ["", "Dead leg from t = 0, per leg (completion of the 2 m line; healthy time):", "",
                  "| leg | law | policy | healthy (policy) | search: best completion (outcome, time) |",
                  "|---|---|---|---|---|"]
        srch = {r["leg"]: r for r in dl.get("search", {}).get("legs", [])}
        for a, b in zip(dl["law"]["per_leg"], dl["policy"]["per_leg"], strict=True):
            s = srch.get(b["leg"])
            cell = f"{s['best']['completion']:.2f} ({s['best']['outcome']}, {s['best']['time_s']:.0f} s)" if s else ""
            lines.append(f"| {b['leg']} | {a['completion']:.2f} ({a['outcome']}) | {b['completion']:.2f} "
                         f"({b['outcome']}) | {b['healthy_s']:.0f} s | {cell} |")
    text = "\n".join(lines) + "\n"
    files.write_text(out / "policy_heldout.md", text)
    return text


def _uptime() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("mujoco", help="boards on the MuJoCo plant")
    m.add_argument("--n", type=int, default=100)
    m.add_argument("--chunk", type=int, default=25)
    o = sub.add_parser("omni", help="omnidirectional starts on flat ground")
    o.add_argument("--n", type=int, default=400)
    o.add_argument("--plant", default="prototype", choices=["nominal", "prototype"])
    o.add_argument("--split", default="test", choices=["tuning", "validation", "test"],
                   help="whose seeds draw the starts (tuning / validation: for picking; test: the judgement)")
    s = sub.add_parser("spath", help="the paper's S path: cross-track error")
    s.add_argument("--n", type=int, default=20)
    s.add_argument("--plant", default="prototype", choices=["prototype", "mujoco"],
                   help="mujoco: the second physics (writes spath_mujoco.json)")
    for q in (o, s):
        q.add_argument("--policy", help="a policy.toml in place of the packaged policy")
    d = sub.add_parser("deadleg", help="a leg dead from the start")
    d.add_argument("--search", type=int, default=0, help="CMA-ES generations of a search on each failing leg")
    d.add_argument("--leg", type=int, help="only this leg in --search (default: every failing leg)")
    g = sub.add_parser("start", help="the start row's settings on tuning seeds (omni starts, flat speed)")
    g.add_argument("--n", type=int, default=400, help="omni starts per plant")
    g.add_argument("--flat", type=int, default=10, help="flat 3 m lines")
    g.add_argument("--share", type=float, nargs="+", default=[3.0, 10.0])
    g.add_argument("--window", type=float, nargs="+", default=[20.0])
    g.add_argument("--dead", type=float, nargs="+", default=[0.1, 0.3])
    g.add_argument("--save", help="write the one setting given (one share, window, dead) on the packaged policy to "
                   "this policy.toml instead of running the grid")
    g.add_argument("--policy", help="a policy.toml without a start row in place of the packaged policy (which has "
                   "one since the start row shipped: docs/results/policy_start/policy_before.toml is the one before)")
    c = sub.add_parser("paired", help="--policy (and --detour) on one set, paired with stored rows")
    c.add_argument("set", choices=SETS)
    c.add_argument("--n", type=int, required=True)
    c.add_argument("--plant", default="prototype", choices=["prototype", "mujoco"], help="boards / spath only")
    c.add_argument("--against", required=True, help="the stored JSON (eval.json, omni_*.json, spath*.json, "
                   "mujoco.json or a paired JSON)")
    c.add_argument("--key", default="policy", help="whose rows in --against: law, policy or other")
    c.add_argument("--start", type=int, default=0, help="the first trial (terrain families; for chunks)")
    c.add_argument("--check", type=int, default=1, help="stored trials rerun (without the detour) to check them")
    c.add_argument("--check-policy", help="the stored controller's policy.toml (default: --policy)")
    c.add_argument("--label", required=True, help="the JSON's name under --out")
    r = sub.add_parser("report", help="the md table from the JSON files")
    for q in (o, s, c):
        q.add_argument("--detour", action="store_true", help="board_detour.py's picked detour on every controller")
        q.add_argument("--detour-variant", default="pick", help="with --detour: board_detour.py's VARIANTS entry "
                       "(default: the pick; e.g. its slope-guarded pick)")
    c.add_argument("--policy", help="a policy.toml in place of the packaged policy")
    for p in (m, o, s, d, g, c, r):
        if p is not r:
            p.add_argument("--jobs", type=int, default=2)
        p.add_argument("--out", default=str(RESULTS), help="results folder (default docs/results/policy_heldout)")
    a = ap.parse_args()
    global POLICY, DETOUR
    POLICY = getattr(a, "policy", None)
    DETOUR = detour_pick(a.detour_variant) if getattr(a, "detour", False) else None
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.cmd == "mujoco":
        mujoco_boards(out, a.n, a.chunk, a.jobs)
    elif a.cmd == "omni":
        omni(out, a.n, a.plant, a.jobs, split=a.split)
    elif a.cmd == "spath":
        spath(out, a.n, a.jobs, a.plant)
    elif a.cmd == "deadleg":
        deadleg(out, a.jobs, a.search, a.leg)
    elif a.cmd == "paired":
        if a.plant == "mujoco" and a.set not in ("boards", "spath"):
            ap.error("--plant mujoco: boards or spath only")
        paired(out, a.set, a.n, a.plant, a.jobs, Path(a.against), a.key, a.check,
               a.check_policy if a.check_policy is not None else POLICY, a.label, a.start)
    elif a.cmd == "start" and a.save:
        if len(a.share) != 1 or len(a.window) != 1 or len(a.dead) != 1:
            ap.error("--save writes one setting: give one --share, --window and --dead")
        import tomllib

        from echinus.control.policy import save_policy

        with resources.as_file(resources.files("echinus") / "data" / "policy.toml") as f:
            src = Path(POLICY) if POLICY else f
            meta = dict(tomllib.loads(src.read_text()).get("meta", {}))  # the base file's history, kept
        meta["start_row"] = (f"start_time {a.window[0]} s, start_dead {a.dead[0]} rad, share {a.share[0]}, its field "
                             "rows zero: python studies/policy_heldout.py start (docs/learning.md, 'More held-out "
                             "measurements')")
        save_policy(a.save, with_start(packaged_policy(), a.share[0], a.window[0], a.dead[0]), meta)
    elif a.cmd == "start":
        start_grid(out, a.n, a.flat, a.jobs, a.share, a.window, a.dead)
    else:
        print(report(out), end="")


if __name__ == "__main__":
    main()
