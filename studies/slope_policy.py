"""Does a policy trained with the law's traverse on climb routes straight up slopes of up to 10 deg, without
losing boards, flat ground or the stuck leg? (docs/learning.md, "Slopes: a traverse", "A field for the
traverse", "A warm start from the climb study")

    nice echinus train examples/train-slope.toml --out out/train-slope --jobs 2     # tuning seeds
    python studies/slope_policy.py pick --train out/train-slope                     # validation seeds
    python studies/slope_policy.py curve --train out/train-slope                    # the start per generation
    python studies/slope_policy.py test                                             # test seeds, once
    python studies/policy_heldout.py omni --policy docs/results/slope_policy/policy.toml --out DIR   # omni, S
    python studies/slope_policy.py warm --with-start                                # climb fields, policy loop
    python studies/slope_policy.py start          # writes examples/train-slope-warm.toml (the warm start)

``warm``: the climb study's searched 8, 10, 12 deg fields (docs/results/climb_limit/climb.json) mapped into
the policy's heading frame at their own direction of travel (echinus.tuning.warm_start), step by step: in
the climb study's world, from the loop's level start pose on a real plane, and in the policy loop on TUNING
routes straight up at exactly that slope under several frames (the route, the traverse slow or at once, the
law's steering); writes docs/results/slope_policy/warm.json. ``start``: the training's warm start, the
packaged policy's rows with the 10 deg field mapped into its uphill and lateral rows.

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
import sys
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
    sys.modules[spec.name] = mod  # dataclasses look their module up there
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


# ---- step 1: the climb study's fields inside the policy loop (tuning seeds) ------------------------------------

CLIMB_JSON = RESULTS.parent / "climb_limit" / "climb.json"


def climb_fields(slopes: list[float]) -> dict[float, list[float]]:
    """The climb study's searched field (32 numbers, ground frame) for each of ``slopes`` [deg]."""
    rows = {float(r["slope"]): r["theta"] for r in json.loads(CLIMB_JSON.read_text())["slopes"]}
    missing = [s for s in slopes if float(s) not in rows]
    if missing:
        raise SystemExit(f"{CLIMB_JSON}: no field for {missing} deg (it has {sorted(rows)})")
    return {float(s): rows[float(s)] for s in slopes}


def travel(theta: list[float], slope: float, yaws: list[float], horizon: float = 30.0) -> list[dict[str, float]]:
    """The field in the climb study's own world (studies/climb_limit.py: tilted gravity, paper12, mu_s 0.6, its
    gain 8, 0.02 s ticks) from each start yaw: uphill x and left y gained [m] and the SIGNED direction of travel
    [deg, counter-clockwise from straight uphill, + = to the left]."""
    import numpy as np

    from echinus.model.contact import ContactParams
    from echinus.model.robot import RobotSpec
    from echinus.sim.world import BatchWorld
    from echinus.util.quat import quat_to_matrix

    cl = _study("climb_limit")
    spec = RobotSpec.paper12()
    setup = cl.Setup(spec, ContactParams(mu_s=0.6), 2, 1.0, horizon, 1.5, 8.0)
    worlds = [setup.start(slope, y) for y in yaws]
    bw = BatchWorld(worlds, threads=2)
    p0 = bw.positions().copy()
    th = np.repeat(np.asarray([theta], dtype=np.float64), len(worlds), axis=0)
    steps = int(round(cl.TICK / worlds[0].dt))
    for _ in range(int(round(horizon / cl.TICK))):
        d = np.einsum("bij,nj->bni", quat_to_matrix(bw.orientations()), spec.leg_directions)
        bw.step(cl.policy_speeds(th, cl.basis(d), bw.leg_lengths(), spec, setup.gain), steps)
    dp = bw.positions() - p0
    return [{"yaw": float(y), "x": float(q[0]), "y": float(q[1]),
             "direction_deg": float(np.degrees(np.arctan2(q[1], q[0])))}
            for y, q in zip(yaws, dp, strict=True)]


