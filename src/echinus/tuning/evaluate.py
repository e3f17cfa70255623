"""Held-out evaluation of a learned policy against the packaged law (docs/learning.md, "Results"):

    python -m echinus.tuning.evaluate --policy out/train-full/policy.toml --out out/eval --boards 100 --jobs 2

Only TEST seeds (echinus.util.seeds, 30000-39999), never seen in training; both controllers on the same
trials (paired), the project's rules: success = reached, stuck = < 5 cm of tracker progress in 30 s,
timeout 300 s. Sets:

- boards: experiment 5's boards (piles up to 0.2 m) on the 3 m line: rates with Wilson 95 % intervals,
  exact McNemar (echinus.eval.stats.mcnemar) of the policy against the law;
- uphill: planes rising straight along the 3 m line by U(0, 10) deg, and slope: the same range with the
  uphill direction U(0, 360) deg off the route (climbing and descending); the controller may leave the route;
- flat: the 3 m line on flat ground: reached, mean speed (3 m / time to the end) with a 95 % interval;
- dead leg: leg l stuck at t = 15 s on the 2 m line on test seed 30000 + l (l = 0..N-1), reached within
  3 x the same seed's healthy time;
- mujoco: boards on the MuJoCo plant (``--mujoco N``), if MuJoCo is installed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from echinus.control.policy import PolicyParams
from echinus.eval.stats import format_rate, mcnemar, wilson_interval
from echinus.model.terrain_gen import within_healthy_time
from echinus.tuning import policy_trials as P

TIMEOUT, STUCK = 300.0, 30.0
NAMES = ("law", "policy", "other")


def _rate(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    k = sum(r["outcome"] == "reached" for r in rows)
    n = len(rows)
    return {"successes": k, "trials": n, "rate": k / n, "wilson95": list(wilson_interval(k, n)),
            "text": format_rate(k, n)}


def _paired(rows: list[list[dict[str, Any]]], base: int = 0, new: int = 1) -> dict[str, Any]:
    ok = [[r["outcome"] == "reached" for r in rs] for rs in rows]
    gained, lost, p = mcnemar(ok[base], ok[new])
    return {"gained": gained, "lost": lost, "p": p}


def _speed(rows: Sequence[dict[str, Any]], length: float) -> dict[str, Any]:
    sp = [length / r["duration_s"] for r in rows if r["outcome"] == "reached" and r["duration_s"] > 0]
    if not sp:
        return {"mean_mm_s": math.nan, "ci95_mm_s": [math.nan, math.nan], "n": 0}
    m = float(np.mean(sp))
    h = 1.96 * float(np.std(sp, ddof=1)) / math.sqrt(len(sp)) if len(sp) > 1 else math.nan
    return {"mean_mm_s": 1000 * m, "ci95_mm_s": [1000 * (m - h), 1000 * (m + h)], "n": len(sp)}


def _run(pols: list[PolicyParams | None], families: tuple[str, ...], n: int, diff: P.Difficulty, plant: str,
         jobs: int, start: int = 0) -> list[list[dict[str, Any]]]:
    trials = P.trial_list(families, "test", n, start)
    return P.evaluate(pols, trials, diff, plant, TIMEOUT, STUCK, jobs)


def evaluate_policy(policy: PolicyParams, boards: int = 100, slopes: int = 40, flat: int = 20, dead: bool = True,
                    mujoco: int = 0, jobs: int = 2, log: Any = print, dead_legs: int | None = None,
                    other: PolicyParams | None = None) -> dict[str, Any]:
    """Every set above for the packaged law and ``policy`` (and ``other``, a second policy: McNemar of
    ``policy`` against it too); one JSON-able dict. ``dead_legs``: only legs 0..dead_legs-1 (default all)."""
    pols: list[PolicyParams | None] = [None, policy] + ([other] if other is not None else [])
    names = NAMES[:len(pols)]
    out: dict[str, Any] = {"timeout_s": TIMEOUT, "stuck_s": STUCK}
    base = P.Difficulty(families=("flat",), boards_max_height=0.2, slope_deg=(0.0, 10.0), dead_at=(15.0, 15.0))
    sets = [("boards", boards, "prototype"), ("uphill", slopes, "prototype"), ("slope", slopes, "prototype"),
            ("flat", flat, "prototype"), ("mujoco boards", mujoco, "mujoco")]
    for name, n, plant in sets:
        if n <= 0:
            continue
        t0 = time.time()
        fam = "boards" if name == "mujoco boards" else name
        rows = _run(pols, (fam,), n, base, plant, jobs)
        res: dict[str, Any] = {"seeds": [rows[0][0]["seed"], rows[0][-1]["seed"]], "plant": plant,
                               **{k: _rate(r) for k, r in zip(names, rows, strict=True)}, "mcnemar": _paired(rows)}
        if other is not None:
            res["mcnemar_other"] = _paired(rows, 2, 1)
        if name == "flat":
            res.update({f"{k}_speed": _speed(r, 3.0) for k, r in zip(names, rows, strict=True)})
        if name in ("uphill", "slope"):
            res["by_angle"] = _by_angle(rows)
        res["rows"] = {k: r for k, r in zip(names, rows, strict=True)}
        out[name] = res
        log(f"{name}: " + ", ".join(f"{k} {res[k]['text']}" for k in names) + f" ({time.time() - t0:.0f} s)")
    if dead:
        t0 = time.time()
        from echinus.eval.experiments.common import SPEC

        nl = SPEC.n_legs if dead_legs is None else min(SPEC.n_legs, dead_legs)
        healthy = _run(pols, ("dead_leg",), nl, P.Difficulty(families=("dead_leg",), dead_at=(1000.0, 1000.0)),
                       "prototype", jobs)
        hurt = _run(pols, ("dead_leg",), nl, P.Difficulty(families=("dead_leg",), dead_at=(15.0, 15.0)),
                    "prototype", jobs)
        res = {}
        for k, hr, dr in zip(names, healthy, hurt, strict=True):
            ok = [within_healthy_time(d, h) for h, d in zip(hr, dr, strict=True)]
            res[k] = {"within_3x": sum(ok), "legs": nl, "reached": sum(d["outcome"] == "reached" for d in dr),
                      "healthy_reached": sum(h["outcome"] == "reached" for h in hr),
                      "per_leg": [{"leg": int(d["terrain_leg"]), "outcome": d["outcome"],
                                   "time_s": d["duration_s"], "healthy_s": h["duration_s"],
                                   "completion": d["completion"]} for h, d in zip(hr, dr, strict=True)]}
        res["seeds"] = [hurt[0][0]["seed"], hurt[0][-1]["seed"]]
        out["dead_leg"] = res
        log("dead leg at 15 s: " + ", ".join(f"{k} {res[k]['within_3x']}/{nl}" for k in names)
            + f" within 3x the healthy time ({time.time() - t0:.0f} s)")
    return out


def _by_angle(rows: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    bins = [(0.0, 2.5), (2.5, 5.0), (5.0, 7.5), (7.5, 10.0)]
    out = []
    for lo, hi in bins:
        cell: dict[str, Any] = {"deg": [lo, hi]}
        for k, rs in zip(NAMES, rows, strict=False):
            sel = [r for r in rs if lo <= r["terrain_angle_deg"] < hi]
            cell[k] = f"{sum(r['outcome'] == 'reached' for r in sel)}/{len(sel)}"
            won = [r["terrain_angle_deg"] for r in sel if r["outcome"] == "reached"
                   and math.cos(math.radians(r["terrain_uphill_deg"])) > 0.0]
            cell[f"{k}_steepest_climbed_deg"] = max(won) if won else None
        out.append(cell)
    return out


def markdown(res: dict[str, Any]) -> str:
    names = [k for k in NAMES if any(k in r for r in res.values() if isinstance(r, dict))]
    vs = " | McNemar policy vs other (gained / lost, p)" if "other" in names else ""
    lines = [f"| set | seeds | {' | '.join(names)} | McNemar policy vs law (gained / lost, p){vs} |",
             "|---|---|" + "---|" * len(names) + "---|" + ("---|" if vs else "")]
    for name in ("boards", "uphill", "slope", "flat", "mujoco boards"):
        if name in res:
            r = res[name]
            m = r["mcnemar"]
            cells = " | ".join(r[k]["text"] for k in names)
            row = f"| {name} ({r['plant']}) | {r['seeds'][0]}-{r['seeds'][1]} | {cells} | " \
                  f"{m['gained']} / {m['lost']}, p = {m['p']:.3g} |"
            if vs:
                o = r["mcnemar_other"]
                row += f" {o['gained']} / {o['lost']}, p = {o['p']:.3g} |"
            lines.append(row)
    blank = " |" * (len(names) + (2 if vs else 1))
    if "flat" in res:
        for k in names:
            s = res["flat"][f"{k}_speed"]
            lines.append(f"| flat mean speed, {k} | | {s['mean_mm_s']:.1f} mm/s (95 % CI {s['ci95_mm_s'][0]:.1f}-"
                         f"{s['ci95_mm_s'][1]:.1f}, n = {s['n']}) |" + blank[2:])
    if "dead_leg" in res:
        d = res["dead_leg"]
        cells = " | ".join(f"{d[k]['within_3x']}/{d[k]['legs']} (reached {d[k]['reached']})" for k in names)
        lines.append(f"| dead leg at 15 s, 2 m line, within 3x healthy | {d['seeds'][0]}-{d['seeds'][1]} | {cells} |"
                     + (" |" * (2 if vs else 1)))
    return "\n".join(lines) + "\n"


def _main(argv: Sequence[str] | None = None) -> int:  # pragma: no cover - run by hand (docs/learning.md)
    import argparse
    from pathlib import Path as FsPath

    from echinus.control.law_files import load_policy
    from echinus.util import files

    ap = argparse.ArgumentParser(description="A learned policy vs the packaged law on held-out test seeds")
    ap.add_argument("--policy", required=True)
    ap.add_argument("--against", help="a second policy.toml, also paired against --policy (McNemar)")
    ap.add_argument("--out", default="out/eval")
    ap.add_argument("--boards", type=int, default=100)
    ap.add_argument("--slopes", type=int, default=40)
    ap.add_argument("--flat", type=int, default=20)
    ap.add_argument("--mujoco", type=int, default=0)
    ap.add_argument("--no-dead", action="store_true")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    other = load_policy(a.against) if a.against else None
    res = evaluate_policy(load_policy(a.policy), a.boards, a.slopes, a.flat, not a.no_dead, a.mujoco, a.jobs,
                          other=other)
    out = FsPath(a.out)
    out.mkdir(parents=True, exist_ok=True)
    files.write_json(out / "eval.json", {"policy": a.policy, "against": a.against, **res})
    files.write_text(out / "eval.md", markdown(res))
    print(markdown(res))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(_main())
