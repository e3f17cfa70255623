"""The terrain benchmark (docs/experiments.md, "Terrain benchmark"): seeded terrains of four families
(``echinus.model.terrain_gen``), seeds split into tuning / validation / test, closed-loop trials
and success rates with Wilson 95 % intervals.

Seeds come from the one seed rule, ``echinus.util.seeds`` (tuning 10000-, validation 20000-, test
30000-); ``seeds("test", n, purpose="tune")`` raises, so a tuner can never be handed a test seed.

    python -m echinus.eval.benchmark --plant prototype --split test --n 100 --out out/bench --jobs 2
    python -m echinus.eval.benchmark ... --gait gait.toml     # the law with a [gait] table's parameters
    python -m echinus.eval.benchmark ... --policy policy.toml # a learned policy (echinus train) instead
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

from echinus.control.gait import GaitParams
from echinus.control.routes import Route
from echinus.eval.experiments.common import run_jobs, trial_closed
from echinus.eval.stats import format_rate, wilson_interval
from echinus.model.terrain_gen import FAMILIES, generate
from echinus.util import files
from echinus.util import validation as v
from echinus.util.seeds import SPLITS, seeds

LENGTH = 3.0  # [m] the route: a straight line along +x from the origin, as experiment 5
STUCK_TIME = 30.0  # [s] no 5 cm of progress for this long = stuck (a failure), as experiment 5
TIMEOUT = 300.0  # [s]


def trial(family: str, seed: int, plant: str, length: float = LENGTH, gait: GaitParams | None = None,
          policy: Any = None) -> dict[str, Any]:
    """One benchmark trial: the closed loop (``trial_closed``, the law with ``gait``'s parameters, default
    defaults.toml's, or a learned ``policy``) along a ``length`` [m] line on the family's terrain for
    ``seed``; the plant (prototype draw, sensor noise) uses the same seed. Returns the score and the
    terrain's drawn parameters."""
    d = generate(family, seed)
    r = trial_closed(Route.line(length), plant, int(seed), TIMEOUT, terrain=d.terrain, stuck_time=STUCK_TIME,
                     gait_params=gait, policy=policy)
    return {"family": family, "seed": int(seed), "plant": plant, **{f"terrain_{k}": x for k, x in d.params.items()},
            **r.score}


def _job(family: str, seed: int, plant: str, length: float, gait: GaitParams | None = None,
         policy: Any = None) -> dict[str, Any]:
    from echinus.sim.world import SimulationError

    try:
        return trial(family, seed, plant, length, gait, policy)
    except SimulationError as e:  # a diverged simulation is a failed trial, not an abort
        return {"family": family, "seed": int(seed), "plant": plant, "outcome": "diverged", "completion": 0.0,
                "error": str(e)}


def run(families: Sequence[str], split: str, n: int, plant: str, jobs: int = 1,
        length: float = LENGTH, gait: GaitParams | None = None, policy: Any = None) -> list[dict[str, Any]]:
    """n trials per family on ``split``'s first n seeds (the law with ``gait``, or ``policy``); one row per
    trial, in order."""
    for f in families:
        if f not in FAMILIES:
            raise v.ConfigError(f"family = {f!r} is unknown; allowed: {', '.join(FAMILIES)}")
    work: list[tuple[Any, tuple[Any, ...], dict[str, Any]]] = [
        (_job, (f, s, plant, length, gait, policy), {}) for f in families for s in seeds(split, n)]
    out: list[dict[str, Any]] = run_jobs(work, jobs)
    return out


def summarize(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (plant, family) and per plant over all families: successes, trials, rate, Wilson 95 %."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["plant"], r["family"]), []).append(r)
        groups.setdefault((r["plant"], "all"), []).append(r)
    out = []
    for (plant, fam), rs in groups.items():
        k = sum(r["outcome"] == "reached" for r in rs)
        lo, hi = wilson_interval(k, len(rs))
        outcomes: dict[str, int] = {}
        for r in rs:
            outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
        done = [r["duration_s"] for r in rs if r["outcome"] == "reached"]
        out.append({"plant": plant, "family": fam, "successes": k, "trials": len(rs), "rate": k / len(rs),
                    "wilson95": [lo, hi], "outcomes": outcomes,
                    "median_time_s": float(sorted(done)[len(done) // 2]) if done else math.nan,
                    "text": format_rate(k, len(rs))})
    return out


def _main(argv: Sequence[str] | None = None) -> int:  # pragma: no cover - a research helper, run by hand
    import argparse

    from echinus.eval.tune_trials import load_gait

    ap = argparse.ArgumentParser(description="Run the terrain benchmark; write rows.json and summary.md")
    ap.add_argument("--plant", default="prototype", choices=["nominal", "prototype", "mujoco"])
    ap.add_argument("--split", default="test", choices=SPLITS)
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--n", type=int, default=100, help="trials per family")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default="out/benchmark")
    ap.add_argument("--gait", default=None, help="a TOML whose [gait] table replaces the law's defaults")
    ap.add_argument("--policy", default=None, help="a learned policy.toml (echinus train) drives instead of the law")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    gait = load_gait(a.gait) if a.gait else None
    pol = None
    if a.policy:
        from echinus.control.policy import load_policy

        pol = load_policy(a.policy)
        gait = pol.gait
    rows = run(a.families.split(","), a.split, a.n, a.plant, a.jobs, gait=gait, policy=pol)
    summ = summarize(rows)
    out = FsPath(a.out)
    files.write_json(out / f"rows-{a.plant}-{a.split}.json", {"rows": rows, "summary": summ,
                                                               "gait": (gait or GaitParams()).to_dict(),
                                                               **({"policy": pol.to_dict()["policy"]} if pol else {}),
                                                               "wall_s": time.perf_counter() - t0})
    lines = [f"| {s['plant']} | {s['family']} | {s['text']} | {s['outcomes']} | {s['median_time_s']:.0f} |"
             for s in summ]
    files.write_text(out / f"summary-{a.plant}-{a.split}.md",
                     "| plant | family | reached | outcomes | median time [s] |\n|---|---|---|---|---|\n"
                     + "\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wall {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(_main())
