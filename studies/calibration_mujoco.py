"""Out of the model's class: what does calibrating echinus against recorded runs of the MuJoCo plant buy?
(docs/calibration.md, "Out of the model's class: MuJoCo").

MuJoCo is a different physics for the same robot (elliptic friction cone solved with the normal force,
soft constraints with an added mass, no tangential spring, a velocity servo per leg that runs slow under
load; docs/cross-check.md), so no echinus parameter set reproduces it exactly. The study:

1. records closed-loop MuJoCo runs (``echinus run --plant mujoco``): ``fit`` pairs, each calibrated on
   its own (``echinus calibrate``), and ``holdout`` runs used by no fit;
2. prediction error on the held-out runs (the multiple-shooting metric of ``calibrate``: every window
   simulated from its measured start with the recorded commands, predicted vs recorded attitude change
   and camera path change at the window's end), nominal model vs each calibration, on all windows and on
   the windows the start screen keeps (the screen at the nominal parameters, the same set for every model);
3. the open-loop deployment of Fig. 10: the proposed gait generated on the nominal model, on each
   calibrated model (read back from its ``model.toml``, as ``echinus gait --config`` does) and, as the
   floor a perfect model would reach, on MuJoCo itself; plus the discrete baseline; each replayed on the
   MuJoCo plant (deterministic: one deployment per gait) and scored as Fig. 10 (centroid error).

    python studies/calibration_mujoco.py [--out DIR]

writes ``study.json`` (every number), ``study.md`` (the tables) and ``deploy.png`` (and the runs and fits
it made) into ``--out`` (default ``docs/results/calibration_mujoco/``). Its seeds are the MuJoCo runs'
own (1-6, the split ``other`` of the seed rule: nothing is tuned on them).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from echinus.calibration.logs import choose_windows, load_run
from echinus.calibration.problem import Params, Problem, value_of
from echinus.calibration.report import calibrate, prediction_error
from echinus.control.controller import ClosedLoopController, default_timeout
from echinus.control.gait import GaitParams
from echinus.control.loop import Run, generate_gait, replay_gait
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.eval.runs import RunConfig, execute, write_run
from echinus.eval.scoring import score_run
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.sim.plants import make_plant
from echinus.util import files

SPEC = RobotSpec.paper12()


RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "calibration_mujoco"  # the default --out


def record(out: Path, path: str, seed: int, plant: str = "mujoco") -> Path:
    """One closed-loop run on ``plant``, written as ``echinus run`` writes it (the calibration's input)."""
    d = out / "runs" / f"{plant}_{path}_s{seed}"
    if not (d / "summary.json").is_file():
        cfg = RunConfig(controller="closed", plant=plant, seed=seed, path=Route.preset(path))
        run, score, extra = execute(cfg, progress=False)
        write_run(d, cfg, run, score, extra, html=False)
    return d


def heldout(dirs: list[Path], models: dict[str, Params], window_s: float, per_run: int) -> dict[str, Any]:
    """Per held-out run: the prediction error of every model (``prediction_error``) on all windows and
    on the windows the start screen keeps at the nominal parameters."""
    names = list(models)
    out: dict[str, Any] = {}
    for d in dirs:
        log = load_run(d)
        pb = Problem([log], choose_windows([log], window_s, per_run), ContactParams())
        row: dict[str, Any] = {"windows": len(pb.windows)}
        row["all"] = dict(zip(names, prediction_error(pb, list(models.values())), strict=True))
        flip = pb.start_sensitive(models["nominal"])
        keep = [w for w, f in zip(pb.windows, flip, strict=True) if not f]
        row["windows_screened"] = len(keep)
        if len(keep) >= 3:
            ps = Problem([log], keep, ContactParams())
            row["screened"] = dict(zip(names, prediction_error(ps, list(models.values())), strict=True))
        out[d.name] = row
    return out


def _gait_on(plant: Any, path: Route) -> Any:
    gait, _ = generate_gait(plant, ClosedLoopController(SPEC, path, GaitParams()), default_timeout(path), 0)
    return gait


def _score(run: Run, path: Route) -> dict[str, Any]:
    s = score_run(run, path, SPEC).to_dict()
    end = path.points[0] if path.closed else path.points[-1]
    s["end_error_m"] = float(np.linalg.norm(run.position[-1, :2] - end)) if len(run.position) else math.nan
    return s


def placement_yaw(deployment: int) -> float:
    """[rad] the placement error of deployment d: 0 for d = 0, else N(0, 1 deg) from the prototype plant's
    deployment stream (sim.plants.draw_prototype), so "new deployments" mean the same on both plants."""
    if deployment == 0:
        return 0.0
    return math.radians(float(np.random.default_rng([0x6465706C, int(deployment)]).normal(0.0, 1.0)))


def _placed(gait: Any, yaw: float) -> dict[str, Any]:
    from echinus.util.quat import quat_mul

    init = dict(gait.initial)
    qz = np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])
    init["orientation"] = quat_mul(qz, np.asarray(init.get("orientation", (1.0, 0.0, 0.0, 0.0)))).tolist()
    return init


