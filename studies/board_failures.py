"""Why do board trials fail? The failure taxonomy written up in docs/tuning.md ("Why board trials fail").

    python studies/board_failures.py [--n 100] [--law FILE] [--jobs 2] [--figures DIR]
    python studies/board_failures.py --compare-keep K [--grow G] [--n 100]   # the side-rule prototype
    python studies/board_failures.py --probe [--n 100]      # parameter probes and perturbations, paired
    python studies/board_failures.py --versus-defaults --split test --start 0 --n 300   # the law vs the defaults
    python studies/board_failures.py --versus-defaults --plant mujoco --split test --start 50 --n 100

Prints its tables; the failures' records (taxonomy) or the paired counts (the other modes) go to
``--out`` (default ``docs/results/board_failures/``) as ``taxonomy.json``, ``compare_keep.json``,
``probe.json`` or ``versus_defaults.json``; ``--figures DIR`` also writes ``DIR/board_failures.png``.

The trials of ``echinus tune`` (echinus.tuning.tune_trials): family ``boards``, the prototype plant, the 3 m
line, stuck = < 5 cm of progress in 30 s, timeout 300 s, on the first N VALIDATION seeds (20000..; never
the test seeds 30000..), with the law of ``--law`` (default: the packaged tuned law, run 4).

1. All N trials on the compiled loop, as ``tune`` scores them; then the same trials under other rules
   (stuck after 60 s; no stuck rule with a 300 s and a 900 s timeout; "reached" = within one robot
   radius of the route's end instead of 5 cm), so that scoring artefacts show as rows of their own.
2. Every failure again on the Python reference loop (bit-equal to the compiled one; asserted), with the
   gait law's state logged at every tick: kicks and escapes, their sides, the counter of failed kicks.
   From the record: where it stopped (x, cross-track, the boards' height under and around the centre),
   the last 30 s (the stuck window: path length of the centre, how far it strayed from where it ended,
   escapes and kicks fired, how many consecutive escapes went to opposite sides), the legs extended at
   the end (and those of them pointing down: propping the body), the centre's height over the ground.
3. Each failure in one class (rules in ``classify``), with what the same trial does given time (no stuck
   rule, 900 s); a table with counts and example seeds; ``--figures``: one figure of three examples.

``--compare-keep K [--grow G]``: the prototype of a different escape rule, on the reference loop, paired
against the law as it is on the same N seeds (exact McNemar): during a run of escapes (stalls after which
the robot rolled < escape_gain), the side changes only every K-th escape instead of every time (K = 1: as
now; K = 1000: never), and with G > 0 the n-th escape of the run lasts G x n times longer. A wrapper
around the law's state (``keep_side``), not a change of echinus.control.gait (the C++ twin must match it).
``--probe``: the law as it is against a few [gait] overrides and tracker lookaheads (PROBES), and against
changes of a parameter far too small to matter physically (how chaotic one trial's outcome is), paired.
Wall time (2 cores shared with other jobs, load 3-4): part 1 ~60 s, all 100 ~3 min with the figure;
--compare-keep ~250 s for 100 seeds on 2 processes.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from echinus.control.gait import GaitParams
from echinus.control.law_files import load_gait
from echinus.control.loop import run_closed_loop, run_closed_loop_batch
from echinus.control.routes import Route
from echinus.eval.experiments.common import SPEC, closed_result, closed_spec
from echinus.eval.stats import format_rate, mcnemar
from echinus.tuning import tune_trials as T
from echinus.util import cores
from echinus.util.files import write_json, write_with
from echinus.util.quat import quat_to_matrix
from echinus.util.seeds import seeds

SETUP = T.TrialSetup(plant="prototype")  # 3 m, timeout 300 s, stuck 30 s, boards up to 0.2 m
TUNED = resources.files("echinus").joinpath("data/tuned.toml")  # the packaged tuned law (run 4)
RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "board_failures"  # the default --out


def spec(seed: int, law: GaitParams, timeout: float = 300.0, stuck: float | None = 30.0) -> Any:
    t, _ = T.terrain("boards", seed, SETUP)
    return closed_spec(Route.line(SETUP.length), SETUP.plant, seed, timeout, terrain=t, stuck_time=stuck,
                       gait_params=law)


def batch(seeds: list[int], law: GaitParams, timeout: float, stuck: float | None, jobs: int) -> list[Any]:
    """Score rows (and the minimum distance to the route's end) of the seeds on the compiled loop."""
    specs = [spec(s, law, timeout, stuck) for s in seeds]
    rows = []
    for sp, r in zip(specs, run_closed_loop_batch(specs, threads=jobs), strict=True):
        sc = dict(closed_result(sp, r).score)
        sc["end_dist_m"] = float(np.min(np.linalg.norm(r.position[:, :2] - Route.line(SETUP.length).end, axis=1)))
        rows.append(sc)
    return rows


def keep_side(ctl: Any, keep: int, grow: float = 0.0) -> None:
    """The prototype side rule (module docstring) around a ClosedLoopController's law: after the law (or a
    camera kick) starts an escape that follows a failed escape, its side is set to the previous escape's,
    flipped only when the escape's number in the run (e = fails - escape_kicks) is a multiple of ``keep``;
    ``grow`` > 0: that escape also lasts escape_duration x (1 + grow x e), at most 7.5 s (the firmware's
    times are < 7.9 s). Applied right after the tick that started the kick, whose own commands do not use
    the new side yet, so it is the law with a different rule, not a correction after the fact."""
    law, p, orig = ctl.law, ctl.gait, ctl.on_imu
    mem = {"kick": 0.0, "sign": 1.0}

    def rule(st: Any, before: float) -> None:
        e = int(st.fails[0]) - p.escape_kicks
        if st.escape[0] and e >= 1:
            st.sign[0] = before if e % keep else -before
            if grow > 0.0:
                st.kick_time[0] = min(7.5, p.escape_duration * (1.0 + grow * e))

    def on_imu(reading: Any, dt: float) -> Any:
        st = law.state
        if st.kick_time[0] > mem["kick"] + 1e-12:  # a camera kick started since the last tick
            rule(st, mem["sign"])
        before, kick0 = float(st.sign[0]), float(st.kick_time[0])
        u = orig(reading, dt)
        if st.kick_time[0] > kick0 + 1e-12:  # the law's watchdog started one (its side is used from next tick)
            rule(st, before)
        mem["kick"], mem["sign"] = float(st.kick_time[0]), float(st.sign[0])
        return u

    ctl.on_imu = on_imu


def reference(seed: int, law: GaitParams, keep: int = 1, log: bool = False,
              grow: float = 0.0) -> tuple[Any, Any, np.ndarray]:
    """One trial on the Python reference loop; the law's state per tick (kick_time, escape, fails, sign)."""
    sp = spec(seed, law)
    ctl = sp.controller
    if keep > 1 or grow > 0.0:
        keep_side(ctl, keep, grow)
    rows: list[tuple[float, float, float, float]] = []
    if log:
        inner = ctl.on_imu

        def on_imu(reading: Any, dt: float) -> Any:
            u = inner(reading, dt)
            st = ctl.law.state
            rows.append((float(st.kick_time[0]), float(st.escape[0]), float(st.fails[0]), float(st.sign[0])))
            return u

        ctl.on_imu = on_imu
    r = run_closed_loop(sp.plant, ctl, sp.sensors, sp.timeout, sp.seed, fast=False, initial=sp.initial,
                        events=sp.events)
    return sp, r, np.array(rows).reshape(-1, 4)


def _outcome(job: tuple[int, dict[str, Any], int, float]) -> str:
    seed, law, keep, grow = job
    sp, r, _ = reference(seed, GaitParams.from_dict(law), keep, grow=grow)
    return str(closed_result(sp, r).score["outcome"])


def features(seed: int, law: GaitParams, expected: dict[str, Any]) -> dict[str, Any]:
    """What the failed trial did (module docstring, 2)."""
    sp, r, lg = reference(seed, law, log=True)
    sc = closed_result(sp, r).score
    assert sc["outcome"] == expected["outcome"] and abs(sc["completion"] - expected["completion"]) < 1e-9, seed
    terrain, tm, p = sp.plant.terrain, r.time, r.position
    kick, esc = lg[:, 0], lg[:, 1] > 0.5
    start = np.r_[kick[0] > 0.0, kick[1:] > kick[:-1] + 1e-9]
    w0 = float(r.extra.get("stuck_at", tm[-1])) - SETUP.stuck_time  # the stuck window: its last 30 s
    win = tm >= w0
    seg = p[win, :2]
    sides = lg[start & win & esc, 3]
    gh = terrain.ground_height(*p[-1, :2])
    ring = [terrain.ground_height(p[-1, 0] + d * math.cos(a), p[-1, 1] + d * math.sin(a))
            for d in (0.15, 0.3) for a in np.linspace(0.0, 2 * math.pi, 16, endpoint=False)]
    world = SPEC.leg_directions @ quat_to_matrix(r.orientation[-1:])[0].T
    down, ahead = world[:, 2], world[:, 0] * math.cos(r.heading[-1]) + world[:, 1] * math.sin(r.heading[-1])
    ext = np.flatnonzero(r.leg_lengths[-1] > SPEC.leg_length_min + 0.5 * SPEC.stroke)
    full = r.leg_lengths[-1] > SPEC.leg_length_max - 0.1 * SPEC.stroke
    return {"seed": seed, "outcome": sc["outcome"], "completion": sc["completion"], "end_s": float(tm[-1]),
            "stall_from_s": w0, "x": float(p[-1, 0]), "y": float(p[-1, 1]),
            "max_cross_track_m": sc["max_cross_track_m"], "ground_m": gh, "pile_near_m": max(ring) - gh,
            "centre_over_ground_m": float(p[-1, 2] - gh),
            "window_path_m": float(np.sum(np.linalg.norm(np.diff(seg, axis=0), axis=1))),
            "window_spread_m": float(np.max(np.linalg.norm(seg - seg[-1], axis=1))),
            "window_escapes": int(len(sides)), "window_kicks": int(np.sum(start & win & ~esc)),
            "window_flips": int(np.sum(sides[1:] != sides[:-1])), "escapes": int(np.sum(start & esc)),
            "kicks": int(np.sum(start & ~esc)), "extended": ext.tolist(),
            "propping": [int(n) for n in ext if down[n] < -0.3],
            "rear_pushers_full": int(np.sum(full & (down < -0.3) & (ahead < 0.0))),
            "front_stance_out": int(np.sum((r.leg_lengths[-1] > SPEC.leg_length_min + 0.5 * SPEC.stroke)
                                           & (down < -0.3) & (ahead > 0.0))),
            "speed_cm_s": 100 * sc["completion"] * SETUP.length / max(w0, 1.0)}


def classify(f: dict[str, Any]) -> str:
    """The class of one failure (rules in this order)."""
    if f["outcome"] == "fell":
        return "fell (the centre inside a pile)"
    if f["completion"] >= 0.99:
        return "at the end, outside the 5 cm goal"
    if f["max_cross_track_m"] > 0.4:
        return "off the route"
    if f["outcome"] == "timeout":
        return "timeout while progressing"
    if f["window_spread_m"] < 0.05 and f["window_path_m"] < 0.1:
        return "static dead point"
    on = f["ground_m"] >= 0.02  # the centre above a board (2 cm = one layer), else above the floor
    if f["window_escapes"] >= 2 and f["window_flips"] >= f["window_escapes"] - 2 and (on or f["pile_near_m"] >= 0.04):
        return "rocking at a pile, escapes alternating sides: " + ("on the pile" if on else "beside it")
    return "other"


def figure(examples: list[dict[str, Any]], law: GaitParams, file: str) -> None:
    """Per example: the top view (boards, route, centre, the stuck window, where kicks and escapes started)
    and x, y over time with the escapes' starts."""
    from echinus.eval.plots import _figure, draw_terrain_xy

    fig, axes = _figure(2, len(examples), figsize=(5.2 * len(examples), 6.4), squeeze=False,
                        gridspec_kw={"height_ratios": [1.3, 1]})
    for j, f in enumerate(examples):
        sp, r, lg = reference(f["seed"], law, log=True)
        a, b = axes[0, j], axes[1, j]
        draw_terrain_xy(a, sp.plant.terrain)
        p, tm, win = r.position, r.time, r.time >= f["stall_from_s"]
        a.plot([0, SETUP.length], [0, 0], "r-", lw=1.5, label="route")
        a.plot(p[:, 0], p[:, 1], "b-", lw=0.8, label="centre")
        a.plot(p[win, 0], p[win, 1], "m-", lw=1.2, label="last 30 s")
        kick = lg[:, 0]
        starts = np.flatnonzero(np.r_[kick[0] > 0, kick[1:] > kick[:-1] + 1e-9])
        for k in starts:
            a.plot(p[k, 0], p[k, 1], "^" if lg[k, 3] > 0 else "v", color="k" if lg[k, 1] > 0.5 else "0.6", ms=5)
        a.set(xlim=(-0.1, 3.2), ylim=(-0.7, 0.7), xlabel="x [m]", ylabel="y [m]",
              title=f"seed {f['seed']}: {f['outcome']} at {f['end_s']:.0f} s, {100 * f['completion']:.0f} %")
        a.set_aspect("equal")
        b.plot(tm, p[:, 0], "b-", lw=1, label="x [m]")
        b.plot(tm, 5 * p[:, 1], "g-", lw=0.8, label="5 y [m]")
        for k in starts:
            b.axvline(tm[k], color="k" if lg[k, 1] > 0.5 else "0.7", lw=0.6, ls="-" if lg[k, 3] > 0 else ":")
        b.axvspan(f["stall_from_s"], f["end_s"], color="m", alpha=0.1)
        b.set(xlabel="time [s]", title=f"given time: {f.get('given_time', '')}")
        b.grid(alpha=0.3)
    axes[0, 0].legend(loc="lower left", fontsize=7)
    axes[1, 0].legend(loc="upper left", fontsize=7)
    fig.suptitle("failed validation boards (tuned law, prototype plant): escapes black, kicks grey; "
                 "triangle up / solid line = left, down / dotted = right", fontsize=9)
    fig.tight_layout()
    write_with(file, lambda tmp: fig.savefig(tmp, dpi=100))


def taxonomy(seeds: list[int], law: GaitParams, jobs: int, figures: str | None) -> dict[str, Any]:
    t0 = time.time()
    base = batch(seeds, law, 300.0, 30.0, jobs)
    ok = [r["outcome"] == "reached" for r in base]
    print(f"# {len(seeds)} validation boards, seeds {seeds[0]}-{seeds[-1]}, prototype plant\n")
    print("| rule | reached |\n|---|---|")
    print(f"| as tune scores (stuck 30 s, timeout 300 s) | {format_rate(sum(ok), len(ok))} |")
    later: dict[str, list[dict[str, Any]]] = {}
    for name, to, st in (("stuck 60 s, timeout 300 s", 300.0, 60.0), ("no stuck rule, timeout 300 s", 300.0, None),
                         ("no stuck rule, timeout 900 s", 900.0, None)):
        later[name] = rows = batch(seeds, law, to, st, jobs)
        print(f"| {name} | {format_rate(sum(r['outcome'] == 'reached' for r in rows), len(rows))} |")
    near = sum(a or r["end_dist_m"] <= SPEC.radius for a, r in zip(ok, base, strict=True))
    print(f"| stuck 30 s, reached = within one radius ({SPEC.radius:.2f} m) of the end | "
          f"{format_rate(near, len(ok))} |")
    print(f"\n(compiled runs: {time.time() - t0:.0f} s wall)\n")
    given = later["no stuck rule, timeout 900 s"]
    fails = []
    for s, r, g in zip(seeds, base, given, strict=True):
        if r["outcome"] != "reached":
            f = features(s, law, r)
            f["class"], f["given_time"] = classify(f), (f"reached at {g['duration_s']:.0f} s"
                                                       if g["outcome"] == "reached" else g["outcome"])
            fails.append(f)
    classes = Counter(f["class"] for f in fails)
    print(f"| class | failures (of {len(fails)}) | completion, median (range) | escapes in the last 30 s, median |"
          " given time (no stuck rule, 900 s): reached <= 300 s / later / never / fell | examples |")
    print("|---|---|---|---|---|---|")
    for c, n in classes.most_common():
        fs = [f for f in fails if f["class"] == c]
        comp = sorted(f["completion"] for f in fs)
        gv = Counter("fell" if g.startswith("fell") else "never" if g == "timeout" else
                     "<=300" if float(g.split()[2]) <= 300 else "later" for g in (f["given_time"] for f in fs))
        print(f"| {c} | {n} | {comp[len(comp) // 2]:.2f} ({comp[0]:.2f}-{comp[-1]:.2f}) | "
              f"{np.median([f['window_escapes'] for f in fs]):.0f} | {gv['<=300']} / {gv['later']} / {gv['never']} / "
              f"{gv['fell']} | {', '.join(str(f['seed']) for f in fs[:3])} |")
    q = [10, 50, 90]
    t_ok = [r["duration_s"] for r, a in zip(base, ok, strict=True) if a]
    print(f"\nprogress speed before the stall [cm/s], 10/50/90 %: failures "
          f"{np.percentile([f['speed_cm_s'] for f in fails], q).round(2)}, successes (3 m / time) "
          f"{np.percentile([100 * SETUP.length / t for t in t_ok], q).round(2)}; successes' time [s], "
          f"50/90/100 %: {np.percentile(t_ok, [50, 90, 100]).round(0)}")
    for key in ("window_spread_m", "window_path_m", "centre_over_ground_m", "pile_near_m", "ground_m",
                "rear_pushers_full", "front_stance_out", "window_escapes", "window_flips"):
        print(f"{key}, 10/50/90 %: {np.percentile([f[key] for f in fails], q).round(3)}")
    print("\n" + "\n".join(json.dumps({k: (round(x, 3) if isinstance(x, float) else x) for k, x in f.items()})
                           for f in fails))
    if figures:
        pick = [f for f in fails if f["class"].startswith("rocking")][:2] + [
            f for f in fails if not f["class"].startswith("rocking")][:1]
        figure(pick, law, f"{figures}/board_failures.png")
    return {"seeds": seeds, "reached": [r["outcome"] == "reached" for r in base],
            "rules": {name: [r["outcome"] for r in rows] for name, rows in later.items()}, "failures": fails}


def compare_keep(seeds: list[int], law: GaitParams, keep: int, grow: float, jobs: int) -> dict[str, Any]:
    """The law as it is (compiled loop: bit-equal to the reference) against the prototype rule, paired."""
    t0 = time.time()
    ra = [r["outcome"] == "reached" for r in batch(seeds, law, 300.0, 30.0, jobs)]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        rb = [x == "reached" for x in pool.map(_outcome, [(s, law.to_dict(), keep, grow) for s in seeds])]
    gained, lost, p = mcnemar(ra, rb)
    print(f"law as it is: {format_rate(sum(ra), len(ra))}; side kept for {keep} escapes, grow {grow:g}: "
          f"{format_rate(sum(rb), len(rb))}; "
          f"gained {gained} / lost {lost}, McNemar p = {p:.3g} ({time.time() - t0:.0f} s wall)")
    return {"seeds": seeds, "keep": keep, "grow": grow, "law": ra, "variant": rb, "gained": gained, "lost": lost,
            "p": p}


PROBES: dict[str, tuple[dict[str, float], float | None]] = {  # [gait] overrides, tracker lookahead [m]
    "escape 7.5 s": ({"escape_duration": 7.5}, None), "escape 120 deg": ({"escape_angle_deg": 120.0}, None),
    "escape 150 deg": ({"escape_angle_deg": 150.0}, None), "drift_gain 0": ({"drift_gain": 0.0}, None),
    "steer_max 10 deg": ({"steer_max_deg": 10.0}, None), "lookahead 0.3 m": ({}, 0.3),
    "lookahead 0.4 m": ({}, 0.4), "lookahead 0.6 m": ({}, 0.6),
    # far below anything that matters physically: how chaotic one trial's outcome is
    "kick_angle +0.16 deg": ({"kick_angle_deg": 25.5}, None), "alpha +0.13 deg": ({"alpha_deg": 12.2}, None),
    "escape_angle -0.6 deg": ({"escape_angle_deg": 77.0}, None), "stall_time +0.03 s": ({"stall_time": 2.7}, None),
}


def probe(seeds: list[int], law: GaitParams, jobs: int) -> dict[str, Any]:
    """The law as it is against each of PROBES on the compiled loop, paired (exact McNemar)."""
    import dataclasses

    ra = [r["outcome"] == "reached" for r in batch(seeds, law, 300.0, 30.0, jobs)]
    print(f"law as it is: {format_rate(sum(ra), len(ra))}\n")
    print("| variant | reached | gained / lost | p |\n|---|---|---|---|")
    out: dict[str, Any] = {"seeds": seeds, "law": ra, "variants": {}}
    for name, (over, look) in PROBES.items():
        specs = [spec(s, GaitParams.from_dict({**law.to_dict(), **over})) for s in seeds]
        if look is not None:
            for sp in specs:
                sp.controller = dataclasses.replace(sp.controller, lookahead=look)
        rb = [r.outcome == "reached" for r in run_closed_loop_batch(specs, threads=jobs)]
        g, lo, p = mcnemar(ra, rb)
        print(f"| {name} | {format_rate(sum(rb), len(rb))} | {g} / {lo} | {p:.2g} |")
        out["variants"][name] = {"reached": rb, "gained": g, "lost": lo, "p": p}
    return out


def versus_defaults(seeds: list[int], law: GaitParams, jobs: int) -> dict[str, Any]:
    """The law against the defaults (GaitParams(), the escape on), paired, as tune scores (stuck 30 s) and
    with no stuck rule (arrived within the 300 s timeout)."""
    out: dict[str, Any] = {"seeds": seeds}
    for stuck in (30.0, None):
        t0 = time.time()
        ra, rb = ([r["outcome"] == "reached" for r in batch(seeds, g, 300.0, stuck, jobs)] for g in (GaitParams(), law))
        g, lo, p = mcnemar(ra, rb)
        rule = "stuck 30 s" if stuck else "no stuck rule"
        print(f"{rule}: defaults {format_rate(sum(ra), len(ra))}, law {format_rate(sum(rb), len(rb))}, "
              f"gained {g} / lost {lo}, McNemar p = {p:.3g} ({time.time() - t0:.0f} s wall)")
        out[rule] = {"defaults": ra, "law": rb, "gained": g, "lost": lo, "p": p}
    return out


def versus_defaults_mujoco(split: str, n: int, start: int, law: GaitParams, jobs: int) -> dict[str, Any]:
    """The same pairing on the MuJoCo plant, as tune scores it (stuck 30 s; ~6.6 s a trial a process)."""
    t0 = time.time()
    ra, rb = ([r["outcome"] == "reached" for r in rows] for rows in
              T.evaluate([GaitParams(), law], T.trial_list(["boards"], split, n, start), T.TrialSetup(plant="mujoco"),
                         jobs=jobs))
    g, lo, p = mcnemar(ra, rb)
    print(f"MuJoCo, stuck 30 s: defaults {format_rate(sum(ra), len(ra))}, law {format_rate(sum(rb), len(rb))}, "
          f"gained {g} / lost {lo}, McNemar p = {p:.3g} ({time.time() - t0:.0f} s wall)")
    return {"split": split, "start": start, "n": n, "plant": "mujoco",
            "stuck 30 s": {"defaults": ra, "law": rb, "gained": g, "lost": lo, "p": p}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="validation seeds 20000.. (default 100)")
    ap.add_argument("--law", default=None, help="a [gait] TOML (default: the packaged tuned law)")
    ap.add_argument("--out", default=str(RESULTS), help="folder of the JSON results (default: %(default)s)")
    ap.add_argument("--jobs", type=int, default=0, help="threads / processes (default 0: all cores)")
    ap.add_argument("--figures", help="write DIR/board_failures.png")
    ap.add_argument("--compare-keep", type=int, default=0, metavar="K", help="the side-rule prototype instead")
    ap.add_argument("--grow", type=float, default=0.0, help="with --compare-keep: escapes grow (keep_side)")
    ap.add_argument("--probe", action="store_true", help="the compiled-loop probes (PROBES) instead")
    ap.add_argument("--versus-defaults", action="store_true", help="the law vs the defaults, paired, two rules")
    ap.add_argument("--split", default="validation", choices=("validation", "test"),
                    help="seeds for --versus-defaults (the taxonomy and probes use validation only)")
    ap.add_argument("--start", type=int, default=0, help="first seed of the split (default 0)")
    ap.add_argument("--plant", default="prototype", choices=("prototype", "mujoco"),
                    help="for --versus-defaults (mujoco: the stuck rule only)")
    a = ap.parse_args()
    a.jobs = cores.jobs(a.jobs)
    with resources.as_file(TUNED) as tuned:
        law = load_gait(a.law or tuned)
    val = seeds("validation", a.n, purpose="tune")
    if a.versus_defaults and a.plant == "mujoco":
        name, res = "versus_defaults", versus_defaults_mujoco(a.split, a.n, a.start, law, a.jobs)
    elif a.versus_defaults:
        name, res = "versus_defaults", versus_defaults(seeds(a.split, a.n, a.start), law, a.jobs)
    elif a.probe:
        name, res = "probe", probe(val, law, a.jobs)
    elif a.compare_keep:
        name, res = "compare_keep", compare_keep(val, law, a.compare_keep, a.grow, a.jobs)
    else:
        name, res = "taxonomy", taxonomy(val, law, a.jobs, a.figures)
    write_json(Path(a.out) / f"{name}.json", {"law": a.law or "packaged tuned.toml", **res})


if __name__ == "__main__":
    main()
