"""The trials ``echinus train`` optimises on (docs/learning.md): terrain families with a difficulty,
seeded by the one seed rule (echinus.util.seeds), run in batches on the compiled loop with the policy in
place of the law, scored by echinus.tuning.tune_trials' objective.

| family | route | what seed s draws |
|---|---|---|
| ``flat`` | 3 m line | nothing: flat ground (the prototype plant and sensor noise from s) |
| ``boards`` | 3 m line | ``Terrain.boards(seed=s)`` with piles up to ``boards_max_height`` (tune_trials) |
| ``slope`` | 3 m line | a plane tilted by U(``slope_deg``), uphill U(0, 360) deg off the route (tune_trials) |
| ``uphill`` | 3 m line | a plane rising straight along the route by U(``slope_deg``) ("straight up") |
| ``dead_leg`` | 2 m line | leg s mod N stuck from t ~ U(``dead_at``) s (``faults.legs``, kind "stuck") |
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from echinus.control.loop import run_closed_loop_batch
from echinus.control.policy import PolicyParams
from echinus.control.routes import Route
from echinus.eval.experiments.common import SPEC, closed_result, closed_spec
from echinus.model.terrain_gen import uphill
from echinus.tuning import tune_trials as T
from echinus.tuning.executors import EXECUTORS
from echinus.util import validation as v

FAMILIES = ("flat", "boards", "slope", "uphill", "dead_leg")
_DEAD_TAG = 0x6465_6164  # the dead-leg family's random stream: default_rng([tag, seed])


@dataclasses.dataclass(frozen=True)
class Difficulty:
    """One curriculum stage's terrain: families, pile height [m], slope range [deg], dead-leg time [s]."""

    families: tuple[str, ...] = ("flat", "boards")
    boards_max_height: float = 0.2
    slope_deg: tuple[float, float] = (0.0, 10.0)
    dead_at: tuple[float, float] = (0.0, 30.0)

    def __post_init__(self) -> None:
        fams = tuple(dict.fromkeys(self.families))
        if not fams or any(f not in FAMILIES for f in fams):
            raise v.ConfigError(f"families = {list(self.families)!r} must be a non-empty list of {list(FAMILIES)}")
        object.__setattr__(self, "families", fams)
        v.in_range(self.boards_max_height, "boards_max_height", 0.01, 0.3, unit="m")
        for key, lim in (("slope_deg", 40.0), ("dead_at", 3600.0)):
            r = tuple(getattr(self, key))
            if len(r) != 2:
                raise v.ConfigError(f"{key} = {list(r)!r} must be [lo, hi]")
            lo, hi = (v.in_range(a, key, 0.0, lim) for a in r)
            if lo > hi:
                raise v.ConfigError(f"{key} = {list(r)!r}: the low end must not exceed the high end")
            object.__setattr__(self, key, (lo, hi))


def trial_spec(policy: PolicyParams | None, family: str, seed: int, diff: Difficulty, plant: str, timeout: float,
               stuck_time: float, gait: Any = None) -> tuple[Any, dict[str, Any]]:
    """One trial as a TrialSpec (the policy drives; None = the law ``gait``) and its row's fields."""
    setup = T.TrialSetup(plant=plant, length=3.0, timeout=timeout, stuck_time=stuck_time,
                         boards_max_height=diff.boards_max_height, slope_deg=diff.slope_deg)
    terrain: Any = None
    drawn: dict[str, float] = {}
    faults = None
    length = 3.0
    if family in ("boards", "slope"):
        terrain, drawn = T.terrain(family, seed, setup)
    elif family == "uphill":
        terrain, a = uphill(seed, diff.slope_deg)
        drawn = {"angle_deg": a, "uphill_deg": 0.0}
    elif family == "dead_leg":
        rng = np.random.default_rng([_DEAD_TAG, int(seed)])
        at = float(rng.uniform(*diff.dead_at))
        leg = int(seed) % SPEC.n_legs
        faults = {"legs": [{"leg": leg, "kind": "stuck", "at": at}]}
        drawn, length = {"leg": float(leg), "at_s": at}, 2.0
    elif family != "flat":
        raise v.ConfigError(f"terrain family = {family!r} is unknown; allowed: {', '.join(FAMILIES)}")
    law = policy.gait if policy is not None else gait
    sp = closed_spec(Route.line(length), plant, seed, timeout, terrain=terrain, stuck_time=stuck_time,
                     faults=faults, gait_params=law)
    if family in ("slope", "uphill"):  # the level resting pose above the sunk plane (tune_trials)
        sp.initial = {"position": (0.0, 0.0, SPEC.rest_height())}
    if policy is not None:
        sp.controller = dataclasses.replace(sp.controller, policy=policy)
    return sp, {"family": family, "seed": int(seed), "plant": plant, **{f"terrain_{k}": x for k, x in drawn.items()}}