def ladder(theta: list[float], slope: float, offset: float, yaws: list[float], horizon: float = 30.0
           ) -> dict[str, float]:
    """Where the mapped field loses ground, step by step in the climb study's own world (paper12, tilted
    gravity, 6 start yaws, uphill x kept at the horizon, mean [m]): "climb" its own field; "mapped" the policy
    rows (warm_policy's one + lateral, the side the field travels on) read in a heading frame held EXACTLY at
    ``offset`` with the true leg lengths (the frame change and the clamp in place of the sigmoid); "estimate"
    the same with the policy's own length estimate (its commands integrated, clipped to the stroke) in place
    of the true lengths; "policy dt" the latter at the policy loop's control period."""
    import numpy as np

    from echinus.control.policy import NB as nb
    from echinus.model.contact import ContactParams
    from echinus.model.robot import RobotSpec
    from echinus.sim.world import BatchWorld
    from echinus.tuning.warm_start import basis_matrix, ground_axes
    from echinus.util.quat import quat_to_matrix

    cl = _study("climb_limit")
    spec = RobotSpec.paper12()
    setup = cl.Setup(spec, ContactParams(mu_s=0.6), 2, 1.0, horizon, 1.5, 8.0)
    pol, _ = warm_policy(theta, slope, offset)
    lat = pol.a[nb:]
    sig = -1.0 if offset > 0 else 1.0  # the lateral signal's sign on this side, |value| as mapped
    from echinus.tuning.warm_start import lateral_signal
    s_lat = abs(lateral_signal(slope, offset)) * sig
    A = np.asarray(pol.a[:nb]) + s_lat * np.asarray(lat)
    B = np.asarray(pol.b[:nb]) + s_lat * np.asarray(pol.b[nb:])
    M = ground_axes(slope, offset)
    lo, stroke, v = spec.leg_length_min, spec.stroke, spec.leg_speed
    out: dict[str, float] = {}
    for name, tick in (("climb", cl.TICK), ("mapped", cl.TICK), ("estimate", cl.TICK), ("policy dt", 0.01)):
        worlds = [setup.start(slope, y) for y in yaws]
        bw = BatchWorld(worlds, threads=2)
        x0 = bw.positions()[:, 0].copy()
        est = np.full((len(worlds), spec.n_legs), lo)
        steps = int(round(tick / worlds[0].dt))
        th = np.repeat(np.asarray([theta], dtype=np.float64), len(worlds), axis=0)
        for _ in range(int(round(horizon / tick))):
            d = np.einsum("bij,nj->bni", quat_to_matrix(bw.orientations()), spec.leg_directions)
            if name == "climb":
                u = cl.policy_speeds(th, cl.basis(d), bw.leg_lengths(), spec, setup.gain)
            else:
                phi = basis_matrix((d @ M).reshape(-1, 3)).reshape(len(worlds), spec.n_legs, nb)
                target = np.clip(0.5 + phi @ A, 0.0, 1.0)
                L = bw.leg_lengths() if name == "mapped" else est
                u = np.ascontiguousarray(v * np.clip(8.0 * (target - (L - lo) / stroke) + phi @ B, -1.0, 1.0))
                est = np.clip(est + u * tick, lo, lo + stroke)
            bw.step(u, steps)
        out[name] = float(np.mean(bw.positions()[:, 0] - x0))
    return out


