"""Does a designed calibration run identify the robot? (docs/calibration.md, "Designed runs".) For each
prototype robot K the plan of ``echinus calibrate --plan`` (designed once, on the nominal model) is
recorded on K open loop with the prototype's sensors (deployment 1) and fitted by ``echinus calibrate``;
beside it today's calibration: two closed-loop S runs of K (deployments 1 and 2), fitted the same way.
Errors against K's drawn parameters and the coverage of the fits' 95 % intervals.

    python studies/calibration_design.py --first 30000 --count 10 [--out DIR] [--budget 120]

Prototypes: the test range of the one seed rule (echinus.util.seeds, 30000-); the design was developed
on 10000-10001 (tuning range). The plan (``WORK/plan/``), the runs and the fits (``WORK/p<K>_*``) go under
``--work`` (default ``out/calibration_design``); the rows (``OUT/rows.json``) and the plan's plan.json and
plan.md under ``--out`` (default ``docs/results/calibration_design/``). Rows already in rows.json are kept
(the study resumes).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from echinus.calibration import design
from echinus.calibration.fit import parse_hold
from echinus.calibration.report import calibrate
from echinus.control.gaitfile import GaitFile
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.eval.runs import RunConfig, execute, write_run
from echinus.eval.scoring import score_run
from echinus.sim.plants import make_plant
from echinus.util.files import write_json, write_text

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "calibration_design"  # the default --out


def record_plan(gait: GaitFile, prototype: int, seed: int, folder: Path) -> dict[str, Any]:
    """The plan deployed open loop on prototype K with the prototype's sensors, written as a run folder
    that ``echinus calibrate`` reads; returns K's drawn parameters (not written: a robot's log does not
    know them)."""
    cfg = RunConfig(controller="open", plant="prototype", prototype=prototype, seed=seed, path=Route.preset("line"),
                    timeout=gait.duration + 1.0)
    plant = make_plant("prototype", cfg.robot, seed=seed, prototype=prototype)
    run = design.record(plant, gait, cfg.sensors.scaled(plant.noise_scale), seed)
    write_run(folder, cfg, run, score_run(run, cfg.path, cfg.robot), {"plan": True}, html=False, plot=False)
    return plant.draw.to_dict()


def record_s(prototype: int, seed: int, folder: Path) -> dict[str, Any]:
    cfg = RunConfig(controller="closed", plant="prototype", prototype=prototype, seed=seed, path=Route.preset("s"))
    run, score, extra = execute(cfg, progress=False)
    truth = extra.pop("prototype")
    write_run(folder, cfg, run, score, extra, html=False, plot=False)
    return dict(truth)


def nominal_logs(gait: GaitFile) -> tuple[Any, Any]:
    """The plan and a closed-loop S run of the same length, recorded on the nominal model with perfect
    sensors, as calibrate's RunLogs (plan, S run)."""
    from echinus.control.controller import ClosedLoopController
    from echinus.control.gait import GaitParams
    from echinus.control.loop import generate_gait
    from echinus.model.contact import ContactParams
    from echinus.model.terrain import Terrain
    from echinus.sim.model_table import gained_world

    spec, c0, flat = gait.robot, ContactParams(), Terrain.flat()
    n = spec.n_legs
    w = gained_world(spec, flat, c0, np.ones(n), 5e-4)
    w.reset(tuple(gait.initial["position"]), np.array(gait.initial["orientation"]),
            np.array(gait.initial["leg_lengths"]))
    o, p, _ = design._simulate(w, gait.commands, int(round(gait.tick_period / 5e-4)))
    legs0 = np.array(gait.initial["leg_lengths"])
    logp = design.synthetic_log(spec, flat, 5e-4, gait.tick_period, gait.commands, o, p, legs0, 30.0)
    _, run = generate_gait(make_plant("nominal", spec), ClosedLoopController(spec, Route.preset("s"), GaitParams()),
                           gait.duration, 0)
    ori = np.vstack([run.initial.get("orientation", (1.0, 0.0, 0.0, 0.0)), run.orientation[:-1]])  # tick starts
    pos = np.vstack([run.initial["position"], run.position[:-1]])
    logs = design.synthetic_log(spec, flat, 5e-4, run.tick_period, run.commands, ori, pos,
                                np.full(n, spec.leg_length_min), 30.0)
    return logp, logs


