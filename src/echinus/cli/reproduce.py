"""``echinus reproduce``: every experiment of the paper's Sec. 4 (docs/experiments.md)."""

from __future__ import annotations

import argparse
from pathlib import Path as FsPath


def cmd_reproduce(args: argparse.Namespace) -> int:
    from echinus.eval.experiments import EXPERIMENTS, reproduce

    only = None
    if args.only is not None:  # --only "" selects nothing: refused by reproduce(), not read as "all"
        only = []
        for tok in args.only.split(","):
            tok = tok.strip()
            if tok:
                only.append(EXPERIMENTS[int(tok) - 1] if tok.isdigit() and 1 <= int(tok) <= len(EXPERIMENTS)
                            else tok)
    reproduce(args.out, only=only, trials=args.trials, quick=args.quick, workers=args.jobs, protocol=args.protocol,
              progress=not args.quiet, gait=args.gait)
    print(f"report: {FsPath(args.out) / 'report.md'}")
    print(f"numbers: {FsPath(args.out) / 'results.json'}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("reproduce", help="rerun every experiment of the paper's Sec. 4; write report.md")
    p.add_argument("--out", default="out/reproduce", help="output folder (default: %(default)s)")
    p.add_argument("--only", help="comma-separated experiments: 1-10 or omni, obstacle, open_loop, "
                                  "closed_vs_open, rough, disturbance, mismatch, faults, calibrated, learned")
    p.add_argument("--trials", type=int, help="override the repeat/trial counts of experiments 3-6")
    p.add_argument("--quick", action="store_true", help="the reduced protocol (CI: under two minutes)")
    p.add_argument("--jobs", type=int, help="worker processes (default: all cores)")
    p.add_argument("--protocol", help="a protocol TOML instead of the packaged one")
    p.add_argument("--gait", help="a TOML whose [gait] table (e.g. `echinus tune`'s gait.toml) replaces the law's "
                                  "default parameters")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_reproduce)
