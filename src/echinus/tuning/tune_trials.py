"""The trials ``echinus tune`` optimises and evaluates on (docs/tuning.md): seeded terrains, a fixed
seed split, the per-trial objective, batched evaluation of many gait-law parameter sets, and success
rates with Wilson 95 % intervals.

Terrains (a 3 m straight route along +x from the origin, as experiment 5):

| family | what seed s draws |
|---|---|
| ``boards`` | experiment 5's boards: ``Terrain.boards(seed=s)``, 24 piles in (0.3, 3) x (-0.6, 0.6) m, up to 0.2 m |
| ``slope`` | a plane tilted by U(slope_deg) deg (default 5-20), its uphill direction U(0, 360) deg from the route; |
|            | sunk 0.25 m x tan(angle) below the start, which is the level resting pose (the robot settles onto it) |

Seed split: the one rule of ``echinus.util.seeds`` (the same seed s also draws the prototype plant
and the sensor noise): tuning 10000-19999, validation 20000-29999, test 30000-39999. The tuner draws its trials from the
tuning seeds only and picks its result on validation seeds; ``seeds("test", ..., purpose="tune")``
raises, so the test seeds (and experiment 5's seeds 0-19) never steer a tune.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from echinus.control.gait import GaitParams
from echinus.control.loop import run_closed_loop_batch
from echinus.control.routes import Route
from echinus.eval.experiments.common import SPEC, closed_result, closed_spec
from echinus.eval.stats import format_rate, wilson_interval
from echinus.model.terrain import Terrain
from echinus.model.terrain_gen import sunk_plane
from echinus.tuning.executors import EXECUTORS, make_executor
from echinus.util import validation as v
from echinus.util.seeds import seeds

FAMILIES = ("boards", "slope")


PLANTS = ("nominal", "prototype", "mujoco")




_SLOPE_TAG = 0x736C_6F70  # the slope family's random stream: default_rng([tag, seed])


@dataclass(frozen=True)
class TrialSetup:
    """What every trial shares: the plant kind, the route length [m], timeout and stuck time [s], the
    boards' pile height [m] and the slopes' angle range [deg]."""

    plant: str = "prototype"
    length: float = 3.0
    timeout: float = 300.0
    stuck_time: float = 30.0
    boards_max_height: float = 0.2
    slope_deg: tuple[float, float] = (5.0, 20.0)

    def __post_init__(self) -> None:
        if self.plant not in PLANTS:
            raise v.ConfigError(f"plant = {self.plant!r} is unknown; allowed: {', '.join(PLANTS)}")
        v.in_range(self.length, "length", 0.5, 20.0, unit="m")
        v.in_range(self.timeout, "timeout", 1.0, 3600.0, unit="s")
        v.in_range(self.stuck_time, "stuck_time", 1.0, 3600.0, unit="s")
        v.in_range(self.boards_max_height, "boards_max_height", 0.01, 0.3, unit="m")
        lo, hi = (v.in_range(a, "slope_deg", 0.0, 40.0, unit="deg") for a in self.slope_deg)
        if lo > hi:
            raise v.ConfigError(f"slope_deg = {list(self.slope_deg)!r}: the low end must not exceed the high end")
        object.__setattr__(self, "slope_deg", (lo, hi))


def terrain(family: str, seed: int, setup: TrialSetup) -> tuple[Terrain, dict[str, float]]:
    """The terrain of ``family`` for ``seed`` and the parameters it drew (SI units, angles in deg)."""
    if family == "boards":
        area = (0.3, setup.length, -0.6, 0.6)
        count = max(1, round(3.75 * (area[1] - area[0]) * (area[3] - area[2])))  # as experiment 5
        t = Terrain.boards(seed=int(seed), max_height=setup.boards_max_height, count=count, area=area)
        return t, {"piles": float(count), "max_height_m": setup.boards_max_height}
    if family == "slope":
        rng = np.random.default_rng([_SLOPE_TAG, int(seed)])
        a, up = float(rng.uniform(*setup.slope_deg)), float(rng.uniform(0.0, 360.0))
        return sunk_plane(a, up), {"angle_deg": a, "uphill_deg": up}
    raise v.ConfigError(f"terrain family = {family!r} is unknown; allowed: {', '.join(FAMILIES)}")


def trial_list(families: Sequence[str], split: str, per_family: int, start: int = 0,
               purpose: str = "evaluate") -> list[tuple[str, int]]:
    """(family, seed) pairs: ``per_family`` seeds of ``split`` from ``start`` for each family, interleaved."""
    for f in families:
        if f not in FAMILIES:
            raise v.ConfigError(f"terrain family = {f!r} is unknown; allowed: {', '.join(FAMILIES)}")
    ss = seeds(split, per_family, start, purpose)
    return [(f, s) for s in ss for f in families]


def trial_objective(score: dict[str, Any], timeout: float, time_weight: float) -> float:
    """One trial's objective (higher is better): reached = 1 + time_weight * (1 - time / timeout), in
    [1, 1 + time_weight]; not reached = its completion in [0, 1]. So any success beats any failure and,
    among successes, faster is better."""
    if score.get("outcome") == "reached":
        t = float(score["duration_s"])
        return 1.0 + time_weight * (1.0 - min(1.0, t / timeout))
    c = float(score.get("completion", 0.0))
    return min(1.0, max(0.0, c)) if math.isfinite(c) else 0.0


def _run_pairs(gaits: list[dict[str, Any]], pairs: list[tuple[int, str, int]], setup: TrialSetup,
               threads: int) -> list[dict[str, Any]]:
    """Run (gait index, family, seed) trials together on the compiled loop; one score row each."""
    route = Route.line(setup.length)
    specs, info = [], []
    for gi, family, seed in pairs:
        t, drawn = terrain(family, seed, setup)
        sp = closed_spec(route, setup.plant, seed, setup.timeout, terrain=t, stuck_time=setup.stuck_time,
                         gait_params=GaitParams.from_dict(gaits[gi]))
        if family == "slope":  # the level resting pose above the sunk plane (not on the ground under it)
            sp.initial = {"position": (0.0, 0.0, SPEC.rest_height())}
        specs.append(sp)
        info.append({"gait": gi, "family": family, "seed": seed, "plant": setup.plant,
                     **{f"terrain_{k}": x for k, x in drawn.items()}})
    runs = run_closed_loop_batch(specs, threads=threads)
    return [{**row, **closed_result(sp, r).score} for row, sp, r in zip(info, specs, runs, strict=True)]


def _run_chunk(job: tuple[list[dict[str, Any]], list[tuple[int, str, int]], TrialSetup]) -> list[dict[str, Any]]:
    """One executor item: a chunk of trials on one thread."""
    gaits, pairs, setup = job
    return _run_pairs(gaits, pairs, setup, 1)


def evaluate(gaits: Sequence[GaitParams], trials: Sequence[tuple[str, int]], setup: TrialSetup, jobs: int = 1,
             executor: Any = "local", address: str | None = None, bar: Any = None) -> list[list[dict[str, Any]]]:
    """Every gait on every (family, seed) trial; ``out[g][j]`` = gait g's score row on trial j.

    ``local``: all trials at once on the compiled loop on ``jobs`` threads (MuJoCo holds the GIL, so on
    that plant ``jobs`` > 1 forks processes instead: echinus.tuning.executors.LocalExecutor); ``ray``:
    chunks of trials as Ray tasks (a local instance, or the cluster at ``address``), or an open executor
    of echinus.tuning.executors (a tune holds one Ray for all its generations). Results do not depend on
    jobs or executor (seeded trials)."""
    if isinstance(executor, str) and executor not in EXECUTORS:
        raise v.ConfigError(f"executor = {executor!r} is unknown; allowed: {', '.join(EXECUTORS)}")
    g = [p.to_dict() for p in gaits]
    pairs = [(gi, f, s) for gi in range(len(g)) for f, s in trials]
    jobs = max(1, int(jobs))
    rows = run_chunked(pairs, jobs, executor, address, bar,
                       in_process=executor == "local" and not (setup.plant == "mujoco" and jobs > 1),
                       local=lambda c: _run_pairs(g, c, setup, jobs), remote=_run_chunk,
                       item=lambda c: (g, c, setup))
    out: list[list[dict[str, Any]]] = [[] for _ in g]
    for r in rows:
        out[r["gait"]].append(r)
    return out


def run_chunked(pairs: list[Any], jobs: int, executor: Any, address: str | None, bar: Any, in_process: bool,
                local: Callable[[list[Any]], list[dict[str, Any]]], remote: Callable[[Any], list[dict[str, Any]]],
                item: Callable[[list[Any]], Any]) -> list[dict[str, Any]]:
    """The score rows of ``pairs`` (trials) in their order, run in about 4 x ``jobs`` chunks so that the bar
    moves: ``in_process``, each chunk by ``local`` (all threads); else each chunk's ``item`` by ``remote``
    on the executor (echinus.tuning.executors: a pool or Ray), put back in chunk order. Tune's and
    train's trials share it."""
    chunk = max(1, math.ceil(len(pairs) / (4 * jobs)))
    chunks = [pairs[i:i + chunk] for i in range(0, len(pairs), chunk)]
    parts: list[list[dict[str, Any]]] = [[] for _ in chunks]
    if in_process:
        for i, c in enumerate(chunks):
            parts[i] = local(c)
            if bar is not None:
                bar.update(len(parts[i]))
    else:
        with open_executor(executor, jobs, address) as ex:
            for i, part in ex.imap_unordered(remote, [item(c) for c in chunks]):
                parts[i] = part
                if bar is not None:
                    bar.update(len(part))
    return [r for part in parts for r in part]  # in chunk order, whatever order they finished in