def run_trials(policies: Sequence[PolicyParams | None], pairs: Sequence[tuple[int, str, int]], diff: Difficulty,
               plant: str, timeout: float, stuck_time: float, threads: int, gait: Any = None) -> list[dict[str, Any]]:
    """(policy index, family, seed) trials together on the compiled loop; one score row each."""
    specs, info = [], []
    for pi, family, seed in pairs:
        sp, row = trial_spec(policies[pi], family, seed, diff, plant, timeout, stuck_time, gait)
        specs.append(sp)
        info.append({"policy": pi, **row})
    runs = run_closed_loop_batch(specs, threads=threads)
    return [{**row, **closed_result(sp, r).score} for row, sp, r in zip(info, specs, runs, strict=True)]


def _run_chunk(job: tuple[list[Any], list[tuple[int, str, int]], Difficulty, str, float, float, Any]
               ) -> list[dict[str, Any]]:
    """One executor item: a chunk of trials on one thread."""
    policies, pairs, diff, plant, timeout, stuck_time, gait = job
    return run_trials(policies, pairs, diff, plant, timeout, stuck_time, 1, gait)


def evaluate(policies: Sequence[PolicyParams | None], trials: Sequence[tuple[str, int]], diff: Difficulty,
             plant: str, timeout: float, stuck_time: float, jobs: int = 1, executor: Any = "local",
             address: str | None = None, bar: Any = None, gait: Any = None) -> list[list[dict[str, Any]]]:
    """Every policy on every (family, seed) trial: ``out[p][j]``. ``executor``: ``local`` (threads in this
    process), ``ray``, or an open executor of echinus.tuning.executors (a training run holds one Ray).
    Seeded trials: the result does not depend on ``jobs`` or the executor."""
    if isinstance(executor, str) and executor not in EXECUTORS:
        raise v.ConfigError(f"executor = {executor!r} is unknown; allowed: {', '.join(EXECUTORS)}")
    pairs = [(pi, f, s) for pi in range(len(policies)) for f, s in trials]
    jobs = max(1, int(jobs))
    rows = T.run_chunked(pairs, jobs, executor, address, bar, in_process=executor == "local",
                         local=lambda c: run_trials(policies, c, diff, plant, timeout, stuck_time, jobs, gait),
                         remote=_run_chunk,
                         item=lambda c: (list(policies), c, diff, plant, timeout, stuck_time, gait))
    out: list[list[dict[str, Any]]] = [[] for _ in policies]
    for r in rows:
        out[r["policy"]].append(r)
    return out


def trial_list(families: Sequence[str], split: str, per_family: int, start: int = 0,
               purpose: str = "evaluate") -> list[tuple[str, int]]:
    """(family, seed) pairs from echinus.util.seeds, interleaved by seed."""
    from echinus.util.seeds import seeds

    for f in families:
        if f not in FAMILIES:
            raise v.ConfigError(f"terrain family = {f!r} is unknown; allowed: {', '.join(FAMILIES)}")
    return [(f, s) for s in seeds(split, per_family, start, purpose) for f in families]


__all__ = ["FAMILIES", "Difficulty", "evaluate", "run_trials", "trial_list", "trial_spec"]
