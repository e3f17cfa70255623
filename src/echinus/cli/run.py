"""``echinus run``, ``gait`` and ``replay``: one run configuration, tracked closed loop, generated
open loop or deployed from a gait file."""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

import argparse
from pathlib import Path as FsPath

from echinus.cli.common import common_run_args, run_config
from echinus.util import files


def cmd_run(args: argparse.Namespace) -> int:
    from echinus.eval.runs import RUN_OUTPUTS, describe, execute, write_run

    cfg = run_config(args)
    files.check_out_dir(args.out, outputs=RUN_OUTPUTS)
    run, score, extra = execute(cfg, progress=not args.quiet)
    paths = write_run(FsPath(args.out), cfg, run, score, extra, html=not args.no_html)
    paths += _mcap(args)
    print(describe(score))
    for p in paths:
        print(f"  {p}")
    return 0


def cmd_gait(args: argparse.Namespace) -> int:
    from echinus.eval.runs import GAIT_OUTPUTS, gait_job

    cfg = run_config(args)
    files.check_out_dir(args.out, outputs=GAIT_OUTPUTS)
    for p in gait_job(cfg, FsPath(args.out), progress=not args.quiet, ensemble=args.ensemble,
                      posterior=args.posterior, alphas=args.alphas, betas=args.betas):
        print(p)
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from echinus.eval.runs import RUN_OUTPUTS, describe, replay_job

    cfg = run_config(args)
    files.check_out_dir(args.out, outputs=RUN_OUTPUTS)
    paths, score = replay_job(FsPath(args.gait), cfg, FsPath(args.out), html=not args.no_html)
    paths += _mcap(args)
    print(describe(score))
    for p in paths:
        print(f"  {p}")
    return 0


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated numbers, e.g. 15,20") from None


def _mcap(args: argparse.Namespace) -> list[FsPath]:
    """--mcap: the run folder also as run.mcap (echinus.hw.mcap_log; docs/formats.md "MCAP logs")."""
    if not getattr(args, "mcap", False):
        return []
    from echinus.hw.mcap_log import write_mcap

    return [write_mcap(args.out)]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("run", help="track a path: closed loop, or a gait generated open loop and deployed")
    common_run_args(p, "out/run")
    p.add_argument("--controller", choices=["closed", "open"], help="closed | open (default closed)")
    p.add_argument("--plant", choices=["nominal", "prototype", "mujoco", "sil"], help="default prototype")
    p.add_argument("--prototype", type=int, help="the prototype robot K (default: the seed's); --seed is then the "
                                                 "deployment (placement, sensor noise)")
    p.add_argument("--slow", action="store_true", help="call the Python controller at every IMU sample")
    p.add_argument("--policy", help="a learned policy.toml (echinus train) drives instead of the law")
    p.add_argument("--no-html", action="store_true", help="skip replay.html")
    p.add_argument("--mcap", action="store_true", help="also write run.mcap (Foxglove; needs echinus[logs])")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("gait", help="generate an open-loop gait on the nominal model (gait.csv + gait.json)")
    common_run_args(p, "out/gait")
    p.add_argument("--ensemble", metavar="KIND:N",
                   help="prior:N | posterior:N: pick the law (Eq. 19's alpha, beta on a grid) whose gait has the "
                        "lowest mean centroid error deployed on N plants of the prototype prior (tuning seeds) or "
                        "of --posterior; writes ensemble.json beside the gait (docs/gait.md)")
    p.add_argument("--posterior", metavar="FIT_JSON",
                   help="the fit.json of `echinus calibrate`: generate on its point, draw the ensemble from its "
                        "intervals")
    p.add_argument("--alphas", type=_floats, help="candidate alpha_deg values, comma-separated (default 12.5,...,22.5)")
    p.add_argument("--betas", type=_floats, help="candidate beta_deg values, comma-separated (default 65,70,75)")
    p.set_defaults(func=cmd_gait)
    p = sub.add_parser("replay", help="deploy a gait file on a plant with no feedback")
    p.add_argument("gait", help="gait CSV written by `echinus gait` (its .json sidecar beside it)")
    common_run_args(p, "out/replay")
    p.add_argument("--plant", choices=["nominal", "prototype", "mujoco", "sil"],
                   help="default prototype; sil: the gait streamed to the firmware on simavr (LEGS frames)")
    p.add_argument("--prototype", type=int, help="the prototype robot K (default: the seed's)")
    p.add_argument("--no-html", action="store_true", help="skip replay.html")
    p.add_argument("--mcap", action="store_true", help="also write run.mcap (Foxglove; needs echinus[logs])")
    p.set_defaults(func=cmd_replay)
