"""``echinus export RUN --mcap``: a run folder in the field's log format (MCAP, Foxglove; docs/formats.md)."""

from __future__ import annotations

import argparse

from echinus.util.validation import ConfigError


def cmd_export(args: argparse.Namespace) -> int:
    from echinus.hw.mcap_log import write_mcap

    if not args.mcap:
        raise ConfigError("echinus export: say what to write: --mcap (Rerun recordings are not offered: "
                          "rerun-sdk is a 187 MB wheel, docs/formats.md \"MCAP logs\")")
    print(write_mcap(args.run, args.out))
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("export", help="write a run folder (run, replay, robot) as MCAP, openable in Foxglove")
    p.add_argument("run", help="run folder (trajectory.csv + summary.json)")
    p.add_argument("--mcap", action="store_true", help="write MCAP (JSON-schema channels; needs echinus[logs])")
    p.add_argument("--out", help="file to write (default: RUN/run.mcap)")
    p.set_defaults(func=cmd_export)
