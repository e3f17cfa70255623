"""Experiment 9 (issue 10, extension of Fig. 10): the proposed open-loop gait generated on a model
calibrated from recorded runs of each prototype robot, deployed on new deployments of the same robot,
beside the gaits of Fig. 10 deployed on the same robots.

Per prototype robot K (a range used nowhere else), the protocol's ``calibration`` says what is recorded:
"plan" (the default since issue 26): the designed calibration manoeuvre (``echinus calibrate --plan
--settle S --through-rolls``, designed once on the nominal model) deployed open loop on K with deployment
plan_seed, fitted through its rolls with plan.md's line and ``--fit-start-xy``; "s_runs" (before issue 26):
two closed-loop S runs (``echinus run --plant prototype --prototype K --seed S`` for S in record_seeds).
The runs are written as run folders, ``echinus calibrate`` fits the model to them (it reads only what a
robot records), the proposed gait is generated on the fitted model.toml, and every method's gait is
deployed on K with the deploy_seeds (placements the fit never saw). Columns: proposed (the default law
generated on the nominal model alone, as Fig. 10 before issue 26), prior ensemble (the law picked over
the prototype prior, experiment 3's proposed gait), calibrated (generated on the fitted point), calibrated
ensemble (the law picked over plants drawn from the robot's fit.json posterior, generated on its point:
echinus.eval.robust_gait), true model (generated on K's drawn parameters: what a perfect calibration
gives), discrete, IK; and the no-mismatch figure (the nominal gait on the nominal plant). The unit of
the statistics is the robot: a robot's deployments differ only in placement, so each robot's mean over
its deployments is one sample.
"""

from __future__ import annotations

import contextlib
import json
import math
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from echinus.eval.experiments.common import (
    Context,
    Section,
    TrialResult,
    _cm,
    _diverged,
    ensemble_method,
    make_path,
    trial_generate_model,
    trial_generate_posterior,
    trial_generate_true,
    trial_replay,
    trial_replay_robot,
)
from echinus.util import validation as v

METHODS = ("proposed", "prior ensemble", "calibrated", "calibrated ensemble", "true model", "discrete",
           "ik")  # the order of the table and figure
SHARED = ("proposed", "prior ensemble", "discrete", "ik")  # one gait for every robot (the others per robot)
CALIBRATIONS = ("plan", "s_runs")  # the protocol's ``calibration``: what each robot records for its fit


def _record(path_name: str, prototype: int, seed: int, folder: str) -> dict[str, Any]:
    """One recorded closed-loop run, written as ``echinus run`` writes it; the drawn parameters are
    returned for the report but not written (a real robot's log does not know them)."""
    from echinus.eval.runs import RunConfig, execute, write_run

    cfg = RunConfig(controller="closed", plant="prototype", prototype=prototype, seed=seed, path=make_path(path_name))
    run, score, extra = execute(cfg, progress=False)
    truth = extra.pop("prototype")
    write_run(Path(folder), cfg, run, score, extra, html=False, plot=False)  # calibrate reads csv + json only
    return {"truth": truth, "outcome": score.outcome, "duration_s": score.duration}


def _record_plan(gait: Any, prototype: int, seed: int, folder: str) -> dict[str, Any]:
    """The calibration plan deployed open loop on prototype K with its sensors (what ``echinus robot
    --gait`` records), written as a run folder; K's drawn parameters are returned, not written."""
    from echinus.calibration import design
    from echinus.control.routes import Route
    from echinus.eval.runs import RunConfig, write_run
    from echinus.eval.scoring import score_run
    from echinus.sim.plants import make_plant

    cfg = RunConfig(controller="open", plant="prototype", prototype=prototype, seed=seed, path=Route.preset("line"),
                    timeout=gait.duration + 1.0)
    plant = make_plant("prototype", cfg.robot, seed=seed, prototype=prototype)
    run = design.record(plant, gait, cfg.sensors.scaled(plant.noise_scale), seed)
    score = score_run(run, cfg.path, cfg.robot)
    write_run(Path(folder), cfg, run, score, {"plan": True}, html=False, plot=False)
    return {"truth": plant.draw.to_dict(), "outcome": "plan", "duration_s": gait.duration}


