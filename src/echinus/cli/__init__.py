"""The ``echinus`` command line: one module per command, each with its parser (``register``) beside the
function it runs. Every output is written atomically."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from echinus.cli import calibrate, demo, export_mjcf, reproduce, robot, run, simulate, sweep, train, tune
from echinus.sim.world import SimulationError
from echinus.util.meta import __version__
from echinus.util.validation import ConfigError

COMMANDS = (simulate, run, calibrate, export_mjcf, robot, reproduce, sweep, tune, train, demo)  # --help's order


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="echinus",
        description="Simulation, gait generation and control for radial-skeleton (sea-urchin) robots.",
    )
    parser.add_argument("--version", action="version", version=f"echinus {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for m in COMMANDS:
        m.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except ConfigError as e:
        print(f"echinus {args.command}: error: {e}", file=sys.stderr)
        return 2
    except FileNotFoundError as e:
        print(f"echinus {args.command}: error: {e.filename or e}: no such file", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"echinus {args.command}: the simulation failed: {e}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("interrupted: files already written are complete; nothing partial was left", file=sys.stderr)
        return 130


__all__ = ["build_parser", "main"]
