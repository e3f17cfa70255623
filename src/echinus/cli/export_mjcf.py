"""``echinus export-mjcf``: the same robot and terrain as a MuJoCo model."""

from __future__ import annotations

import argparse
import sys


def cmd_export_mjcf(args: argparse.Namespace) -> int:
    from echinus.sim.mujoco_world import export_mjcf
    from echinus.sim.scenario import Scenario

    over = {"dt": args.dt}
    sc = Scenario.from_toml(args.config, **over) if args.config else Scenario.from_dict({}, None, **over)
    try:
        path = export_mjcf(args.out, sc.robot, sc.terrain, sc.contact, sc.dt,
                           hfield_files=args.hfield_files)
    except ImportError as e:  # the [mujoco] extra is missing
        print(f"echinus export-mjcf: error: {e}", file=sys.stderr)
        return 2
    print(path)
    print(f"open it with: python -m mujoco.viewer --mjcf={path}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("export-mjcf", help="write the MuJoCo model (MJCF) of a scenario's robot and terrain")
    p.add_argument("config", nargs="?",
                   help="scenario TOML ([robot], [terrain], [contact], [sim] dt); default: embedded")
    p.add_argument("--out", default="out/echinus.xml", help="MJCF file to write (default: %(default)s)")
    p.add_argument("--dt", type=float, help="[s] time step of the model (default: the scenario's sim.dt, 5e-4)")
    p.add_argument("--hfield-files", action="store_true", help="heightfields as .bin files beside the XML, not inline")
    p.set_defaults(func=cmd_export_mjcf)
