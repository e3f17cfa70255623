"""Does the rough-terrain closed loop fare the same on the same board layouts in echinus (nominal, prototype)
and in MuJoCo? The physics cross-check on boards, written up in docs/cross-check.md.

    python studies/boards_physics.py [--layouts 10] [--first-seed 100] [--plants nominal,prototype,mujoco]

Layouts are the experiment's boards (3 m line, boards up to 0.2 m, 24 boards per 6.4 m^2) with seeds
from --first-seed on (the experiment itself uses seeds 0-19, so the default 100.. are layouts it never
saw). Prints per plant: reached / layouts with a Wilson 95 % interval, and the mean completion; the
per-layout outcomes go to ``--out`` (default ``docs/results/boards_physics/``) as ``boards_physics.json``.
It is a measurement, not a test.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from echinus.control.routes import Route
from echinus.eval.experiments.common import trial_closed
from echinus.eval.stats import wilson_interval
from echinus.model.terrain import Terrain
from echinus.util import cores
from echinus.util.files import write_json

LENGTH = 3.0  # [m]
RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "boards_physics"  # the default --out


def layout(seed: int) -> Terrain:
    area = (0.3, LENGTH, -0.6, 0.6)
    count = max(1, round(3.75 * (area[1] - area[0]) * (area[3] - area[2])))
    return Terrain.boards(seed=seed, max_height=0.2, count=count, area=area)


def one(args: tuple[str, int]) -> tuple[str, int, str, float]:
    plant, seed = args
    r = trial_closed(Route.line(LENGTH), plant, seed, 300.0, terrain=layout(seed), stuck_time=30.0)
    return plant, seed, str(r.score["outcome"]), float(r.score["completion"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--layouts", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--plants", default="nominal,prototype,mujoco")
    ap.add_argument("--jobs", type=int, default=0, help="processes (default 0: all cores)")
    ap.add_argument("--out", default=str(RESULTS), help="folder of boards_physics.json (default: %(default)s)")
    a = ap.parse_args()
    plants = a.plants.split(",")
    jobs = [(p, a.first_seed + i) for p in plants for i in range(a.layouts)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(cores.jobs(a.jobs)) as ex:
        res = list(ex.map(one, jobs))
    for p in plants:
        rows = [r for r in res if r[0] == p]
        k = sum(r[2] == "reached" for r in rows)
        lo, hi = wilson_interval(k, len(rows))
        comp = sum(r[3] for r in rows) / len(rows)
        outs = " ".join(f"{r[1]}:{r[2][0]}" for r in rows)
        print(f"{p:10s} reached {k}/{len(rows)} (95 % CI {100 * lo:.0f}-{100 * hi:.0f} %), "
              f"mean completion {100 * comp:.0f} %   [{outs}]")
    print(f"wall {time.perf_counter() - t0:.0f} s")
    rows = [{"plant": p, "seed": s, "outcome": o, "completion": c} for p, s, o, c in res]
    write_json(Path(a.out) / "boards_physics.json", {"plants": plants, "rows": rows})


if __name__ == "__main__":
    main()
