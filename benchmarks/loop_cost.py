"""What a closed-loop tick costs beyond its physics (issue 22): the terrain benchmark's trials on the
compiled engine, then the same plant steps replayed with no controller at all.

Each trial is the terrain benchmark's (``echinus.eval.benchmark``: the family's terrain for the seed, the
prototype plant and sensors of that seed, the law's defaults). The engine runs it with every record on
(``engine``) and with only the records the benchmark's score reads (``engine, score records``); then a
fresh plant of the same seed, reset to the same start, replays the recorded commands through
``World.rollout``'s core (``physics``: the same steps, bit for bit, which the script checks). Times are
process CPU time (one thread), so other load on a shared machine shows less. Prints per-tick costs and
the engine's steps/s as a fraction of the bare core's on the same trajectories.

    python benchmarks/loop_cost.py --family boards --n 20 --split validation
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

from echinus.control.engine import LoopRun
from echinus.control.loop import _start
from echinus.control.routes import Route
from echinus.eval.benchmark import LENGTH, STUCK_TIME, TIMEOUT
from echinus.eval.experiments.common import closed_spec
from echinus.model.terrain_gen import generate
from echinus.util.seeds import seeds


def _spec(family: str, seed: int, plant: str) -> Any:
    d = generate(family, seed)
    return closed_spec(Route.line(LENGTH), plant, seed, TIMEOUT, terrain=d.terrain, stuck_time=STUCK_TIME)


def engine(family: str, seed: int, plant: str, records: str) -> tuple[float, float, LoopRun, dict[str, Any]]:
    """(engine CPU s, IMU-draw CPU s, the run, its start) for one trial."""
    spec = _spec(family, seed, plant)
    init = _start(spec.plant, spec.controller, spec.initial)
    lr = LoopRun(spec.plant, spec.controller, spec.sensors, spec.timeout, spec.seed, spec.events, faults=spec.faults,
                 records=records)
    t_eng = t_srv = 0.0
    while True:
        t0 = time.process_time()
        stop = lr.step()
        t1 = time.process_time()
        more = lr.service(stop)
        t_srv += time.process_time() - t1
        t_eng += t1 - t0
        if not more:
            break
    return t_eng, t_srv, lr, init


def physics(family: str, seed: int, plant: str, init: dict[str, Any], commands: np.ndarray,
            steps: int) -> tuple[float, np.ndarray]:
    """(CPU s, final position) of the same steps with no controller: World.rollout's core call."""
    p = _spec(family, seed, plant).plant
    p.reset(**init)
    c = np.ascontiguousarray(commands)
    t0 = time.process_time()
    out = p._w.rollout(c, steps)
    return time.process_time() - t0, np.asarray(out["position"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", default="boards")
    ap.add_argument("--split", default="validation")
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--plant", default="prototype")
    a = ap.parse_args()
    rows = []
    for s in seeds(a.split, a.n):
        e_all, srv, lr, init = engine(a.family, s, a.plant, "all")
        e_min, _, lr2, _ = engine(a.family, s, a.plant, "score")
        rec = lr.finish()
        k = len(rec["time"])
        ph, pos = physics(a.family, s, a.plant, init, rec["commands"], lr.steps)
        same = bool(np.array_equal(pos, rec["position"])) and int(lr2.loop.tick) == k
        rows.append((s, k, e_all, e_min, srv, ph, same, lr.outcome))
    ticks = sum(r[1] for r in rows)
    e_all, e_min, srv, ph = (sum(r[i] for r in rows) for i in (2, 3, 4, 5))
    steps = ticks * lr.steps
    load = os.getloadavg()
    print(f"{len(rows)} {a.family} trials ({a.plant}, {a.split}), {ticks} ticks of {lr.steps} steps; "
          f"load {load[0]:.2f} {load[1]:.2f}; process CPU time, one thread")
    print(f"physics replay bit-identical to the engine's records: {all(r[6] for r in rows)}")
    print("| part | CPU s | us per tick | M steps/s | of bare physics |")
    print("|---|---|---|---|---|")
    for name, t in (("physics only (World.rollout core)", ph), ("engine, every record", e_all),
                    ("engine, score records only", e_min)):
        print(f"| {name} | {t:.3f} | {1e6 * t / ticks:.2f} | {steps / t / 1e6:.2f} | {ph / t:.1%} |")
    print(f"| IMU draws between engine calls (Python) | {srv:.3f} | {1e6 * srv / ticks:.2f} | | |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
