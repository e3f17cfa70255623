"""``echinus tune TUNE.toml --out DIR``: CMA-ES over the gait law's parameters (docs/tuning.md).

Each generation, CMA-ES (the ``cma`` package, in the box [0, 1]^d that maps linearly onto each
tuned parameter's [lo, hi]) proposes ``population`` parameter sets; each runs the same fresh batch of
tuning trials (``echinus.tuning.tune_trials``: boards and slopes, seeds from the tuning split only,
every set on the same seeds) on the compiled loop, and its objective is the mean of
``trial_objective`` (success first, then speed). After the last generation the start, the CMA mean
and the best set of each of the last ``candidates`` generations run on the validation seeds; the best
there is the result. The CMA state is checkpointed atomically after every generation
(``DIR/checkpoint.pkl``): the same command, run again, continues an interrupted tune, and ``--test N``
adds (or reruns) the held-out evaluation on N test seeds per family without retuning.

Outputs: ``gait.toml`` (a ``[gait]`` table: ``run --config``, ``gait --config``, ``reproduce --gait``,
``tools/gen_defaults.py --gait``), ``tune.json`` (the history), ``objective.png``, ``tune.toml`` (the
config), and with ``--test``: ``test-PLANT.json`` and ``test.md`` (start vs tuned, Wilson 95 % intervals).
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from echinus.control.gait import GaitParams
from echinus.control.law_files import load_gait
from echinus.eval.plots import plot_search
from echinus.tuning import tune_trials as T
from echinus.util import cores, files
from echinus.util import validation as v
from echinus.util.seeds import SPLIT_SIZE

# Tunable parameters and the widest range allowed for each: GaitParams' own limits, narrowed to what the
# firmware's fixed-point law accepts ([wire] in defaults.toml: times < 7.9 s, drift_gain <= 1, still <= 2).
LIMITS: dict[str, tuple[float, float]] = {
    "alpha_deg": (1.0, 60.0), "beta_deg": (30.0, 89.0), "stall_time": (0.2, 7.5), "kick_duration": (0.2, 7.5),
    "kick_angle_deg": (5.0, 150.0), "drift_gain": (0.0, 1.0), "steer_max_deg": (0.0, 60.0),
    "still_distance": (0.02, 2.0), "escape_gain": (0.1, 4.0), "escape_angle_deg": (10.0, 180.0),
    "escape_duration": (0.5, 7.5),
}


DEFAULT_RANGES: dict[str, tuple[float, float]] = {
    "alpha_deg": (5.0, 35.0), "beta_deg": (50.0, 88.0), "stall_time": (0.5, 7.0), "kick_duration": (0.5, 7.0),
    "kick_angle_deg": (10.0, 120.0), "drift_gain": (0.0, 1.0), "steer_max_deg": (0.0, 45.0),
    "still_distance": (0.05, 1.0),
}


TUNE_KEYS = {"seed": 0, "generations": 20, "population": 10, "sigma0": 0.25, "trials": 12, "validation": 20,
             "candidates": 3, "time_weight": 0.1, "families": list(T.FAMILIES), "flat_check": True,
             "flat_attitudes": 0, "flat_weight": 2.0}


PICK_KEYS = ("validation", "candidates", "flat_check")  # the final pick only: changing them keeps the generations


class _Randn:
    """CMA-ES's normal draws from a seeded Generator; pickled with the CMA state, so a resumed tune
    draws exactly what an uninterrupted one would."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng([0x74756E65, int(seed)])

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


