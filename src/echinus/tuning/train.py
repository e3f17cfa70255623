"""``echinus train TRAIN.toml --out DIR``: CMA-ES over the learned policy (docs/learning.md).

Each generation CMA-ES (the ``cma`` package, its normal draws from a seeded Generator pickled with it)
proposes ``population`` policy vectors around the start (default: the law itself, w_law = 1); each runs the
same fresh batch of tuning-seed trials of the current curriculum stage (``[[stage]]``: families and
difficulty, from generation ``from`` on) on the compiled loop; its objective is the mean of
``tune_trials.trial_objective`` (reached = 1 + time_weight x (1 - t / timeout), else the completion).
The state is checkpointed atomically after every generation (``DIR/checkpoint.pkl``): the same command
continues an interrupted training bit for bit (and a larger ``train.generations`` extends it); a checkpoint of
another config is refused. After the last
generation the start, the CMA mean and the best of each of the last ``candidates`` generations run on
validation seeds of the last stage; the best there is the result.

Outputs: ``policy.toml`` (``run --policy``), ``train.json`` (history, validation), ``learning_curve.png``,
``train.toml`` (the config as read).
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
from echinus.control.policy import NB, PolicyParams, save_policy
from echinus.eval.plots import plot_search
from echinus.tuning import policy_trials as P
from echinus.tuning import tune_trials as TT
from echinus.util import cores, files
from echinus.util import validation as v
from echinus.util.seeds import SPLIT_SIZE

TRAIN_KEYS = {"seed": 0, "generations": 20, "population": 12, "sigma0": 0.2, "trials": 4, "validation": 8,
              "candidates": 3, "time_weight": 0.5, "free": ["w_law", "gain", "a", "b", "mix"], "guard_p": 0.2,
              "baseline": False}
BLOCKS = ("w_law", "gain", "a", "b", "mix")  # PolicyParams.blocks()
ROW_BLOCKS = ("a", "b", "mix")  # blocks with one row per signal (train.free "a.lateral")
TRIAL_KEYS = {"plant": "prototype", "timeout": 300.0, "stuck_time": 30.0}
STAGE_KEYS = {"from", "families", "boards_max_height", "slope_deg", "dead_at"}
# The final pick only, or more generations of the same run: changing them keeps the generations done.
PICK_KEYS = ("validation", "candidates", "generations", "guard_p")


class _Randn:
    """CMA-ES's normal draws from a seeded Generator (pickled with the CMA state: resume = no interruption)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng([0x7472_6169, int(seed)])

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


