"""What the experiments share: the protocol tables, the seeded trial functions, the process pool that
runs them, and the report's sections and figures.
"""

from __future__ import annotations

import os
import sys
import tomllib
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.controller import ClosedLoopController, default_timeout
from echinus.control.events import Events, ObstacleAppears, Push
from echinus.control.gait import GaitParams
from echinus.control.gaitfile import GaitFile
from echinus.control.loop import Run, TrialSpec, generate_gait, replay_gait, run_closed_loop_batch
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.control.tracker import CircleObstacle
from echinus.control.yaw_align import YawAlignParams
from echinus.eval.scoring import score_run, score_track
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim.faults import Faults
from echinus.sim.plants import make_plant
from echinus.sim.world import DEFAULT_DT
from echinus.util import files
from echinus.util import validation as v

TITLES = {
    "omni": "1. Omnidirectional motion and the L-shaped path (Fig. 8)",
    "obstacle": "2. Obstacle avoidance (Fig. 9)",
    "open_loop": "3. Open-loop comparison: proposed vs discrete vs inverse kinematics (Fig. 10)",
    "closed_vs_open": "4. Closed loop vs open loop (Fig. 11)",
    "rough": "5. Rough terrain (Fig. 12)",
    "disturbance": "6. External disturbance (Fig. 13)",
    "mismatch": "7. Extension: accuracy against model mismatch (open loop, discrete, closed loop)",
    "faults": "8. Extension: faults survived (dead legs, IMU and camera outages)",
    "calibrated": "9. Extension of Fig. 10: the proposed gait generated on a calibrated model",
    "learned": "10. Extension: the paper's law, the packaged law and the learned policy side by side",
}


SPEC = RobotSpec.paper12()


CLEARANCE = SPEC.leg_length_max + 0.5 * SPEC.radius  # the controller's obstacle inflation [m]


# ============================================================================ protocol
def load_protocol(file: str | os.PathLike[str] | None = None, quick: bool = False) -> dict[str, dict[str, Any]]:
    """The protocol tables (the packaged ``experiments.toml`` unless ``file``), with the ``[quick.*]``
    overrides applied when ``quick``."""
    if file is None:
        text = resources.files("echinus").joinpath("data/experiments.toml").read_text(encoding="utf-8")
        source = "echinus/data/experiments.toml"
    else:
        source = str(file)
        try:
            text = FsPath(file).read_text(encoding="utf-8")
        except FileNotFoundError:
            raise v.ConfigError(f"{file}: no such protocol file") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise v.ConfigError(f"{source}: not valid TOML: {e}") from None
    v.known_keys(data, set(EXPERIMENTS) | {"quick"}, "top level", source)
    proto = {k: dict(data.get(k, {})) for k in EXPERIMENTS}
    if quick:
        for k, over in data.get("quick", {}).items():
            if k not in EXPERIMENTS:
                raise v.ConfigError(f"{source}: quick.{k} is not an experiment; allowed: {', '.join(EXPERIMENTS)}")
            proto[k].update(over)
    return proto


def make_path(name: str) -> Route:
    """``line``, ``s``, ``o``, ``l``, ``eight``, or ``NAME@SIZE`` (line length / S, O radius / L leg) [m]."""
    base, _, size = str(name).partition("@")
    if not size:
        return Route.preset(base)
    x = v.positive(size, f"path size in {name!r}", unit="m")
    makers: dict[str, Callable[[float], Route]] = {"line": Route.line, "s": Route.s_curve, "o": Route.circle,
                                                  "l": lambda a: Route.l_shape(a, a), "eight": Route.figure_eight}
    if base not in makers:
        raise v.ConfigError(f"path = {name!r} is unknown; allowed: {', '.join(makers)} (optionally @size)")
    return makers[base](x)


# ============================================================================ trials (run in workers)
@dataclass
class TrialResult:
    """What a worker sends back: the score, a decimated trajectory for figures, and extras."""

    score: dict[str, Any]
    xy: NDArray[np.float64]
    t: NDArray[np.float64]
    extra: dict[str, Any] = field(default_factory=dict)


def _decimate(run: Run, every: float = 0.2) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    k = max(1, int(round(every / run.tick_period)))
    return run.position[::k, :2].copy(), run.time[::k].copy()