def deploy(paths: list[str], model_files: dict[str, Path],
           deployments: int = 5) -> tuple[dict[str, Any], dict[str, Any]]:
    """Fig. 10 on the MuJoCo plant. Gaits: ``proposed/nominal`` (generated on ContactParams()), one
    ``proposed/NAME`` per calibrated model.toml, ``proposed/mujoco`` (generated on MuJoCo: the floor of
    a perfect model) and ``discrete``; each replayed on MuJoCo from ``deployments`` placements (yaw
    ``placement_yaw(d)``). Returns (per path and gait: every deployment's score and their mean / std of
    the centroid error; the first deployment's xy track for the figure)."""
    from echinus.planners import baseline_gait

    scores: dict[str, Any] = {}
    tracks: dict[str, Any] = {}
    for q in paths:
        path = Route.preset(q)
        gens: dict[str, Any] = {"proposed/nominal": make_plant("nominal", SPEC)}
        for name, f in model_files.items():
            gens[f"proposed/{name}"] = RunConfig.from_toml(f).make_plant("nominal")  # as `echinus gait --config`
        gens["proposed/mujoco"] = make_plant("mujoco", SPEC)
        gaits = {k: _gait_on(p, path) for k, p in gens.items()}
        gaits["discrete"] = baseline_gait("discrete", SPEC, path)
        scores[q], tracks[q] = {}, {}
        for k, g in gaits.items():
            runs = [replay_gait(make_plant("mujoco", SPEC), g, _placed(g, placement_yaw(d)))
                    for d in range(deployments)]
            each = [_score(r, path) for r in runs]
            err = [e["centroid_error_m"] for e in each]
            scores[q][k] = {"deployments": each, "mean_error_m": float(np.mean(err)), "std_error_m": float(np.std(err)),
                            "completion": float(np.mean([e["completion"] for e in each])),
                            "end_error_m": float(np.mean([e["end_error_m"] for e in each]))}
            tracks[q][k] = runs[0].position[::20, :2].tolist()
            if k.startswith("proposed/") and k != "proposed/mujoco":  # the gait on its own model: no mismatch
                scores[q][k]["on_own_model"] = _score(replay_gait(gens[k], g), path)
    return scores, tracks


HOLDS = {"yaw": {"imu_yaw_offset": 0.0, "imu_yaw_rate": SensorConfig().imu_yaw_drift},  # the MuJoCo runs' truth
         "gains": {"leg_gains": 1.0}}  # MuJoCo's legs are identical


def parse_fit(spec: str) -> tuple[str, list[int], dict[str, float]]:
    """``A-B[-C..][:HOLD[+HOLD]]`` (seeds of the fit runs; HOLDS by name) -> (name, seeds, hold)."""
    seeds_s, _, holds = spec.partition(":")
    seeds = [int(x) for x in seeds_s.split("-") if x]
    hold: dict[str, float] = {}
    for h in (x for x in holds.split("+") if x):
        if h not in HOLDS:
            raise SystemExit(f"--fits {spec!r}: hold {h!r} is unknown; allowed: {', '.join(HOLDS)}")
        hold.update(HOLDS[h])
    name = "cal_" + "".join(str(x) for x in seeds) + "".join(f"_{h}" for h in holds.split("+") if h)
    return name, seeds, hold


