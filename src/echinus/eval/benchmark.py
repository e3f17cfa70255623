"""The terrain benchmark (docs/experiments.md, "Terrain benchmark"): seeded terrains of four families
(``echinus.model.terrain_gen``), seeds split into tuning / validation / test, closed-loop trials
and success rates with Wilson 95 % intervals.

Seeds come from the one seed rule, ``echinus.util.seeds`` (tuning 10000-, validation 20000-, test
30000-); ``seeds("test", n, purpose="tune")`` raises, so a tuner can never be handed a test seed.

    echinus benchmark --plant prototype --split test --n 100 --out out/bench   # (echinus.cli.benchmark)
    echinus benchmark ... --gait gait.toml     # the law with a [gait] table's parameters
    echinus benchmark ... --policy policy.toml  # a learned policy (echinus train) instead
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

from echinus.control.gait import GaitParams
from echinus.control.routes import Route
from echinus.eval.experiments.common import run_jobs, trial_closed
from echinus.eval.stats import format_rate, wilson_interval
from echinus.model.terrain_gen import FAMILIES, generate
from echinus.util import cores, files
from echinus.util import validation as v
from echinus.util.seeds import seeds

LENGTH = 3.0  # [m] the route: a straight line along +x from the origin, as experiment 5
STUCK_TIME = 30.0  # [s] no 5 cm of progress for this long = stuck (a failure), as experiment 5
TIMEOUT = 300.0  # [s]
PLANTS = ("nominal", "prototype", "mujoco")


def trial(family: str, seed: int, plant: str, length: float = LENGTH, gait: GaitParams | None = None,
          records: str = "score", policy: Any = None) -> dict[str, Any]:
    """One benchmark trial: the closed loop (``trial_closed``, the law with ``gait``'s parameters, default
    defaults.toml's, or a learned ``policy``) along a ``length`` [m] line on the family's terrain for
    ``seed``; the plant (prototype draw, sensor noise) uses the same seed. Returns the score and the
    terrain's drawn parameters. Only what the score reads is recorded (``records="all"`` records
    everything: the same score)."""
    d = generate(family, seed)
    r = trial_closed(Route.line(length), plant, int(seed), TIMEOUT, terrain=d.terrain, stuck_time=STUCK_TIME,
                     gait_params=gait, records=records, policy=policy)
    return {"family": family, "seed": int(seed), "plant": plant, **{f"terrain_{k}": x for k, x in d.params.items()},
            **r.score}


def _job(family: str, seed: int, plant: str, length: float, gait: GaitParams | None = None,
         policy: Any = None) -> dict[str, Any]:
    from echinus.sim.world import SimulationError

    try:
        return trial(family, seed, plant, length, gait, policy=policy)
    except SimulationError as e:  # a diverged simulation is a failed trial, not an abort
        return {"family": family, "seed": int(seed), "plant": plant, "outcome": "diverged", "completion": 0.0,
                "error": str(e)}


def run(families: Sequence[str], split: str, n: int, plant: str, jobs: int | None = None,
        length: float = LENGTH, gait: GaitParams | None = None, bar: Any = None,
        policy: Any = None) -> list[dict[str, Any]]:
    """n trials per family on ``split``'s first n seeds (the law with ``gait``, or ``policy``), on ``jobs``
    processes (default: every core); one row per trial, in order. ``bar``: a tqdm-like progress bar."""
    for f in families:
        if f not in FAMILIES:
            raise v.ConfigError(f"family = {f!r} is unknown; allowed: {', '.join(FAMILIES)}")
    if plant not in PLANTS:
        raise v.ConfigError(f"plant = {plant!r} is unknown; allowed: {', '.join(PLANTS)}")
    work: list[tuple[Any, tuple[Any, ...], dict[str, Any]]] = [
        (_job, (f, s, plant, length, gait, policy), {}) for f in families for s in seeds(split, n)]
    workers = cores.jobs(jobs)
    if workers > 1 and len(work) > 1:
        _preload()
    out: list[dict[str, Any]] = run_jobs(work, workers, bar)
    return out


def _preload() -> None:
    """Imports, before the workers fork, what every worker's first trials import: scoring's k-d tree
    (scipy.spatial) and the heightfield's smoothing (scipy.ndimage), with the NumPy modules they pull
    in. The forked workers then share them instead of each importing them again: ~0.55 s of CPU a
    worker (AMD EPYC Zen 2, measured 2026-12-22), the same time once in the parent."""
    import scipy.ndimage  # noqa: F401
    import scipy.spatial  # noqa: F401


def summarize(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (plant, family) and per plant over all families: successes, trials, rate, Wilson 95 %."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["plant"], r["family"]), []).append(r)
    for r in rows:  # after the families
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


def table(rows: Sequence[dict[str, Any]]) -> dict[str, list[Any]]:
    """The rows as columns: every key of any row, in first-seen order (families draw different
    terrain parameters), None where a row has none (a diverged trial has no score)."""
    keys: dict[str, None] = {}
    for r in rows:
        keys.update(dict.fromkeys(r))
    return {k: [r.get(k) for r in rows] for k in keys}


def write(out: str | FsPath, rows: Sequence[dict[str, Any]], summary: Sequence[dict[str, Any]],
          meta: dict[str, Any]) -> list[FsPath]:
    """Write ``out``/rows.parquet (one row per trial; rows.json when pyarrow is not installed),
    summary.json (the summary and ``meta``) and summary.md, all or nothing (a staged folder).
    Returns the paths written."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        pa = pq = None
    names = ["rows.parquet" if pa is not None else "rows.json", "summary.json", "summary.md"]
    lines = [f"| {s['plant']} | {s['family']} | {s['text']} | "
             f"{', '.join(f'{k} {c}' for k, c in sorted(s['outcomes'].items()))} | {s['median_time_s']:.0f} |"
             for s in summary]
    with files.staged_dir(out) as stage:
        if pa is not None:
            t = pa.table(table(rows))
            files.write_with(stage / names[0], lambda p: pq.write_table(t, p))
        else:
            files.write_json(stage / names[0], {"rows": list(rows)})
        files.write_json(stage / names[1], {"summary": list(summary), **meta})
        files.write_text(stage / names[2], "| plant | family | reached | outcomes | median time [s] |\n"
                         "|---|---|---|---|---|\n" + "\n".join(lines) + "\n")
    return [FsPath(out) / n for n in names]


__all__ = ["LENGTH", "PLANTS", "STUCK_TIME", "TIMEOUT", "run", "summarize", "table", "trial", "write"]
