"""``echinus run`` / ``gait`` / ``replay``: configuration, the job, and its output files.

A run is configured by a TOML file (every table optional; docs/formats.md, "Run files") and the
command-line flags, which override it. Outputs go to one folder, each file written atomically:
trajectory.csv, summary.json, trajectory.png, replay.html (and gait.csv/gait.json for ``gait``).
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from echinus.control.controller import ClosedLoopController, default_timeout
from echinus.control.dead_leg import DeadLegParams
from echinus.control.detour import DetourParams
from echinus.control.gait import GaitParams
from echinus.control.gaitfile import GaitFile
from echinus.control.loop import Run, generate_gait, replay_gait, run_closed_loop
from echinus.control.pile_move import PileMoveParams
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.control.yaw_align import YawAlignParams
from echinus.eval.scoring import Score, score_run
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim import stability
from echinus.sim.faults import Faults
from echinus.sim.plants import make_plant
from echinus.sim.scenario import MAX_RECORD_BYTES, WORLD_TABLES
from echinus.sim.world import DEFAULT_DT
from echinus.util import files
from echinus.util import validation as v
from echinus.util.meta import __version__

CONTROLLERS = ("closed", "open")


PLANTS = ("nominal", "prototype", "mujoco")


MAX_TIMEOUT = 1e5  # [s] longest run, whether given or the path's default


GAIT_OUTPUTS = ("gait.csv", "gait.json", "ensemble.json")  # ensemble.json: `gait --ensemble` only


RUN_OUTPUTS = ("trajectory.csv", "summary.json", "trajectory.png", "replay.html")  # every file a run may write


RUN_KEYS = {"path", "controller", "plant", "seed", "prototype", "timeout", "dt", "fast"}


@dataclass
class RunConfig:
    """Everything a run needs; defaults are the paper robot on flat ground tracking the S path."""

    path: Route = field(default_factory=lambda: Route.preset("s"))
    controller: str = "closed"
    plant: str = "prototype"
    seed: int = 0
    prototype: int | None = None  # the prototype robot K (default: drawn from seed, with the deployment)
    timeout: float | None = None  # [s]; default: 3 x the path length at 1 cm/s
    dt: float = DEFAULT_DT
    fast: bool = True
    robot: RobotSpec = field(default_factory=RobotSpec.paper12)
    terrain: Terrain = field(default_factory=Terrain.flat)
    contact: ContactParams = field(default_factory=ContactParams)
    gait: GaitParams = field(default_factory=GaitParams)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    source: str | None = None
    model: Any = None  # a [model] table: the calibrated model (sim.model_table.ModelTable)
    faults: Faults = field(default_factory=Faults)  # a [faults] table (echinus.sim.faults)
    yaw_align: YawAlignParams = field(default_factory=YawAlignParams)  # [yaw_align] (echinus.control.yaw_align)
    detour: DetourParams = field(default_factory=DetourParams)  # [detour] (echinus.control.detour); off by default
    dead_leg: DeadLegParams = field(default_factory=DeadLegParams)  # [dead_leg] (echinus.control.dead_leg); off
    pile_move: PileMoveParams = field(default_factory=PileMoveParams)  # [pile_move] (echinus.control.pile_move); off
    policy: Any = None  # `run --policy FILE`: a learned PolicyParams drives; its [gait] replaces gait

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise v.ConfigError(f"{v.where(self.source, 'controller')} = {self.controller!r} is unknown; "
                                f"allowed: {', '.join(CONTROLLERS)}")
        if self.plant not in PLANTS and self.plant != "sil":
            raise v.ConfigError(f"{v.where(self.source, 'plant')} = {self.plant!r} is unknown; "
                                f"allowed: {', '.join(PLANTS)}")
        self.seed = v.seed(self.seed, "run.seed", self.source)
        if self.prototype is not None:
            self.prototype = v.seed(self.prototype, "run.prototype", self.source)
            if self.plant != "prototype":  # only the prototype plant draws a robot K: refused, not ignored
                raise v.ConfigError(f"{v.where(self.source, 'run.prototype')} = {self.prototype} (--prototype) is for "
                                    f"plant = 'prototype' only; plant = {self.plant!r} has no prototype draw")
        self.fast = v.boolean(self.fast, "run.fast", self.source)
        if self.policy is not None and self.plant == "sil":
            raise v.ConfigError("--policy: the learned policy runs in the compiled loop (not in the SIL firmware); "
                                "choose another plant")
        if self.detour.enabled and self.plant == "sil":
            raise v.ConfigError(f"{v.where(self.source, 'detour.time')} = {self.detour.time:g} s: the pile detour runs "
                                "in the simulated closed loop, not with the SIL firmware's host; choose another plant "
                                "or remove [detour]")
        if self.dead_leg.enabled and (self.fast or self.plant == "sil" or self.controller != "closed"):
            raise v.ConfigError(f"{v.where(self.source, 'dead_leg.enabled')} = true: the dead-leg controller runs on "
                                "the host's Python closed loop only (run.fast = false, controller = 'closed', not the "
                                "SIL plant); the compiled loop and the firmware do not have it")
        if self.pile_move.enabled and self.plant == "sil":
            raise v.ConfigError(f"{v.where(self.source, 'pile_move.time')} = {self.pile_move.time:g} s: the pile move "
                                "runs in the simulated closed loop, not with the SIL firmware's host; choose another "
                                "plant or remove [pile_move]")
        self.dt = v.in_range(self.dt, "dt", 0.0, 0.002, lo_open=True, source=self.source, unit="s")
        stability.check_dt(self.dt, self.robot, self.contact, self.source)
        try:
            self.faults.check(self.robot.n_legs, self.plant)
        except v.ConfigError as e:
            raise v.ConfigError(f"{self.source}: {e}" if self.source else str(e)) from None
        if self.faults and self.controller != "closed":
            raise v.ConfigError(f"{v.where(self.source, 'faults')}: controller = {self.controller!r} replays a gait "
                                "without sensors or events; faults need controller = 'closed'")
        if self.timeout is not None:
            self.timeout = v.in_range(self.timeout, "timeout", 0.0, MAX_TIMEOUT, lo_open=True, source=self.source,
                                      unit="s")
        elif self.timeout_s > MAX_TIMEOUT:
            raise v.ConfigError(
                f"{v.where(self.source, 'path')}: {self.path.name!r} is {self.path.length:.4g} m long, so its default "
                f"timeout (3 x the length at 1 cm/s) is {self.timeout_s:.4g} s, above the limit {MAX_TIMEOUT:g} s; "
                "give run.timeout (--timeout) or a shorter path")
        tick = 1.0 / self.sensors.imu_rate
        if round(tick / self.dt) < 1 or abs(round(tick / self.dt) * self.dt - tick) > 1e-9:
            raise v.ConfigError(
                f"{v.where(self.source, 'sensors.imu_rate')} = {self.sensors.imu_rate:g} Hz: its period {tick:g} s "
                f"(the control tick) must be a whole number of steps of dt = {self.dt:g} s")
        ticks = int(np.ceil(self.timeout_s * self.sensors.imu_rate))
        need = ticks * 8 * (23 + 2 * self.robot.n_legs)  # the closed loop's per-tick record (control.loop)
        if need > MAX_RECORD_BYTES:
            raise v.ConfigError(
                f"{v.where(self.source, 'timeout')}: {self.timeout_s:.4g} s at the {self.sensors.imu_rate:g} Hz "
                f"control tick is {ticks} records, {need / 2**30:.3g} GiB of memory (the limit is "
                f"{MAX_RECORD_BYTES / 2**30:g} GiB); give a shorter run.timeout (--timeout)")

    @property
    def timeout_s(self) -> float:
        return float(self.timeout) if self.timeout is not None else default_timeout(self.path)

    @classmethod
    def from_toml(cls, file: str | os.PathLike[str], **overrides: Any) -> RunConfig:
        return cls.from_dict(v.load_toml(file, "run file"), str(file), **overrides)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None, **overrides: Any) -> RunConfig:
        v.known_keys(data, {"run", "path", "robot", "terrain", "contact", "gait", "sensors", "model", "faults",
                            "yaw_align", "detour", "dead_leg", "pile_move"}, "top level", source)
        run = dict(data.get("run", {}))
        v.known_keys(run, RUN_KEYS, "run", source)
        kw: dict[str, Any] = {"source": source}
        if "path" in data:
            kw["path"] = Route.from_dict(data["path"], source)
        elif "path" in run:
            try:
                kw["path"] = Route.preset(run["path"])
            except v.ConfigError as e:
                raise v.ConfigError(f"{v.where(source, 'run.')}{e}") from None
        for key in ("controller", "plant", "seed", "prototype", "timeout", "dt", "fast"):
            if key in run:
                kw[key] = run[key]
        kw.update(v.tables(data, {**WORLD_TABLES, "gait": GaitParams.from_dict, "sensors": SensorConfig.from_dict,
                                  "yaw_align": YawAlignParams.from_dict, "detour": DetourParams.from_dict,
                                  "dead_leg": DeadLegParams.from_dict,
                                  "pile_move": PileMoveParams.from_dict}, source))
        if "model" in data:
            from echinus.sim.model_table import ModelTable

            kw["model"] = ModelTable.from_dict(data["model"], kw.get("robot", RobotSpec.paper12()), source)
        kw.update({k: val for k, val in overrides.items() if val is not None})
        return cls(**kw)

    def to_dict(self) -> dict[str, Any]:
        return {
            "run": {"path": self.path.name, "controller": self.controller, "plant": self.plant, "seed": self.seed,
                    **({} if self.prototype is None else {"prototype": self.prototype}),
                    "timeout_s": self.timeout_s, "dt": self.dt, "fast": self.fast},
            "path": {"name": self.path.name, "points": self.path.points.tolist(), "closed": self.path.closed},
            "robot": self.robot.to_dict(), "terrain": self.terrain.to_dict(), "contact": self.contact.to_dict(),
            "gait": self.gait.to_dict(), "sensors": self.sensors.to_dict(), "yaw_align": self.yaw_align.to_dict(),
            **({} if self.model is None else {"model": self.model.to_dict()}),
            **({"faults": self.faults.to_dict()} if self.faults else {}),
            **({"detour": self.detour.to_dict()} if self.detour.enabled else {}),
            **({"dead_leg": self.dead_leg.to_dict()} if self.dead_leg.enabled else {}),
            **({"pile_move": self.pile_move.to_dict()} if self.pile_move.enabled else {}),
            **({} if self.policy is None else {"policy": self.policy.to_dict()["policy"]}),
        }

    # ---------------------------------------------------------------- pieces
    def make_plant(self, kind: str | None = None) -> Any:
        kind = kind or self.plant
        if kind == "nominal" and self.model is not None:  # echinus's own model is the calibrated one
            return self.model.make_plant(self.robot, self.terrain, self.dt, self.seed)
        return make_plant(kind, self.robot, self.terrain, self.contact, self.dt, self.seed, prototype=self.prototype)

    def make_controller(self) -> ClosedLoopController:
        return ClosedLoopController(self.robot, self.path, self.gait, yaw_align=self.yaw_align, policy=self.policy,
                                    detour=self.detour, dead_leg=self.dead_leg if self.dead_leg.enabled else None,
                                    pile_move=self.pile_move)


def _progress(total: float, desc: str, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=round(total, 1), unit="sim s", desc=desc, disable=not (enabled and sys.stderr.isatty()),
                bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim s [{elapsed}<{remaining}]")


def execute(cfg: RunConfig, progress: bool = True) -> tuple[Run, Score, dict[str, Any]]:
    """Run the configured job: closed loop on the plant, or a gait generated on the nominal model
    and replayed open loop on the plant. Returns the run, its score and extra summary fields."""
    extra: dict[str, Any] = {}
    with _progress(cfg.timeout_s, f"{cfg.controller} {cfg.path.name} on {cfg.plant}", progress) as bar:
        if cfg.plant == "sil":
            from echinus.hw.sil import run_sil

            if cfg.controller != "closed":
                raise v.ConfigError(f"controller = {cfg.controller!r} with plant = 'sil': the firmware runs the "
                                    "closed loop only (use controller = 'closed')")
            if not cfg.fast:
                raise v.ConfigError("fast = false with plant = 'sil': the firmware is the law, there is no Python "
                                    "reference controller to run")
            firmware_gait_check(cfg.gait, cfg.source)
            firmware_robot_check(cfg.robot, cfg.source)
            # the firmware against the nominal simulator with this run's dt, terrain, robot and contact
            run = run_sil(cfg.path, cfg.timeout_s, seed=cfg.seed, sensors=cfg.sensors, plant=cfg.make_plant("nominal"),
                          gait=cfg.gait, progress=bar, faults=cfg.faults or None, yaw_align=cfg.yaw_align)
            extra["firmware"] = {k: run.extra[k] for k in ("update_cycles", "faults_seen", "gait_ack",
                                                           "yaw_align_sent", "yaw_align_ack") if k in run.extra}
            _check_gait_ack(run.extra.get("gait_ack"), cfg)
        elif cfg.controller == "closed":
            plant = cfg.make_plant()
            sensors = cfg.sensors.scaled(getattr(plant, "noise_scale", 1.0))
            run = run_closed_loop(plant, cfg.make_controller(), sensors, cfg.timeout_s, cfg.seed, fast=cfg.fast,
                                  progress=bar, faults=cfg.faults or None)
            if getattr(plant, "draw", None) is not None:
                extra["prototype"] = plant.draw.to_dict()
        else:
            gait, gen = generate_gait(cfg.make_plant("nominal"), cfg.make_controller(), cfg.timeout_s, cfg.seed,
                                      progress=bar)
            extra["generation"] = {"outcome": gen.outcome, "duration_s": float(gen.time[-1]) if len(gen.time) else 0}
            plant = cfg.make_plant()
            run = replay_gait(plant, gait)
            if getattr(plant, "draw", None) is not None:
                extra["prototype"] = plant.draw.to_dict()
    if run.yaw_estimate is not None:  # the yaw alignment: its last estimate and how many windows it used
        y = run.yaw_estimate
        last = float(y[-1]) if len(y) and np.isfinite(y[-1]) else None
        extra["yaw_align"] = {"final_estimate_deg": None if last is None else math.degrees(last),
                              "windows": run.extra.get("yaw_windows"), "used": run.extra.get("yaw_used")}
    return run, score_run(run, cfg.path, cfg.robot), extra


def firmware_gait_check(gait: GaitParams, source: str | None = None) -> None:
    """Before a SIL run: the [gait] values the firmware's fixed-point law refuses ([wire] in defaults.toml),
    each named with its range; the GAIT ACK (_check_gait_ack) catches anything else after the run."""
    from echinus.util import defaults as D

    w = D.WIRE
    t, a = w["time_max"], math.degrees(w["kick_angle_max"])
    limits = (("stall_time", gait.stall_time, t, True, " s"), ("kick_duration", gait.kick_duration, t, True, " s"),
              ("kick_angle_deg", gait.kick_angle_deg, a, True, " deg"),
              ("drift_gain", gait.drift_gain, w["drift_gain_max"], False, ""),
              ("still_distance", gait.still_distance, w["still_distance_max"], False, " centre heights"))
    for key, val, hi, strict, unit in limits:
        if (val >= hi) if strict else (val > hi):
            raise v.ConfigError(f"{v.where(source, f'gait.{key}')} = {val:g} is outside what the firmware accepts "
                                f"(plant = 'sil'): {'below' if strict else 'at most'} {hi:g}{unit} ([wire] in "
                                "defaults.toml)")


def firmware_robot_check(robot: RobotSpec, source: str | None = None) -> None:
    """The firmware is built for one robot (robot_config.h, from defaults.toml's [robot]): its legs, stroke
    and full-duty leg speed. Another [robot] would be driven as if it were that one (a slower leg_speed
    scaled twice: duty from the firmware's speed, then times the plant's), so it is refused."""
    fw = RobotSpec.paper12()
    same = (robot.n_legs == fw.n_legs and np.allclose(robot.leg_directions, fw.leg_directions, atol=1e-6)
            and math.isclose(robot.leg_length_max - robot.leg_length_min, fw.leg_length_max - fw.leg_length_min,
                             rel_tol=1e-6)
            and math.isclose(robot.leg_speed, fw.leg_speed, rel_tol=1e-6))
    if not same:
        raise v.ConfigError(f"{v.where(source, 'robot')}: plant = 'sil' runs the firmware built for {fw.name!r} ("
                            f"{fw.n_legs} legs, stroke {fw.leg_length_max - fw.leg_length_min:g} m, leg_speed "
                            f"{fw.leg_speed:g} m/s); this [robot] ({robot.name!r}, {robot.n_legs} legs, leg_speed "
                            f"{robot.leg_speed:g} m/s) differs: rebuild the firmware for it (tools/gen_defaults.py) "
                            "or use plant = 'nominal'")


def _check_gait_ack(acks: Any, cfg: RunConfig) -> None:
    """The firmware answers GAIT with an ACK; anything but "ok" means it kept its own defaults, so the
    run did not use the [gait] the summary would record: an error, and no outputs are written."""
    from echinus.hw import wire

    if not acks:
        raise v.ConfigError("plant = 'sil': the firmware never acknowledged the GAIT parameters; the run did not "
                            "use the [gait] table")
    bad = [a for a in acks if a != wire.ACK_OK]
    if bad:
        raise v.ConfigError(f"{v.where(cfg.source, 'gait')}: the firmware refused the GAIT parameters "
                            f"({wire.ACK_NAMES.get(bad[0], bad[0])}) and would run on its own defaults; a value is "
                            f"outside what its fixed-point law accepts ([wire] in defaults.toml): {cfg.gait.to_dict()}")


def write_run(out: FsPath, cfg: RunConfig, run: Run, score: Score, extra: dict[str, Any],
              html: bool = True, plot: bool = True) -> list[FsPath]:
    """Write trajectory.csv, summary.json, trajectory.png (if ``plot``) and replay.html (if ``html``) into
    ``out``. All are made in a hidden staging folder inside ``out`` first and moved in only when every one is complete
    (files.staged_dir), so a failure or a signal leaves the previous outputs as they were. An older run's output
    that this run does not write (replay.html under --no-html) is removed in the same commit: the folder holds
    one run."""
    with files.staged_dir(out, owned=RUN_OUTPUTS) as tmp:
        made = _write_run_files(tmp, cfg, run, score, extra, html, plot)
    return [out / p.name for p in made]


def _write_run_files(out: FsPath, cfg: RunConfig, run: Run, score: Score, extra: dict[str, Any],
                     html: bool, plot: bool = True) -> list[FsPath]:
    from echinus.eval.plots import plot_run
    from echinus.eval.replay_html import write_replay

    paths = [out / "trajectory.csv", out / "summary.json"] + ([out / "trajectory.png"] if plot else [])
    ct = cfg.path.cross_track(run.position[:, :2]) if len(run.position) else np.zeros(0)
    files.write_csv(paths[0], {
        "t": run.time, "pos": run.position, "quat": run.orientation, "leg": run.leg_lengths, "cmd": run.commands,
        "heading": run.heading, "imu_quat": run.imu, "camera": run.camera, "cross_track": ct,
    }, {"t": "s", "pos": "m", "quat": "-", "leg": "m", "cmd": "m/s", "heading": "rad", "imu_quat": "-",
        "camera": "m", "cross_track": "m"})
    files.write_json(paths[1], {
        "echinus": __version__, **score.to_dict(), "controller": cfg.controller, "plant": cfg.plant,
        "seed": cfg.seed, "prototype_robot": cfg.seed if cfg.prototype is None else cfg.prototype,
        "path": cfg.path.name, "path_length_m": cfg.path.length,
        "tracker_progress_m": run.progress, **extra, "config": cfg.to_dict(),
    })
    title = (f"{cfg.controller}-loop, {cfg.path.name} path, {cfg.plant} plant, seed {cfg.seed}: "
             f"mean error {100 * score.mean_cross_track:.1f} cm, {score.outcome}")
    if plot:
        files.write_with(paths[2], lambda p: plot_run(run, cfg.path, cfg.terrain, title, p))
    if html:
        paths.append(out / "replay.html")
        write_replay(paths[-1], cfg.robot, run.time, run.position, run.orientation, run.leg_lengths,
                     cfg.path.points, cfg.terrain, title=title)
    return paths


def gait_job(cfg: RunConfig, out: FsPath, progress: bool = True, ensemble: str | None = None,
             posterior: str | os.PathLike[str] | None = None, alphas: Any = None, betas: Any = None) -> list[FsPath]:
    """Generate an open-loop gait on the nominal model and write gait.csv + gait.json. With ``ensemble``
    (``prior:N`` | ``posterior:N``, the latter with ``posterior`` = a fit.json): the candidate laws of the
    (alphas x betas) grid around cfg.gait, each generated on the model (the fit's point for a posterior)
    and deployed on the ensemble's N plants; the one with the lowest mean centroid error is written,
    with every candidate's record in ensemble.json (echinus.eval.robust_gait, docs/gait.md)."""
    if ensemble is None:
        if posterior is not None:
            raise v.ConfigError("--posterior needs --ensemble posterior:N (the number of plants to draw from it)")
        if alphas or betas:
            raise v.ConfigError("--alphas / --betas are the candidate grid of --ensemble; give --ensemble KIND:N")
        with _progress(cfg.timeout_s, f"gait {cfg.path.name}", progress) as bar:
            gait, _ = generate_gait(cfg.make_plant("nominal"), cfg.make_controller(), cfg.timeout_s, cfg.seed,
                                    progress=bar)
        record = None
    else:
        gait, record = _ensemble_gait(cfg, ensemble, posterior, alphas, betas, progress)
    with files.staged_dir(out, owned=GAIT_OUTPUTS) as tmp:
        made = list(gait.write(tmp / "gait.csv"))
        if record is not None:
            files.write_json(tmp / "ensemble.json", record)
            made.append(tmp / "ensemble.json")
    return [out / p.name for p in made]


def _ensemble_gait(cfg: RunConfig, ensemble: str, posterior: str | os.PathLike[str] | None, alphas: Any, betas: Any,
                   progress: bool) -> tuple[GaitFile, dict[str, Any]]:
    import dataclasses
    import json

    from tqdm import tqdm

    from echinus.eval import robust_gait as rg

    es = rg.EnsembleSpec.parse(ensemble)
    if es.kind == "posterior" and posterior is None:
        raise v.ConfigError(f"--ensemble {ensemble}: a posterior ensemble needs --posterior FIT_JSON (calibrate's)")
    if es.kind == "prior" and posterior is not None:
        raise v.ConfigError(f"--ensemble {ensemble} with --posterior {posterior}: use --ensemble posterior:N to draw "
                            "the plants from the fit")
    if cfg.policy is not None:
        raise v.ConfigError("--ensemble searches the gait law's parameters; it cannot be combined with --policy")
    if es.kind == "prior":
        def model() -> Any:
            return cfg.make_plant("nominal")

        plants = rg.prior_plants(cfg.robot, cfg.contact, es.size, terrain=cfg.terrain, dt=cfg.dt)
        source: dict[str, Any] = {"kind": "prior", "seeds": [int(p.draw.seed) for p in plants]}
    else:
        fpath = FsPath(str(posterior))
        try:
            fit = json.loads(fpath.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise v.ConfigError(f"--posterior {fpath}: cannot read it as JSON ({e})") from None
        point, draws = rg.posterior_draws(fit, cfg.robot.n_legs, es.size, str(fpath))

        def model() -> Any:  # the gait is generated on the fit's point
            return rg.model_plant(cfg.robot, cfg.contact, point["mu_s"], point["k_n"], point["leg_gains"],
                                  cfg.terrain, cfg.dt)

        plants = [rg.model_plant(cfg.robot, cfg.contact, d["mu_s"], d["k_n"], d["leg_gains"], cfg.terrain, cfg.dt,
                                 d["yaw_offset_rad"]) for d in draws]
        source = {"kind": "posterior", "fit": str(fpath), "point": point, "draws": draws}
    grid = rg.candidate_grid(cfg.gait, alphas or rg.ALPHAS_DEG, betas or rg.BETAS_DEG)
    base = cfg.make_controller()

    def controller(gp: GaitParams) -> ClosedLoopController:
        return dataclasses.replace(base, gait=gp)

    with tqdm(total=len(grid), unit="candidate", desc=f"gait {cfg.path.name} over {ensemble}",
              disable=not (progress and sys.stderr.isatty())) as bar:
        res = rg.robust_gait(model, controller, grid, plants, cfg.timeout_s, cfg.seed, progress=bar)
    return res.gait, {**res.to_dict(), "ensemble": source, "path": cfg.path.name}


def replay_job(gait_path: FsPath, cfg: RunConfig, out: FsPath, html: bool = True) -> tuple[list[FsPath], Score]:
    """Deploy a gait file on cfg.plant with no feedback; score against the gait's own path."""
    gait = GaitFile.read(gait_path, robot=cfg.robot)
    if gait.ticks == 0:
        raise v.ConfigError(f"gait file {gait_path}: 0 rows, nothing to replay")
    pinfo = gait.meta.get("path")
    path = cfg.path
    if isinstance(pinfo, dict) and "points" in pinfo:
        path = Route(pinfo["points"], name=str(pinfo.get("name", "gait")), closed=bool(pinfo.get("closed", False)))
    cfg.path = path
    extra: dict[str, Any] = {"gait_file": str(gait_path)}
    if cfg.plant == "sil":  # the gait streamed to the firmware as LEGS frames, against the nominal simulator
        from echinus.hw.leg_stream import replay_sil

        plant = cfg.make_plant("nominal")
        run = replay_sil(gait, plant, sensors=cfg.sensors, seed=cfg.seed)
        extra["firmware"] = {k: run.extra[k] for k in ("update_cycles", "faults_seen")}
    else:
        plant = cfg.make_plant()
        run = replay_gait(plant, gait)
    score = score_run(run, path, cfg.robot)
    if getattr(plant, "draw", None) is not None:
        extra["prototype"] = plant.draw.to_dict()
    cfg.controller = "open"
    return write_run(out, cfg, run, score, extra, html=html), score


def describe(score: Score) -> str:
    return (f"outcome {score.outcome}, completion {100 * score.completion:.0f} %, mean cross-track error "
            f"{100 * score.mean_cross_track:.1f} cm (max {100 * score.max_cross_track:.1f} cm), "
            f"{score.duration:.0f} s simulated")


__all__ = ["GAIT_OUTPUTS", "RUN_OUTPUTS", "RunConfig", "describe", "execute", "gait_job", "replay_job", "write_run"]