def level_drop(theta: list[float], slope: float, offset: float, yaws: list[float], horizon: float = 30.0
               ) -> list[float]:
    """The mapped field (the side it travels on, true lengths, heading frame held along +x) from the policy
    loop's start: the LEVEL resting pose above a real plane (sunk_plane, uphill ``offset`` clockwise of +x,
    gravity vertical), turned ``yaw`` deg, dropped 0.2 s, then driven; uphill distance gained [m] per yaw."""
    import math

    import numpy as np

    from echinus.control.policy import NB as nb
    from echinus.model.contact import ContactParams
    from echinus.model.robot import RobotSpec
    from echinus.model.terrain_gen import sunk_plane
    from echinus.sim.world import BatchWorld, World
    from echinus.tuning.warm_start import basis_matrix, lateral_signal
    from echinus.util.quat import quat_to_matrix

    spec = RobotSpec.paper12()
    pol, _ = warm_policy(theta, slope, offset)
    s_lat = lateral_signal(slope, offset)
    A = np.asarray(pol.a[:nb]) + s_lat * np.asarray(pol.a[nb:])
    B = np.asarray(pol.b[:nb]) + s_lat * np.asarray(pol.b[nb:])
    lo, stroke, v = spec.leg_length_min, spec.stroke, spec.leg_speed
    worlds = []
    for yaw in yaws:
        w = World(spec, terrain=sunk_plane(slope, -offset), contact=ContactParams())
        h = math.radians(yaw) / 2
        w.reset(position=(0.0, 0.0, spec.rest_height()), orientation=(math.cos(h), 0.0, 0.0, math.sin(h)))
        w.step(np.zeros(spec.n_legs), int(round(0.2 / w.dt)))
        worlds.append(w)
    bw = BatchWorld(worlds, threads=2)
    p0 = bw.positions().copy()
    steps = int(round(0.02 / worlds[0].dt))
    for _ in range(int(round(horizon / 0.02))):
        r = np.einsum("bij,nj->bni", quat_to_matrix(bw.orientations()), spec.leg_directions)
        phi = basis_matrix(r.reshape(-1, 3)).reshape(len(worlds), spec.n_legs, nb)
        L = bw.leg_lengths()
        bw.step(np.ascontiguousarray(v * np.clip(8.0 * (np.clip(0.5 + phi @ A, 0.0, 1.0) - (L - lo) / stroke)
                                                 + phi @ B, -1.0, 1.0)), steps)
    u = math.radians(-offset)
    d = bw.positions() - p0
    return [float(q[0] * math.cos(u) + q[1] * math.sin(u)) for q in d]


def warm_policy(theta: list[float], slope: float, offset: float, base: PolicyParams | None = None,
                gait: GaitParams | None = None) -> tuple[PolicyParams, dict[str, Any]]:
    """The climb field mapped into the heading frame at ``offset`` (echinus.tuning.warm_start.climb_rows).
    base None: the field ALONE (signals one + lateral: the even part in "one", the odd part / the lateral signal
    in "lateral"; w_law 0, the climb study's gain 8, no law share), on ``gait``. base a policy with an
    "uphill" and a "lateral" row: the base's one row kept, its uphill row replaced by (even part - the base's
    one row) / the uphill signal on that traverse (sin(slope) cos(offset)), so that on the traverse at that
    slope the fields are the climb study's and on flat ground the base's; the lateral row as above."""
    import math

    from echinus.tuning.warm_start import climb_rows

    c = climb_rows(theta, slope, offset)
    lat = c["lateral"]
    info = {"slope_deg": slope, "offset_deg": offset, "lateral": lat, "target_rms": c["target_rms"]}
    if base is None:
        a = [*c["a_even"], *(c["a_odd"] / lat)]
        b = [*c["b_even"], *(c["b_odd"] / lat)]
        return PolicyParams(("one", "lateral"), 0.0, 8.0, tuple(a), tuple(b), gait or GaitParams()), info
    sig = base.signals
    one, up, side = sig.index("one"), sig.index("uphill"), sig.index("lateral")
    s_up = math.sin(math.radians(slope)) * math.cos(math.radians(offset))
    info["uphill"] = s_up
    a, b = list(base.a), list(base.b)
    for vec, ev, od in ((a, c["a_even"], c["a_odd"]), (b, c["b_even"], c["b_odd"])):
        base_one = vec[16 * one:16 * one + 16]
        vec[16 * up:16 * up + 16] = [(e - o) / s_up for e, o in zip(ev, base_one, strict=True)]
        vec[16 * side:16 * side + 16] = list(od / lat)
    x = base.vector()
    bl = base.blocks()
    x[bl["a"]], x[bl["b"]] = a, b
    return base.with_vector(x), info


