"""Does PPO on the Gymnasium env learn what `echinus train` learns, per CPU second, as well as CMA-ES? (a study)

    nice python studies/ppo_vs_es.py es --jobs 2                  # CMA-ES: `echinus train` generation by generation
    nice python studies/ppo_vs_es.py ppo --mode legs              # PPO for the CPU seconds es.json used
    nice python studies/ppo_vs_es.py ppo --mode law               # PPO through the law's (alpha, beta)
    nice python studies/ppo_vs_es.py report                       # both curves, the held-out table, the figure
    python studies/ppo_vs_es.py ppo --budget 20 --val 1 --out /tmp/x   # a seconds-long smoke run

The task is `echinus train`'s (echinus.tuning.train, policy_trials, examples/train-quick.toml): the 3 m line
on the prototype plant, the families flat and boards in a curriculum (piles <= 0.1 m for the first
``STAGE2_AT`` generations, then <= 0.2 m), tuning seeds (10000-, echinus.util.seeds) for the training, and
its objective, tune_trials.trial_objective (reached: 1 + time_weight x (1 - t / timeout), else the
completion; timeout 150 s, stuck = < 5 cm of progress in 30 s, time_weight 1). Two arms, each one process:

- ``es``: `echinus train` (CMA-ES over the policy's 98 numbers from the law, population 10, 3 tuning seeds a
  family a generation) run one generation a call (its checkpoint resumes bit for bit), the process CPU time
  (threads and scoring workers included) recorded after each; its own final pick on validation seeds too.
- ``ppo``: stable-baselines3's PPO (MlpPolicy 64-64, torch on 1 thread) on ``EchinusVectorEnv`` (2 robots on
  one thread) whose episodes ARE those trials (``scenario=``: terrain, prototype plant and start state of a
  tuning seed, the next seed each episode, the same curriculum switched at the same share of the budget;
  ``RouteTask(length=3, max_time=150, stuck_time=30)``), for the CPU seconds the es arm used. ``--mode legs``:
  the env as an RL user gets it (9 observations, 12 leg speeds every 0.05 s, the env's reward). ``--mode law``:
  ``EchinusEnv(action_mode="law")`` x 2 (SB3's DummyVecEnv): the action is the paper's law's (alpha, beta) every
  0.05 s, the law (gait.hpp, 100 Hz) rolling towards the tracker's heading: PPO on top of the law.

Both curves are the objective on the same validation seeds (``--val`` a family from 20050) against training
CPU seconds: es = the CMA mean after each generation (the start, the law, at 0 s), through the compiled closed
loop as `train` scores it; ppo = the policy (deterministic) after each PPO update, through the env on the same
terrains, plants and start states, scored by the same formula on the true progress. ``report`` adds the
held-out comparison on more validation seeds (``--held`` a family from 20100): the law, the es arm's
pick, PPO's last policy. Outputs in docs/results/ppo_vs_es/ (es.json, ppo_legs.json, ppo_vs_es.json,
ppo_vs_es.png); written up in docs/learning.md, "Side by side with PPO". Needs the ``rl`` extra
(stable-baselines3, torch) for ``ppo``.
"""

from __future__ import annotations

import argparse
import resource
import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from echinus.eval.experiments.common import SPEC
from echinus.model.terrain import Terrain
from echinus.tuning import policy_trials as P
from echinus.tuning import tune_trials as TT
from echinus.util import files
from echinus.util.seeds import seeds

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "ppo_vs_es"  # the default --out
TIMEOUT, STUCK, TIME_WEIGHT, LENGTH = 150.0, 30.0, 1.0, 3.0
FAMILIES = ("flat", "boards")
STAGE2_AT = 5  # the generation from which boards go up to 0.2 m (train-quick's curriculum, flat + boards only)
STAGES = (P.Difficulty(FAMILIES, boards_max_height=0.1), P.Difficulty(FAMILIES, boards_max_height=0.2))
VAL_START, HELD_START = 50, 100  # validation seeds 20050.. for the curves, 20100.. held out (train picks on 20000..)


