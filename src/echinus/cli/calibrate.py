"""``echinus calibrate``: fit the model to recorded runs (docs/calibration.md)."""

from __future__ import annotations

import argparse


def cmd_calibrate(args: argparse.Namespace) -> int:
    from echinus.calibration.fit import parse_hold
    from echinus.calibration.report import calibrate

    res, made = calibrate(args.runs, args.out, holdout=args.holdout, window_s=args.window, per_run=args.windows,
                          cma_generations=args.cma, max_iter=args.iterations, progress=not args.quiet,
                          hold=parse_hold(args.hold or ""))
    print(f"robust cost {res.cost0:.0f} (nominal) -> {res.cost:.0f}; mu_s {res.params.mu_s:.4g}, "
          f"k_n {res.params.k_n:.4g} N/m")
    for p in made:
        print(f"  {p}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("calibrate", help="fit contact and leg gains to recorded runs; write model.toml + fit.json")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="folders written by `echinus run` / `echinus robot`")
    p.add_argument("--out", default="out/calibrate", help="output folder (default: %(default)s)")
    p.add_argument("--holdout", help="a run folder not fitted on, to report the prediction error")
    p.add_argument("--window", type=float, default=2.0, help="[s] longest window (default: %(default)s)")
    p.add_argument("--windows", type=int, default=40, help="windows per run (default: %(default)s)")
    p.add_argument("--cma", type=int, default=0, help="CMA-ES generations before Gauss-Newton (default: 0)")
    p.add_argument("--iterations", type=int, default=8, help="Gauss-Newton evaluations (default: %(default)s)")
    p.add_argument("--hold", help="parameters kept at given values, NAME=VALUE,... (names of fit.json; leg_gains=1 "
                   "holds every gain; imu_yaw_offset [rad], imu_yaw_rate [rad/s])")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_calibrate)