def on_route(pol: PolicyParams, slope: float, offset: float, seeds: list[int], plant: str, jobs: int
             ) -> list[dict[str, Any]]:
    """The field with its frame held by the ROUTE instead of the traverse: a 3 m line along +x on a plane of
    ``slope`` whose uphill lies ``offset`` clockwise of the line (sunk_plane, uphill at -offset), the law's
    traverse, drift steering and kicks off, so the heading frame is the tracker's along the line. Per seed: the
    terrain benchmark's outcome and completion, and the uphill distance gained [m] (the final centre on the
    plane's uphill direction)."""
    import dataclasses
    import math

    from echinus.control.loop import run_closed_loop_batch
    from echinus.control.routes import Route
    from echinus.eval.experiments.common import SPEC, closed_result, closed_spec
    from echinus.model.terrain_gen import sunk_plane

    g = dataclasses.replace(pol.gait, traverse_grade_deg=0.0, drift_gain=0.0, stall_time=1e6)
    pol = dataclasses.replace(pol, gait=g)
    u = math.radians(-offset)
    specs = []
    for sd in seeds:
        sp = closed_spec(Route.line(3.0), plant, sd, TIMEOUT, terrain=sunk_plane(slope, -offset), stuck_time=STUCK,
                         gait_params=g)
        sp.initial = {"position": (0.0, 0.0, SPEC.rest_height())}
        sp.controller = dataclasses.replace(sp.controller, policy=pol)
        specs.append(sp)
    out = []
    for sd, sp, r in zip(seeds, specs, run_closed_loop_batch(specs, threads=jobs), strict=True):
        sc = closed_result(sp, r).score
        end = r.position[-1]
        out.append({"seed": sd, "outcome": sc["outcome"], "completion": float(sc["completion"]),
                    "duration_s": float(sc["duration_s"]),
                    "uphill_m": float(end[0] * math.cos(u) + end[1] * math.sin(u))})
    return out


WARM_SIGNALS = ("one", "uphill", "lateral", "stall", "kick", "start")  # the packaged six, turn -> lateral


def warm_base() -> PolicyParams:
    """The packaged policy with its turn row (zero fields; its law share acts only in turns, the S path) made
    room for the lateral row (zero): on every straight route the packaged policy trial for trial, until the
    lateral row or the traverse moves."""
    import dataclasses

    pk = packaged_policy()
    a, b, mix = [], [], []
    for sgn in WARM_SIGNALS:
        if sgn in pk.signals:
            g = pk.signals.index(sgn)
            a += pk.a[16 * g:16 * g + 16]
            b += pk.b[16 * g:16 * g + 16]
            mix.append(pk.mix[g])
        else:
            a, b, mix = a + [0.0] * 16, b + [0.0] * 16, mix + [0.0]
    return dataclasses.replace(pk, signals=WARM_SIGNALS, a=tuple(a), b=tuple(b), mix=tuple(mix), turn_tau=0.0,
                               turn_dead=0.0, turn_source="heading")


def warm_start(slope: float = 10.0) -> tuple[PolicyParams, dict[str, Any]]:
    """The training's warm start: warm_base with the climb study's ``slope`` field mapped in (warm_policy with
    the base) at the field's own direction of travel, and the law's traverse at the grade that holds the
    heading there (switchback 179 deg: one side, the frame fixed to the fall line), turning at once (1000
    deg/s) on a ground estimate low-passed over 0.5 s: with the traverse's 30 deg/s and 6 s the frame is off
    for the first seconds and the field falls into a standing stance it never leaves (``warm``, "fast")."""
    import dataclasses

    from echinus.tuning.warm_start import traverse_grade

    theta = climb_fields([slope])[slope]
    tr = travel(theta, slope, [10.0, 30.0, 50.0, 70.0, 90.0, 110.0])
    side = [t["direction_deg"] for t in tr if t["x"] > 0.05 and t["direction_deg"] <= 0]
    offset = sum(side) / len(side)
    base = warm_base()
    g = dataclasses.replace(base.gait, traverse_grade_deg=round(traverse_grade(slope, abs(offset)), 2),
                            traverse_rate_deg=1000.0, traverse_switch_deg=179.0, traverse_filter=0.5)
    pol, info = warm_policy(theta, slope, offset, base=dataclasses.replace(base, gait=g))
    return pol, {**info, "travel": tr}


