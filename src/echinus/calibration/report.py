"""The ``echinus calibrate`` job: load runs, fit, write DIR/model.toml, DIR/fit.json, DIR/report.md and
its figures (docs/calibration.md describes the files). Every file is written atomically."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.calibration.fit import FitResult, fit, robust_cost
from echinus.calibration.logs import STATIC_TILT, RunLog, choose_windows, load_run
from echinus.calibration.problem import Params, Problem, conj, rotvec_between, value_of
from echinus.model.contact import ContactParams
from echinus.util import files
from echinus.util.meta import __version__
from echinus.util.quat import quat_mul


def _nominal(pb: Problem) -> Params:
    return Params(pb.contact0.mu_s, pb.contact0.k_n, np.ones(pb.n), 0.0, 0.0)


def prediction_error(pb: Problem, params: list[Params]) -> list[dict[str, float]]:
    """Per parameter set: RMS attitude change error [deg] and position change error [m] at the windows'
    last samples, and the robust cost of all samples."""
    pos, ori = pb.simulate(params)
    R = pb.residuals(params)
    out = []
    for i in range(len(params)):
        att, xy = [], []
        for j, w in enumerate(pb.windows):
            log = pb.logs[w.run]
            k = w.length - 1
            q0m, xy0 = pb.starts[j]
            d_meas = quat_mul(conj(q0m), log.imu[min(w.start + k + 1, log.ticks - 1)])
            d_pred = quat_mul(conj(ori[i, j, 0]), ori[i, j, k + 1])
            att.append(float(np.linalg.norm(rotvec_between(d_pred[None], d_meas[None]))))
            if len(pb.cam_k[j]):
                kc, rc = pb.cam_k[j][-1], pb.cam_rows[j][-1]
                xy.append(float(np.linalg.norm((pos[i, j, kc + 1, :2] - pos[i, j, 0, :2]) - (log.camera[rc] - xy0))))
        out.append({"attitude_rms_deg": math.degrees(float(np.sqrt(np.mean(np.square(att))))),
                    "position_rms_m": float(np.sqrt(np.mean(np.square(xy)))) if xy else math.nan,
                    "robust_cost": float(robust_cost(R[i]))})
    return out


def calibrate(runs: list[str | Path], out: str | Path, holdout: str | Path | None = None, window_s: float = 2.0,
              per_run: int = 40, cma_generations: int = 0, max_iter: int = 8, threads: int = 0, seed: int = 0,
              progress: bool = True, hold: dict[str, float] | None = None,
              roll_tilt_deg: float = math.degrees(STATIC_TILT), still_xy: bool = False,
              fit_starts: bool = False, start_xy: bool = False, still_s: float = 0.0,
              window_ci: int = 0, push_cut_s: float = 0.0) -> tuple[FitResult, list[Path]]:
    """Fit the model to ``runs`` (run folders) and write the outputs into ``out``; ``hold``: parameters
    kept at given values (calibration.fit.hold_theta); ``roll_tilt_deg``: the attitude change between
    50 ms IMU averages that ends a window (calibration.logs.choose_windows; a designed run: its plan.json);
    ``still_xy``: each window's camera start from the frames of its rest phase (logs.measured_start);
    ``fit_starts``: each window's start tilt fitted as a nuisance, ``start_xy``: its x-y too
    (calibration.fit.fit); ``still_s``: windows start only where the IMU was still that long before
    (logs.choose_windows; a designed run: its plan.json); ``window_ci``: that many bootstrap resamplings over
    windows, and the window-clustered sandwich, beside the Gauss-Newton intervals (fit.window_intervals;
    fit.json's ci95_window_sandwich and ci95_window_bootstrap); ``push_cut_s``: windows end where a push
    begins after that quiet time, and the next starts there (logs.choose_windows)."""
    import sys

    from tqdm import tqdm

    from echinus.util import validation as v

    window_s = v.in_range(window_s, "--window", 0.0, 600.0, lo_open=True, unit="s")
    per_run = v.integer(per_run, "--windows", 1, 10_000)
    cma_generations = v.integer(cma_generations, "--cma", 0, 10_000)
    max_iter = v.integer(max_iter, "--iterations", 1, 10_000)
    roll_tilt = math.radians(v.in_range(roll_tilt_deg, "--roll-tilt", 0.5, 30.0, unit="deg"))
    still_s = v.in_range(still_s, "--still", 0.0, 5.0, unit="s")
    window_ci = v.integer(window_ci, "--window-ci", 0, 100_000)
    push_cut_s = v.in_range(push_cut_s, "--push-cut", 0.0, 5.0, unit="s")
    _distinct_runs(runs, holdout)
    outp = files.check_out_dir(out, outputs=CALIBRATE_OUTPUTS)  # before the fit: a bad folder fails now
    logs: list[RunLog] = []
    for r in runs:
        logs.append(load_run(r, logs[0].robot if logs else None))
    contact0 = _contact0(logs[0])
    pb = Problem(logs, choose_windows(logs, window_s, per_run, roll_tilt=roll_tilt, still_s=still_s,
                                     push_cut_s=push_cut_s), contact0, threads,
                 still_xy=still_xy)
    # Windows whose nominal outcome flips with the start's measurement error are dropped (kept if
    # fewer than 3 would remain): they pull the fit towards parameters that damp tipping.
    flip = pb.start_sensitive(_nominal(pb))
    dropped = int(np.count_nonzero(flip))
    if dropped and len(pb.windows) - dropped >= 3:
        pb = Problem(logs, [w for w, f in zip(pb.windows, flip, strict=True) if not f], contact0, threads,
                     still_xy=still_xy)
    else:
        dropped = 0
    pb.dropped = dropped
    with tqdm(unit="sims", desc=f"calibrate ({len(pb.windows)} windows, {pb.sim_seconds:.0f} sim s each)",
              disable=not (progress and sys.stderr.isatty())) as bar:
        res = fit(pb, cma_generations, max_iter, seed, bar, hold=hold, fit_starts=fit_starts or start_xy,
                  start_xy=start_xy, window_ci=window_ci)
    nominal = _nominal(pb)
    held: dict[str, Any] = {}
    if holdout is not None:
        hl = load_run(holdout, logs[0].robot)
        hp = Problem([hl], choose_windows([hl], window_s, per_run, roll_tilt=roll_tilt, still_s=still_s,
                                     push_cut_s=push_cut_s), contact0,
                     threads,
                     still_xy=still_xy)
        before, after = prediction_error(hp, [nominal, res.params])
        held = {"run": str(holdout), "windows": len(hp.windows), "nominal": before, "calibrated": after}
    # staged: model.toml, fit.json, report.md and residuals.png are replaced together or not at all
    with files.staged_dir(outp, owned=CALIBRATE_OUTPUTS) as d:
        made = [d / name for name in CALIBRATE_OUTPUTS]
        files.write_text(made[0], model_toml(res, logs[0], [str(r) for r in runs]))
        files.write_json(made[1], fit_json(res, pb, nominal, held, [str(r) for r in runs]))
        files.write_with(made[3], lambda p: _figure(pb, [nominal, res.params], p))
        files.write_text(made[2], _report(res, pb, nominal, held, [str(r) for r in runs]))
    return res, [outp / name for name in CALIBRATE_OUTPUTS]


CALIBRATE_OUTPUTS = ("model.toml", "fit.json", "report.md", "residuals.png")


def _distinct_runs(runs: list[str | Path], holdout: str | Path | None) -> None:
    """The same run twice would count its windows twice (intervals too narrow by sqrt 2); a fitted run
    as the hold-out is no hold-out. Both are refused, compared by the folders' real paths."""
    from echinus.util import validation as v

    if not runs:
        raise v.ConfigError("calibrate: give at least one run folder")
    seen: dict[Path, str] = {}
    for r in runs:
        key = Path(r).resolve()
        if key in seen:
            raise v.ConfigError(f"run {r} is given twice (also as {seen[key]}): its windows would count twice and "
                                "the intervals come out too narrow; give each run once")
        seen[key] = str(r)
    if holdout is not None and Path(holdout).resolve() in seen:
        raise v.ConfigError(f"--holdout {holdout} is also a fitted run ({seen[Path(holdout).resolve()]}): a "
                            "hold-out must be a run the fit did not see")


def _contact0(log: RunLog) -> ContactParams:
    c = log.summary.get("config", {}).get("contact")
    return ContactParams.from_dict(c, log.source) if c else ContactParams()


def model_toml(res: FitResult, log: RunLog, runs: list[str]) -> str:
    import tomli_w

    c = res.params.contact(_contact0(log))
    table = {"robot": log.robot.to_dict(), "model": {**c.to_dict(), "leg_gains": [float(g) for g in res.params.gains]}}
    head = (f"# echinus {__version__} calibrate: the model fitted to {len(runs)} run(s): {', '.join(runs)}\n"
            "# [model] is echinus's own model (gait generation, --plant nominal); see fit.json for intervals.\n")
    return head + tomli_w.dumps(table)


def fit_json(res: FitResult, pb: Problem, nominal: Params, held: dict[str, Any], runs: list[str]) -> dict[str, Any]:
    params = {}
    for k in res.names:
        ok, why = res.identifiable[k]
        params[k] = {"value": value_of(res.params, k), "ci95": list(res.ci[k]), "nominal": value_of(nominal, k),
                     "identifiable": ok, "reason": why}
        for key, ci in (("ci95_window_sandwich", res.ci_sandwich), ("ci95_window_bootstrap", res.ci_bootstrap)):
            if ci and not math.isnan(ci[k][0]):  # --window-ci, a fitted parameter; null: unbounded (as ci95)
                params[k][key] = list(ci[k])
    return {"echinus": __version__, "runs": runs, "windows": len(pb.windows),
            "windows_dropped_start_sensitive": pb.dropped, "simulated_s_per_evaluation":
            pb.sim_seconds, "evaluations": res.evaluations, "cost_nominal": res.cost0, "cost": res.cost,
            "parameters": params, "units": {"k_n": "N/m", "imu_yaw_offset": "rad", "imu_yaw_rate": "rad/s"},
            "holdout": held, **({"start_tilts_deg": np.degrees(res.start_tilts).tolist()}  # --fit-starts: (W, 2)
                                if len(res.start_tilts) else {}),
            **({"start_shifts_cm": (100.0 * res.start_xy).tolist()} if len(res.start_xy) else {})}  # --fit-start-xy


def _figure(pb: Problem, params: list[Params], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos, ori = pb.simulate(params)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5))
    log = pb.logs[0]
    have = np.isfinite(log.camera[:, 0])
    a1.plot(log.camera[have, 0], log.camera[have, 1], ".", ms=1, color="0.6", label="camera (recorded)")
    tilt_t, tilt_m = [], []
    for j, w in enumerate(pb.windows):
        if w.run != 0:
            continue
        xy0 = pb.starts[j][1]
        for i, c in enumerate(("tab:red", "tab:blue")[:len(params)]):
            xy = pos[i, j, :w.length + 1, :2] - pos[i, j, 0, :2] + xy0
            a1.plot(xy[:, 0], xy[:, 1], color=c, lw=1, label=("nominal", "calibrated")[i] if j == 0 else None)
            t = (w.start + np.arange(w.length + 1)) * log.tick
            a2.plot(t, np.degrees(_tilt(ori[i, j, :w.length + 1])), color=c, lw=1,
                    label=("nominal", "calibrated")[i] if j == 0 else None)
        tilt_t.append((w.start + np.arange(w.length)) * log.tick)
        tilt_m.append(np.degrees(_tilt(log.imu[w.start:w.start + w.length])))
    if tilt_t:
        a2.plot(np.concatenate(tilt_t), np.concatenate(tilt_m), ".", ms=1, color="0.4", label="IMU (recorded)")
    a1.set(xlabel="x [m]", ylabel="y [m]", title="path: windows predicted from the measured start", aspect="equal")
    a2.set(xlabel="t [s]", ylabel="tilt from upright [deg]", title="attitude in the windows")
    a1.legend(fontsize=8)
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def _tilt(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angle [rad] between the body z axis and world z (unit quaternions)."""
    return np.asarray(np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)))


def _report(res: FitResult, pb: Problem, nominal: Params, held: dict[str, Any], runs: list[str]) -> str:
    lines = [f"# Calibration report (echinus {__version__})", "",
             f"Runs: {', '.join(runs)}; {len(pb.windows)} windows, {pb.sim_seconds:.0f} s simulated per evaluation, "
             f"{res.evaluations} evaluations. Robust cost: nominal {res.cost0:.0f}, calibrated {res.cost:.0f}.", "",
             "| parameter | value | 95 % interval | nominal | identifiable |", "|---|---|---|---|---|"]
    for k in res.names:
        lo, hi = res.ci[k]
        ok, why = res.identifiable[k]
        lines.append(f"| {k} | {value_of(res.params, k):.5g} | [{lo:.5g}, {hi:.5g}] | {value_of(nominal, k):.5g} | "
                     f"{'yes' if ok else 'no'}: {why} |")
    lines += ["", "![predicted vs recorded path and attitude](residuals.png)", ""]
    if held:
        b, a = held["nominal"], held["calibrated"]
        lines += [f"Held-out run {held['run']} ({held['windows']} windows), error at the windows' ends:", "",
                  "| model | attitude RMS [deg] | position RMS [cm] | robust cost |", "|---|---|---|---|",
                  f"| nominal | {b['attitude_rms_deg']:.3f} | {100 * b['position_rms_m']:.2f} | "
                  f"{b['robust_cost']:.0f} |",
                  f"| calibrated | {a['attitude_rms_deg']:.3f} | {100 * a['position_rms_m']:.2f} | "
                  f"{a['robust_cost']:.0f} |", ""]
    else:
        lines += ["No held-out run was given (--holdout RUN_DIR).", ""]
    return "\n".join(lines)


__all__ = ["CALIBRATE_OUTPUTS", "calibrate", "fit_json", "model_toml", "prediction_error"]
