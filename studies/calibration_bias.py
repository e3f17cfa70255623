"""Where does the calibration's bias come from? (docs/calibration.md, "The bias".) A run recorded on a
prototype robot of the development range is windowed and screened exactly as ``echinus calibrate`` does
it; then the robust cost is evaluated at the drawn (true) parameters and at the nominal ones with each
part of the windows' start state taken from the recorded truth instead of the sensors, one at a time:
the attitude (tilt and heading), the camera x-y, the leg lengths integrated from the commands, the height
and settling. The part whose truth makes the true parameters the cheapest is what the fit lacks.

    python studies/calibration_bias.py --robot 0 [--what plan|s] [--fit 12] [--work DIR] [--out DIR]
    python studies/calibration_bias.py --robot 0 --what plan --settle 1 --budget 330 --roll-tilt 30 [--push-cut 1] \
        --windows

``--windows``: instead of the start variants, the one Gauss-Newton step from the true parameters split into
each window's part (docs/calibration.md "The bias through the rolls"): which windows pull the fit off the
truth, and what they start in.

``--fit N``: each variant is also fitted (N Gauss-Newton evaluations from the nominal model), and so is
the measured start with ``--fit-starts``. Robots: the tuning range of the one seed rule (``--robot 0`` is
prototype 10000, echinus.util.seeds); never a test robot. Writes ``OUT/bias_<what>_<K>.json``
(default OUT: docs/results/calibration_bias/).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.calibration import design
from echinus.calibration.fit import robust_cost
from echinus.calibration.logs import choose_windows, integrate_legs, load_run
from echinus.calibration.problem import SETTLE, Params, Problem, _qz
from echinus.calibration.report import _contact0, _nominal
from echinus.control.gaitfile import GaitFile
from echinus.control.loop import Run
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.eval.runs import RunConfig, execute, write_run
from echinus.eval.scoring import score_run
from echinus.model.contact import ContactParams
from echinus.sim.plants import make_plant
from echinus.util.files import write_json
from echinus.util.quat import quat_mul
from echinus.util.seeds import seeds

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "calibration_bias"  # the default --out

# (name, true attitude, true x-y, true legs, true height, settling [s]); the rest: calibrate's measured start
VARIANTS = (("measured (calibrate)", False, False, False, False, SETTLE),
            ("true attitude", True, False, False, False, SETTLE),
            ("true x-y", False, True, False, False, SETTLE),
            ("true legs", False, False, True, False, SETTLE),
            ("true attitude + x-y", True, True, False, False, SETTLE),
            ("true attitude + x-y, no settling", True, True, False, False, 0.0),
            ("true attitude + x-y + height", True, True, False, True, SETTLE),
            ("true start (attitude, x-y, legs, height), no settling", True, True, True, True, 0.0))


class StartProblem(Problem):
    """calibrate's Problem with parts of each window's start replaced by the truth: ``legs_true`` (W, N)
    leg lengths, ``z_true`` (W,) centre heights (Problem.settle_s: the legs-held settling before each window)."""

    legs_true: NDArray[np.float64] | None = None
    z_true: NDArray[np.float64] | None = None

    def window_start(self, j: int, legs: NDArray[np.float64], q: NDArray[np.float64],
                     contact: ContactParams) -> tuple[NDArray[np.float64], float]:
        lg = legs if self.legs_true is None else self.legs_true[j]
        if self.z_true is not None:
            return lg, float(self.z_true[j])
        return super().window_start(j, lg, q, contact)


def record(what: str, prototype: int, seed: int, folder: Path, gait: GaitFile | None,
           noise: float | None) -> tuple[Run, dict[str, Any]]:
    """A run of robot ``prototype`` (deployment ``seed``) written to ``folder``; its truth (Run) and draw.
    ``noise``: the sensors' noise scale (default: the prototype's)."""
    if what == "plan":
        assert gait is not None
        cfg = RunConfig(controller="open", plant="prototype", prototype=prototype, seed=seed,
                        path=Route.preset("line"), timeout=gait.duration + 1.0)
        plant = make_plant("prototype", cfg.robot, seed=seed, prototype=prototype)
        sens = cfg.sensors.scaled(plant.noise_scale if noise is None else noise)
        run = design.record(plant, gait, sens, seed)
        write_run(folder, cfg, run, score_run(run, cfg.path, cfg.robot), {}, html=False, plot=False)
        return run, plant.draw.to_dict()
    cfg = RunConfig(controller="closed", plant="prototype", prototype=prototype, seed=seed, path=Route.preset("s"))
    run, score, extra = execute(cfg, progress=False)
    truth = dict(extra.pop("prototype"))
    write_run(folder, cfg, run, score, extra, html=False, plot=False)
    return run, truth


def true_params(truth: dict[str, Any], drift: float) -> Params:
    return Params(float(truth["mu_s"]), float(truth["k_n"]), np.array(truth["leg_gains"]), 0.0, drift)


def true_starts(pb: Problem, runs: list[Run], drift: float) -> tuple[list[Any], NDArray[np.float64],
                                                                      NDArray[np.float64]]:
    """Per window: the true start (attitude in the IMU's frame, x-y), leg lengths and height at the
    window's first tick (the state after the tick before)."""
    starts, legs, z = [], [], []
    for w in pb.windows:
        r = runs[w.run]
        k = w.start - 1
        q = np.asarray(r.initial.get("orientation", (1.0, 0.0, 0.0, 0.0)), dtype=float) if k < 0 else r.orientation[k]
        p = np.asarray(r.initial["position"], dtype=float) if k < 0 else r.position[k]
        lg = (np.asarray(r.initial["leg_lengths"], dtype=float) if k < 0 else r.leg_lengths[k])
        q_imu = quat_mul(_qz(drift * w.start * pb.logs[w.run].tick), q)  # the IMU's drift, noise-free
        starts.append((q_imu, np.array(p[:2])))
        legs.append(lg)
        z.append(p[2])
    return starts, np.array(legs), np.array(z)


def costs(pb: Problem, ps: list[Params]) -> list[float]:
    return [float(c) for c in robust_cost(pb.residuals(ps))]


def errors(res: Any, truth: dict[str, Any], drift: float, cost_truth: float) -> dict[str, Any]:
    """A fit's errors against the drawn parameters and how many gain intervals hold the truth."""
    g = np.array(truth["leg_gains"])
    return {"gain_rms_err": float(np.sqrt(np.mean((res.params.gains - g) ** 2))),
            "gain_rms_nominal": float(np.sqrt(np.mean((1.0 - g) ** 2))),
            "mu_err": res.params.mu_s / truth["mu_s"] - 1.0, "k_n_err": res.params.k_n / truth["k_n"] - 1.0,
            "yaw_offset_err_deg": math.degrees(res.params.yaw0), "yaw_rate_err": res.params.yaw_rate - drift,
            "gain_intervals_holding_truth": int(sum(res.ci[f"leg_gain_{i}"][0] <= x <= res.ci[f"leg_gain_{i}"][1]
                                                    for i, x in enumerate(g))),
            "cost_fit": res.cost, "cost_truth": cost_truth, "evaluations": res.evaluations}


PUSH_BEFORE = 0.5  # [s] a window "starts in a push" where some leg is commanded in its first tick or this long before


def window_bias(pb: Problem, runs: list[Run], tp: Params, truth: dict[str, Any], drift: float,
                meas: list[Any], st: list[Any], spin: list[float], free_restitution: bool = False) -> dict[str, Any]:
    """The one Gauss-Newton step from the true parameters (each window's start tilt and x-y as nuisances at
    0, eliminated per window: fit.window_scores) and each window's additive part of it, from the measured
    starts and from the true ones; with classes of windows left out. The step is the linearised fit's
    error: a part that the truth's starts remove is the start's bias, a part that stays is the model's.
    ``free_restitution``: restitution free too (calibrate frees it where its interval is narrow enough)."""
    from echinus.calibration.fit import STEP, CountingResidual, jacobian, param_kind, window_scores
    from echinus.calibration.problem import param_names, rotvec_between
    from echinus.util import exact

    n = pb.n
    names = param_names(n, extra=True)
    th = np.zeros(len(names) + 4 * len(pb.windows))
    th[0], th[1] = math.log(tp.mu_s / pb.contact0.mu_s), math.log(tp.k_n / pb.contact0.k_n)
    th[2:2 + n], th[2 + n], th[3 + n] = tp.gains - 1.0, tp.yaw0, tp.yaw_rate
    steps = np.array([STEP[param_kind(k)] for k in names] + [STEP["start_tilt"], STEP["start_tilt"],
                                                              STEP["start_xy"], STEP["start_xy"]] * len(pb.windows))
    phys = list(range(n + 4)) + ([n + 4] if free_restitution else [])
    free = phys + list(range(len(names), len(th)))
    g_true = np.array(truth["leg_gains"])

    def step_of(H: NDArray[np.float64], u: NDArray[np.float64], keep: NDArray[np.bool_]) -> NDArray[np.float64]:
        Hs = exact.fsum_rows(H[keep].reshape(int(keep.sum()), -1).T).reshape(len(phys), len(phys))
        y = exact.cholesky_solve(Hs, -exact.fsum_rows(u[keep].T))
        return np.full(len(phys), math.nan) if y is None else y

    def summary(y: NDArray[np.float64]) -> dict[str, Any]:
        return {"gain_rms_err": float(np.sqrt(np.mean(y[2:2 + n] ** 2))), "gain_err": y[2:2 + n].tolist(),
                "mu_err": math.expm1(float(y[0])), "k_n_err": math.expm1(float(y[1])),
                "yaw_offset_err_deg": math.degrees(float(y[2 + n])),
                **({"restitution_err": math.expm1(float(y[n + 4]))} if free_restitution else {})}

    out: dict[str, Any] = {"truth_gain_rms_nominal": float(np.sqrt(np.mean((g_true - 1.0) ** 2)))}
    parts: dict[str, Any] = {}
    for start in ("measured", "true attitude + x-y"):
        pb.starts = list(meas) if start == "measured" else [(s[0], s[1]) for s in st]
        ev = CountingResidual(pb, None, True, True)
        J = jacobian(ev, th, free, steps)
        r = ev.residuals(th[None])[0]
        Jfull = np.zeros((len(r), len(th)))
        Jfull[:, free] = J
        H, u = window_scores(ev, Jfull, r, phys)
        parts[start] = (H, u, r)
    pb.starts = list(meas)
    H, u, r = parts["measured"]
    Ht, ut, rt = parts["true attitude + x-y"]
    W = len(pb.windows)
    Hall = exact.fsum_rows(H.reshape(W, -1).T).reshape(len(phys), len(phys))
    Hinv = exact.pinv_sym(Hall)
    owner = pb.row_window
    rows = []
    for j, w in enumerate(pb.windows):
        log = pb.logs[w.run]
        lag = int(round(PUSH_BEFORE / log.tick))
        cmd0 = log.commands[w.start]
        before = log.commands[max(0, w.start - lag):w.start + 1]
        tilt = [math.degrees(float(np.linalg.norm(rotvec_between(runs[w.run].orientation[w.start + k - 5][None],
                                                                  runs[w.run].orientation[w.start + k][None]))))
                for k in range(5, w.length, 5)]
        c = robust_cost(r[:len(owner)][owner == j])
        ct = robust_cost(rt[:len(owner)][owner == j])
        part = -exact.matvec(Hinv, u[j])
        rows.append({"window": j, "start_s": w.start * log.tick, "length_s": w.length * log.tick,
                     "legs_commanded_at_start": [int(i) for i in np.flatnonzero(cmd0 != 0.0)],
                     "legs_commanded_before": [int(i) for i in np.flatnonzero(np.any(before != 0.0, axis=0))],
                     "legs_commanded_in_window": [int(i) for i in np.flatnonzero(np.any(
                         log.commands[w.start:w.start + w.length] != 0.0, axis=0))],
                     "turn_rate_at_start_deg_s": spin[j],
                     "max_turn_50ms_deg": max(tilt) if tilt else 0.0,
                     "cost_at_truth": float(c), "cost_at_truth_true_start": float(ct),
                     "rows": int(np.count_nonzero(owner == j)),
                     "step_part": summary(part) | {"theta": part.tolist()}})
    classes = {
        "all windows": np.ones(W, dtype=bool),
        "no leg commanded at the start or 0.5 s before": np.array([not x["legs_commanded_before"] for x in rows]),
        "no leg commanded at the start": np.array([not x["legs_commanded_at_start"] for x in rows]),
        "no roll inside (50 ms turn < 3 deg)": np.array([x["max_turn_50ms_deg"] < 3.0 for x in rows]),
        "started still (turn rate < 1 deg/s)": np.array([x["turn_rate_at_start_deg_s"] < 1.0 for x in rows]),
    }
    out["step"] = {}
    for name, keep in classes.items():
        out["step"][name] = {"windows": int(keep.sum()), "measured starts": summary(step_of(H, u, keep)),
                             "true starts": summary(step_of(Ht, ut, keep))}
        m, t = out["step"][name]["measured starts"], out["step"][name]["true starts"]
        print(f"{name} ({int(keep.sum())} windows): one step from the truth: gains RMS {100 * m['gain_rms_err']:.2f} % "
              f"(true starts {100 * t['gain_rms_err']:.2f} %), mu_s {100 * m['mu_err']:+.2f} % "
              f"({100 * t['mu_err']:+.2f} %), k_n {100 * m['k_n_err']:+.0f} %", flush=True)
    out["per_window"] = rows
    top = sorted(rows, key=lambda x: -float(np.linalg.norm(np.array(x["step_part"]["theta"])[2:2 + n])))[:12]
    for x in top:
        print(f"  window {x['window']:2d} t {x['start_s']:6.1f} s: gains part "
              f"{100 * x['step_part']['gain_rms_err']:.3f} % RMS, mu_s {100 * x['step_part']['mu_err']:+.2f} %, "
              f"legs at start {x['legs_commanded_at_start']}, "
              f"before {x['legs_commanded_before']}, turn {x['turn_rate_at_start_deg_s']:.1f} deg/s, roll "
              f"{x['max_turn_50ms_deg']:.1f} deg, cost {x['cost_at_truth']:.0f} (true start "
              f"{x['cost_at_truth_true_start']:.0f}) over {x['rows']} rows", flush=True)
    return out


def main() -> None:
    from echinus.calibration.fit import fit
    from echinus.calibration.problem import rotvec_between

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", type=int, default=0, help="the robot: tuning seed number N (prototype 10000 + N)")
    ap.add_argument("--what", choices=("plan", "s"), default="plan", help="the designed plan (120 s budget) or two "
                    "closed-loop S runs")
    ap.add_argument("--noise", type=float, default=None, help="sensor noise scale (default: the prototype's 2)")
    ap.add_argument("--fit", type=int, default=0, help="also fit each variant with N Gauss-Newton evaluations")
    ap.add_argument("--settle", type=float, default=0.0, help="[s] the plan designed with this settling rest "
                    "(calibrate --plan --settle) and windowed with its --still (default: 0, the plan of before)")
    ap.add_argument("--budget", type=float, default=120.0, help="[s] the plan's length (default: %(default)s)")
    ap.add_argument("--roll-tilt", type=float, default=None, help="[deg] calibrate --roll-tilt instead of the "
                    "plan.json's (30: windows through the rolls; file suffix _rt<deg>)")
    ap.add_argument("--push-cut", type=float, default=0.0, help="[s] calibrate --push-cut: windows end where a "
                    "push begins after this quiet time (default: 0, off; file suffix _pc<s>)")
    ap.add_argument("--windows", action="store_true", help="per window: its share of the one Gauss-Newton step "
                    "from the true parameters (starts fitted as calibrate --fit-start-xy fits them; "
                    "fit.window_scores), i.e. which windows pull the fit off the truth, with what each window "
                    "starts in (a leg pushing, the turning rate, a roll inside); and that step with classes of "
                    "windows left out (instead of the start variants; file suffix _windows)")
    ap.add_argument("--free-restitution", action="store_true", help="--windows: restitution free in the step too "
                    "(as calibrate frees it where identifiable; file suffix _e)")
    ap.add_argument("--work", default="out/calibration_bias", help="folder of the plan and the runs")
    ap.add_argument("--out", default=str(RESULTS), help="folder of bias_<what>_<K>.json (default: %(default)s)")
    a = ap.parse_args()
    prototype = seeds("tuning", 1, start=a.robot)[0]
    work = Path(a.work)
    t0 = time.process_time()
    gait = None
    window_s, per_run, roll_tilt, still_xy, still_s = 2.0, 20, None, False, 0.0
    if a.what == "plan":
        plan_dir = work / ("plan" + (f"_settle{a.settle:g}" if a.settle else "")
                           + (f"_b{a.budget:g}" if a.budget != 120.0 else ""))
        if not (plan_dir / "gait.csv").is_file():
            design.write_plan(design.design(budget_s=a.budget, settle_s=a.settle), plan_dir)
        gait = GaitFile.read(plan_dir / "gait.csv")
        pj = json.loads((plan_dir / "plan.json").read_text())
        window_s, per_run = float(pj["calibrate"]["window_s"]), int(pj["calibrate"]["windows"]) + 10
        roll_tilt, still_xy = math.radians(float(pj["calibrate"]["roll_tilt_deg"] if a.roll_tilt is None
                                                 else a.roll_tilt)), True
        still_s = float(pj["calibrate"].get("still_s", 0.0))
    tag = (f"{a.what}_{prototype}" + ("" if a.noise is None else f"_noise{a.noise:g}")
           + (f"_settle{a.settle:g}" if a.settle else "") + (f"_b{a.budget:g}" if a.budget != 120.0 else ""))
    out_tag = (tag + (f"_rt{a.roll_tilt:g}" if a.roll_tilt is not None else "") + (f"_pc{a.push_cut:g}" if a.push_cut
                                                                                      else "")
               + ("_windows" if a.windows else "") + ("_e" if a.free_restitution else ""))
    runs: list[Run] = []
    logs: list[Any] = []
    truth: dict[str, Any] = {}
    for s in ((1,) if a.what == "plan" else (1, 2)):
        run, truth = record(a.what, prototype, s, work / f"{tag}_s{s}", gait, a.noise)
        runs.append(run)
        logs.append(load_run(work / f"{tag}_s{s}", logs[0].robot if logs else None))
    drift = SensorConfig().scaled(2.0).imu_yaw_drift  # the prototype IMU's drift (its yaw offset is 0)
    c0 = _contact0(logs[0])
    kw: dict[str, Any] = {} if roll_tilt is None else {"roll_tilt": roll_tilt, "still_s": still_s}
    if a.push_cut:
        kw["push_cut_s"] = a.push_cut
    wins = choose_windows(logs, window_s, per_run, **kw)
    pb = StartProblem(logs, wins, c0, 0, still_xy=still_xy)
    flip = pb.start_sensitive(_nominal(pb))
    if np.count_nonzero(flip) and len(wins) - np.count_nonzero(flip) >= 3:
        pb = StartProblem(logs, [w for w, f in zip(wins, flip, strict=True) if not f], c0, 0, still_xy=still_xy)
    tp, nom = true_params(truth, drift), _nominal(pb)
    meas = list(pb.starts)
    st, legs, z = true_starts(pb, runs, drift)
    rv = [rotvec_between(m[0][None], s[0][None])[0] for m, s in zip(meas, st, strict=True)]
    att_err = [math.degrees(float(np.linalg.norm(r[:2]))) for r in rv]
    yaw_err = [math.degrees(float(r[2])) for r in rv]
    xy_err = [100 * float(np.linalg.norm(m[1] - s[1])) for m, s in zip(meas, st, strict=True)]
    legs_meas = np.vstack([integrate_legs(logs[r], tp.gains[None], [w.start for w in pb.windows if w.run == r])[0]
                           for r in range(len(logs))])
    order = np.argsort([w.run for w in pb.windows], kind="stable")
    leg_err = np.empty(len(pb.windows))
    leg_err[order] = 1000 * np.max(np.abs(legs_meas - legs[order]), axis=1)
    # the true turning rate at each window's start, over the 0.1 s before it (what the settling from rest ignores)
    spin = [math.degrees(float(np.linalg.norm(rotvec_between(runs[w.run].orientation[w.start - 11][None],
                                                             runs[w.run].orientation[w.start - 1][None])))) / 0.1
            if w.start > 11 else 0.0 for w in pb.windows]
    rows = []
    print(f"robot {prototype}, {a.what}: {len(pb.windows)} windows, {pb.residuals([nom]).shape[1]} residual rows; "
          f"measured start errors: tilt RMS per axis {math.sqrt(np.mean(np.square(att_err)) / 2):.2f} deg (max "
          f"{max(att_err):.2f}), heading RMS {math.sqrt(np.mean(np.square(yaw_err))):.2f} deg, x-y RMS per axis "
          f"{math.sqrt(np.mean(np.square(xy_err)) / 2):.2f} cm (max {max(xy_err):.2f}), legs max "
          f"{max(leg_err):.2f} mm; true turning rate at the starts RMS {math.sqrt(np.mean(np.square(spin))):.2f} deg/s "
          f"(max {max(spin):.2f})",
          flush=True)
    if a.windows:
        res = window_bias(pb, runs, tp, truth, drift, meas, st, spin, a.free_restitution)
        res.update({"prototype": prototype, "what": a.what, "windows": len(pb.windows), "truth": truth,
                    "cpu_s": time.process_time() - t0})
        write_json(Path(a.out) / f"bias_{out_tag}.json", res)
        print(f"CPU {res['cpu_s']:.0f} s")
        return
    for name, att, xy, lg, zz, settle in VARIANTS:
        pb.starts = [((s if att else m)[0], (s if xy else m)[1]) for m, s in zip(meas, st, strict=True)]
        pb.legs_true, pb.z_true, pb.settle_s = (legs if lg else None), (z if zz else None), settle
        c = costs(pb, [tp, nom])
        row: dict[str, Any] = {"start": name, "cost_truth": c[0], "cost_nominal": c[1]}
        if a.fit:
            row["fit"] = errors(fit(pb, max_iter=a.fit, free_extra=False), truth, drift, c[0])
        rows.append(row)
        print(json.dumps(row), flush=True)
    if a.fit:  # calibrate's own remedy: the measured start, its tilt and x-y fitted as nuisances
        pb.starts, pb.legs_true, pb.z_true, pb.settle_s = meas, None, None, SETTLE
        res = fit(pb, max_iter=a.fit, free_extra=False, fit_starts=True, start_xy=True)
        hold = {"mu_s": tp.mu_s, "k_n": tp.k_n, "imu_yaw_offset": 0.0, "imu_yaw_rate": drift,
                **{f"leg_gain_{i}": float(g) for i, g in enumerate(tp.gains)}}
        at_truth = fit(pb, max_iter=a.fit, free_extra=False, fit_starts=True, start_xy=True, hold=hold)  # starts free
        rows.append({"start": "measured, --fit-starts (tilt and x-y fitted)",
                     "fit": errors(res, truth, drift, at_truth.cost)})
        print(json.dumps(rows[-1]), flush=True)
    out = {"prototype": prototype, "what": a.what, "noise": a.noise, "windows": len(pb.windows),
           "rows_residual": int(pb.residuals([nom]).shape[1]), "truth": truth,
           "start_errors": {"tilt_deg": att_err, "heading_deg": yaw_err, "xy_cm": xy_err, "legs_mm": leg_err.tolist(),
                            "rate_deg_s": spin},
           "variants": rows, "cpu_s": time.process_time() - t0}
    write_json(Path(a.out) / f"bias_{out_tag}.json", out)
    print(f"CPU {out['cpu_s']:.0f} s")


if __name__ == "__main__":
    main()
