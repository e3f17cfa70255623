"""``echinus train``: CMA-ES over the learned policy on batched closed-loop trials (docs/learning.md)."""

from __future__ import annotations

import argparse
from pathlib import Path as FsPath


def cmd_train(args: argparse.Namespace) -> int:
    from echinus.tuning.train import TrainConfig, train

    r = train(TrainConfig.from_toml(args.config), args.out, jobs=args.jobs, executor=args.executor,
              address=args.address, progress=not args.quiet)
    fin = r["validation"]
    print(f"chosen on {fin['trials']} validation trials: {fin['chosen']} (objective {fin['objective']:.4f})")
    for name in ("policy.toml", "train.json", "learning_curve.png"):
        print(f"  {FsPath(args.out) / name}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("train", help="CMA-ES over the learned policy (a curriculum of terrains); write policy.toml")
    p.add_argument("config", help="training TOML ([train], [trials], [[stage]], [policy], [gait]; docs/learning.md)")
    p.add_argument("--out", default="out/train", help="output folder; run again to continue (default: %(default)s)")
    p.add_argument("--executor", choices=["local", "ray"], default="local", help="default: %(default)s")
    p.add_argument("--address", help="ray: the cluster's address (default: a local Ray instance)")
    p.add_argument("--jobs", type=int, help="threads (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)