class TrainConfig:
    """A training: ``[train]`` (TRAIN_KEYS), ``[trials]`` (plant, timeout, stuck_time), ``[[stage]]`` (the
    curriculum), ``[policy]`` (the start and its signals; default the law) and ``[gait]`` (the law under it)."""

    def __init__(self, data: dict[str, Any], source: str = "<train>") -> None:
        v.known_keys(data, {"train", "trials", "stage", "policy", "gait"}, "top level", source)
        self.raw, self.source = data, source
        t = dict(data.get("train", {}))
        v.known_keys(t, set(TRAIN_KEYS), "train", source)
        g = {**TRAIN_KEYS, **t}
        self.seed = v.integer(g["seed"], "train.seed", 0, 2**31 - 1, source)
        self.generations = v.integer(g["generations"], "train.generations", 1, 10_000, source)
        self.population = v.integer(g["population"], "train.population", 2, 1000, source)
        self.sigma0 = v.in_range(g["sigma0"], "train.sigma0", 0.0, 10.0, lo_open=True, source=source)
        self.trials = v.integer(g["trials"], "train.trials", 1, 1000, source)
        self.validation = self._validation(g["validation"], source)
        self.guard_p = v.in_range(g["guard_p"], "train.guard_p", 0.0, 1.0, source=source)
        if not isinstance(g["baseline"], bool):
            raise v.ConfigError(f"{source}: train.baseline = {g['baseline']!r} must be true or false")
        self.baseline = g["baseline"]
        free = g["free"]
        if (not isinstance(free, list) or not free or len(set(free)) != len(free)
                or any(not isinstance(k, str) or k.split(".")[0] not in BLOCKS for k in free)):
            raise v.ConfigError(f"{source}: train.free = {free!r} must be a non-empty list of distinct names of "
                                f"{', '.join(BLOCKS)} (or a, b, mix with one signal: \"a.lateral\")")
        self.free = tuple(free)
        self.candidates = v.integer(g["candidates"], "train.candidates", 1, 1000, source)
        self.time_weight = v.in_range(g["time_weight"], "train.time_weight", 0.0, 10.0, source=source)
        if self.generations * self.trials > SPLIT_SIZE:
            raise v.ConfigError(f"{source}: train.generations x train.trials = {self.generations * self.trials} > "
                                f"{SPLIT_SIZE} tuning seeds")
        tr = dict(data.get("trials", {}))
        v.known_keys(tr, set(TRIAL_KEYS), "trials", source)
        tr = {**TRIAL_KEYS, **tr}
        if tr["plant"] not in TT.PLANTS:
            raise v.ConfigError(f"{source}: trials.plant = {tr['plant']!r} is unknown; allowed: {', '.join(TT.PLANTS)}")
        self.plant = str(tr["plant"])
        self.timeout = v.in_range(tr["timeout"], "trials.timeout", 1.0, 3600.0, source=source, unit="s")
        self.stuck_time = v.in_range(tr["stuck_time"], "trials.stuck_time", 1.0, 3600.0, source=source, unit="s")
        stages = data.get("stage", [{"from": 0}])
        if not isinstance(stages, list) or not stages:
            raise v.ConfigError(f"{source}: [[stage]] must be a non-empty array of tables")
        self.stages: list[tuple[int, P.Difficulty]] = []
        for i, st in enumerate(stages):
            if not isinstance(st, dict):
                raise v.ConfigError(f"{source}: stage {i} must be a table")
            v.known_keys(st, STAGE_KEYS, f"stage[{i}]", source)
            at = v.integer(st.get("from", 0), f"stage[{i}].from", 0, self.generations - 1, source)
            if (i == 0 and at != 0) or (i > 0 and at <= self.stages[-1][0]):
                raise v.ConfigError(f"{source}: stage[{i}].from = {at}: the first stage starts at 0, each later one "
                                    "after the previous")
            kw: dict[str, Any] = {k: (tuple(x) if isinstance(x, list) else x) for k, x in st.items() if k != "from"}
            try:
                self.stages.append((at, P.Difficulty(**kw)))
            except (v.ConfigError, TypeError) as e:
                raise v.ConfigError(f"{source}: stage[{i}]: {e}") from None
        try:
            gait = GaitParams.from_dict(dict(data.get("gait", {})), source)
            self.start = PolicyParams.from_dict({"policy": dict(data.get("policy", {})), "gait": gait.to_dict()},
                                                source)
        except v.ConfigError as e:
            raise v.ConfigError(e.args[0] if str(e).startswith(source) else f"{source}: {e}") from None
        for k in self.free:  # a row of one signal: "a.lateral" moves that signal's 16 numbers of a
            blk, _, sig = k.partition(".")
            if sig and (blk not in ROW_BLOCKS or sig not in self.start.signals or blk in self.free):
                raise v.ConfigError(f"{source}: train.free = {list(self.free)!r}: {k!r} must name a row of "
                                    f"{', '.join(ROW_BLOCKS)} of a signal of policy.signals "
                                    f"{list(self.start.signals)} whose whole block is not also free")

    @staticmethod
    def _validation(x: Any, source: str) -> dict[str, int] | int:
        """``train.validation``: seeds per family of the last stage, or a table family -> seeds."""
        if not isinstance(x, dict):
            return v.integer(x, "train.validation", 1, SPLIT_SIZE, source)
        if not x:
            raise v.ConfigError(f"{source}: train.validation must name at least one family")
        for f in x:
            if f not in P.FAMILIES:
                raise v.ConfigError(f"{source}: train.validation.{f}: unknown family; allowed: {', '.join(P.FAMILIES)}")
        return {f: v.integer(n, f"train.validation.{f}", 1, SPLIT_SIZE, source) for f, n in x.items()}

    def free_index(self) -> np.ndarray:
        """The positions in the policy vector that CMA-ES moves (``train.free``); the others stay the start's."""
        bl, idx = self.start.blocks(), np.arange(self.start.size)
        out = []
        for k in BLOCKS:
            if k in self.free:
                out.append(idx[bl[k]])
                continue
            per = 1 if k == "mix" else NB  # numbers per signal row of the block
            for g, sig in enumerate(self.start.signals):
                if f"{k}.{sig}" in self.free:
                    out.append(idx[bl[k]][g * per:(g + 1) * per])
        return np.concatenate(out)

    def full_vector(self, x: Any) -> np.ndarray:
        out = self.start.vector()
        out[self.free_index()] = np.asarray(x, dtype=np.float64)
        return out

    def validation_trials(self) -> list[tuple[str, int]]:
        """(family, seed) of the final pick: validation seeds (20000-29999), interleaved by seed."""
        val = self.validation
        if isinstance(val, int):
            return P.trial_list(self.stages[-1][1].families, "validation", val, 0, purpose="tune")
        per = {f: P.trial_list((f,), "validation", n, 0, purpose="tune") for f, n in val.items()}
        return [t for i in range(max(val.values())) for f in val for t in per[f][i:i + 1]]

    @classmethod
    def from_toml(cls, file: str | os.PathLike[str]) -> TrainConfig:
        return cls(v.load_toml(file, "training file"), str(file))

    def stage(self, generation: int) -> P.Difficulty:
        return [d for at, d in self.stages if at <= generation][-1]

    def digest(self) -> str:
        """What a checkpoint must match to be continued (the pick's keys excluded)."""
        raw = {**self.raw, "train": {k: x for k, x in self.raw.get("train", {}).items() if k not in PICK_KEYS}}
        return hashlib.sha256(json.dumps(raw, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def pick(self) -> dict[str, Any]:
        return {"validation": self.validation, "candidates": self.candidates, "generations": self.generations,
                "guard_p": self.guard_p}


OUTPUTS = ("policy.toml", "train.json", "learning_curve.png")  # what a finished training writes


def objectives(rows: list[list[dict[str, Any]]], timeout: float, time_weight: float) -> list[float]:
    return [float(np.mean([TT.trial_objective(r, timeout, time_weight) for r in rs])) for rs in rows]


def _rate(rows: list[dict[str, Any]]) -> float:
    return sum(r["outcome"] == "reached" for r in rows) / max(1, len(rows))


def _checkpoint(path: FsPath, state: dict[str, Any]) -> None:
    with files.atomic_open(path, "wb") as f:
        pickle.dump(state, f)


def train(config: TrainConfig, out: str | os.PathLike[str], jobs: int | None = None, executor: str = "local",
          address: str | None = None, progress: bool = True, stop_after: int | None = None) -> dict[str, Any]:
    """Run (or continue) the training in ``out``; returns train.json's content. ``stop_after``: stop once
    that many generations are done (a checkpoint, no outputs: tests of the resume)."""
    try:
        import cma
    except ImportError:
        raise v.ConfigError("echinus train needs the cma package: pip install 'echinus[tune]'") from None
    from tqdm import tqdm

    outp = files.check_out_dir(out, outputs=(*OUTPUTS, "checkpoint.pkl", "train.toml"))
    jobs = cores.jobs(jobs)
    ck = outp / "checkpoint.pkl"
    if ck.exists():
        state = files.read_pickle(ck, "training checkpoint")
        if state.get("digest") != config.digest():
            raise v.ConfigError(f"--out {outp}: {ck} is a checkpoint of another training config; resuming needs "
                                "the same TRAIN.toml (only train.generations (more), train.validation and "
                                "train.candidates may change): use another folder or remove it")
        if len(state["history"]) > config.generations:
            raise v.ConfigError(f"--out {outp}: its checkpoint has {len(state['history'])} generations, more than "
                                f"train.generations = {config.generations}; a training can be extended, not cut")
    else:
        es = cma.CMAEvolutionStrategy(config.start.vector()[config.free_index()], config.sigma0, {
            "popsize": config.population, "randn": _Randn(config.seed), "verbose": -9})
        state = {"digest": config.digest(), "es": es, "history": [], "final": None}
    files.write_text(outp / "train.toml", _toml_text(config.raw))
    start = config.start
    with TT.held_executor(executor, address) as executor:  # one Ray for the whole training
        with tqdm(total=config.generations, initial=len(state["history"]), desc="train", unit="gen",
                  disable=not progress) as bar:
            while len(state["history"]) < config.generations:
                if stop_after is not None and len(state["history"]) >= stop_after:
                    return {"stopped": len(state["history"])}
                g = len(state["history"])
                es = state["es"]
                xs = es.ask()
                pols: list[PolicyParams | None] = [start.with_vector(config.full_vector(x)) for x in xs]
                if config.baseline:
                    pols.append(None)  # the law underneath on the same trials: the learning curve's reference
                diff = config.stage(g)
                trials = P.trial_list(diff.families, "tuning", config.trials, g * config.trials, purpose="tune")
                rows = P.evaluate(pols, trials, diff, config.plant, config.timeout, config.stuck_time, jobs, executor,
                                  address, gait=start.gait)
                f = objectives(rows, config.timeout, config.time_weight)
                ref = {"law_objective": f.pop(), "law_reached": _rate(rows.pop())} if config.baseline else {}
                es.tell(xs, [-fi for fi in f])  # cma minimises
                b = int(np.argmax(f))
                state["history"].append({
                    "generation": g, "families": list(diff.families), "seeds": [trials[0][1], trials[-1][1]],
                    "objective_best": f[b], "objective_mean": float(np.mean(f)), "reached_best": _rate(rows[b]),
                    "reached_mean": float(np.mean([_rate(r) for r in rows])),
                    "vector_best": [float(t) for t in config.full_vector(xs[b])],
                    "vector_mean": [float(t) for t in config.full_vector(es.mean)], "sigma": float(es.sigma),
                    "objectives": f, **ref})
                _checkpoint(ck, state)
                bar.update(1)
                bar.set_postfix(best=f"{f[b]:.3f}", mean=f"{np.mean(f):.3f}", reached=f"{_rate(rows[b]):.2f}")
            if state["final"] is None or state["final"].get("pick") != config.pick():
                state["final"] = _validate(state, config, jobs, executor, address)
                _checkpoint(ck, state)
        return _write(outp, config, state)


def _validate(state: dict[str, Any], cfg: TrainConfig, jobs: int, executor: Any,
              address: str | None) -> dict[str, Any]:
    """The pick, paired against the law underneath on validation seeds: the start, the CMA mean and the best
    and mean of each of the last ``candidates`` generations (``pick``)."""
    hist = state["history"]
    cands = [("start", cfg.start.vector()), ("cma mean", cfg.full_vector(state["es"].mean))]
    for h in hist[-cfg.candidates:]:
        cands += [(f"best of generation {h['generation']}", np.asarray(h["vector_best"])),
                  (f"mean of generation {h['generation']}", np.asarray(h["vector_mean"]))]
    trials = cfg.validation_trials()
    pols: list[PolicyParams | None] = [None, *(cfg.start.with_vector(x) for _, x in cands)]
    rows = P.evaluate(pols, trials, cfg.stages[-1][1], cfg.plant, cfg.timeout, cfg.stuck_time, jobs, executor,
                      address, gait=cfg.start.gait)
    x = np.zeros(cfg.start.size)
    x[0] = 1.0  # w_law = 1, all else 0: the law; with the start's settings (a "start" row needs its window)
    law = cfg.start.with_vector(x)
    out = pick(rows[0], [(n, [float(t) for t in x], rs) for (n, x), rs in zip(cands, rows[1:], strict=True)],
               [float(t) for t in law.vector()], cfg.timeout, cfg.time_weight, cfg.guard_p)
    return {"seeds": [min(s for _, s in trials), max(s for _, s in trials)], "trials": len(trials),
            "pick": cfg.pick(), **out}


def pick(law_rows: list[dict[str, Any]], cands: list[tuple[str, list[float], list[dict[str, Any]]]],
         law_vector: list[float], timeout: float, time_weight: float, guard_p: float) -> dict[str, Any]:
    """The final pick from paired validation rows (the same trials in the same order for the law and every
    candidate): a candidate is out if on any family it loses more trials to the law than it gains with
    exact McNemar p < ``guard_p``; of the rest the best mean objective wins, the law itself (``law_vector``)
    on a tie and when none is left."""
    from echinus.eval.stats import mcnemar

    fams = list(dict.fromkeys(r["family"] for r in law_rows))

    def per_family(rs: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
        out = {}
        for fam in fams:
            mine = [r for r in rs if r["family"] == fam]
            base = [r for r in law_rows if r["family"] == fam]
            gained, lost, p = mcnemar([r["outcome"] == "reached" for r in base],
                                      [r["outcome"] == "reached" for r in mine])
            out[fam] = {"trials": len(mine), "reached": _rate(mine), "law_reached": _rate(base),
                        "objective": objectives([mine], timeout, time_weight)[0],
                        "law_objective": objectives([base], timeout, time_weight)[0],
                        "gained": gained, "lost": lost, "p": p, "worse": lost > gained and p < guard_p}
        return out

    f0 = objectives([law_rows], timeout, time_weight)[0]
    table: list[dict[str, Any]] = []
    for name, x, rs in cands:
        fam = per_family(rs)
        table.append({"name": name, "vector": x, "objective": objectives([rs], timeout, time_weight)[0],
                      "reached": _rate(rs), "families": fam, "passed": not any(d["worse"] for d in fam.values())})
    best: dict[str, Any] = {"name": "law", "vector": law_vector, "objective": f0}
    for c in table:
        if c["passed"] and c["objective"] > best["objective"]:
            best = c
    return {"families": {fam: sum(r["family"] == fam for r in law_rows) for fam in fams},
            "law": {"objective": f0, "reached": _rate(law_rows)}, "candidates": table,
            "chosen": best["name"], "vector": best["vector"], "objective": best["objective"]}


def _toml_text(data: dict[str, Any]) -> str:
    import tomli_w

    return tomli_w.dumps(data)


def _write(outp: FsPath, cfg: TrainConfig, state: dict[str, Any]) -> dict[str, Any]:
    fin, hist = state["final"], state["history"]
    pol = cfg.start.with_vector(fin["vector"])
    won = next((c for c in fin["candidates"] if c["name"] == fin["chosen"]), fin.get("law"))
    meta = {
        "source": f"echinus train {cfg.source}", "generations": len(hist), "population": cfg.population,
        "validation_trials": fin["trials"],
        "plant": cfg.plant, "chosen": fin["chosen"], "validation_objective": fin["objective"],
        "validation_reached": won["reached"], "validation_seeds": fin["seeds"]}
    result = {"config": cfg.raw, "source": cfg.source, "history": hist, "validation": fin,
              "policy": pol.to_dict()}
    with files.staged_dir(outp, owned=OUTPUTS) as d:  # replaced together
        save_policy(d / "policy.toml", pol, meta)
        files.write_json(d / "train.json", result)
        plot_search(d / "learning_curve.png", hist, fin, stage_key="families")
    return result


__all__ = ["TrainConfig", "objectives", "pick", "train"]
