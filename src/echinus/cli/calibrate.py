"""``echinus calibrate``: fit the model to recorded runs, or (``--plan``) write a calibration run designed
to identify the robot (docs/calibration.md)."""

from __future__ import annotations

import argparse
from typing import Any


def cmd_calibrate(args: argparse.Namespace) -> int:
    from echinus.util import validation as v

    if args.plan:
        return _plan(args)
    if not args.runs:
        raise v.ConfigError("calibrate: give at least one run folder (RUN_DIR ...), or --plan to write a "
                            "calibration run")
    if args.through_rolls:
        raise v.ConfigError("calibrate --through-rolls is for --plan only (fit a plan with its plan.json's "
                            "--roll-tilt)")
    for flag in ("budget", "config", "settle"):
        if getattr(args, flag) is not None:
            raise v.ConfigError(f"calibrate --{flag} is for --plan only (it shapes the designed run)")
    from echinus.calibration.fit import parse_hold
    from echinus.calibration.report import calibrate

    res, made = calibrate(args.runs, args.out, holdout=args.holdout, window_s=args.window or 2.0,
                          per_run=args.windows, cma_generations=args.cma, max_iter=args.iterations,
                          progress=not args.quiet, hold=parse_hold(args.hold or ""),
                          roll_tilt_deg=2.0 if args.roll_tilt is None else args.roll_tilt,
                          still_xy=args.still_xy, fit_starts=args.fit_starts, start_xy=args.fit_start_xy,
                          still_s=args.still, window_ci=args.window_ci, push_cut_s=args.push_cut)
    print(f"robust cost {res.cost0:.0f} (nominal) -> {res.cost:.0f}; mu_s {res.params.mu_s:.4g}, "
          f"k_n {res.params.k_n:.4g} N/m")
    for p in made:
        print(f"  {p}")
    return 0