def check_protocol(p: dict[str, Any]) -> dict[str, Any]:
    """The calibration keys of the protocol, validated (ConfigError naming the key, value and range);
    returns them with their defaults."""
    cal = p.get("calibration", "plan")
    if cal not in CALIBRATIONS:
        raise v.ConfigError(f"calibrated.calibration = {cal!r}: allowed {', '.join(repr(c) for c in CALIBRATIONS)} "
                            "(the designed plan, or two closed-loop runs on record_path)")
    return {"calibration": cal,
            "plan_budget": v.in_range(p.get("plan_budget", 120.0), "calibrated.plan_budget", 10.0, 600.0, unit="s"),
            "plan_settle": v.in_range(p.get("plan_settle", 1.0), "calibrated.plan_settle", 0.0, 5.0, unit="s"),
            "plan_iterations": v.integer(p.get("plan_iterations", 12), "calibrated.plan_iterations", 1, 10_000),
            "plan_seed": v.integer(p.get("plan_seed", 1), "calibrated.plan_seed", 0, 2**63 - 1)}


def _design_plan(ctx: Context, c: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    """The calibration plan (designed once on the nominal model, the same for every robot), written to
    OUT/calibrated/plan (gait.csv, gait.json, plan.json, plan.md) as ``calibrate --plan`` writes it."""
    from echinus.calibration import design
    from echinus.control.gaitfile import GaitFile

    plan = design.design(budget_s=c["plan_budget"], settle_s=c["plan_settle"], through_rolls=True,
                         threads=ctx.workers)
    folder = ctx.out / "calibrated" / "plan"
    design.write_plan(plan, folder)
    return GaitFile.read(folder / "gait.csv"), json.loads((folder / "plan.json").read_text(encoding="utf-8"))


def _deploy(method: str, path_name: str, robot: int, deploys: list[int], payload: Any,
            gait_params: Any = None) -> list[TrialResult]:
    """One method's gait for one robot, deployed on each of ``deploys``: ``payload`` is the calibrated
    [model] table (method "calibrated"), (fit.json, ensemble name) ("calibrated ensemble"), the shared
    gait (SHARED) or None (true model)."""
    from echinus.sim.world import SimulationError

    path = make_path(path_name)
    try:
        if method == "calibrated":
            gait = trial_generate_model(path, payload, gait_params)
        elif method == "calibrated ensemble":
            gait = trial_generate_posterior(path, payload[0], payload[1], gait_params)
        elif method == "true model":
            gait = trial_generate_true(path, robot, gait_params)
        else:
            gait = payload
    except SimulationError as e:  # a gait that cannot be generated is an error, as in the other experiments
        raise RuntimeError(f"generating the {method} gait for robot {robot} on {path_name}: {e}") from e
    out = []
    for s in deploys:
        try:
            out.append(trial_replay_robot(gait, path, robot, s))
        except SimulationError as e:  # a deployment that diverges is a failed trial, counted
            out.append(_diverged(str(e)))
    return out


def mean_ci(x: Any, confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and its Student-t interval (nan, nan for fewer than two samples)."""
    from scipy.stats import t

    a = np.asarray(x, dtype=np.float64)
    m = float(np.mean(a))
    if len(a) < 2:
        return m, math.nan, math.nan
    h = float(t.ppf(0.5 + confidence / 2, len(a) - 1) * np.std(a, ddof=1) / math.sqrt(len(a)))
    return m, m - h, m + h


def _calibrate_all(ctx: Context, p: dict[str, Any], c: dict[str, Any], robots: list[int],
                   logs: Path) -> tuple[dict[int, Any], dict[int, Any], dict[str, Any], dict[str, Any]]:
    """Record each robot's runs (in ``logs``), calibrate, and return its [model] table, its fit.json,
    the fit summary (keyed by robot as a string, as results.json has it) and the plan's summary (empty
    for "s_runs")."""
    from echinus.calibration.report import calibrate

    kw: dict[str, Any]
    plan_info: dict[str, Any] = {}
    if c["calibration"] == "plan":
        gait, pj = _design_plan(ctx, c)
        names = {k: [f"p{k}_plan"] for k in robots}
        jobs: list[Any] = [(_record_plan, (gait, k, c["plan_seed"], str(logs / "recorded" / f"p{k}_plan")), {})
                           for k in robots]
        pc = pj["calibrate"]  # plan.md's line, with --fit-start-xy (docs/calibration.md, "Windows through the rolls")
        kw = {"window_s": float(pc["window_s"]), "per_run": int(pc["windows"]) + 10,
              "max_iter": c["plan_iterations"], "roll_tilt_deg": float(pc["roll_tilt_deg"]),
              "still_xy": bool(pc["still_xy"]), "still_s": float(pc.get("still_s", 0.0)),
              "fit_starts": True, "start_xy": True}
        plan_info = {"duration_s": pj["duration_s"], "windows": pc["windows"], "command": pc["command"],
                     "probes": sum(s["kind"] == "probe" for s in pj["segments"]),
                     "rolls": sum(s["kind"] == "roll" for s in pj["segments"]),
                     "cramer_rao_sd": pj["cramer_rao_sd"]}
    else:
        names = {k: [f"p{k}_s{s}" for s in p["record_seeds"]] for k in robots}
        jobs = [(_record, (str(p["record_path"]), k, int(s), str(logs / "recorded" / f"p{k}_s{s}")), {})
                for k in robots for s in p["record_seeds"]]
        kw = {"per_run": int(p["windows"]), "max_iter": int(p["iterations"])}
    rec = ctx.run(jobs, "calibrated: record")
    per = len(jobs) // len(robots)
    truth = {k: rec[i * per]["truth"] for i, k in enumerate(robots)}
    models: dict[int, Any] = {}
    posteriors: dict[int, Any] = {}
    fits: dict[str, Any] = {}
    out = ctx.out.resolve()
    for i, k in enumerate(robots):
        # relative to the temporary folder, so that fit.json and report.md name the runs the same each time
        dirs: list[str | Path] = [Path("recorded") / n for n in names[k]]
        c0 = time.process_time()
        with contextlib.chdir(logs):
            res, made = calibrate(dirs, out / "calibrated" / f"p{k}", threads=ctx.workers, progress=False, **kw)
        models[k] = tomllib.loads(made[0].read_text(encoding="utf-8"))["model"]
        posteriors[k] = json.loads(made[1].read_text(encoding="utf-8"))  # fit.json: the posterior's intervals
        g_true = np.asarray(truth[k]["leg_gains"])
        fits[str(k)] = {
            "mu_s": [truth[k]["mu_s"], res.params.mu_s], "k_n": [truth[k]["k_n"], res.params.k_n],
            "gain_rms_error_fit": float(np.sqrt(np.mean((res.params.gains - g_true) ** 2))),
            "gain_rms_error_nominal": float(np.sqrt(np.mean((1.0 - g_true) ** 2))),
            "leg_gains": [g_true.tolist(), np.asarray(res.params.gains).tolist()],
            "cost_nominal": res.cost0, "cost": res.cost, "fit_cpu_s": round(time.process_time() - c0, 2),
            "recorded": [{"outcome": r["outcome"], "duration_s": r["duration_s"]} for r in rec[i * per:(i + 1) * per]]}
    return models, posteriors, fits, plan_info


def gait_key(p: dict[str, Any], method: str) -> str:
    """The gait cache's name of a shared method."""
    return ensemble_method(p["prior_ensemble"]) if method == "prior ensemble" else method


def gaits(p: dict[str, Any]) -> list[tuple[str, str]]:
    """The (method, path) gaits shared by every robot (the others are generated per robot)."""
    return [(gait_key(p, m), str(q)) for q in p["paths"] for m in METHODS if m in SHARED
            and m in p.get("methods", METHODS)]


def _payload(ctx: Context, p: dict[str, Any], method: str, robot: int, path: str, models: dict[int, Any],
             posteriors: dict[int, Any]) -> Any:
    if method == "calibrated":
        return models[robot]
    if method == "calibrated ensemble":
        return posteriors[robot], ensemble_method(p["ensemble"], p.get("ensemble_alphas"), p.get("ensemble_betas"))
    return ctx.gaits.get((gait_key(p, method), path))


def exp_calibrated(ctx: Context, p: dict[str, Any]) -> Section:
    paths = [str(q) for q in p["paths"]]
    robots = list(range(int(p["first_prototype"]), int(p["first_prototype"]) + int(p["prototypes"])))
    deps = [int(s) for s in p["deploy_seeds"]]
    asked = [str(m) for m in p.get("methods", METHODS)]
    bad = [m for m in asked if m not in METHODS]
    if bad or "calibrated" not in asked or "proposed" not in asked:
        raise v.ConfigError(f"calibrated.methods = {asked!r}: allowed {', '.join(METHODS)}, with 'proposed' and "
                            "'calibrated' among them")
    methods = [m for m in METHODS if m in asked]
    c = check_protocol(p)
    seen, key = ({c["plan_seed"]}, "plan_seed") if c["calibration"] == "plan" else \
        ({int(s) for s in p["record_seeds"]}, "record_seeds")
    clash = set(deps) & seen
    if clash:
        raise v.ConfigError(f"calibrated.deploy_seeds {sorted(clash)} are also {key}: the gaits must be "
                            "deployed on deployments the calibration never saw")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="echinus-calibrated-") as tmp:
        models, posteriors, fits, plan_info = _calibrate_all(ctx, p, c, robots, Path(tmp))
    t1 = time.perf_counter()
    ctx.gaits_for(gaits(p), "calibrated: gaits")
    t2 = time.perf_counter()
    keys = [(m, k, q) for q in paths for m in methods for k in robots]
    jobs: list[Any] = [(_deploy, (m, q, k, deps, _payload(ctx, p, m, k, q, models, posteriors), ctx.gait), {})
                       for m, k, q in keys]
    jobs += [(trial_replay, (ctx.gaits[("proposed", q)], make_path(q), "nominal", 0), {}) for q in paths]
    res = ctx.run(jobs, "calibrated: generate, deploy")
    walls = {"record_and_calibrate": t1 - t0, "baseline_gaits": t2 - t1,
             "generate_and_deploy": time.perf_counter() - t2}
    runs: dict[tuple[str, int, str], list[TrialResult]] = dict(zip(keys, res[:len(keys)], strict=True))
    ideal = {q: r.score["centroid_error_m"] for q, r in zip(paths, res[len(keys):], strict=True)}
    sec = _section(ctx, p, c, paths, methods, robots, deps, runs, ideal, fits)
    sec.numbers["wall_s"] = {k: round(x, 2) for k, x in walls.items()}
    sec.numbers["calibration_protocol"] = {**c, **({"plan": plan_info} if plan_info else {})}
    return sec


