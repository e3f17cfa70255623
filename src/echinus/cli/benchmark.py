"""``echinus benchmark``: the terrain benchmark (docs/experiments.md, "Terrain benchmark"): closed-loop
trials on seeded terrains of four families, on a split of the one seed rule (echinus.util.seeds)."""

from __future__ import annotations

import argparse
import sys
import time


def cmd_benchmark(args: argparse.Namespace) -> int:
    from echinus.control.gait import GaitParams
    from echinus.eval import benchmark as B
    from echinus.util import cores
    from echinus.util import validation as v

    families = [f.strip() for f in args.families.split(",") if f.strip()]
    if not families:
        raise v.ConfigError(f"--families = {args.families!r}: name at least one of {', '.join(B.FAMILIES)}")
    n = v.integer(args.n, "--n", 1, 10_000)
    jobs = cores.jobs(args.jobs)
    gait, policy = None, None
    if args.gait and args.policy:
        raise v.ConfigError("--gait and --policy: give one (a policy.toml carries the law it runs on)")
    if args.gait:
        from echinus.control.law_files import load_gait

        gait = load_gait(args.gait)
    if args.policy:
        from echinus.control.law_files import load_policy

        policy = load_policy(args.policy)
        gait = policy.gait
    t0 = time.perf_counter()
    from tqdm import tqdm

    with tqdm(total=len(families) * n, desc=f"benchmark {args.plant} {args.split}", unit="trial",
              disable=args.quiet or not sys.stderr.isatty()) as bar:
        rows = B.run(families, args.split, n, args.plant, jobs, gait=gait, bar=bar, policy=policy)
    summary = B.summarize(rows)
    wall = time.perf_counter() - t0
    meta = {"plant": args.plant, "split": args.split, "families": families, "n": n, "jobs": jobs,
            "gait": (gait or GaitParams()).to_dict(), "gait_file": args.gait, "policy_file": args.policy,
            **({"policy": policy.to_dict()["policy"]} if policy is not None else {}), "wall_s": wall}
    paths = B.write(args.out, rows, summary, meta)
    for s in summary:
        print(f"{s['plant']} {s['family']}: {s['text']}")
    note = "" if paths[0].suffix == ".parquet" else " (pyarrow is not installed: rows as JSON; " \
        "pip install 'echinus[sweep]' for Parquet)"
    print(f"{len(rows)} trials in {wall:.1f} s wall on {jobs} worker(s); wrote {', '.join(map(str, paths))}{note}")
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from echinus.eval.benchmark import PLANTS
    from echinus.model.terrain_gen import FAMILIES
    from echinus.util.seeds import SPLITS

    p = sub.add_parser("benchmark", help="the terrain benchmark: closed-loop trials on seeded terrains, rates")
    p.add_argument("--plant", default="prototype", choices=PLANTS, help="default: %(default)s")
    p.add_argument("--split", default="test", choices=list(SPLITS), help="seeds of this split (default: %(default)s)")
    p.add_argument("--families", default=",".join(FAMILIES), help="comma-separated (default: all four)")
    p.add_argument("--n", type=int, default=100, help="trials per family: the split's first n seeds (default 100)")
    p.add_argument("--gait", help="a TOML whose [gait] table replaces the law's defaults (tune's gait.toml)")
    p.add_argument("--policy", help="a learned policy.toml (echinus train) drives instead of the law")
    p.add_argument("--jobs", type=int, help="worker processes (default: all cores)")
    p.add_argument("--out", default="out/benchmark",
                   help="folder for rows.parquet, summary.json, summary.md (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_benchmark)