def cpu_seconds() -> float:
    """This process's CPU time [s], its threads and its finished child processes (scoring workers) included."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def load() -> str:
    return "load average " + " ".join(f"{x:.1f}" for x in __import__("os").getloadavg())


def train_config(generations: int) -> dict[str, Any]:
    """The es arm's training file (examples/train-quick.toml with flat + boards in both stages)."""
    return {"train": {"seed": 0, "generations": generations, "population": 10, "sigma0": 0.15, "trials": 3,
                      "validation": 6, "candidates": 3, "time_weight": TIME_WEIGHT},
            "trials": {"plant": "prototype", "timeout": TIMEOUT, "stuck_time": STUCK},
            "stage": [{"from": 0, "families": list(FAMILIES), "boards_max_height": 0.1},
                      {"from": STAGE2_AT, "families": list(FAMILIES), "boards_max_height": 0.2}][
                :1 if generations <= STAGE2_AT else 2],
            "policy": {"signals": ["one", "uphill", "stall"], "w_law": 1.0, "gain": 0.0}}


# ---------------------------------------------------------------- the trials as env episodes
def trial_world(family: str, seed: int, diff: P.Difficulty) -> tuple[Any, Terrain]:
    """The plant (a prototype SimPlant: a World) and terrain of `train`'s trial (family, seed), in the closed
    loop's start state (resting upright under the route's start, loop._start)."""
    sp, _ = P.trial_spec(None, family, seed, diff, "prototype", TIMEOUT, STUCK)
    plant = sp.plant
    terrain = getattr(plant, "terrain", None) or Terrain.flat()
    init = dict(sp.initial or {})
    init.setdefault("position", (0.0, 0.0, terrain.ground_height(0.0, 0.0) + SPEC.rest_height()))
    plant.reset(**init)
    return plant, terrain


