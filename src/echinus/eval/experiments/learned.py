"""Experiment 10 (not in the paper): the paper's law (Eq. 19 only), the packaged law (the omni law with its
escape, the defaults) and the packaged learned policy (echinus/data/policy.toml, docs/learning.md) on the
same held-out trials: boards, routes straight up slopes, flat ground and a leg that dies on the way.

Every trial seed is a TEST seed of the one seed rule (echinus.util.seeds: 30000..), so nothing here was
seen by the training that made the policy; the terrain draws are those of the training's families
(echinus.tuning.policy_trials, which eval may not import: the slope's draw is repeated below), so these
numbers are the first trials of docs/results/learning/eval.md's sets.
"""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

import math
from importlib import resources
from typing import Any

import numpy as np

from echinus.control.law_files import load_policy
from echinus.control.policy import PolicyParams
from echinus.control.routes import Route
from echinus.eval.experiments.common import SPEC, Context, Section, trial_closed
from echinus.eval.stats import format_rate, mcnemar, wilson_interval
from echinus.model import terrain_gen
from echinus.model.terrain import Terrain
from echinus.util import validation as v
from echinus.util.seeds import seeds

CONTROLLERS = {"paper": "paper's law (Eq. 19 only)", "law": "packaged law (omni + escape)",
               "policy": "learned policy"}
SETS = ("boards", "slopes", "flat", "dead leg")


def packaged_policy() -> PolicyParams:
    """The learned policy shipped with echinus (``echinus/data/policy.toml``; docs/learning.md)."""
    with resources.as_file(resources.files("echinus").joinpath("data/policy.toml")) as f:
        return load_policy(f)


def uphill(seed: int, max_deg: float) -> tuple[Terrain, float]:
    """The plane rising straight along +x by U(0, max_deg) deg drawn from ``seed``, and that angle."""
    return terrain_gen.uphill(seed, (0.0, max_deg))


def _boards(seed: int, length: float, max_height: float) -> Terrain:
    area = (0.3, length, -0.6, 0.6)
    count = max(1, round(3.75 * (area[1] - area[0]) * (area[3] - area[2])))  # as experiment 5
    return Terrain.boards(seed=int(seed), max_height=max_height, count=count, area=area)


def _rate(ok: list[bool]) -> dict[str, Any]:
    k, n = sum(ok), len(ok)
    lo, hi = wilson_interval(k, n)
    return {"successes": k, "trials": n, "rate": k / n, "wilson95": [lo, hi], "text": format_rate(k, n)}


def _speed(res: list[Any], length: float) -> dict[str, Any]:
    sp = [length / r.score["duration_s"] for r in res if r.score["outcome"] == "reached"]
    if not sp:
        return {"mean_mm_s": math.nan, "ci95_mm_s": [math.nan, math.nan], "n": 0}
    m = float(np.mean(sp))
    h = 1.959964 * float(np.std(sp, ddof=1)) / math.sqrt(len(sp)) if len(sp) > 1 else math.nan
    return {"mean_mm_s": 1000 * m, "ci95_mm_s": [1000 * (m - h), 1000 * (m + h)], "n": len(sp)}


