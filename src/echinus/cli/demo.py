"""``echinus demo``: the main job with its embedded defaults (the closed loop on the S path)."""

from __future__ import annotations

import argparse
from pathlib import Path as FsPath

from echinus.util import files


def cmd_demo(args: argparse.Namespace) -> int:
    from echinus.eval.runs import RUN_OUTPUTS, RunConfig, describe, execute, write_run

    # The paper's closed loop (Fig. 7, right) on the S path, driving the "prototype" plant.
    cfg = RunConfig(controller="closed", plant="prototype", seed=args.seed)
    files.check_out_dir(args.out, outputs=RUN_OUTPUTS)
    print(f"echinus demo: closed-loop tracking of the S path ({cfg.path.length:.2f} m) by the 12-legged robot on "
          f"the prototype plant, seed {cfg.seed}")
    run, score, extra = execute(cfg, progress=not args.quiet)
    paths = write_run(FsPath(args.out), cfg, run, score, extra)
    print(describe(score))
    print("demo outputs:")
    for p in paths:
        print(f"  {p}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("demo", help="the main job with embedded defaults; prints where the outputs are")
    p.add_argument("--out", default="out/demo", help="output folder (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_demo)