def _result(run: Run, path: Route, score: dict[str, Any] | None = None, **extra: Any) -> TrialResult:
    xy, t = _decimate(run)
    return TrialResult(score if score is not None else score_run(run, path, SPEC).to_dict(), xy, t, extra)


def _score(job: tuple[NDArray[np.float64], NDArray[np.float64], str, Route]) -> dict[str, Any]:
    xy, time, outcome, path = job
    return score_track(xy, time, outcome, path, SPEC).to_dict()


def _scores(specs: list[TrialSpec], runs: list[Run], workers: int) -> list[dict[str, Any] | None]:
    """The closed-loop runs' scores, on ``workers`` processes: scoring (forward-only progress, exact
    cross-track) is Python, about 0.03 s a board trial. Kept after timing it (2026-12-22, AMD EPYC, 2 vCPUs,
    load 6-7): 40 prototype board trials with 2 workers, median wall 16.1 s with it vs 17.6 s scoring in
    the parent (A/B 0.96, 3 pairs)."""
    if workers <= 1 or len(runs) <= 1:
        return [None] * len(runs)
    import multiprocessing as mp

    jobs = [(r.position[:, :2].copy(), r.time, r.outcome, s.controller.path) for s, r in zip(specs, runs, strict=True)
            if r.outcome != "diverged"]
    ctx = mp.get_context("fork") if sys.platform.startswith("linux") else mp.get_context()
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        done = iter(list(pool.map(_score, jobs, chunksize=max(1, len(jobs) // (4 * workers)))))
    return [next(done) if r.outcome != "diverged" else None for r in runs]


def trial_generate(path: Route, gait_params: GaitParams | None = None) -> GaitFile:
    """The proposed method's open-loop gait: the closed loop inside the nominal model."""
    ctl = ClosedLoopController(SPEC, path, gait_params or GaitParams())
    gait, _ = generate_gait(make_plant("nominal", SPEC), ctl, default_timeout(path), 0)
    return gait


def trial_generate_model(path: Route, model: dict[str, Any], gait_params: GaitParams | None = None) -> GaitFile:
    """The proposed gait generated on echinus's model ``model`` (a [model] table, e.g. a calibrated
    model.toml's) instead of the nominal one."""
    from echinus.sim.model_table import ModelTable

    plant = ModelTable.from_dict(model, SPEC).make_plant(SPEC, None, DEFAULT_DT, 0)
    gait, _ = generate_gait(plant, ClosedLoopController(SPEC, path, gait_params or GaitParams()),
                            default_timeout(path), 0)
    return gait


def trial_generate_true(path: Route, prototype: int, gait_params: GaitParams | None = None) -> GaitFile:
    """The proposed gait generated on prototype robot ``prototype`` itself (its drawn parameters, no
    placement error): what a perfect calibration would give."""
    plant = make_plant("prototype", SPEC, seed=0, prototype=prototype)
    plant.yaw_offset = 0.0
    gait, _ = generate_gait(plant, ClosedLoopController(SPEC, path, gait_params or GaitParams()),
                            default_timeout(path), 0)
    return gait


def ensemble_method(n: Any, alphas: Any = None, betas: Any = None) -> str:
    """The gait-cache name of the proposed gait picked over ``n`` plants on the (alphas x betas) grid
    (None: echinus.eval.robust_gait's default grid): "ensemble:N:ALPHAS:BETAS"."""
    from echinus.eval import robust_gait as rg

    k = v.integer(n, "ensemble", 1, 1000)
    a = [float(x) for x in (rg.ALPHAS_DEG if alphas is None else alphas)]
    b = [float(x) for x in (rg.BETAS_DEG if betas is None else betas)]
    return f"ensemble:{k}:{','.join(f'{x:g}' for x in a)}:{','.join(f'{x:g}' for x in b)}"


def _grid(method: str) -> tuple[int, list[float], list[float]]:
    _, n, a, b = method.split(":")
    return int(n), [float(x) for x in a.split(",")], [float(x) for x in b.split(",")]


def trial_ensemble_candidate(path: Route, method: str, index: int,
                             gait_params: GaitParams | None = None) -> tuple[GaitFile | None, dict[str, Any]]:
    """Candidate ``index`` of the prior search ``method`` (ensemble_method's name): its law's gait
    generated on the nominal model and deployed on the N prototypes of the tuning seeds
    (echinus.eval.robust_gait.evaluate_candidate). Context.gaits_for runs every candidate as one job
    and picks the lowest mean (robust_gait.pick)."""
    from echinus.eval import robust_gait as rg
    from echinus.model.contact import ContactParams

    n, a, b = _grid(method)
    gp = rg.candidate_grid(gait_params or GaitParams(), a, b)[index]
    return rg.evaluate_candidate(make_plant("nominal", SPEC), ClosedLoopController(SPEC, path, gp),
                                 rg.prior_plants(SPEC, ContactParams(), n), default_timeout(path))


def ensemble_candidates(method: str, gait_params: GaitParams | None = None) -> list[GaitParams]:
    from echinus.eval import robust_gait as rg

    _, a, b = _grid(method)
    return rg.candidate_grid(gait_params or GaitParams(), a, b)


def trial_generate_posterior(path: Route, fit: dict[str, Any], method: str,
                             gait_params: GaitParams | None = None) -> GaitFile:
    """The proposed gait picked over N plants drawn from a calibration's fit.json posterior, generated on
    its point (``method``: ensemble_method's name, N and the grid)."""
    from echinus.eval import robust_gait as rg
    from echinus.model.contact import ContactParams

    n, a, b = _grid(method)
    point, draws = rg.posterior_draws(fit, SPEC.n_legs, n)
    c = ContactParams()
    plants = [rg.model_plant(SPEC, c, d["mu_s"], d["k_n"], d["leg_gains"], yaw_offset_rad=d["yaw_offset_rad"])
              for d in draws]
    res = rg.robust_gait(lambda: rg.model_plant(SPEC, c, point["mu_s"], point["k_n"], point["leg_gains"]),
                         lambda gp: ClosedLoopController(SPEC, path, gp),
                         rg.candidate_grid(gait_params or GaitParams(), a, b), plants, default_timeout(path))
    return res.gait


def trial_replay_robot(gait: GaitFile, path: Route, prototype: int, seed: int) -> TrialResult:
    """Deploy a gait on prototype robot ``prototype``, deployment ``seed`` (its placement)."""
    return _result(replay_gait(make_plant("prototype", SPEC, seed=seed, prototype=prototype), gait), path)


def trial_baseline(method: str, path: Route) -> GaitFile:
    from echinus.planners import baseline_gait

    return baseline_gait(method, SPEC, path)


def trial_replay(gait: GaitFile, path: Route, plant: str, seed: int) -> TrialResult:
    return _result(replay_gait(make_plant(plant, SPEC, seed=seed), gait), path)


def trial_replay_spread(gait: GaitFile, path: Route, seed: int, spread: float) -> TrialResult:
    return _result(replay_gait(make_plant("prototype", SPEC, seed=seed, spread=spread), gait), path)


def closed_spec(path: Route, plant: str, seed: int, timeout: float | None = None, terrain: Terrain | None = None,
                obstacle: dict[str, Any] | None = None, push: dict[str, Any] | None = None,
                stuck_time: float | None = None, spread: float = 1.0, faults: dict[str, Any] | None = None,
                gait: dict[str, Any] | None = None, gait_params: GaitParams | None = None,
                yaw_align: dict[str, Any] | None = None, records: str = "all", policy: Any = None,
                initial: dict[str, Any] | None = None) -> TrialSpec:
    """One closed-loop trial as a spec for the compiled loop: optionally an obstacle that appears, a
    push (impulse, or a force for push["duration"] s), the stuck watchdog (echinus.control.events), a
    [faults] table (echinus.sim.faults), and the law's parameters: ``gait_params`` (default:
    defaults.toml's) with a [gait] table of overrides on top (e.g. the faults experiment's dead_stalls);
    ``yaw_align``: a [yaw_align] table of overrides (echinus.control.yaw_align, e.g. enabled = false);
    ``records``: "score" keeps only what a scored trial reads (time, position; engine.RECORDS);
    ``policy``: a learned PolicyParams drives (echinus.control.policy; its [gait] is the law under it);
    ``initial``: the plant's start state (default: resting on the terrain under the path's start)."""
    p = make_plant(plant, SPEC, terrain=terrain, seed=seed, spread=spread)
    law = gait_params or GaitParams()
    if gait:
        law = GaitParams.from_dict({**law.to_dict(), **gait})
    ctl = ClosedLoopController(SPEC, path, law, yaw_align=YawAlignParams.from_dict(yaw_align or {}), policy=policy)
    obstacles: tuple[ObstacleAppears, ...] = ()
    if obstacle is not None:
        obs = CircleObstacle((float(obstacle["center"][0]), float(obstacle["center"][1])), float(obstacle["radius"]))
        obstacles = (ObstacleAppears(float(obstacle["appear_at"]), obs),)
    pushes: tuple[Push, ...] = ()
    if push is not None:
        pushes = (Push(float(push["time"]), float(push["size"]), float(push["direction"]),
                       "impulse" if push["kind"] == "impulse" else "force", float(push.get("duration", 0.0))),)
    events = Events(pushes, obstacles, stuck_time)
    sensors = SensorConfig().scaled(getattr(p, "noise_scale", 1.0))
    return TrialSpec(p, ctl, sensors, timeout or default_timeout(path), seed, initial=initial, events=events,
                     faults=Faults.from_dict(faults) if faults else None, records=records)


def closed_result(spec: TrialSpec, run: Run, score: dict[str, Any] | None = None) -> TrialResult:
    if run.outcome == "diverged":
        return _diverged(str(run.extra.get("error", "")))
    extra: dict[str, Any] = {}
    if "stuck_at" in run.extra:
        extra["stuck_at"] = run.extra["stuck_at"]
    if spec.events is not None and spec.events.pushes:
        k = int(np.searchsorted(np.arange(len(run.time)) * run.tick_period, spec.events.pushes[0].time))
        if k < len(run.time):  # the centre where the push met it (the end of the tick before)
            extra["push_position"] = (run.position[k - 1, :2] if k > 0 else np.asarray(run.initial["position"])[:2]
                                      ).tolist()
    return _result(run, spec.controller.path, score, **extra)


def trial_closed(path: Route, plant: str, seed: int, timeout: float | None = None, terrain: Terrain | None = None,
                 obstacle: dict[str, Any] | None = None, push: dict[str, Any] | None = None,
                 stuck_time: float | None = None, spread: float = 1.0, faults: dict[str, Any] | None = None,
                 gait: dict[str, Any] | None = None, gait_params: GaitParams | None = None,
                 yaw_align: dict[str, Any] | None = None, records: str = "all", policy: Any = None,
                 initial: dict[str, Any] | None = None) -> TrialResult:
    """One closed-loop run (``closed_spec``); ``run_jobs`` batches these on the compiled loop."""
    spec = closed_spec(path, plant, seed, timeout, terrain, obstacle, push, stuck_time, spread, faults, gait,
                       gait_params, yaw_align, records, policy, initial)
    return closed_result(spec, run_closed_loop_batch([spec], threads=1)[0])


def _diverged(error: str) -> TrialResult:
    nan = float("nan")
    score = {"mean_cross_track_m": nan, "max_cross_track_m": nan, "path_error_m": nan,
             "centroid_error_m": nan, "completion": 0.0, "duration_s": nan, "outcome": "diverged"}
    return TrialResult(score, np.zeros((1, 2)), np.zeros(1), {"error": error})


def _call(job: tuple[Callable[..., Any], tuple[Any, ...], dict[str, Any]]) -> Any:
    """Run one job; a trial whose simulation diverges is a failed trial ("diverged"), not an abort."""
    from echinus.sim.world import SimulationError

    fn, args, kw = job
    try:
        return fn(*args, **kw)
    except SimulationError as e:
        if fn in (trial_generate, trial_baseline, trial_generate_model, trial_generate_true):
            raise
        return _diverged(str(e))


def run_jobs(jobs: Sequence[tuple[Callable[..., Any], tuple[Any, ...], dict[str, Any]]], workers: int,
             bar: Any = None) -> list[Any]:
    """Run (fn, args, kwargs) jobs, in order: closed-loop trials together on the compiled loop on
    ``workers`` threads, the others on ``workers`` processes (1 = in this process)."""
    closed = [i for i, j in enumerate(jobs) if j[0] is trial_closed]
    if closed:
        specs = [closed_spec(*jobs[i][1], **jobs[i][2]) for i in closed]
        runs = run_closed_loop_batch(specs, threads=max(1, workers))
        done = {i: closed_result(sp, r, sc) for i, sp, r, sc in
                zip(closed, specs, runs, _scores(specs, runs, workers), strict=True)}
        if bar is not None:
            bar.update(len(closed))
        rest = [j for i, j in enumerate(jobs) if i not in done]
        others = iter(run_jobs(rest, workers, bar) if rest else [])
        return [done[i] if i in done else next(others) for i in range(len(jobs))]
    out: list[Any] = []
    if workers <= 1 or len(jobs) <= 1:
        for j in jobs:
            out.append(_call(j))
            if bar is not None:
                bar.update(1)
        return out
    import multiprocessing as mp

    ctx = mp.get_context("fork") if sys.platform.startswith("linux") else mp.get_context()
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        for r in pool.map(_call, jobs):
            out.append(r)
            if bar is not None:
                bar.update(1)
    return out


# ============================================================================ experiments
GAIT_TRIALS = (trial_closed, trial_generate, trial_generate_model, trial_generate_true, trial_ensemble_candidate,
               trial_generate_posterior)  # take gait_params


@dataclass
class Section:
    """One experiment's part of the report; ``numbers`` is what results.json records."""

    name: str
    setup: str
    columns: list[str]
    rows: list[list[Any]]
    paper: str
    figures: list[str] = field(default_factory=list)
    notes: str = ""
    numbers: dict[str, Any] = field(default_factory=dict)


class Context:
    """Shared by the experiments of one reproduce call: output folder, workers, gait cache, bars."""

    def __init__(self, out: FsPath, workers: int, progress: bool, gait: GaitParams | None = None) -> None:
        self.out, self.workers, self.progress = out, workers, progress
        self.gaits: dict[tuple[str, str], GaitFile] = {}
        self.gait = gait  # the law's parameters of every closed-loop trial and generated gait (None: defaults)

    def bar(self, total: int, desc: str) -> Any:
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit="trial", disable=not (self.progress and sys.stderr.isatty()))

    def run(self, jobs: list[tuple[Callable[..., Any], tuple[Any, ...], dict[str, Any]]], desc: str) -> list[Any]:
        if self.gait is not None:  # `reproduce --gait FILE`: the law's parameters of every closed loop
            jobs = [(fn, args, {**kw, "gait_params": self.gait}) if fn in GAIT_TRIALS
                    and "gait_params" not in kw else (fn, args, kw) for fn, args, kw in jobs]
        with self.bar(len(jobs), desc) as b:
            return run_jobs(jobs, self.workers, b)

    def gaits_for(self, items: list[tuple[str, str]], desc: str) -> None:
        """Generate (method, path name) gaits not yet cached; an "ensemble:..." gait's candidates run as
        jobs of their own (one per law of the grid) and the lowest mean error is kept."""
        from echinus.eval.robust_gait import pick

        todo = [it for it in dict.fromkeys(items) if it not in self.gaits]
        jobs: list[tuple[Callable[..., Any], tuple[Any, ...], dict[str, Any]]] = []
        spans = []
        for m, p in todo:
            k = len(jobs)
            if m.startswith("ensemble:"):
                jobs += [(trial_ensemble_candidate, (make_path(p), m, i), {})
                         for i in range(len(ensemble_candidates(m, self.gait)))]
            else:
                jobs.append((trial_generate, (make_path(p),), {}) if m == "proposed"
                            else (trial_baseline, (m, make_path(p)), {}))
            spans.append((k, len(jobs)))
        res = self.run(jobs, desc)
        for (m, p), (a, b) in zip(todo, spans, strict=True):
            if m.startswith("ensemble:"):
                n = _grid(m)[0]
                found = res[a:b]
                self.gaits[(m, p)] = pick([g for g, _ in found], [r for _, r in found],
                                          ensemble_candidates(m, self.gait), n, default_timeout(make_path(p))).gait
            else:
                self.gaits[(m, p)] = res[a]

    def figure(self, name: str, draw: Callable[[Any], None], size: tuple[float, float] = (10, 5)) -> str:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=size)
        draw(fig)
        fig.tight_layout()
        files.write_with(self.out / name, lambda p: fig.savefig(p, dpi=110, format="png"))
        plt.close(fig)
        return name


def _mean_std(x: Sequence[float]) -> tuple[float, float]:
    a = np.asarray(x, dtype=np.float64)
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0


def _cm(x: float) -> float:
    return round(100.0 * x, 2)


# ============================================================================ report
def _fmt(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:g}"
    return str(x)


EXPERIMENTS = ("omni", "obstacle", "open_loop", "closed_vs_open", "rough", "disturbance", "mismatch", "faults",
               "calibrated", "learned")