class TuneConfig:
    """A tune: ``[tune]`` (TUNE_KEYS), ``[trials]`` (TrialSetup), ``[params]`` (name = [lo, hi]) and
    ``[gait]`` (the start and the untuned parameters; default: defaults.toml's)."""

    def __init__(self, data: dict[str, Any], source: str = "<tune>") -> None:
        v.known_keys(data, {"tune", "trials", "params", "gait"}, "top level", source)
        t = v.table(data, "tune", source)
        v.known_keys(t, set(TUNE_KEYS), "tune", source)
        self.raw, self.source = data, source
        self.seed = v.integer(t.get("seed", 0), "tune.seed", 0, 2**31 - 1, source)
        self.generations = v.integer(t.get("generations", TUNE_KEYS["generations"]), "tune.generations", 1, 1000,
                                     source)
        self.population = v.integer(t.get("population", TUNE_KEYS["population"]), "tune.population", 2, 200, source)
        self.sigma0 = v.in_range(t.get("sigma0", TUNE_KEYS["sigma0"]), "tune.sigma0", 0.0, 1.0, lo_open=True,
                                 source=source)
        self.trials = v.integer(t.get("trials", TUNE_KEYS["trials"]), "tune.trials", 1, 1000, source)
        self.validation = v.integer(t.get("validation", TUNE_KEYS["validation"]), "tune.validation", 1, 10_000, source)
        self.candidates = v.integer(t.get("candidates", TUNE_KEYS["candidates"]), "tune.candidates", 1, 1000, source)
        self.flat_check = t.get("flat_check", True)
        if not isinstance(self.flat_check, bool):
            raise v.ConfigError(f"{source}: tune.flat_check = {self.flat_check!r} must be true or false")
        self.flat_attitudes = v.integer(t.get("flat_attitudes", 0), "tune.flat_attitudes", 0, 1000, source)
        self.flat_weight = v.in_range(t.get("flat_weight", 2.0), "tune.flat_weight", 0.0, 100.0, source=source)
        self.time_weight = v.in_range(t.get("time_weight", TUNE_KEYS["time_weight"]), "tune.time_weight", 0.0, 1.0,
                                      source=source)
        fams = t.get("families", TUNE_KEYS["families"])
        if not isinstance(fams, list) or not fams or any(f not in T.FAMILIES for f in fams):
            raise v.ConfigError(f"{source}: tune.families = {fams!r} must be a non-empty list of {list(T.FAMILIES)}")
        self.families = list(dict.fromkeys(fams))
        if self.generations * self.trials > SPLIT_SIZE:
            raise v.ConfigError(f"{source}: tune.generations x tune.trials = {self.generations * self.trials} > "
                                f"{SPLIT_SIZE} tuning seeds")
        tr = v.table(data, "trials", source)
        v.known_keys(tr, set(T.TrialSetup.__dataclass_fields__), "trials", source)
        if "slope_deg" in tr:
            if not isinstance(tr["slope_deg"], list):
                raise v.ConfigError(f"{source}: trials.slope_deg = {tr['slope_deg']!r} must be [lo, hi] degrees")
            tr["slope_deg"] = tuple(tr["slope_deg"])
        try:
            self.setup = T.TrialSetup(**tr)
            self.start = GaitParams.from_dict(v.table(data, "gait", source), source)
        except v.ConfigError as e:
            raise v.ConfigError(e.args[0] if str(e).startswith(source) else f"{source}: {e}") from None
        except (TypeError, ValueError) as e:  # a value of the wrong type that a check did not name
            raise v.ConfigError(f"{source}: [trials]/[gait]: {e}") from None
        self.ranges = self._ranges(data.get("params"), source)

    def _ranges(self, table: Any, source: str) -> dict[str, tuple[float, float]]:
        table = {k: list(r) for k, r in DEFAULT_RANGES.items()} if table is None else table
        v.known_keys(table, set(LIMITS), "params", source)
        if len(table) < 2:  # the cma package needs a dimension >= 2
            raise v.ConfigError(f"{source}: [params] names {len(table)} parameter(s): CMA-ES needs at least 2; name "
                                f"two or more of {', '.join(LIMITS)}")
        out: dict[str, tuple[float, float]] = {}
        for k, r in table.items():
            if not (isinstance(r, list) and len(r) == 2):
                raise v.ConfigError(f"{source}: params.{k} = {r!r} must be [lo, hi]")
            a, b = LIMITS[k]
            lo, hi = (v.in_range(x, f"params.{k}", a, b, source=source) for x in r)
            if not lo < hi:
                raise v.ConfigError(f"{source}: params.{k} = {r!r}: lo must be below hi")
            x0 = getattr(self.start, k)
            if not lo <= x0 <= hi:
                raise v.ConfigError(f"{source}: params.{k} = {r!r} does not contain the start {x0:g} ([gait].{k})")
            out[k] = (lo, hi)
        a_hi = out.get("alpha_deg", (0.0, self.start.alpha_deg))[1]
        b_lo = out.get("beta_deg", (self.start.beta_deg, 0.0))[0]
        if a_hi >= b_lo:
            raise v.ConfigError(f"{source}: the alpha_deg range reaches {a_hi:g} >= beta_deg's low end {b_lo:g}: "
                                "every candidate needs alpha < beta")
        return out

    @classmethod
    def from_toml(cls, file: str | os.PathLike[str]) -> TuneConfig:
        return cls(v.load_toml(file, "tune file"), str(file))

    def digest(self) -> str:
        """What a checkpoint must match to be continued: everything that changes the generations (the
        pick's settings, PICK_KEYS, are checked separately: a new pick reuses the generations)."""
        raw = {**self.raw, "tune": {k: x for k, x in self.raw.get("tune", {}).items() if k not in PICK_KEYS}}
        return hashlib.sha256(json.dumps(raw, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def pick(self) -> dict[str, Any]:
        return {"validation": self.validation, "candidates": self.candidates, "flat_check": self.flat_check}

    def encode(self, p: GaitParams) -> list[float]:
        return [(getattr(p, k) - lo) / (hi - lo) for k, (lo, hi) in self.ranges.items()]

    def decode(self, x: Any) -> GaitParams:
        d = self.start.to_dict()
        for xi, (k, (lo, hi)) in zip(x, self.ranges.items(), strict=True):
            d[k] = round(lo + (hi - lo) * min(1.0, max(0.0, float(xi))), 6)
        return GaitParams.from_dict(d)


def _objectives(rows: list[list[dict[str, Any]]], cfg: TuneConfig) -> list[float]:
    return [float(np.mean([T.trial_objective(r, cfg.setup.timeout, cfg.time_weight) for r in rs])) for rs in rows]


def _bar(total: int, initial: int, progress: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc="tune", unit="trial", disable=not progress, smoothing=0.05)


def tune(config: TuneConfig, out: str | os.PathLike[str], jobs: int = 0, executor: str = "local",
         address: str | None = None, progress: bool = True, test: int = 0,
         test_plants: tuple[str, ...] = ("prototype",)) -> dict[str, Any]:
    """Run (or continue) the tune in ``out``; with ``test`` > 0 also the held-out test (start vs tuned on
    ``test`` test seeds per family on each of ``test_plants``). Returns tune.json's content."""
    try:
        import cma
    except ImportError:
        raise v.ConfigError("echinus tune needs the cma package: pip install 'echinus[tune]'") from None

    outp = files.check_out_dir(out, outputs=("gait.toml", "tune.json", "objective.png", "checkpoint.pkl", "tune.toml"))
    jobs = cores.jobs(jobs)
    test = v.integer(test, "--test", 0, SPLIT_SIZE)
    for plant in test_plants:
        if plant not in (*T.PLANTS, "flat"):
            raise v.ConfigError(f"--test-plants: {plant!r} is unknown; allowed: {', '.join(T.PLANTS)}, flat")
    ck = outp / "checkpoint.pkl"
    if ck.exists():
        state = files.read_pickle(ck, "tune checkpoint")
        if not isinstance(state, dict) or not {"digest", "es", "history", "final"} <= set(state):
            raise v.ConfigError(f"{ck}: not a tune checkpoint; remove it to start again")
        if state["digest"] != config.digest():
            raise v.ConfigError(f"--out {outp}: holds a tune of another config ({ck}); use another folder or "
                                "remove it")
    else:
        es = cma.CMAEvolutionStrategy(config.encode(config.start), config.sigma0, {
            "popsize": config.population, "bounds": [0.0, 1.0], "randn": _Randn(config.seed), "verbose": -9})
        state = {"digest": config.digest(), "es": es, "history": [], "final": None}
    files.write_text(outp / "tune.toml", _toml_text(config.raw))
    per_gen = config.population * config.trials * len(config.families)
    total = config.generations * per_gen + (config.candidates + 2) * config.validation * len(config.families)
    with T.held_executor(executor, address) as executor:  # one Ray for the whole tune
        with _bar(total, len(state["history"]) * per_gen, progress) as bar:
            while len(state["history"]) < config.generations:
                g = len(state["history"])
                es = state["es"]
                xs = es.ask()
                gaits = [config.decode(x) for x in xs]
                trials = T.trial_list(config.families, "tuning", config.trials, g * config.trials, purpose="tune")
                rows = T.evaluate(gaits, trials, config.setup, jobs, executor, address, bar)
                f = _objectives(rows, config)
                flat = [_flat_penalty(gi, g, config) for gi in gaits] if config.flat_attitudes else [0.0] * len(f)
                f = [fi - pi for fi, pi in zip(f, flat, strict=True)]
                es.tell(xs, [-fi for fi in f])  # cma minimises
                b = int(np.argmax(f))
                state["history"].append({
                    "generation": g, "seeds": [trials[0][1], trials[-1][1]], "objective_best": f[b],
                    "objective_mean": float(np.mean(f)), "reached_best": _rate(rows[b]),
                    "params_best": gaits[b].to_dict(), "params_mean": config.decode(es.mean).to_dict(),
                    "sigma": float(es.sigma), "objectives": f, "flat_penalties": flat})
                _checkpoint(ck, state)
            if state["final"] is None or state["final"].get("pick") != config.pick():
                state["final"] = _validate(state, config, jobs, executor, address, bar)
                _checkpoint(ck, state)
        result = _write(outp, config, state)
        if test > 0:
            result["test"] = held_out(outp, config, test, test_plants, jobs, executor, address, progress)
    return result


def _rate(rows: list[dict[str, Any]]) -> float:
    return sum(r["outcome"] == "reached" for r in rows) / max(1, len(rows))


def _checkpoint(path: FsPath, state: dict[str, Any]) -> None:
    with files.atomic_open(path, "wb") as f:
        pickle.dump(state, f)


def _validate(state: dict[str, Any], cfg: TuneConfig, jobs: int, executor: Any, address: str | None,
              bar: Any) -> dict[str, Any]:
    """The start, the CMA mean and the best of each of the last ``candidates`` generations on the
    validation seeds; the best mean objective there wins (the start on a tie: no change without gain).
    With ``flat_check``, a candidate that succeeds in fewer of the 400 flat-ground starts (docs/gait.md)
    than the start is out: a tune must not cost the flat ground."""
    hist = state["history"]
    cands = [("start", cfg.start), ("cma mean", cfg.decode(state["es"].mean))]
    cands += [(f"best of generation {h['generation']}", GaitParams.from_dict(h["params_best"]))
              for h in hist[-cfg.candidates:]]
    trials = T.trial_list(cfg.families, "validation", cfg.validation, 0, purpose="tune")
    rows = T.evaluate([c for _, c in cands], trials, cfg.setup, jobs, executor, address, bar)
    f = _objectives(rows, cfg)
    flat = [_flat_successes(c) for _, c in cands] if cfg.flat_check else [0] * len(cands)
    ok = [k >= flat[0] for k in flat]
    best = max((i for i in range(len(cands)) if ok[i]), key=lambda i: (f[i], -i))
    return {"seeds": [trials[0][1], trials[-1][1]], "trials": len(trials), "pick": cfg.pick(),
            "candidates": [{"name": n, "params": c.to_dict(), "objective": fi, "reached": _rate(rs),
                            **({"flat_successes": k, "flat_starts": 400} if cfg.flat_check else {})}
                           for (n, c), fi, rs, k in zip(cands, f, rows, flat, strict=True)],
            "chosen": cands[best][0], "params": cands[best][1].to_dict(), "objective": f[best]}


def _toml_text(data: dict[str, Any]) -> str:
    import tomli_w

    return tomli_w.dumps(data)


def gait_toml(params: GaitParams, note: str) -> str:
    """A ``[gait]`` table with every parameter of the law, with a comment saying where it came from."""
    head = "".join(f"# {line}\n" for line in note.splitlines())
    return head + _toml_text({"gait": params.to_dict()})


def _write(outp: FsPath, cfg: TuneConfig, state: dict[str, Any]) -> dict[str, Any]:
    fin, hist = state["final"], state["history"]
    tuned = GaitParams.from_dict(fin["params"])
    won = next(c for c in fin["candidates"] if c["name"] == fin["chosen"])
    note = (f"echinus tune {cfg.source}: {len(hist)} generations x {cfg.population} candidates x "
            f"{cfg.trials * len(cfg.families)} tuning trials ({', '.join(cfg.families)}) on the {cfg.setup.plant} "
            f"plant;\nchosen on {fin['trials']} validation trials: {fin['chosen']} (objective {fin['objective']:.4f}, "
            f"reached {100 * won['reached']:.0f} %).\n"
            "Use: echinus run --config THIS; echinus reproduce --gait THIS; tools/gen_defaults.py --gait THIS")
    result = {"config": cfg.raw, "source": cfg.source, "setup": T.setup_dict(cfg.setup),
              "ranges": {k: list(r) for k, r in cfg.ranges.items()}, "history": hist, "validation": fin,
              "gait": tuned.to_dict()}
    with files.staged_dir(outp, owned=("gait.toml", "tune.json", "objective.png")) as d:  # replaced together
        files.write_text(d / "gait.toml", gait_toml(tuned, note))
        files.write_json(d / "tune.json", result)
        plot_search(d / "objective.png", hist, fin)
    return result


def held_out(outp: FsPath, cfg: TuneConfig, per_family: int, plants: tuple[str, ...], jobs: int,
             executor: Any = "local", address: str | None = None, progress: bool = True) -> dict[str, Any]:
    """Start vs tuned on the first ``per_family`` test seeds of each family, on each plant: success
    rates with Wilson 95 % intervals, in ``test-PLANT.json`` (one file per plant, so plants can be run
    with different counts) and ``test.md`` (every test-*.json in the folder)."""
    import dataclasses

    tuned = load_gait(outp / "gait.toml")
    trials = T.trial_list(cfg.families, "test", per_family)
    res: dict[str, Any] = {}
    for plant in plants:
        if plant == "flat":
            res[plant] = _flat(cfg.start, tuned)
            files.write_json(outp / "test-flat.json", res[plant])
            continue
        setup = dataclasses.replace(cfg.setup, plant=plant)
        with _bar(2 * len(trials), 0, progress) as bar:
            rows = T.evaluate([cfg.start, tuned], trials, setup, jobs, executor, address, bar)
        res[plant] = {"seeds": [trials[0][1], trials[-1][1]], "per_family": per_family,
                      **{name: {"gait": g.to_dict(), "summary": T.summarize(rs), "rows": rs}
                         for name, g, rs in zip(("start", "tuned"), (cfg.start, tuned), rows, strict=True)}}
        files.write_json(outp / f"test-{plant}.json", res[plant])
    lines = ["| plant | gait | family | reached (95 % Wilson CI) | outcomes | median time [s] |",
             "|---|---|---|---|---|---|"]
    for path in sorted(outp.glob("test-*.json")):
        d = v.load_json(path, "test result")
        plant = path.stem[len("test-"):]
        if plant == "flat":
            lines += [f"| flat, {d['starts']} omnidirectional starts | {n} | - | {d[n]['text']} | - | "
                      f"{d[n]['median_time_s']:.0f} |" for n in ("start", "tuned")]
            continue
        for name in ("start", "tuned"):
            lines += [f"| {plant} | {name} | {s['family']} | {s['text']} | {s['outcomes']} | "
                      f"{s['median_time_s'] if s['median_time_s'] is not None else float('nan'):.0f} |"
                      for s in d[name]["summary"]]
    files.write_text(outp / "test.md", "\n".join(lines) + "\n")
    return res


def _flat_run(g: GaitParams) -> Any:
    """The flat-ground check of docs/gait.md: 50 random attitudes x 8 headings, 1 m within 15 % sideways
    in 60 s (the default gait: 400 of 400)."""
    from echinus.eval.omni import omni_trials

    return omni_trials(g, n_attitudes=50, n_headings=8, seed=0)


def _flat_successes(g: GaitParams) -> int:
    return int(np.sum(_flat_run(g).success))


def _flat_penalty(g: GaitParams, generation: int, cfg: TuneConfig) -> float:
    """flat_weight x the failed fraction of flat_attitudes x 8 flat-ground starts, their attitudes drawn
    fresh for each generation (seed generation + 1; the final check's 400 use seed 0)."""
    from echinus.eval.omni import omni_trials

    r = omni_trials(g, n_attitudes=cfg.flat_attitudes, n_headings=8, seed=generation + 1)
    return float(cfg.flat_weight * (1.0 - np.mean(r.success)))


def _flat(start: GaitParams, tuned: GaitParams) -> dict[str, Any]:
    """The flat-ground check for start and tuned."""
    from echinus.eval.stats import format_rate

    out: dict[str, Any] = {"starts": 400}
    for name, g in (("start", start), ("tuned", tuned)):
        r = _flat_run(g)
        k = int(np.sum(r.success))
        out[name] = {"successes": k, "text": format_rate(k, len(r.success)),
                     "median_time_s": float(np.nanmedian(r.t_goal)) if np.any(r.success) else float("nan")}
    return out


__all__ = ["DEFAULT_RANGES", "LIMITS", "TuneConfig", "gait_toml", "held_out", "tune"]