def write_train(path: Path, pol: PolicyParams, info: dict[str, Any], header: str, body: str) -> None:
    """A TRAIN.toml: ``header`` (comments), ``body`` ([train], [trials], [[stage]] text), the warm start's
    [policy] and [gait]."""
    from echinus.control.policy import _toml_value

    d = pol.to_dict()
    lines = [header.rstrip(), "", body.strip(), "", "[policy]"]
    for k, x in d["policy"].items():
        if k in ("a", "b"):
            lines.append(f"{k} = [")
            for g, sgn in enumerate(pol.signals):
                row = x[16 * g:16 * g + 16]
                lines.append(f"    # {sgn}")
                lines += ["    " + ", ".join(repr(float(t)) for t in row[i:i + 4]) + "," for i in range(0, 16, 4)]
            lines.append("]")
        else:
            lines.append(f"{k} = {_toml_value(x)}")
    lines += ["", "[gait]"] + [f"{k} = {_toml_value(x)}" for k, x in d["gait"].items()]
    files.write_text(path, "\n".join(lines) + "\n")


WARM_HEADER = """\
# The warm-started slope training of docs/learning.md ("A warm start from the climb study"), written by
#   python studies/slope_policy.py start            (this file; the [policy] and [gait] tables are generated)
# The start: the packaged policy (src/echinus/data/policy.toml) with its turn row (zero fields, a law share
# in turns only) made room for a "lateral" row, and the climb study's searched 10 deg field
# (docs/results/climb_limit/climb.json) mapped into the heading frame at its own direction of travel (72 deg
# right of the fall line; echinus.tuning.warm_start): its part even under the mirror in the "uphill" row
# (less the packaged one row, over the uphill signal on that traverse, sin 10 cos 72 = 0.054), its odd part in
# "lateral" (over the lateral signal there, 0.165; the mirror side gets the mirror field). The law's traverse
# underneath at 3.11 deg, the grade that holds the heading 72 deg off a 10 deg fall line, one side (179 deg),
# turning at once (1000 deg/s) on a ground estimate low-passed over 0.5 s (at 30 deg/s and 6 s the field falls
# into a standing stance while its frame turns: studies/slope_policy.py warm).
# CMA-ES moves the uphill and lateral rows (64 numbers); every candidate runs the same 10 routes and 10 boards
# a generation (20 trials), 12 candidates, 12 generations on 6-10 deg, then 4 on 0-10 deg with flat ground.
#   nice echinus train examples/train-slope-warm.toml --out out/train-slope-warm --jobs 2
#   python studies/slope_policy.py pick --train out/train-slope-warm --tag warm       # validation seeds
#   python studies/slope_policy.py curve --train out/train-slope-warm --tag warm      # the start per generation
"""
WARM_BODY = """\
[train]
seed = 31
generations = 16
population = 12
sigma0 = 2.0
trials = 10         # tuning seeds per family per generation (all candidates the same ones)
candidates = 2
time_weight = 0.5
free = ["a.uphill", "b.uphill", "a.lateral", "b.lateral"]
guard_p = 0.2
baseline = false

[train.validation]  # train's own pick against the law underneath; the pick that counts is studies/slope_policy.py
uphill = 2

[trials]
plant = "prototype"
timeout = 300.0
stuck_time = 30.0

[[stage]]            # the grades nothing climbs yet, boards in the objective
from = 0
families = ["uphill", "boards"]
slope_deg = [6.0, 10.0]
boards_max_height = 0.2

[[stage]]            # the goal's range, flat ground back in the objective
from = 12
families = ["uphill", "boards", "flat"]
slope_deg = [0.0, 10.0]
boards_max_height = 0.2
"""