def open_executor(executor: Any, jobs: int, address: str | None) -> Any:
    """A new executor by name (closed after the call), or the caller's open one (left open)."""
    if not isinstance(executor, str):
        return contextlib.nullcontext(executor)
    return make_executor(executor, jobs if executor == "local" else None, address)


def held_executor(executor: str, address: str | None = None) -> Any:
    """For a run of many ``evaluate`` calls (a tune, a training): ``ray`` opens one Ray executor for all
    of them (closed with the run, Ray shut down if it started it); ``local`` stays the name."""
    if executor == "ray":
        return make_executor("ray", None, address)
    return contextlib.nullcontext(executor)


def summarize(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per family, slopes also split into climbing (the route's uphill component > 0) and descending,
    and over all: successes, trials, rate, Wilson 95 % interval, outcomes, median time."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["family"], []).append(r)
        if "terrain_uphill_deg" in r:
            up = math.cos(math.radians(r["terrain_uphill_deg"])) > 0.0
            groups.setdefault(f"{r['family']} ({'climbing' if up else 'descending'})", []).append(r)
        groups.setdefault("all", []).append(r)
    out = []
    for fam, rs in groups.items():
        k = sum(r["outcome"] == "reached" for r in rs)
        outcomes: dict[str, int] = {}
        for r in rs:
            outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
        done = sorted(r["duration_s"] for r in rs if r["outcome"] == "reached")
        out.append({"family": fam, "successes": k, "trials": len(rs), "rate": k / len(rs),
                    "wilson95": list(wilson_interval(k, len(rs))), "outcomes": outcomes,
                    "median_time_s": float(done[len(done) // 2]) if done else math.nan,
                    "text": format_rate(k, len(rs))})
    return out


def setup_dict(setup: TrialSetup) -> dict[str, Any]:
    d = asdict(setup)
    d["slope_deg"] = list(setup.slope_deg)
    return d


__all__ = ["FAMILIES", "TrialSetup", "evaluate", "summarize", "terrain",
           "trial_list", "trial_objective"]