def _recorded(p: dict[str, Any], c: dict[str, Any]) -> str:
    """The setup's sentence on what each robot recorded and how it was fitted."""
    if c["calibration"] == "plan":
        return (f"the designed calibration plan (`echinus calibrate --plan --budget {c['plan_budget']:g} --settle "
                f"{c['plan_settle']:g} --through-rolls`, designed once on the nominal model: OUT/calibrated/plan) "
                f"deployed open loop with deployment {c['plan_seed']} and recorded as a run folder, `echinus "
                "calibrate` on it with plan.md's line (windows through the rolls) and `--fit-start-xy` "
                f"({c['plan_iterations']} Gauss-Newton evaluations)")
    return (f"closed-loop runs on the {p['record_path']} path with deployments "
            f"{', '.join(str(s) for s in p['record_seeds'])} recorded as run folders, `echinus calibrate` "
            f"({p['windows']} windows per run, {p['iterations']} Gauss-Newton evaluations)")


def _section(ctx: Context, p: dict[str, Any], c: dict[str, Any], paths: list[str], methods: list[str],
             robots: list[int], deps: list[int], runs: dict[tuple[str, int, str], list[TrialResult]],
             ideal: dict[str, float], fits: dict[str, Any]) -> Section:
    rows: list[list[Any]] = []
    nums: dict[str, Any] = {}
    for q in paths:
        for m in methods:
            per_robot = [float(np.mean([r.score["centroid_error_m"] for r in runs[(m, k, q)]])) for k in robots]
            mean, lo, hi = mean_ci(per_robot)
            lo = max(0.0, lo) if math.isfinite(lo) else lo  # an error is not negative (t is symmetric)
            comp = float(np.mean([r.score["completion"] for k in robots for r in runs[(m, k, q)]]))
            ratio = mean / ideal[q] if ideal[q] > 0 else math.inf
            rows.append([q, m, _cm(mean), _cm(lo) if math.isfinite(lo) else "-", _cm(hi) if math.isfinite(hi) else "-",
                         round(ratio, 2), round(comp, 3)])
            nums[f"{q}/{m}"] = {"mean_error_m": mean, "ci95_m": [lo, hi], "per_robot_m": per_robot,
                                "ratio_to_no_mismatch": ratio, "completion": comp,
                                "trials": [r.score for k in robots for r in runs[(m, k, q)]]}
        nums[f"{q}/no mismatch"] = {"mean_error_m": ideal[q]}
        for m in (x for x in ("calibrated", "calibrated ensemble", "prior ensemble") if x in methods):
            diff = [a - b for a, b in zip(nums[f"{q}/{m}"]["per_robot_m"], nums[f"{q}/proposed"]["per_robot_m"],
                                          strict=True)]
            d, dlo, dhi = mean_ci(diff)
            nums[f"{q}/{m} - proposed"] = {"mean_m": d, "ci95_m": [dlo, dhi]}
    order = {q: sorted(methods, key=lambda m: nums[f"{q}/{m}"]["mean_error_m"]) for q in paths}
    fig10 = [m for m in ("calibrated", "discrete", "ik") if m in methods]  # Fig. 10's, the proposed one calibrated
    goal = {q: {"lowest_of_fig10": min(fig10, key=lambda m: nums[f"{q}/{m}"]["mean_error_m"]) == "calibrated",
                "within_1.5x_no_mismatch": nums[f"{q}/calibrated"]["ratio_to_no_mismatch"] <= 1.5} for q in paths}
    if "calibrated ensemble" in methods:  # issue 26: the ensemble gait lowest of its Fig. 10 three, below nominal
        three = ["calibrated ensemble"] + [m for m in ("discrete", "ik") if m in methods]
        for q in paths:
            e = {m: nums[f"{q}/{m}"]["mean_error_m"] for m in [*three, "proposed"]}
            goal[q]["ensemble_lowest_of_fig10"] = min(three, key=lambda m: e[m]) == "calibrated ensemble"
            goal[q]["ensemble_below_nominal"] = e["calibrated ensemble"] < e["proposed"]
    nums.update({"order": order, "goal": goal, "robots": robots, "deploy_seeds": deps, "calibration": fits})
    fig = ctx.figure("fig10_calibrated.png", lambda f: _draw(f, paths, methods, robots, runs, nums, ideal),
                     (4 * (len(paths) + 1), 4.2))
    fit_lines = [f"robot {k}: mu_s {f['mu_s'][0]:.3f} -> fit {f['mu_s'][1]:.3f} "
                 f"({100 * (f['mu_s'][1] / f['mu_s'][0] - 1):+.0f} %), k_n {f['k_n'][0]:.0f} -> {f['k_n'][1]:.0f} N/m, "
                 f"leg gains RMS error {100 * f['gain_rms_error_fit']:.2f} % "
                 f"(nominal 1.0: {100 * f['gain_rms_error_nominal']:.2f} %)" for k, f in fits.items()]
    notes = ("Ordering (lowest mean first): " + "; ".join(f"{q}: {' < '.join(o)}" for q, o in order.items()) + ". "
             "Goal (the calibrated gait lowest of Fig. 10's three methods and within 1.5x of no mismatch): "
             + "; ".join(f"{q}: {'met' if g['lowest_of_fig10'] and g['within_1.5x_no_mismatch'] else 'not met'}"
                         for q, g in goal.items()) + ". "
             + ("Issue 26's goal (the calibrated ensemble gait lowest of it, discrete and IK, and below the nominal "
                "gait): " + "; ".join(
                    f"{q}: {'met' if g['ensemble_lowest_of_fig10'] and g['ensemble_below_nominal'] else 'not met'}"
                    for q, g in goal.items()) + ". " if "calibrated ensemble" in methods else "")
             + "Minus proposed (paired by robot) [cm]: "
             + "; ".join(f"{q}: " + ", ".join(f"{m} {100 * nums[f'{q}/{m} - proposed']['mean_m']:+.2f}"
                                              for m in ("calibrated", "calibrated ensemble", "prior ensemble")
                                              if f"{q}/{m} - proposed" in nums) for q in paths)
             + ".\n\nCalibration (true -> fitted): " + "; ".join(fit_lines) + ".")
    return Section(
        "calibrated",
        f"Prototype robots {robots[0]}-{robots[-1]} (used nowhere else). For each: {_recorded(p, c)}, "
        "the proposed gait generated on the fitted model.toml ('calibrated'), picked over "
        f"{p.get('ensemble', '-')} plants drawn from the fit.json posterior and generated on its point ('calibrated "
        f"ensemble'), and generated on the robot's drawn parameters ('true model'); 'proposed' is the default law "
        "generated on the nominal model, 'prior ensemble' experiment 3's gait picked over "
        f"{p.get('prior_ensemble', '-')} prototypes of the tuning seeds; every gait deployed open loop on the same "
        "robot with the new deployments "
        f"{', '.join(str(s) for s in deps)}. Centroid error as in experiment 3; mean over robots (each robot's mean "
        "over its deployments is one sample) with its 95 % t interval (its low end clipped at 0); ratio = mean / "
        "the no-mismatch figure (the nominal gait on the nominal plant: "
        + ", ".join(f"{q} {100 * ideal[q]:.2f} cm" for q in paths) + ").",
        ["path", "method", "mean error [cm]", "95 % CI low [cm]", "95 % CI high [cm]", "ratio to no mismatch",
         "completion"], rows,
        "Fig. 10 (calibrated model, Sec. 3.1): the proposed method has the smallest error on line, S and O.",
        [fig], notes=notes, numbers=nums)