def study(out: str | Path, fit_specs: list[str], holdout_seeds: list[int], holdout_paths: list[str],
          paths: list[str], fit_path: str = "s", window_s: float = 2.0, per_run: int = 40, iterations: int = 8,
          cma: int = 0, deployments: int = 5) -> dict[str, Any]:
    o = Path(out)
    t0 = time.monotonic()
    fits: dict[str, Any] = {}
    models: dict[str, Params] = {"nominal": Params(ContactParams().mu_s, ContactParams().k_n, np.ones(SPEC.n_legs),
                                                   0.0, 0.0)}
    model_files: dict[str, Path] = {}
    for fs in fit_specs:
        name, seeds, hold = parse_fit(fs)
        dirs: list[str | Path] = [record(o, fit_path, s) for s in seeds]
        res, made = calibrate(dirs, o / name, window_s=window_s, per_run=per_run, cma_generations=cma,
                              max_iter=iterations, progress=False, hold=hold)
        fj = json.loads(made[1].read_text())
        fits[name] = {"runs": [str(d) for d in dirs], "hold": hold, "cost_nominal": res.cost0, "cost": res.cost,
                      "windows": fj["windows"], "dropped": fj["windows_dropped_start_sensitive"],
                      "parameters": {k: {"value": value_of(res.params, k), "ci95": list(res.ci[k]),
                                         "identifiable": res.identifiable[k][0]} for k in res.names}}
        models[name] = res.params
        model_files[name] = made[0]
        print(f"{name}: cost {res.cost0:.0f} -> {res.cost:.0f}; mu_s {res.params.mu_s:.4f}, k_n {res.params.k_n:.0f}",
              flush=True)
    held_dirs = [record(o, q, s) for q in holdout_paths for s in holdout_seeds]
    held = heldout(held_dirs, models, window_s, per_run)
    # the metric's floor: the same runs on echinus's own nominal plant, predicted by the true (nominal) model
    floor = heldout([record(o, q, s, plant="nominal") for q in holdout_paths for s in holdout_seeds],
                    {"nominal": models["nominal"]}, window_s, per_run)
    print("held-out prediction errors done", flush=True)
    scores, tracks = deploy(paths, model_files, deployments)
    result = {"fit_path": fit_path, "fits": fits, "holdout": held, "floor": floor, "deploy": scores,
              "deployments": deployments, "wall_s": time.monotonic() - t0}
    files.write_json(o / "study.json", result)
    files.write_text(o / "study.md", report(result))
    files.write_with(o / "deploy.png", lambda p: _figure(tracks, paths, p))
    return result


def _rms(rows: dict[str, Any], model: str, key: str, part: str = "all") -> float:
    vals = [r[part][model][key] for r in rows.values() if part in r]
    return float(np.sqrt(np.mean(np.square(vals)))) if vals else math.nan


