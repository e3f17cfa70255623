"""``echinus export RUN --mcap | --rerun``: a run folder in the field's log formats (MCAP for Foxglove, a Rerun
recording; docs/formats.md)."""

from __future__ import annotations

import argparse

from echinus.util.validation import ConfigError


def cmd_export(args: argparse.Namespace) -> int:
    if not (args.mcap or args.rerun):
        raise ConfigError("echinus export: say what to write: --mcap (Foxglove) and/or --rerun (a Rerun recording)")
    if args.out and args.mcap and args.rerun:
        raise ConfigError("echinus export: --out names one file; with both --mcap and --rerun leave it out "
                          "(RUN/run.mcap and RUN/run.rrd)")
    if args.mcap:
        from echinus.hw.mcap_log import write_mcap

        print(write_mcap(args.run, args.out))
    if args.rerun:
        from echinus.hw.rerun_log import write_rerun

        print(write_rerun(args.run, args.out))
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("export", help="write a run folder (run, replay, robot) as MCAP (Foxglove) or a Rerun recording")
    p.add_argument("run", help="run folder (trajectory.csv + summary.json)")
    p.add_argument("--mcap", action="store_true", help="write MCAP (JSON-schema channels; needs echinus[logs])")
    p.add_argument("--rerun", action="store_true",
                   help="write a Rerun recording, the robot in 3-D (needs echinus[viz]: rerun-sdk, ~190 MB)")
    p.add_argument("--out", help="file to write (default: RUN/run.mcap, RUN/run.rrd)")
    p.set_defaults(func=cmd_export)