def _draw(fig: Any, paths: list[str], methods: list[str], robots: list[int],
          runs: dict[tuple[str, int, str], list[TrialResult]], nums: dict[str, Any], ideal: dict[str, float]) -> None:
    axs = fig.subplots(1, len(paths) + 1)
    w = 0.8 / len(methods)
    colors = {"proposed": "b", "prior ensemble": "tab:blue", "calibrated": "c", "calibrated ensemble": "tab:orange",
              "true model": "k", "discrete": "g", "ik": "m"}
    for j, m in enumerate(methods):
        st = [nums[f"{q}/{m}"] for q in paths]
        means = np.array([100 * s["mean_error_m"] for s in st])
        lo = np.array([100 * s["ci95_m"][0] for s in st])
        hi = np.array([100 * s["ci95_m"][1] for s in st])
        err = None if np.isnan(lo).any() else np.vstack([means - lo, hi - means])
        axs[0].bar(np.arange(len(paths)) + j * w, means, w, yerr=err, capsize=3, label=m, color=colors[m])
    for i, q in enumerate(paths):
        axs[0].hlines(100 * ideal[q], i - w / 2, i + w * (len(methods) - 0.5), colors="r", linestyles="--",
                      label="no mismatch" if i == 0 else None)
    axs[0].set_xticks(np.arange(len(paths)) + w * (len(methods) - 1) / 2, paths)
    axs[0].set_ylabel("mean centroid error [cm] (95 % CI over robots)")
    axs[0].legend(fontsize=7)
    axs[0].set_title(f"{len(robots)} robots")
    for ax, q in zip(axs[1:], paths, strict=True):
        path = make_path(q)
        ax.plot(path.points[:, 0], path.points[:, 1], "r-", lw=2)
        for m in methods:
            xy = runs[(m, robots[0], q)][0].xy
            ax.plot(xy[:, 0], xy[:, 1], ":", color=colors[m], lw=1.4, label=m)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{q}, robot {robots[0]}")
        ax.grid(alpha=0.3)