class Trials:
    """The env's scenario: `train`'s trials in order, (flat, s), (boards, s), (flat, s + 1), ... over tuning
    seeds from ``start``; ``diff`` is the curriculum stage, switched from outside. With ``fixed`` (a list of
    (family, seed)) those instead, in order, then the last one again (evaluation: only the first episodes count)."""

    def __init__(self, diff: P.Difficulty, start: int = 0, fixed: Sequence[tuple[str, int]] | None = None) -> None:
        self.diff, self.next, self.fixed, self.handed = diff, int(start), list(fixed or []), 0

    def __call__(self, rng: np.random.Generator) -> tuple[Any, Terrain]:
        if self.fixed:
            fam, s = self.fixed[min(self.handed, len(self.fixed) - 1)]
        else:
            fam = FAMILIES[self.handed % len(FAMILIES)]
            s = seeds("tuning", 1, self.next + self.handed // len(FAMILIES), purpose="tune")[0]
        self.handed += 1
        return trial_world(fam, s, self.diff)


def make_env(num_envs: int, scenario: Trials, same_step: bool = True) -> Any:
    from echinus.envs import EchinusVectorEnv, RouteTask

    task = RouteTask(length=LENGTH, max_time=TIMEOUT, stuck_time=STUCK)
    return EchinusVectorEnv(num_envs, task=task, robot=SPEC, settle=0.0, threads=1, scenario=scenario,
                            autoreset_mode="same_step" if same_step else "next_step")


def law_env(scenario: Trials) -> Any:
    """The single env in law mode (its (alpha, beta) every 0.05 s, the gait law at 100 Hz towards psi_d) on
    the trials: SB3's Monitor over it, for the episode returns."""
    from stable_baselines3.common.monitor import Monitor

    from echinus.envs import EchinusEnv, RouteTask

    task = RouteTask(length=LENGTH, max_time=TIMEOUT, stuck_time=STUCK)
    return Monitor(EchinusEnv(action_mode="law", task=task, robot=SPEC, settle=0.0, scenario=scenario),
                   info_keywords=("progress",))


def sb3_env(mode: str, n: int, scenario: Trials) -> Any:
    """SB3's VecEnv for ``mode``: legs = ours over EchinusVectorEnv, law = DummyVecEnv of ``n`` law envs."""
    if mode == "legs":
        return sb3_vec_env(make_env(n, scenario))
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([lambda: law_env(scenario)] * n)


def sb3_vec_env(venv: Any) -> Any:
    """stable-baselines3's VecEnv over an EchinusVectorEnv in same-step autoreset (SB3 takes no Gymnasium
    VectorEnv): terminal observations and time-limit truncation in the infos as SB3 reads them."""
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class _Vec(VecEnv):  # type: ignore[misc]
        def __init__(self) -> None:
            self.venv, self._a = venv, None  # before VecEnv's __init__, which reads render_mode through get_attr
            super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
            self._ret, self._len = np.zeros(venv.num_envs), np.zeros(venv.num_envs, dtype=int)

        def reset(self) -> Any:
            seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
            obs, _ = self.venv.reset(seed=seed)
            self._reset_seeds()
            self._ret[:], self._len[:] = 0.0, 0
            return obs

        def step_async(self, actions: Any) -> None:
            self._a = np.asarray(actions, dtype=np.float64)

        def step_wait(self) -> Any:
            obs, r, term, trunc, info = self.venv.step(self._a)
            done = term | trunc
            self._ret += r
            self._len += 1
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
            for i in np.flatnonzero(done):
                infos[i] = {"terminal_observation": info["final_obs"][i], "TimeLimit.truncated": bool(trunc[i]),
                            "episode": {"r": float(self._ret[i]), "l": int(self._len[i])},
                            "progress": float(info["progress"][i])}
                self._ret[i], self._len[i] = 0.0, 0
            return obs, r.astype(np.float32), done, infos

        def close(self) -> None:
            pass

        def get_attr(self, name: str, indices: Any = None) -> list[Any]:
            return [getattr(self.venv, name)] * len(self._idx(indices))

        def set_attr(self, name: str, value: Any, indices: Any = None) -> None:
            setattr(self.venv, name, value)

        def env_method(self, name: str, *args: Any, indices: Any = None, **kw: Any) -> list[Any]:
            return [getattr(self.venv, name)(*args, **kw)] * len(self._idx(indices))

        def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
            return [False] * len(self._idx(indices))

        def _idx(self, indices: Any) -> list[int]:
            return list(range(self.num_envs)) if indices is None else list(np.atleast_1d(indices))

    return _Vec()


def make_ppo(vec: Any, seed: int, n_steps: int = 512, batch_size: int = 128) -> Any:
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    return PPO("MlpPolicy", vec, n_steps=n_steps, batch_size=batch_size, n_epochs=10, learning_rate=3e-4,
               gamma=0.995, gae_lambda=0.95, ent_coef=0.0, seed=seed, device="cpu", verbose=0)


def _row(trial: tuple[str, int], progress: float, reached_: bool, fell: bool, stuck: bool, t: float) -> dict[str, Any]:
    out = "reached" if reached_ else ("fell" if fell else "stuck" if stuck else "timeout")
    return {"family": trial[0], "seed": trial[1], "outcome": out, "duration_s": t,
            "completion": min(1.0, progress / LENGTH)}


def score_env(predict: Any, trials: Sequence[tuple[str, int]], diff: P.Difficulty, mode: str = "legs") -> list[
        dict[str, Any]]:
    """Each (family, seed) trial once through the env (legs: all in one batch; law: one after another),
    actions from ``predict(obs)``; the first episode of each robot scored as `train` scores a trial
    (outcome, duration_s, completion)."""
    if mode == "law":
        rows = []
        for tr in trials:
            env = law_env(Trials(diff, fixed=[tr])).unwrapped
            obs, _ = env.reset(seed=0)
            while True:
                obs, _, term, trunc, info = env.step(predict(obs[None])[0])
                if term or trunc:
                    rows.append(_row(tr, info["progress"], info["reached"], info["fell"], info["stuck"], info["time"]))
                    break
        return rows
    venv = make_env(len(trials), Trials(diff, fixed=trials), same_step=False)
    obs, _ = venv.reset(seed=0)
    got: list[dict[str, Any] | None] = [None] * len(trials)
    t = 0.0
    while any(r is None for r in got):
        obs, _, term, trunc, info = venv.step(predict(obs))
        t += venv.period
        for i in np.flatnonzero(term | trunc):
            if got[i] is None:
                p = float(info["progress"][i])
                reach = bool(term[i]) and p >= LENGTH - venv.task.reach_tolerance and not info["fell"][i]
                got[i] = _row(trials[i], p, reach, bool(info["fell"][i]), bool(info["stuck"][i]), t)
    return [r for r in got if r is not None]


def objective(rows: Sequence[dict[str, Any]]) -> float:
    return float(np.mean([TT.trial_objective(r, TIMEOUT, TIME_WEIGHT) for r in rows]))


def reached(rows: Sequence[dict[str, Any]]) -> float:
    return float(np.mean([r["outcome"] == "reached" for r in rows]))


def val_trials(n: int, start: int) -> list[tuple[str, int]]:
    return P.trial_list(FAMILIES, "validation", n, start, purpose="tune")


def score_es(vectors: Sequence[Sequence[float]], trials: Sequence[tuple[str, int]], jobs: int) -> list[list[dict[
        str, Any]]]:
    from echinus.tuning.train import TrainConfig

    start = TrainConfig(train_config(STAGE2_AT + 1)).start
    return P.evaluate([start.with_vector(np.asarray(x)) for x in vectors], trials, STAGES[1], "prototype", TIMEOUT,
                      STUCK, jobs)


# ---------------------------------------------------------------- the arms
def run_es(args: argparse.Namespace) -> None:
    from echinus.tuning.train import TrainConfig, train

    cfg = TrainConfig(train_config(args.generations), "studies/ppo_vs_es.py es")
    work = Path(tempfile.mkdtemp(prefix="ppo_vs_es_es_"))
    t0, w0, gens = cpu_seconds(), time.time(), []
    try:
        for g in range(args.generations):
            stop = g + 1 if g + 1 < args.generations else None  # the last call also runs train's own pick
            res = train(cfg, work / "run", jobs=args.jobs, progress=False, stop_after=stop)
            gens.append({"generation": g, "cpu_s": cpu_seconds() - t0, "wall_s": time.time() - w0, "load": load()})
            print(f"es: generation {g} done, {gens[-1]['cpu_s']:.0f} s CPU, {gens[-1]['wall_s']:.0f} s wall, "
                  f"{load()}", flush=True)
        total = {"cpu_s": cpu_seconds() - t0, "wall_s": time.time() - w0, "load": load()}
        hist = res["history"]
        for h, gi in zip(hist, gens, strict=True):
            gi.update(objective_best=h["objective_best"], objective_mean=h["objective_mean"])
        vt = val_trials(args.val, VAL_START)
        vecs = [TrainConfig(train_config(STAGE2_AT + 1)).start.vector()] + [h["vector_mean"] for h in hist]
        rows = score_es(vecs, vt, args.jobs)
        curve = [{"cpu_s": 0.0, "what": "start (the law)", "objective": objective(rows[0]),
                  "reached": reached(rows[0])}]
        curve += [{"cpu_s": gi["cpu_s"], "what": f"CMA mean after generation {gi['generation']}",
                   "objective": objective(r), "reached": reached(r)} for gi, r in zip(gens, rows[1:], strict=True)]
        files.write_json(Path(args.out) / "es.json", {
            "config": train_config(args.generations), "generations": gens, "total": total, "curve": curve,
            "validation_seeds": [vt[0][1], vt[-1][1]], "pick": res["validation"], "policy": res["policy"],
            "cpu": "AMD EPYC, 2 vCPUs, no AVX-512", "jobs": args.jobs})
        for c in curve:
            print(f"es: {c['cpu_s']:7.0f} s CPU  {c['what']:32s} objective {c['objective']:.3f} "
                  f"reached {c['reached']:.2f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


def run_ppo(args: argparse.Namespace) -> None:
    import torch

    budget = args.budget
    if budget is None:
        es = files_json(Path(args.out) / "es.json")
        budget = float(es["total"]["cpu_s"])
        switch = float(es["generations"][STAGE2_AT - 1]["cpu_s"]) / budget  # stage 2 from the same share
    else:  # the es arm's share of generations
        switch = STAGE2_AT / 24.0
    torch.set_num_threads(1)
    scen = Trials(STAGES[0], start=5000)  # tuning seeds 15000..: apart from train's 10000.. (only tidiness)
    vec = sb3_env(args.mode, args.envs, scen)
    t0, w0 = cpu_seconds(), time.time()
    model = make_ppo(vec, args.seed, args.n_steps, args.batch)
    snaps: list[dict[str, Any]] = []
    episodes: list[dict[str, float]] = []

    def cb(locals_: dict[str, Any], _globals: dict[str, Any]) -> bool:
        for inf in locals_.get("infos", []):
            if "episode" in inf:
                episodes.append({"r": inf["episode"]["r"], "l": inf["episode"]["l"], "progress": inf["progress"]})
        return True

    while cpu_seconds() - t0 < budget:
        if scen.diff is STAGES[0] and cpu_seconds() - t0 >= switch * budget:
            scen.diff = STAGES[1]
        model.learn(args.n_steps * args.envs, callback=cb, reset_num_timesteps=False, progress_bar=False)
        used = cpu_seconds() - t0
        state = {k: x.detach().clone() for k, x in model.policy.state_dict().items()}
        recent = episodes[-20:]
        snaps.append({"cpu_s": used, "wall_s": time.time() - w0, "timesteps": int(model.num_timesteps),
                      "episodes": len(episodes), "stage": STAGES.index(scen.diff), "state": state,
                      "train_progress": float(np.mean([e["progress"] for e in recent])) if recent else 0.0})
        print(f"ppo: {used:6.0f} s CPU  {model.num_timesteps:7d} steps  {len(episodes):4d} episodes  "
              f"mean progress (last 20) {snaps[-1]['train_progress']:.2f} m  {load()}", flush=True)
    total = {"cpu_s": cpu_seconds() - t0, "wall_s": time.time() - w0, "load": load()}
    vt = val_trials(args.val, VAL_START)
    every = max(1, len(snaps) // args.points)
    picked = [s for i, s in enumerate(snaps) if i % every == every - 1 or i == len(snaps) - 1]

    def policy_of(state: dict[str, Any]) -> Any:
        model.policy.load_state_dict(state)
        return lambda obs: model.predict(obs, deterministic=True)[0]

    init = make_ppo(vec, args.seed, args.n_steps, args.batch)  # the untrained policy at 0 s
    curve = [{"cpu_s": 0.0, "what": "untrained", "timesteps": 0,
              **_scored(score_env(lambda o: init.predict(o, deterministic=True)[0], vt, STAGES[1], args.mode))}]
    for s in picked:
        curve.append({"cpu_s": s["cpu_s"], "what": f"after {s['timesteps']} steps", "timesteps": s["timesteps"],
                      **_scored(score_env(policy_of(s["state"]), vt, STAGES[1], args.mode))})
        print(f"ppo: {s['cpu_s']:7.0f} s CPU  {curve[-1]['what']:24s} objective {curve[-1]['objective']:.3f} "
              f"reached {curve[-1]['reached']:.2f}", flush=True)
    out = Path(args.out)
    # The policy judged held out: the last one within the es arm's CPU seconds (where es.json is there by now).
    cut = float(files_json(out / "es.json")["total"]["cpu_s"]) if (out / "es.json").exists() else budget
    final = ([s for s in snaps if s["cpu_s"] <= cut] or snaps[:1])[-1]
    model.policy.load_state_dict(final["state"])
    model.save(str(out / f"ppo_{args.mode}_model.zip"))
    files.write_json(out / f"ppo_{args.mode}.json", {
        "mode": args.mode, "budget_cpu_s": budget, "stage2_share": switch, "total": total, "curve": curve,
        "judged": {"cpu_s": final["cpu_s"], "timesteps": final["timesteps"], "cut_cpu_s": cut},
        "updates": [{k: x for k, x in s.items() if k != "state"} for s in snaps],
        "episodes": episodes, "validation_seeds": [vt[0][1], vt[-1][1]],
        "hyper": {"envs": args.envs, "n_steps": args.n_steps, "batch_size": args.batch, "n_epochs": 10,
                  "learning_rate": 3e-4, "gamma": 0.995, "gae_lambda": 0.95, "net": [64, 64], "seed": args.seed},
        "cpu": "AMD EPYC, 2 vCPUs, no AVX-512", "torch_threads": 1})


def _scored(rows: list[dict[str, Any]]) -> dict[str, Any]:
    return {"objective": objective(rows), "reached": reached(rows),
            "completion": float(np.mean([r["completion"] for r in rows])),
            "outcomes": {o: sum(r["outcome"] == o for r in rows) for o in ("reached", "stuck", "fell", "timeout")}}


def files_json(path: Path) -> Any:
    import json

    if not path.exists():
        raise SystemExit(f"{path} is missing: run the es arm first (or give --budget)")
    return json.loads(path.read_text())


def run_report(args: argparse.Namespace) -> None:
    from stable_baselines3 import PPO

    out = Path(args.out)
    es = files_json(out / "es.json")
    ppos = {m: files_json(out / f"ppo_{m}.json") for m in ("legs", "law") if (out / f"ppo_{m}.json").exists()}
    ht = val_trials(args.held, HELD_START)
    rows = dict(zip(("law", "es"), score_es([es["pick"]["candidates"][0]["vector"], es["pick"]["vector"]], ht,
                                             args.jobs), strict=True))
    for m in ppos:
        model = PPO.load(str(out / f"ppo_{m}_model.zip"), device="cpu")
        rows[f"ppo {m}"] = score_env(lambda o, mo=model: mo.predict(o, deterministic=True)[0], ht, STAGES[1], m)
    held = {"seeds": [ht[0][1], ht[-1][1]], "trials": len(ht), "es_chosen": es["pick"]["chosen"],
            **{k: _scored(r) for k, r in rows.items()},
            "per_family": {f: {k: _scored([x for x in r if x["family"] == f]) for k, r in rows.items()}
                           for f in FAMILIES},
            "rows": {k: [{"family": x["family"], "seed": x["seed"], "outcome": x["outcome"],
                          "duration_s": x["duration_s"], "completion": x["completion"]} for x in r]
                     for k, r in rows.items()}}
    files.write_json(out / "ppo_vs_es.json", {
        "es_total": es["total"], "es_curve": es["curve"], "held_out": held,
        **{f"ppo_{m}_total": d["total"] for m, d in ppos.items()}, **{f"ppo_{m}_curve": d["curve"] for m, d in
                                                                    ppos.items()},
        **{f"ppo_{m}_judged": d["judged"] for m, d in ppos.items()}, "report_load": load()})
    plot(out / "ppo_vs_es.png", es, ppos)
    for k in rows:
        h = held[k]
        print(f"held out {held['seeds']}: {k:8s} objective {h['objective']:.3f} reached {h['reached']:.2f} "
              f"completion {h['completion']:.2f} {h['outcomes']}")


def plot(path: Path, es: dict[str, Any], ppos: dict[str, dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.4))
    arms = [(es, "CMA-ES, `echinus train` (its CMA mean)", "o-")]
    names = {"legs": "PPO, 12 leg speeds (EchinusVectorEnv)", "law": "PPO, the law's (alpha, beta) (EchinusEnv law)"}
    arms += [(d, names[m], "s-" if m == "legs" else "^-") for m, d in ppos.items()]
    for d, lab, st in arms:
        c = d["curve"]
        ax.plot([p["cpu_s"] for p in c], [p["objective"] for p in c], st, label=lab, ms=4)
    ax.axvline(es["total"]["cpu_s"], color="0.5", lw=0.8, ls="--")
    ax.text(es["total"]["cpu_s"], 0.02, " CMA-ES run ends", fontsize=7, color="0.4")
    ax.axhline(1.0, color="0.6", lw=0.8, ls=":")
    lo, hi = es["validation_seeds"]
    ax.set_xlabel("training CPU time [s] (AMD EPYC, 2 vCPUs; process CPU, threads included)")
    ax.set_ylabel(f"mean objective on validation seeds {lo}-{hi}")
    ax.set_ylim(-0.05, 2.0)
    ax.set_title("flat + boards, prototype plant: objective vs CPU seconds")
    ax.text(0.01, 0.95, "objective: reached = 1 + (1 - t / 150 s), else completion in [0, 1]",
            transform=ax.transAxes, fontsize=7, color="0.4")
    ax.legend(loc="center left", bbox_to_anchor=(0.02, 0.3), fontsize=8)  # the empty band between the arms
    fig.tight_layout()
    files.write_with(path, lambda p: fig.savefig(p, dpi=110))
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    sub = ap.add_subparsers(dest="arm", required=True)
    for name in ("es", "ppo", "report"):
        p = sub.add_parser(name)
        p.add_argument("--out", default=str(RESULTS), help="results folder (default docs/results/ppo_vs_es)")
        p.add_argument("--val", type=int, default=6, help="validation seeds a family for the curves (from 20050)")
        p.add_argument("--jobs", type=int, default=2, help="threads of the compiled closed loop (es, scoring)")
    sub.choices["es"].add_argument("--generations", type=int, default=24)
    pp = sub.choices["ppo"]
    pp.add_argument("--mode", choices=["legs", "law"], default="legs")
    pp.add_argument("--budget", type=float, default=None, help="CPU seconds (default: what es.json used)")
    pp.add_argument("--envs", type=int, default=2)
    pp.add_argument("--n-steps", type=int, default=512, help="PPO's rollout per robot")
    pp.add_argument("--batch", type=int, default=128)
    pp.add_argument("--seed", type=int, default=0)
    pp.add_argument("--points", type=int, default=10, help="policies scored for the curve")
    sub.choices["report"].add_argument("--held", type=int, default=20, help="held-out validation seeds a family")
    args = ap.parse_args()
    Path(args.out).mkdir(parents=True, exist_ok=True)
    print(f"ppo_vs_es {args.arm}: {load()}", flush=True)
    {"es": run_es, "ppo": run_ppo, "report": run_report}[args.arm](args)


if __name__ == "__main__":
    main()
