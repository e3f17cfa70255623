"""The ``echinus`` command line: one module per command, each with its parser (``register``) beside the
function it runs. Every output is written atomically."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from echinus.cli import (
    benchmark,
    calibrate,
    demo,
    export,
    export_mjcf,
    reproduce,
    robot,
    run,
    simulate,
    sweep,
    train,
    tune,
)
from echinus.sim.world import SimulationError
from echinus.util import files
from echinus.util.meta import __version__
from echinus.util.validation import ConfigError

COMMANDS = (simulate, run, calibrate, export_mjcf, export, robot, reproduce, sweep, tune, train, benchmark,
            demo)  # --help's order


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
        with files.sigterm_raises():  # SIGTERM unwinds like Ctrl-C: staging folders and worker pools cleaned up
            return int(args.func(args))
    except ConfigError as e:
        print(f"echinus {args.command}: error: {e}", file=sys.stderr)
        return 2
    except FileNotFoundError as e:
        print(f"echinus {args.command}: error: {_name(e)}: no such file", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"echinus {args.command}: the simulation failed: {e}", file=sys.stderr)
        return 3
    except OSError as e:  # a full disk, a path too long, a device gone: the system's reason, no traceback
        print(f"echinus {args.command}: error: {_name(e)}: {e.strerror or e}", file=sys.stderr)
        return 1
    except MemoryError:
        print(f"echinus {args.command}: error: out of memory (a size or count too large for this machine)",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted: files already written are complete; nothing partial was left", file=sys.stderr)
        return 130
    except files.Terminated as e:
        print("terminated: files already written are complete; nothing partial was left", file=sys.stderr)
        return int(e.code or 143)


def _name(e: OSError) -> str:
    name = str(e.filename) if e.filename is not None else "-"
    return name if len(name) <= 120 else f"{name[:60]}...{name[-40:]} ({len(name)} characters)"


__all__ = ["build_parser", "main"]