def report(r: dict[str, Any]) -> str:
    fits, held, dep = r["fits"], r["holdout"], r["deploy"]
    names = list(fits)
    lines = ["# echinus calibrated against the MuJoCo plant", "",
             "## Fitted parameters (truth: MuJoCo's mapping of ContactParams(); no yaw offset; IMU yaw drift "
             "+1.45e-4 rad/s)", "",
             "| parameter | nominal | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    nominal = {"mu_s": 0.6, "k_n": 2e4, "imu_yaw_offset": 0.0, "imu_yaw_rate": 0.0, "restitution": 0.3,
               "k_s_ratio": 1.0}
    keys = list(next(iter(fits.values()))["parameters"]) if fits else []
    for k in keys:
        cells = []
        for n in names:
            p = fits[n]["parameters"][k]
            cells.append(f"{p['value']:.5g} [{p['ci95'][0]:.4g}, {p['ci95'][1]:.4g}]"
                         + ("" if p["identifiable"] else " (n.i.)"))
        lines.append(f"| {k} | {nominal.get(k, 1.0):.4g} | " + " | ".join(cells) + " |")
    lines += ["", "| fit | windows (dropped by the screen) | robust cost nominal -> fit |", "|---|---|---|"]
    for n in names:
        f = fits[n]
        lines.append(f"| {n} | {f['windows']} ({f['dropped']}) | {f['cost_nominal']:.0f} -> {f['cost']:.0f} |")
    models = ["nominal"] + names
    lines += ["", "## Held-out prediction error (window ends; multiple shooting as in calibrate)", "",
              "| run | windows (screened) | " + " | ".join(f"{m}: att [deg] / pos [cm] / cost" for m in models)
              + " |", "|---|---|" + "---|" * len(models)]
    for run, row in held.items():
        for part in ("all", "screened"):
            if part not in row:
                continue
            cells = [f"{row[part][m]['attitude_rms_deg']:.2f} / {100 * row[part][m]['position_rms_m']:.2f} / "
                     f"{row[part][m]['robust_cost']:.0f}" for m in models]
            n = row["windows"] if part == "all" else row["windows_screened"]
            lines.append(f"| {run} ({part}) | {n} | " + " | ".join(cells) + " |")
    for part in ("all", "screened"):
        lines.append(f"| RMS over runs ({part}) | | " + " | ".join(
            f"{_rms(held, m, 'attitude_rms_deg', part):.2f} / {100 * _rms(held, m, 'position_rms_m', part):.2f} / -"
            for m in models) + " |")
    fl = r.get("floor", {})
    for part in ("all", "screened") if fl else ():  # echinus's own runs predicted by the true (nominal) model
        lines.append(f"| floor: the same runs on echinus's nominal plant, true model ({part}) | | "
                     f"{_rms(fl, 'nominal', 'attitude_rms_deg', part):.2f} / "
                     f"{100 * _rms(fl, 'nominal', 'position_rms_m', part):.2f} / - |" + " |" * (len(models) - 1))
    gaits = list(next(iter(dep.values()))) if dep else []
    lines += ["", f"## Open-loop deployment on MuJoCo ({r.get('deployments', 1)} placements each; Fig. 10 metric: "
              "centroid error mean +- std, completion, end error)", "",
              "| path | " + " | ".join(gaits) + " |", "|---|" + "---|" * len(gaits)]
    for q, row in dep.items():
        lines.append(f"| {q} | " + " | ".join(
            f"{100 * row[g]['mean_error_m']:.1f} +- {100 * row[g]['std_error_m']:.1f} cm, "
            f"{100 * row[g]['completion']:.0f} %, end {100 * row[g]['end_error_m']:.0f} cm" for g in gaits) + " |")
    lines += ["", "Same gaits on their own model (no mismatch, one deployment):", ""]
    for q, row in dep.items():
        own = [f"{g}: {100 * row[g]['on_own_model']['centroid_error_m']:.1f} cm" for g in gaits
               if "on_own_model" in row[g]]
        lines.append(f"- {q}: " + ", ".join(own))
    lines += ["", f"Wall time {r['wall_s']:.0f} s.", ""]
    return "\n".join(lines)


def _figure(tracks: dict[str, Any], paths: list[str], file: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, len(paths), figsize=(4.5 * len(paths), 4.3), squeeze=False)
    for ax, q in zip(axs[0], paths, strict=True):
        p = Route.preset(q)
        ax.plot(p.points[:, 0], p.points[:, 1], "r-", lw=2, label="path")
        for k, xy in tracks[q].items():
            a = np.asarray(xy)
            ax.plot(a[:, 0], a[:, 1], lw=1.2, ls=":" if k == "discrete" else "-", label=k)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{q}: deployed open loop on MuJoCo")
        ax.grid(alpha=0.3)
    axs[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(file, dpi=110, format="png")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--fits", default="1-2,3-4,1-2-3-4,1-2:yaw,1-2:yaw+gains",
                    help="calibrations: seeds of their runs A-B[-C..], optionally :yaw, :gains, :yaw+gains (held at "
                         "the MuJoCo truth)")
    ap.add_argument("--fit-path", default="s")
    ap.add_argument("--holdout-seeds", default="5,6")
    ap.add_argument("--holdout-paths", default="s,line,o")
    ap.add_argument("--paths", default="line,s,o", help="paths of the open-loop deployment (Fig. 10)")
    ap.add_argument("--deployments", type=int, default=5, help="placements per gait on MuJoCo")
    ap.add_argument("--windows", type=int, default=40, help="windows per run")
    ap.add_argument("--iterations", type=int, default=8)
    ap.add_argument("--cma", type=int, default=0)
    a = ap.parse_args(argv)
    study(a.out, [f for f in a.fits.split(",") if f], [int(s) for s in a.holdout_seeds.split(",") if s],
          [q for q in a.holdout_paths.split(",") if q], [q for q in a.paths.split(",") if q], a.fit_path,
          per_run=a.windows, iterations=a.iterations, cma=a.cma, deployments=a.deployments)
    print(Path(a.out) / "study.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
