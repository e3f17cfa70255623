"""``echinus tune``: CMA-ES over the gait law's parameters (docs/tuning.md)."""

from __future__ import annotations

import argparse
from pathlib import Path as FsPath


def cmd_tune(args: argparse.Namespace) -> int:
    from echinus.tuning.tune import TuneConfig, tune

    plants = tuple(p.strip() for p in args.test_plants.split(",") if p.strip())
    r = tune(TuneConfig.from_toml(args.config), args.out, jobs=args.jobs or 0, executor=args.executor,
             address=args.address, progress=not args.quiet, test=args.test, test_plants=plants)
    fin = r["validation"]
    print(f"chosen on {fin['trials']} validation trials: {fin['chosen']} (objective {fin['objective']:.4f})")
    for name in ("gait.toml", "tune.json", "objective.png") + (("test.md",) if args.test else ()):
        print(f"  {FsPath(args.out) / name}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("tune", help="CMA-ES over the gait law's parameters on boards and slopes; write gait.toml")
    p.add_argument("config", help="tune TOML ([tune], [trials], [params], [gait]; docs/tuning.md)")
    p.add_argument("--out", default="out/tune", help="output folder; run again to continue (default: %(default)s)")
    p.add_argument("--executor", choices=["local", "ray"], default="local", help="default: %(default)s")
    p.add_argument("--address", help="ray: the cluster's address (default: a local Ray instance)")
    p.add_argument("--jobs", type=int, help="threads (default: all cores)")
    p.add_argument("--test", type=int, default=0, help="then start vs tuned on N held-out test seeds per family")
    p.add_argument("--test-plants", default="prototype", help="comma-separated plants of --test, and `flat` for the "
                                                            "400 flat-ground starts (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_tune)
