"""echinus vs MuJoCo on one thread, the paper robot on flat ground, measured in alternating slices.

``throughput.py`` measures each engine for a second or more in turn, so a busy moment of a shared
machine lands on one engine only. Here the two alternate in short slices (``--slice`` s each,
``--pairs`` times), each pair giving one ratio; the median ratio and its spread are what to quote.
Same robot, terrain, dt and leg pattern as throughput.py (+-leg_speed, a new row every 20 ms);
``--held`` commands every leg to 0 instead (the robot at rest on three feet, as issue 14 measured).
``--cpu`` times each slice in process CPU time and also prints the best slice of each engine: on a
machine shared with other jobs, CPU time is what two builds can still be compared by (BENCHMARKS.md,
"what exactness costs").

    python benchmarks/flat_ratio.py [--pairs 15] [--slice 0.3] [--held] [--cpu]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import echinus as ec
from echinus.sim import mujoco_world as em
from echinus.sim.world import DEFAULT_DT


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pairs", type=int, default=15, help="alternations (default 15)")
    ap.add_argument("--slice", type=float, default=0.3, help="wall time per engine per pair [s] (default 0.3)")
    ap.add_argument("--held", action="store_true", help="all legs commanded to 0 (at rest) instead of +-leg_speed")
    ap.add_argument("--cpu", action="store_true", help="time in process CPU time; also print each engine's best slice")
    args = ap.parse_args()
    import mujoco

    clock = time.process_time if args.cpu else time.perf_counter

    spec, dt, sub = ec.RobotSpec.paper12(), DEFAULT_DT, 40
    U = np.random.default_rng(0).choice([-1.0, 1.0], size=(4096, spec.n_legs)) * spec.leg_speed
    if args.held:
        U = np.zeros_like(U)
    w = ec.World(spec, ec.Terrain.flat(), ec.ContactParams(), dt=dt, seed=0)
    mw = em.MujocoWorld(spec, ec.Terrain.flat(), ec.ContactParams(), dt=dt)
    m, d = mw.model, mw.data

    def echinus_rate(seconds: float) -> float:
        w.reset()
        t0, k = clock(), 0
        while clock() - t0 < seconds:
            w.rollout(U[:256], substeps=sub)  # 256 x 40 steps per call, ~1.5 ms
            k += 256 * sub
        return k / (clock() - t0)

    def mujoco_rate(seconds: float) -> float:
        mw.reset()
        t0, k = clock(), 0
        while clock() - t0 < seconds:
            d.ctrl[:] = U[(k // sub) % len(U)]
            mujoco.mj_step(m, d, sub)
            k += sub
        return k / (clock() - t0)

    echinus_rate(0.2), mujoco_rate(0.2)  # warm up
    ratios, e_rates, m_rates = [], [], []
    for _ in range(args.pairs):
        e, mj = echinus_rate(args.slice), mujoco_rate(args.slice)
        e_rates.append(e), m_rates.append(mj), ratios.append(e / mj)
    r = np.array(ratios)
    print(f"echinus World.rollout, 1 thread: median {np.median(e_rates) / 1e6:.2f} M steps/s "
          f"(range {min(e_rates) / 1e6:.2f}-{max(e_rates) / 1e6:.2f})")
    print(f"MuJoCo {mujoco.__version__} mj_step(nstep={sub}): median {np.median(m_rates) / 1e3:.1f} k steps/s "
          f"(range {min(m_rates) / 1e3:.1f}-{max(m_rates) / 1e3:.1f})")
    print(f"ratio over {args.pairs} pairs: median {np.median(r):.1f}x, quartiles {np.percentile(r, 25):.1f}-"
          f"{np.percentile(r, 75):.1f}x, range {r.min():.1f}-{r.max():.1f}x")
    if args.cpu:
        print(f"best slices (CPU time): echinus {max(e_rates) / 1e6:.2f} M, MuJoCo {max(m_rates) / 1e3:.1f} k steps/s, "
              f"ratio {max(e_rates) / max(m_rates):.1f}x")


if __name__ == "__main__":
    main()
