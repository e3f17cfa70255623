"""What several commands share: the run flags and the run configuration they describe."""

from __future__ import annotations

import argparse
from pathlib import Path as FsPath
from typing import Any


def run_config(args: argparse.Namespace) -> Any:
    from echinus.control.routes import Route
    from echinus.eval.runs import RunConfig

    over: dict[str, Any] = {
        "controller": getattr(args, "controller", None), "plant": getattr(args, "plant", None),
        "seed": args.seed, "timeout": args.timeout, "dt": args.dt, "prototype": getattr(args, "prototype", None),
    }
    if args.path is not None:
        p = FsPath(args.path)
        over["path"] = (Route.from_csv(p) if p.suffix == ".csv" else Route.from_toml(p)) if p.suffix in (
            ".csv", ".toml") else Route.preset(args.path)
    if getattr(args, "slow", False):
        over["fast"] = False
    if getattr(args, "policy", None):  # a learned policy (echinus train): it and the law under it drive
        from echinus.control.law_files import load_policy

        pol = load_policy(args.policy)
        over["policy"], over["gait"] = pol, pol.gait
    return RunConfig.from_toml(args.config, **over) if args.config else RunConfig(
        **{k: val for k, val in over.items() if val is not None})


def common_run_args(p: argparse.ArgumentParser, out: str) -> None:
    p.add_argument("--config", help="run TOML ([run], [path], [robot], [terrain], [contact], [gait], [sensors])")
    p.add_argument("--path", help="line | s | o | l | eight, or a waypoint file (.toml or .csv)")
    p.add_argument("--seed", type=int, help="seed of the plant draw and the sensors (default 0)")
    p.add_argument("--timeout", type=float, help="[s] give up after this much simulated time")
    p.add_argument("--dt", type=float, help="[s] simulator step (default 5e-4)")
    p.add_argument("--out", default=out, help="output folder (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
