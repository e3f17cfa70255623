"""``echinus simulate``: a passive scenario (drops, terrain checks) with the legs held."""

from __future__ import annotations

import argparse
from pathlib import Path as FsPath


def cmd_simulate(args: argparse.Namespace) -> int:
    from echinus.eval.passive import run_scenario
    from echinus.sim.scenario import Scenario

    # The overrides go through the same checks as the file's values (Scenario.__post_init__).
    over = {"duration": args.duration, "seed": args.seed}
    sc = Scenario.from_toml(args.config, **over) if args.config else Scenario.from_dict({}, None, **over)
    for p in run_scenario(sc, FsPath(args.out), progress=not args.quiet):
        print(p)
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("simulate", help="simulate a scenario TOML with the legs held; write trajectory + figure")
    p.add_argument("config", nargs="?", help="scenario TOML ([robot], [terrain], [contact], [sim]); default: embedded")
    p.add_argument("--out", default="out/simulate", help="output folder (default: %(default)s)")
    p.add_argument("--duration", type=float, help="override sim.duration [s]")
    p.add_argument("--seed", type=int, help="override sim.seed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_simulate)
