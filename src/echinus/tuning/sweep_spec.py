"""The sweep file (``echinus sweep``; docs/experiments.md, "Sweeps"): its tables parsed and every value
checked before any trial runs (echinus.tuning.sweep runs them)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

from echinus.util import validation as v

MAX_TRIALS = 10_000_000  # trials in one sweep: the trial list is built in memory before the first runs


@dataclass
class SweepSpec:
    """A parsed sweep file: the base run config (nested tables), the axes and the seeds."""

    base: dict[str, Any]
    mode: str
    axes: dict[str, Any]  # grid: key -> list of values; random: key -> {uniform|loguniform|choice|int}
    seeds: list[int]
    draws: int = 0
    random_seed: int = 0
    stuck_time: float | None = 30.0
    plot: dict[str, str] = field(default_factory=dict)
    source: str | None = None
    mcap: bool = False  # [sweep] mcap: every computed trial also as DIR/mcap/<trial_id>.mcap (hw.mcap_log)

    @classmethod
    def from_toml(cls, file: str | FsPath) -> SweepSpec:
        return cls.from_dict(v.load_toml(file, "sweep file"), str(file), FsPath(file).parent)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None, root: FsPath | None = None) -> SweepSpec:
        v.known_keys(data, {"base", "sweep", "plot"}, "top level", source)
        base = data.get("base", {})
        if isinstance(base, str):
            base = v.load_toml((root or FsPath(".")) / base, "run file")
        elif not isinstance(base, dict):
            raise v.ConfigError(f"{v.where(source, 'base')} = {v.show(base)[:60]} must be a run file's name or a "
                                "[base] table")
        sw = v.table(data, "sweep", source)
        v.known_keys(sw, {"mode", "seeds", "draws", "random_seed", "stuck_time", "grid", "random", "mcap"}, "sweep",
                     source)
        mode = sw.get("mode", "grid")
        if mode not in ("grid", "random"):
            raise v.ConfigError(f"{v.where(source, 'sweep.mode')} = {mode!r} is unknown; allowed: grid, random")
        axes = v.table(sw, mode, v.where(source, "sweep"))
        for k, val in axes.items():
            if "." not in k:
                raise v.ConfigError(f"{v.where(source, f'sweep.{mode}')}: key {k!r} must be dotted, "
                                    "e.g. gait.alpha_deg")
            if k == "run.seed":  # resolve() sets it per trial: an axis of it would be silently overridden
                raise v.ConfigError(f"{v.where(source, f'sweep.{mode}')}: key 'run.seed' cannot be swept; give the "
                                    "seeds as [sweep] seeds")
            if mode == "grid" and (not isinstance(val, list) or not val):
                raise v.ConfigError(f"{v.where(source, f'sweep.grid.{k}')} = {val!r} must be a non-empty list")
            if mode == "grid":
                for i, x in enumerate(val):
                    _scalar(x, f"sweep.grid.{k}[{i}]", source)
            if mode == "random":
                _check_dist(val, f"sweep.random.{k}", source)
        draws = v.integer(sw.get("draws", 0 if mode == "grid" else 10), "sweep.draws", 1 if mode == "random" else 0,
                          MAX_TRIALS, source)
        st = sw.get("stuck_time", 30.0)
        plot = v.table(data, "plot", source)
        v.known_keys(plot, {"x", "y"}, "plot", source)
        for k, x in plot.items():
            if x not in (*axes, "seed"):
                raise v.ConfigError(f"{v.where(source, f'plot.{k}')} = {x!r} is not a swept key"
                                    f"{v.suggest(x, axes)}; allowed: {', '.join([*axes, 'seed'])}")
        spec = cls(dict(base), mode, axes, _seeds(sw.get("seeds", 1), source), draws,
                   v.seed(sw.get("random_seed", 0), "sweep.random_seed", source),
                   None if st in (0, False) else v.positive(st, "sweep.stuck_time", source=source, unit="s"),
                   {k: str(x) for k, x in plot.items()}, source,
                   v.boolean(sw.get("mcap", False), "sweep.mcap", source))
        n = (math.prod(len(x) for x in axes.values()) if mode == "grid" else draws) * len(spec.seeds)
        if n > MAX_TRIALS:
            raise v.ConfigError(f"{v.where(source, 'sweep')}: {n} trials; the limit is {MAX_TRIALS} (split the sweep)")
        return spec


def _seeds(s: Any, source: str | None) -> list[int]:
    if isinstance(s, int) and not isinstance(s, bool) and 1 <= s <= MAX_TRIALS:
        return list(range(s))
    if isinstance(s, list) and s and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in s):
        return [int(x) for x in s]
    if isinstance(s, dict):
        from echinus.util.seeds import seeds

        v.known_keys(s, {"split", "n", "purpose", "start"}, "sweep.seeds", source)
        try:
            return seeds(str(s.get("split", "")), s.get("n", 1), start=s.get("start", 0),
                         purpose=str(s.get("purpose", "evaluate")))
        except v.ConfigError as e:
            raise v.ConfigError(f"{v.where(source, 'sweep.seeds')}: {e}") from None
    raise v.ConfigError(f"{v.where(source, 'sweep.seeds')} = {s!r}: give a count >= 1, a list of integers >= 0 "
                        "or {split = ..., n = ...}")


def _check_dist(d: Any, key: str, source: str | None) -> None:
    ok = isinstance(d, dict) and len(d) == 1 and next(iter(d)) in ("uniform", "loguniform", "int", "choice")
    if ok:
        kind, a = next(iter(d.items()))
        ok = isinstance(a, list) and (len(a) >= 1 if kind == "choice" else len(a) == 2)
    if not ok:
        raise v.ConfigError(f"{v.where(source, key)} = {d!r}: give one of {{uniform = [lo, hi]}}, "
                            "{loguniform = [lo, hi]}, {int = [lo, hi]} or {choice = [a, b, ...]}")
    kind, a = next(iter(d.items()))
    if kind == "choice":
        for i, x in enumerate(a):
            _scalar(x, f"{key}.choice[{i}]", source)
        return
    lo, hi = ((float(v.integer(x, f"{key}.int", source=source)) if kind == "int" else
               v.in_range(x, f"{key}.{kind}", 0.0 if kind == "loguniform" else None, lo_open=True, source=source))
              for x in a)
    if not lo <= hi:
        raise v.ConfigError(f"{v.where(source, key)} = {d!r}: lo must not be above hi")


def _scalar(x: Any, key: str, source: str | None) -> None:
    """A swept value is one TOML number, string or boolean (a results-file column holds scalars)."""
    if not isinstance(x, int | float | str | bool):
        raise v.ConfigError(f"{v.where(source, key)} = {v.show(x)[:60]} must be a number, a string or a boolean")


__all__ = ["MAX_TRIALS", "SweepSpec"]