def crb_mu(gait: GaitFile, segments: list[dict[str, Any]], out: Path) -> dict[str, Any]:
    """Where the information about mu_s is: per window of the plan and of an S run of its length (both
    as calibrate windows and screens them), the Cramer-Rao sd of ln mu_s from that window alone with
    every other parameter known (1 / sqrt(F_mu,mu)), and over all windows with the others known and
    unknown; written to ``out``."""
    from echinus.calibration.logs import STATIC_TILT, choose_windows
    from echinus.calibration.problem import Params, Problem
    from echinus.model.contact import ContactParams

    c0 = ContactParams()
    logp, logs = nominal_logs(gait)
    res: dict[str, Any] = {}
    for name, log, win, tilt in (("plan", logp, 6.0, design.ROLL_TILT), ("s_run", logs, 2.0, STATIC_TILT)):
        wins = choose_windows([log], win, 10_000, roll_tilt=tilt)
        pb = Problem([log], wins, c0, 0)
        flip = pb.start_sensitive(Params(c0.mu_s, c0.k_n, np.ones(pb.n), 0.0, 0.0))
        kept = [w for w, f in zip(wins, flip, strict=True) if not f] if sum(not f for f in flip) >= 3 else wins
        Fw = design.information_per_window([log], kept, c0)
        F = np.sum(Fw, axis=0)
        rows = []
        for w, Fj in zip(kept, Fw, strict=True):
            t0 = w.start * log.tick
            seg = next((s["kind"] + " " + ",".join(str(x) for x in s["legs"]) for s in segments
                        if s["start_s"] <= t0 + 1.0 < s["start_s"] + s["duration_s"]), "S gait") if name == "plan" \
                else "S gait"
            rows.append({"start_s": t0, "length_s": w.length * log.tick, "segment": seg,
                         "mu_sd_alone": float(1.0 / math.sqrt(Fj[0, 0])) if Fj[0, 0] > 0 else None})
        res[name] = {"windows": rows, "mu_sd_others_known": float(1.0 / math.sqrt(F[0, 0])),
                     "mu_sd_others_unknown": float(design.crb(F)[0])}
    write_json(out, res)
    return res


def crb_compare(gait: GaitFile, out: Path) -> dict[str, Any]:
    """Cramer-Rao bounds of the plan and of a closed-loop S run of the same length, both on the nominal
    model with perfect sensors, each window's start error eliminated as a nuisance (as an offset, and
    simulated: design.information_per_run); written to ``out``."""
    from echinus.calibration.logs import STATIC_TILT
    from echinus.calibration.problem import param_names
    from echinus.model.contact import ContactParams

    c0 = ContactParams()
    n = gait.robot.n_legs
    logp, logs = nominal_logs(gait)
    res: dict[str, Any] = {}
    for name, log, win, tilt in (("plan", logp, 6.0, design.ROLL_TILT), ("s_run", logs, 2.0, STATIC_TILT)):
        for phys in (False, True):
            F, kept, dropped = design.run_information(log, c0, win, start_physics=phys, roll_tilt=tilt)
            sd = design.crb(F)
            res[name + ("_physics" if phys else "")] = {
                "windows": kept, "dropped": dropped,
                "min_eig_gains": design.block_min_eig(F, list(range(2, 2 + n))),
                "crb_sd": {k: (float(x) if math.isfinite(x) else None)
                           for k, x in zip(param_names(n), sd, strict=True)}}
    write_json(out, res)
    return res