def exp_learned(ctx: Context, p: dict[str, Any]) -> Section:
    src = "[learned]"
    nb, ns, nf = (v.integer(p[k], f"{src} {k}", 1, 10_000) for k in ("boards", "slopes", "flat"))
    nd = v.integer(p["dead_legs"], f"{src} dead_legs", 1, SPEC.n_legs)
    max_deg = v.in_range(p["max_slope_deg"], f"{src} max_slope_deg", 0.0, 40.0)
    length, dead_len = (v.in_range(p[k], f"{src} {k}", 0.5, 20.0) for k in ("length", "dead_length"))
    dead_at = v.positive(p["dead_at"], f"{src} dead_at", unit="s")
    timeout, stuck = float(p["timeout"]), float(p["stuck_time"])
    plant = str(p["plant"])
    policy = packaged_policy()
    # per controller: how it runs (the paper's law: the run's law with law = "paper"; the policy carries its own)
    how: dict[str, dict[str, Any]] = {"paper": {"gait": {"law": "paper"}}, "law": {},
                                      "policy": {"policy": policy, "gait_params": policy.gait}}
    line, dline = Route.line(length), Route.line(dead_len)
    trials: list[tuple[str, str, int, Route, dict[str, Any]]] = []  # (set, case, seed, route, kwargs)
    for s in seeds("test", nb):
        trials.append(("boards", "", s, line, {"terrain": _boards(s, length, float(p["boards_max_height"]))}))
    angles = {}
    for s in seeds("test", ns):
        terrain, angles[s] = uphill(s, max_deg)
        trials.append(("slopes", "", s, line, {"terrain": terrain,
                                               "initial": {"position": (0.0, 0.0, SPEC.rest_height())}}))
    for s in seeds("test", nf):
        trials.append(("flat", "", s, line, {}))
    for s in seeds("test", nd):  # leg l on seed 30000 + l, and the same seed healthy (its reference time)
        trials.append(("dead leg", "healthy", s, dline, {}))
        trials.append(("dead leg", "hurt", s, dline,
                       {"faults": {"legs": [{"leg": s % SPEC.n_legs, "kind": "stuck", "at": dead_at}]}}))
    jobs = [(trial_closed, (route, plant, s, timeout), {"stuck_time": stuck, "records": "score", **kw, **how[c]})
            for c in CONTROLLERS for _, _, s, route, kw in trials]
    every = ctx.run(jobs, "learned")
    m = len(trials)
    res = {c: every[k * m:(k + 1) * m] for k, c in enumerate(CONTROLLERS)}

    def pick(c: str, name: str, case: str = "") -> list[Any]:
        return [r for r, t in zip(res[c], trials, strict=True) if t[0] == name and t[1] == case]

    nums: dict[str, Any] = {"seeds": {n: [seeds("test", k)[0], seeds("test", k)[-1]] for n, k in
                                      zip(SETS, (nb, ns, nf, nd), strict=True)}}
    ok: dict[str, dict[str, list[bool]]] = {n: {} for n in SETS}
    for c in CONTROLLERS:
        for n in ("boards", "slopes", "flat"):
            ok[n][c] = [r.score["outcome"] == "reached" for r in pick(c, n)]
        hr, dr = pick(c, "dead leg", "healthy"), pick(c, "dead leg", "hurt")
        ok["dead leg"][c] = [terrain_gen.within_healthy_time(d.score, h.score) for h, d in zip(hr, dr, strict=True)]
        climbed = [angles[t[2]] for t, r in zip(trials, res[c], strict=True)
                   if t[0] == "slopes" and r.score["outcome"] == "reached"]
        runs = {n: [{"seed": t[2], "outcome": r.score["outcome"], "duration_s": r.score["duration_s"],
                     "completion": r.score["completion"]} for t, r in zip(trials, res[c], strict=True)
                    if t[0] == n and t[1] != "healthy"] for n in ("boards", "slopes", "flat")}
        nums[c] = {**{n: _rate(ok[n][c]) for n in SETS}, "flat_speed": _speed(pick(c, "flat"), length),
                   "runs": runs,
                   "steepest_climbed_deg": max(climbed) if climbed else None,
                   "dead_leg_reached": sum(d.score["outcome"] == "reached" for d in dr),
                   "dead_leg_per_leg": [{"leg": t[2] % SPEC.n_legs, "outcome": d.score["outcome"],
                                         "time_s": d.score["duration_s"], "healthy_s": h.score["duration_s"],
                                         "completion": d.score["completion"]}
                                        for t, h, d in zip([t for t in trials if t[1] == "hurt"], hr, dr,
                                                           strict=True)]}
    nums["mcnemar_policy_vs_law"] = {n: dict(zip(("gained", "lost", "p"), mcnemar(ok[n]["law"], ok[n]["policy"]),
                                                 strict=True)) for n in SETS}
    nums["slope_angles_deg"] = [angles[s] for s in seeds("test", ns)]

    def mc(n: str) -> str:
        g = nums["mcnemar_policy_vs_law"][n]
        return f"{g['gained']} / {g['lost']}, p = {g['p']:.3g}"

    def sp(c: str) -> str:
        s = nums[c]["flat_speed"]
        return "-" if not s["n"] else f"{s['mean_mm_s']:.1f} mm/s ({s['ci95_mm_s'][0]:.1f}-{s['ci95_mm_s'][1]:.1f})"

    def deg(c: str) -> str:
        d = nums[c]["steepest_climbed_deg"]
        return "none" if d is None else f"{d:.1f} deg"

    def span(n: str) -> str:
        return "{}-{}".format(*nums["seeds"][n])

    rows: list[list[Any]] = [
        [f"boards, {length:g} m line", span("boards"), *(nums[c]["boards"]["text"] for c in CONTROLLERS),
         mc("boards")],
        [f"straight up 0-{max_deg:g} deg", span("slopes"),
         *(nums[c]["slopes"]["text"] for c in CONTROLLERS), mc("slopes")],
        ["steepest slope climbed", "", *(deg(c) for c in CONTROLLERS), ""],
        [f"flat, {length:g} m line: reached", span("flat"),
         *(nums[c]["flat"]["text"] for c in CONTROLLERS), mc("flat")],
        ["flat: mean speed (95 % CI)", "", *(sp(c) for c in CONTROLLERS), ""],
        [f"leg stuck at {dead_at:g} s, {dead_len:g} m line: within 3x healthy", span("dead leg"),
         *(f"{nums[c]['dead leg']['text']}, reached {nums[c]['dead_leg_reached']}" for c in CONTROLLERS),
         mc("dead leg")],
    ]

    def draw(fig: Any) -> None:
        a, b = fig.subplots(1, 2, gridspec_kw={"width_ratios": [3, 1]})
        x = np.arange(len(SETS))
        w = 0.8 / len(CONTROLLERS)
        for k, (c, label) in enumerate(CONTROLLERS.items()):
            rate = np.array([nums[c][n]["rate"] for n in SETS])
            lo = rate - np.array([nums[c][n]["wilson95"][0] for n in SETS])
            hi = np.array([nums[c][n]["wilson95"][1] for n in SETS]) - rate
            a.bar(x + (k - 1) * w, rate, w, yerr=[lo, hi], capsize=3, label=label, alpha=0.8)
            s = nums[c]["flat_speed"]
            if s["n"]:
                err = [[s["mean_mm_s"] - s["ci95_mm_s"][0]], [s["ci95_mm_s"][1] - s["mean_mm_s"]]] if s["n"] > 1 \
                    else None
                b.bar([k], [s["mean_mm_s"]], 0.7, yerr=err, capsize=3, alpha=0.8, color=f"C{k}")
            else:
                b.text(k, 1.0, "none\nreached", ha="center", va="bottom", fontsize=8)
        a.set_xticks(x, [f"boards\n(n = {nb})", f"up 0-{max_deg:g} deg\n(n = {ns})", f"flat\n(n = {nf})",
                         f"dead leg, <= 3x\n(n = {nd})"])
        a.set_ylim(0, 1.05)
        a.set_ylabel("reached (Wilson 95 %)")
        a.legend(fontsize=8)
        a.grid(alpha=0.3, axis="y")
        b.set_xticks(range(len(CONTROLLERS)), ["paper", "law", "policy"])
        b.set_ylabel("flat: mean speed [mm/s] (95 % CI)")
        b.grid(alpha=0.3, axis="y")

    fig = ctx.figure("fig_learned.png", draw, (11, 4.5))
    setup = (f"The same trials for three controllers on the {plant} plant: the paper's law (Eq. 19 at the commanded "
             "heading, no remedy), the packaged law (the omni law with its escape: the defaults, or `--gait`) and "
             "the learned policy shipped as echinus/data/policy.toml (docs/learning.md; its own [gait] underneath). "
             f"Only test seeds (echinus.util.seeds). Boards: experiment 5's piles up to {p['boards_max_height']} m "
             f"on the {length:g} m line, boards seed = trial seed. Slopes: a plane rising straight along the "
             f"{length:g} m line by U(0, {max_deg:g}) deg (the training's 'uphill' draw); the robot may leave the "
             f"route to climb. Flat: the {length:g} m line; mean speed = {length:g} m / time to the end over the runs "
             f"that reached it. Dead leg: leg (seed mod 12) stuck at its length from t = {dead_at:g} s on the "
             f"{dead_len:g} m line, success = reaching the end within 3x the same seed's healthy time. Success = "
             f"reaching the end; a trial fails when its progress gains less than 5 cm in {stuck:g} s (stuck) or at "
             f"the {timeout:g} s timeout. Rates with Wilson 95 % intervals; exact McNemar of the policy against "
             "the packaged law on the paired trials (gained = trials the policy reaches and the law does not).")
    notes = ("docs/results/learning/eval.md judges the same policy on 300 boards and 100 routes per slope set; "
             "this experiment runs the first of those test seeds, so its counts are a subset of those.")
    return Section("learned", setup, ["set", "test seeds", *CONTROLLERS.values(), "McNemar policy vs law "
                                      "(gained / lost, p)"], rows,
                   "Not in the paper (its law is Eq. 19 alone: the first column).", [fig], notes, nums)