def start(a: argparse.Namespace) -> None:
    """Write examples/train-slope-warm.toml: the warm start (warm_start) and its training."""
    pol, info = warm_start()
    write_train(Path(a.out), pol, info, WARM_HEADER, WARM_BODY)
    print(f"{a.out}: offset {info['offset_deg']:.1f} deg, traverse grade {pol.gait.traverse_grade_deg} deg, "
          f"signals uphill {info['uphill']:.4f}, lateral {info['lateral']:.4f}, target RMS {info['target_rms']:.3f}")


def warm(a: argparse.Namespace) -> dict[str, Any]:
    """Step 1: how far do the climb study's fields climb inside the policy loop? Per field: its signed direction
    of travel in the climb study's world (6 start yaws), then the field mapped into the heading frame at that
    direction, on the compiled loop, on TUNING routes straight up at exactly the field's slope, under three
    frames: "fixed" (the law underneath only turns the frame: traverse at the grade that holds the heading on
    the field's direction, switchback 179 deg, no drift steering, no kicks), "zigzag" (the same, switchback
    100 deg), "law" (the packaged policy's law underneath: its drift steering and kicks turn the frame too)."""
    import dataclasses

    from echinus.tuning.warm_start import traverse_grade

    gait0 = packaged_policy().gait
    frames = {"fixed": dict(drift_gain=0.0, stall_time=1e6, traverse_switch_deg=179.0),
              "zigzag": dict(drift_gain=0.0, stall_time=1e6, traverse_switch_deg=100.0),
              "law": dict(traverse_switch_deg=179.0),
              "fast": dict(drift_gain=0.0, stall_time=1e6, traverse_switch_deg=179.0, traverse_rate_deg=1000.0,
                           traverse_filter=0.5)}
    frames = {k: f for k, f in frames.items() if k in a.frames}
    out: dict[str, Any] = {"climb": str(CLIMB_JSON), "seeds": "tuning", "n": a.n, "rows": []}
    t0, c0 = time.time(), time.process_time()
    for slope, theta in climb_fields(a.slopes).items():
        tr = travel(theta, slope, [10.0, 30.0, 50.0, 70.0, 90.0, 110.0])
        climbing = [t for t in tr if t["x"] > 0.05]
        # the side most climbing starts take; the offset: their mean direction on it
        left = [t for t in climbing if t["direction_deg"] > 0]
        right = [t for t in climbing if t["direction_deg"] <= 0]
        side = left if len(left) >= len(right) else right
        offset = sum(t["direction_deg"] for t in side) / len(side) if side else 70.0
        grade = traverse_grade(slope, abs(offset))
        print(f"{slope:g} deg: climb-study travel {[round(t['direction_deg']) for t in tr]} deg, x "
              f"{[round(t['x'], 2) for t in tr]} m; offset {offset:.1f} deg, traverse grade {grade:.2f} deg",
              flush=True)
        lad = ladder(theta, slope, offset, [10.0, 30.0, 50.0, 70.0, 90.0, 110.0])
        lad["climb from yaw 0"] = travel(theta, slope, [0.0])[0]["x"]  # the loop's yaw, the climb study's start
        drop = level_drop(theta, slope, offset, [0.0, 30.0, 60.0, 90.0])  # the loop's start pose, yaws 0-90
        lad.update({f"level drop, yaw {y:g}": x for y, x in zip((0, 30, 60, 90), drop, strict=True)})
        print("  climb world, uphill kept in 30 s [m]: " + ", ".join(f"{k} {x:.3f}" for k, x in lad.items()),
              flush=True)
        seeds_ = [s_ for _, s_ in P.trial_list(("uphill",), "tuning", a.n, a.start, purpose="tune")]
        pol0, _ = warm_policy(theta, slope, offset, gait=gait0)
        routed = {pl: on_route(pol0, slope, offset, seeds_, pl, a.jobs) for pl in ("nominal", "prototype")}
        for pl, rr in routed.items():
            print(f"  frame held by the route, {pl}: " + ", ".join(f"{r['outcome'][:5]} {r['completion']:.2f} "
                  f"(up {r['uphill_m']:.2f} m, {r['duration_s']:.0f} s)" for r in rr), flush=True)
        diff = P.Difficulty(families=("uphill",), slope_deg=(slope, slope))
        trials = P.trial_list(("uphill",), "tuning", a.n, a.start, purpose="tune")
        names, pols = [], []
        for fname, over in frames.items():
            g = dataclasses.replace(gait0, **{"traverse_grade_deg": grade, "traverse_rate_deg": 30.0,
                                              "traverse_filter": 6.0, **over})
            pol, info = warm_policy(theta, slope, offset, gait=g)
            names.append(fname)
            pols.append(pol)
        if a.with_start:  # the training's warm start (the packaged rows + the 10 deg field), its own traverse
            names.append("warm start")
            pols.append(warm_start()[0])
        rows = P.evaluate(pols, trials, diff, "prototype", TIMEOUT, STUCK, a.jobs)
        for fname, rs in zip(names, rows, strict=True):
            comp = [float(r["completion"]) for r in rs]
            row = {"slope_deg": slope, "frame": fname, "offset_deg": offset, "grade_deg": grade,
                   "travel": tr, "ladder": lad, "on_route": routed, "target_rms": info["target_rms"],
                   "reached": sum(ok(rs)), "n": len(rs),
                   "completion_mean": sum(comp) / len(comp), "completion_max": max(comp),
                   "rows": slim(rs) + [], "cross_track_max_m": [r.get("max_cross_track_m") for r in rs]}
            out["rows"].append(row)
            print(f"  {fname}: reached {row['reached']}/{len(rs)}, completion mean {row['completion_mean']:.3f} "
                  f"max {row['completion_max']:.3f} (x 3 m up the route), outcomes "
                  f"{[r['outcome'][:5] for r in rs]}, max cross-track "
                  f"{[round(x, 2) for x in row['cross_track_max_m'] if x is not None]} m  [load {load()}]", flush=True)
        out.update(wall_s=time.time() - t0, cpu_s=time.process_time() - c0, load=load())
        files.write_text(RESULTS / f"warm{_tag(a)}.json", json.dumps(out, indent=1) + "\n")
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
    w = sub.add_parser("warm")
    w.add_argument("--slopes", type=float, nargs="+", default=[8.0, 10.0, 12.0])
    w.add_argument("--n", type=int, default=6, help="tuning routes per slope")
    w.add_argument("--start", type=int, default=0, help="first tuning seed index")
    w.add_argument("--frames", nargs="+", default=["fixed", "zigzag", "law", "fast"],
                   choices=["fixed", "zigzag", "law", "fast"])
    w.add_argument("--with-start", action="store_true", help="also the training's warm start (warm_start())")
    st = sub.add_parser("start")
    st.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "examples" / "train-slope-warm.toml"))
    m = sub.add_parser("mujoco")
    m.add_argument("--n", type=int, default=30)
    m.add_argument("--controllers", nargs="+", default=["law", "packaged", "candidate"],
                   choices=["law", "packaged", "candidate"])
    for q in (t, m):
        q.add_argument("--policy", default=str(RESULTS / "policy.toml"))
    for q in (p, c, t, m, w):
        q.add_argument("--jobs", type=int, default=2)
        q.add_argument("--tag", default="", help="suffix of the output files (one per training run)")
    a = ap.parse_args()
    {"pick": pick, "curve": curve, "test": test, "mujoco": mujoco, "warm": warm, "start": start}[a.cmd](a)


if __name__ == "__main__":
    main()