def scored(fit_dir: Path, truth: dict[str, Any], drift: float) -> dict[str, Any]:
    """Errors of a fit (its fit.json) against the drawn parameters, and which 95 % intervals hold the truth."""
    fj = json.loads((fit_dir / "fit.json").read_text())
    P = fj["parameters"]
    g = np.array(truth["leg_gains"])
    n = len(g)
    fit_g = np.array([P[f"leg_gain_{i}"]["value"] for i in range(n)])
    true = {"mu_s": truth["mu_s"], "k_n": truth["k_n"], "imu_yaw_offset": 0.0, "imu_yaw_rate": drift,
            **{f"leg_gain_{i}": g[i] for i in range(n)}}
    ci = {k: (-math.inf if P[k]["ci95"][0] is None else P[k]["ci95"][0],
              math.inf if P[k]["ci95"][1] is None else P[k]["ci95"][1]) for k in true}  # null: unbounded
    cover = {k: bool(ci[k][0] <= x <= ci[k][1]) for k, x in true.items()}
    half = {k: 0.5 * (ci[k][1] - ci[k][0]) for k in true}
    other: dict[str, dict[str, Any]] = {}  # --window-ci: the window-clustered intervals' coverage
    for kind in ("sandwich", "bootstrap"):
        key = f"ci95_window_{kind}"
        if all(key in P[k] for k in true):
            lim = {k: (-math.inf if P[k][key][0] is None else P[k][key][0],
                       math.inf if P[k][key][1] is None else P[k][key][1]) for k in true}  # null: unbounded
            other[f"covered_{kind}"] = {k: bool(lim[k][0] <= x <= lim[k][1]) for k, x in true.items()}
            other[f"half_width_{kind}"] = {k: 0.5 * (lim[k][1] - lim[k][0]) for k in true}
    return {
        "gain_rms_err": float(np.sqrt(np.mean((fit_g - g) ** 2))),
        "gain_rms_nominal": float(np.sqrt(np.mean((1.0 - g) ** 2))),
        "gain_max_err": float(np.max(np.abs(fit_g - g))),
        "mu_err": P["mu_s"]["value"] / truth["mu_s"] - 1.0, "k_n_err": P["k_n"]["value"] / truth["k_n"] - 1.0,
        "yaw_offset_err_deg": math.degrees(P["imu_yaw_offset"]["value"]),
        "yaw_rate_err": P["imu_yaw_rate"]["value"] - drift,
        "gain_half_width_median": float(np.median([half[f"leg_gain_{i}"] for i in range(n)])),
        "mu_half_width_rel": half["mu_s"] / P["mu_s"]["value"],
        "gains_unseen": int(sum(not math.isfinite(half[f"leg_gain_{i}"]) for i in range(n))),
        "covered": cover, "windows": fj["windows"], "dropped": fj["windows_dropped_start_sensitive"],
        "cost0": fj["cost_nominal"], "cost": fj["cost"], "half_width": half, **other,
    }


