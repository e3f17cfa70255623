"""``echinus sweep``: closed-loop runs over grids or random draws x seeds (docs/experiments.md)."""

from __future__ import annotations

import argparse
import sys


def cmd_sweep(args: argparse.Namespace) -> int:
    from echinus.tuning.sweep import SweepSpec, run_sweep

    st = run_sweep(SweepSpec.from_toml(args.sweep), args.out, args.executor, args.jobs, args.address, args.limit,
                   progress=not args.quiet, mcap=True if args.mcap else None)
    print(f"{st.computed} trials computed ({st.already_done} already done, {st.total} in the sweep) in "
          f"{st.wall_s:.1f} s: {st.trials_per_s:.2f} trials/s on {args.executor}")
    print(f"results: {st.results}" + (f"\nfigure: {st.figure}" if st.figure else " (incomplete: run again)"))
    if st.invalid:  # refused configs are rows, not an abort; they must not pass as a good sweep
        print(f"echinus sweep: warning: {st.invalid} trial(s) invalid (their config was refused; outcome "
              "'invalid' in the results):", file=sys.stderr)
        for why, n in list(st.reasons.items())[:5]:
            print(f"  {n} x {why}", file=sys.stderr)
        return 1
    return 0 if st.complete else 1


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("sweep", help="closed-loop runs over a grid / random draws of run parameters x seeds")
    p.add_argument("sweep", help="sweep TOML (docs/experiments.md, Sweeps; examples/sweep-quick.toml)")
    p.add_argument("--out", required=True, help="output folder: results.parquet, sweep.png (resumable)")
    p.add_argument("--executor", default="local", choices=["local", "ray"], help="default: %(default)s")
    p.add_argument("--address", help="ray: a cluster's address (default: start a local Ray instance)")
    p.add_argument("--jobs", type=int, help="local workers / local Ray CPUs (default: all cores)")
    p.add_argument("--limit", type=int, help="compute at most this many trials now (the rest on a later run)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--mcap", action="store_true",
                   help="also write each computed trial as OUT/mcap/<trial_id>.mcap (Foxglove; needs echinus[logs]; "
                        "the sweep file's [sweep] mcap = true does the same)")
    p.set_defaults(func=cmd_sweep)