def _plan(args: argparse.Namespace) -> int:
    """``--plan``: design the manoeuvre on the nominal model (or the --config run file's robot, contact,
    sensors and dt) and write DIR/gait.csv, gait.json, plan.json, plan.md."""
    import sys

    from tqdm import tqdm

    from echinus.calibration import design
    from echinus.util import files
    from echinus.util import validation as v

    if args.runs:
        raise v.ConfigError(f"calibrate --plan takes no run folders (got {', '.join(args.runs)}): it writes the run "
                            "to record; fit the recorded run afterwards with `echinus calibrate RUN_DIR`")
    # the fit's flags would be silently dropped: the plan writes them into plan.md's line instead
    for flag in ("holdout", "hold", "roll_tilt", "still", "still_xy", "fit_starts", "fit_start_xy", "window_ci",
                 "push_cut"):
        if getattr(args, flag) or (flag == "roll_tilt" and args.roll_tilt is not None):
            raise v.ConfigError(f"calibrate --plan: --{flag.replace('_', '-')} is for fitting runs, not for "
                                "designing one (plan.md's line gives the fit its values)")
    budget = v.in_range(120.0 if args.budget is None else args.budget, "--budget", 10.0, 600.0, unit="s")
    window = v.in_range(6.0 if args.window is None else args.window, "--window", 2.0, 10.0, unit="s")
    settle = v.in_range(0.0 if args.settle is None else args.settle, "--settle", 0.0, 5.0, unit="s")
    files.check_out_dir(args.out, outputs=design.PLAN_OUTPUTS)  # a bad folder fails before the design
    kw: dict[str, Any] = {}
    if args.config:
        from echinus.eval.runs import RunConfig

        cfg = RunConfig.from_toml(args.config)
        if len(cfg.terrain):
            raise v.ConfigError(f"{args.config}: [terrain] has features; a calibration plan is designed for flat "
                                "ground (record it on a flat floor)")
        kw = {"robot": cfg.robot, "contact": cfg.contact, "sensors": cfg.sensors, "dt": cfg.dt}
    with tqdm(unit="probe", desc="calibrate --plan", disable=args.quiet or not sys.stderr.isatty()) as bar:
        plan = design.design(budget_s=budget, window_s=window, progress=bar, settle_s=settle,
                             through_rolls=args.through_rolls, **kw)
    made = design.write_plan(plan, args.out)
    js = design.plan_json(plan)
    sd = js["cramer_rao_sd"]
    gains = [s for k, s in sd.items() if k.startswith("leg_gain")]
    worst = "unbounded" if any(s is None for s in gains) else f"{100 * max(gains):.2f} %"
    mu = "unbounded" if sd["mu_s"] is None else f"{100 * sd['mu_s']:.1f} %"
    print(f"plan: {plan.duration:.1f} s, {plan.windows} windows; Cramer-Rao sd at the sensors' noise: "
          f"gains <= {worst}, mu_s {mu}")
    print(f"record it open loop, then: {js['calibrate']['command']}")
    for p in made:
        print(f"  {p}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("calibrate", help="fit contact and leg gains to recorded runs; write model.toml + fit.json "
                       "(--plan: write a calibration run designed to identify them)")
    p.add_argument("runs", nargs="*", metavar="RUN_DIR", help="folders written by `echinus run` / `echinus robot`")
    p.add_argument("--out", default="out/calibrate", help="output folder (default: %(default)s)")
    p.add_argument("--holdout", help="a run folder not fitted on, to report the prediction error")
    p.add_argument("--window", type=float, help="[s] longest window (default: 2; --plan: 6, the window the plan is "
                   "designed for)")
    p.add_argument("--windows", type=int, default=40, help="windows per run (default: %(default)s)")
    p.add_argument("--cma", type=int, default=0, help="CMA-ES generations before Gauss-Newton (default: 0)")
    p.add_argument("--iterations", type=int, default=8, help="Gauss-Newton evaluations (default: %(default)s)")
    p.add_argument("--hold", help="parameters kept at given values, NAME=VALUE,... (names of fit.json; leg_gains=1 "
                   "holds every gain; imu_yaw_offset [rad], imu_yaw_rate [rad/s])")
    p.add_argument("--roll-tilt", type=float, help="[deg] change between two 50 ms IMU averages that "
                   "ends a window as a roll (default: 2, range 0.5-30; a designed run: the value in its plan.json)")
    p.add_argument("--still-xy", action="store_true", help="each window's camera start from the frames of the rest "
                   "before it only (a window that starts just after a roll; a designed run: see its plan.json)")
    p.add_argument("--still", type=float, default=0.0, help="[s] a window starts only where the IMU was still for "
                   "this long before it (default: 0, off, range 0-5; a designed run with --settle: the value in its "
                   "plan.json)")
    p.add_argument("--push-cut", type=float, default=0.0, metavar="S", help="[s] a window in which a leg has been "
                   "commanded ends where a push begins after S of quiet, and the next starts there, at rest (default: "
                   "0, off, range 0-5; a designed run through its rolls: 1; docs/calibration.md \"The bias through "
                   "the rolls\")")
    p.add_argument("--fit-starts", action="store_true", help="fit each window's start tilt (2 angles, prior 0.5 deg) "
                   "with the physical parameters, as nuisances (docs/calibration.md, \"Fitted starts\")")
    p.add_argument("--fit-start-xy", action="store_true", help="--fit-starts and each window's start x-y too "
                   "(2 shifts, prior 1 cm; docs/calibration.md, \"The bias\")")
    p.add_argument("--window-ci", type=int, default=0, metavar="N", help="also 95 %% intervals with the window as "
                   "the independent unit: the window-clustered sandwich and N bootstrap resamplings over windows "
                   "(fit.json's ci95_window_sandwich, ci95_window_bootstrap; default: 0, off; docs/calibration.md "
                   "\"Honest intervals\")")
    p.add_argument("--plan", action="store_true", help="write a calibration run (gait.csv + gait.json, plan.json, "
                   "plan.md) designed by its Fisher information to identify every leg gain, mu_s, k_n and the IMU yaw")
    p.add_argument("--budget", type=float, help="--plan: [s] length of the run (default 120, range 10-600)")
    p.add_argument("--settle", type=float, help="--plan: [s] rest before each probe and roll, every window started "
                   "only once the robot has been still this long (default 0: off; fit with the plan's --still)")
    p.add_argument("--through-rolls", action="store_true", help="--plan: fit the plan with windows that run "
                   "through its rolls (its plan.json's --roll-tilt 30; with --settle 1 the recommended plan)")
    p.add_argument("--config", help="--plan: run TOML whose [robot], [contact], [sensors] and dt the plan is for")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_calibrate)