def summary(rows: list[dict[str, Any]], key: str) -> dict[str, Any]:
    rs = [r[key] for r in rows if key in r]
    if not rs:
        return {}
    cov = [c for r in rs for c in r["covered"].values()]
    gcov = [c for r in rs for k, c in r["covered"].items() if k.startswith("leg_gain")]
    extra: dict[str, Any] = {}
    for kind in ("sandwich", "bootstrap"):
        if all(f"covered_{kind}" in r for r in rs):
            c = [r[f"covered_{kind}"] for r in rs]
            extra[f"coverage_{kind}"] = {
                "all": float(np.mean([v for x in c for v in x.values()])),
                "gains": float(np.mean([v for x in c for k, v in x.items() if k.startswith("leg_gain")])),
                "mu_s": float(np.mean([x["mu_s"] for x in c])), "k_n": float(np.mean([x["k_n"] for x in c])),
                "yaw": float(np.mean([x[k] for x in c for k in ("imu_yaw_offset", "imu_yaw_rate")]))}
    return {
        **extra,
        "robots": len(rs),
        "gain_rms_err_mean": float(np.mean([r["gain_rms_err"] for r in rs])),
        "gain_rms_err_max": float(np.max([r["gain_rms_err"] for r in rs])),
        "gain_rms_nominal_mean": float(np.mean([r["gain_rms_nominal"] for r in rs])),
        "gain_within_0.5pct_rms": int(sum(r["gain_rms_err"] <= 0.005 for r in rs)),
        "mu_err_rms": float(np.sqrt(np.mean([r["mu_err"] ** 2 for r in rs]))),
        "mu_within_2pct": int(sum(abs(r["mu_err"]) <= 0.02 for r in rs)),
        "k_n_err_rms": float(np.sqrt(np.mean([r["k_n_err"] ** 2 for r in rs]))),
        "yaw_offset_err_rms_deg": float(np.sqrt(np.mean([r["yaw_offset_err_deg"] ** 2 for r in rs]))),
        "yaw_rate_err_rms": float(np.sqrt(np.mean([r["yaw_rate_err"] ** 2 for r in rs]))),
        "coverage_all": float(np.mean(cov)), "coverage_gains": float(np.mean(gcov)),
        "coverage_mu_s": float(np.mean([r["covered"]["mu_s"] for r in rs])),
        "coverage_k_n": float(np.mean([r["covered"]["k_n"] for r in rs])),
        "coverage_yaw": float(np.mean([r["covered"][k] for r in rs for k in ("imu_yaw_offset", "imu_yaw_rate")])),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--first", type=int, default=30000)
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--budget", type=float, default=120.0, help="[s] plan length (default: %(default)s)")
    ap.add_argument("--iterations", type=int, default=8, help="Gauss-Newton evaluations of both fits")
    ap.add_argument("--what", choices=("plan", "s_runs", "both", "crb", "crb_mu"), default="both",
                    help="the plan's fits, "
                    "today's two-S-run fits or both (one rows file each: rows_plan.json, rows_s_runs.json, rows.json); "
                    "crb: the Cramer-Rao bounds of the plan and an S run of its length (crb_physics.json); "
                    "crb_mu: the mu_s bound of each of their windows (crb_mu.json)")
    ap.add_argument("--windows", type=int, default=40, help="two-S-run fits: windows per run (default: %(default)s)")
    ap.add_argument("--fit-starts", action="store_true", help="both fits with each window's start tilt and x-y fitted "
                    "as nuisances (calibrate --fit-starts); rows in rows_<what>_fit_starts_xy.json, fits in "
                    "WORK/p<K>_*_fsxy (rows_<what>_fit_starts.json: the tilts alone, before the x-y)")
    ap.add_argument("--settle", type=float, default=0.0, help="[s] the plan designed with this settling rest "
                    "(calibrate --plan --settle) and fitted with --still of its plan.json; rows in "
                    "rows_<what>[_fit_starts_xy]_settle<S>[_b<budget>].json (default: 0, the plan of before)")
    ap.add_argument("--roll-tilt", type=float, default=None, help="[deg] calibrate --roll-tilt for the plan's fits "
                    "instead of its plan.json's (30: windows run through the rolls; rows file suffix _rt<deg>)")
    ap.add_argument("--push-cut", type=float, default=0.0, help="[s] the plan's fits with calibrate --push-cut "
                    "(windows end where a push begins; rows file suffix _pc<s>; default: 0, off)")
    ap.add_argument("--window-ci", type=int, default=0, help="the plan's fits with calibrate --window-ci N (the "
                    "window-clustered sandwich and bootstrap intervals beside the Gauss-Newton ones; default: 0)")
    ap.add_argument("--hold", default="", help="the plan's fits with calibrate --hold NAME=VALUE,... (e.g. "
                    "restitution=0.3: kept at the nominal value, never freed by the second stage; rows file suffix "
                    "_h<name><value>...; default: none)")
    ap.add_argument("--out", default=str(RESULTS), help="folder of rows.json, plan.json, plan.md "
                    "(default: %(default)s)")
    ap.add_argument("--work", default="out/calibration_design", help="folder of the plan's gait file, the runs and "
                    "the fits (default: %(default)s)")
    a = ap.parse_args()
    hold = parse_hold(a.hold)
    htag = ("_h" + "_".join(f"{k}{x:g}" for k, x in hold.items())) if hold else ""
    out, res_dir = Path(a.work), Path(a.out)
    t0 = time.process_time()
    plan_dir = out / "plan"
    pj: dict[str, Any] = {}
    if a.what != "s_runs":
        if not (plan_dir / "gait.csv").is_file():
            plan = design.design(budget_s=a.budget, settle_s=a.settle)
            design.write_plan(plan, plan_dir)
            print(f"plan: {plan.duration:.1f} s, {plan.windows} windows, design {time.process_time() - t0:.0f} s CPU",
                  flush=True)
        gait = GaitFile.read(plan_dir / "gait.csv")
        pj = json.loads((plan_dir / "plan.json").read_text())
        window_s, per_run = float(pj["calibrate"]["window_s"]), int(pj["calibrate"]["windows"]) + 10
        roll_tilt = float(pj["calibrate"]["roll_tilt_deg"]) if a.roll_tilt is None else a.roll_tilt
        still_s = float(pj["calibrate"].get("still_s", 0.0))
        tag = (f"_settle{a.settle:g}" if a.settle else "") + (f"_b{a.budget:g}" if a.budget != 120.0 else "")
        for name in ("plan.json", "plan.md"):  # the plan of before: plan.json; others: plan_settle<S>_b<B>.json
            write_text(res_dir / name.replace(".", tag + ".", 1), (plan_dir / name).read_text())
    drift = SensorConfig().scaled(2.0).imu_yaw_drift  # the prototype's IMU drift: fit.json's imu_yaw_rate truth
    if a.what == "crb":
        print(json.dumps(crb_compare(gait, res_dir / "crb_physics.json"), indent=1))
        return
    if a.what == "crb_mu":
        print(json.dumps(crb_mu(gait, pj["segments"], res_dir / "crb_mu.json"), indent=1))
        return
    fs = ("_fit_starts_xy" if a.fit_starts else "") + (f"_settle{a.settle:g}" if a.settle else "") \
        + (f"_b{a.budget:g}" if a.budget != 120.0 else "") \
        + (f"_rt{a.roll_tilt:g}" if a.roll_tilt is not None else "") \
        + (f"_pc{a.push_cut:g}" if a.push_cut else "") + ("_wci" if a.window_ci else "") + htag
    rows_p = res_dir / ("rows" + ("" if a.what == "both" else f"_{a.what}") + fs + ".json")
    sfx = ("_fsxy" if a.fit_starts else "") + (f"_pc{a.push_cut:g}" if a.push_cut else "") \
        + ("_wci" if a.window_ci else "") + htag
    rows: list[dict[str, Any]] = json.loads(rows_p.read_text())["rows"] if rows_p.is_file() else []
    done = {r["prototype"] for r in rows}
    for k in range(a.first, a.first + a.count):
        if k in done:
            continue
        row: dict[str, Any] = {"prototype": k}
        if a.what in ("plan", "both"):
            c0 = time.process_time()
            truth = record_plan(gait, k, 1, out / f"p{k}_plan")
            calibrate([out / f"p{k}_plan"], out / f"p{k}_plan_fit{sfx}", window_s=window_s, per_run=per_run,
                      max_iter=a.iterations, progress=False, roll_tilt_deg=roll_tilt, still_xy=True,
                      fit_starts=a.fit_starts, start_xy=a.fit_starts, still_s=still_s, push_cut_s=a.push_cut,
                      window_ci=a.window_ci, hold=hold)
            row["truth"], row["plan"] = truth, scored(out / f"p{k}_plan_fit{sfx}", truth, drift)
            row["plan"]["cpu_s"] = time.process_time() - c0
        if a.what in ("s_runs", "both"):
            c0 = time.process_time()
            dirs: list[str | Path] = []
            for s in (1, 2):
                truth = record_s(k, s, out / f"p{k}_s{s}")
                dirs.append(out / f"p{k}_s{s}")
            calibrate(dirs, out / f"p{k}_s_fit{sfx}", per_run=a.windows, max_iter=a.iterations, progress=False,
                      fit_starts=a.fit_starts, start_xy=a.fit_starts)
            row["truth"], row["s_runs"] = truth, scored(out / f"p{k}_s_fit{sfx}", truth, drift)
            row["s_runs"]["cpu_s"] = time.process_time() - c0
        rows.append(row)
        print(json.dumps({key: (val if not isinstance(val, dict) else {x: y for x, y in val.items() if x != "covered"})
                          for key, val in row.items() if key != "truth"}), flush=True)
        write_json(rows_p, {"rows": rows, "plan": summary(rows, "plan"), "s_runs": summary(rows, "s_runs")})
    res = {"rows": rows, "plan": summary(rows, "plan"), "s_runs": summary(rows, "s_runs"),
           "plan_cramer_rao_sd": pj.get("cramer_rao_sd")}
    write_json(rows_p, res)
    for key in ("plan", "s_runs"):
        print(key, json.dumps(res[key], indent=1))


if __name__ == "__main__":
    main()
