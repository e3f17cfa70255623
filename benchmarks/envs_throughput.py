"""Env steps per second of the Gymnasium environments: echinus physics (one env, and the vector env on
a BatchWorld) against the same env on MuJoCo (``EchinusEnv(engine="mujoco")``: MujocoWorld wrapped
the same way: same robot, flat ground, dt, action period, observation and reward).

    python benchmarks/envs_throughput.py                  # about a minute
    python benchmarks/envs_throughput.py --period 0.02 --batch 64 --seconds 3

One env step = ``--period`` [s] of simulated time (default 0.05 s = 100 physics steps of 0.5 ms),
random actions from a seeded action space; episodes that end are reset (counted in the time).
Vector rows count every robot's step (B per call). Prints a table and the ratios.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

from echinus.envs import EchinusEnv, EchinusVectorEnv


def run_env(env: Any, seconds: float) -> float:
    env.reset(seed=0)
    env.action_space.seed(0)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(20):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            n += 1
            if term or trunc:
                env.reset()
    return n / (time.perf_counter() - t0)


def run_vec(env: Any, seconds: float) -> float:
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.step(rng.uniform(-1, 1, size=(env.num_envs, 12)))
        n += env.num_envs
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--period", type=float, default=0.05, help="[s] simulated time per env step")
    ap.add_argument("--batch", type=int, default=32, help="robots in the vector env")
    ap.add_argument("--seconds", type=float, default=4.0, help="wall time per row")
    ap.add_argument("--no-mujoco", action="store_true")
    a = ap.parse_args()
    rows: list[tuple[str, float]] = []
    rows.append(("EchinusEnv, legs, echinus physics", run_env(EchinusEnv(action_period=a.period), a.seconds)))
    rows.append(("EchinusEnv, law, echinus physics", run_env(EchinusEnv(action_mode="law", action_period=a.period),
                                                          a.seconds)))
    for th in (1, 0):
        rows.append((f"EchinusVectorEnv({a.batch}), legs, {'1 thread' if th == 1 else 'all cores'}",
                     run_vec(EchinusVectorEnv(a.batch, action_period=a.period, threads=th), a.seconds)))
    if not a.no_mujoco:
        rows.append(("EchinusEnv, legs, MuJoCo physics", run_env(EchinusEnv(engine="mujoco", action_period=a.period),
                                                              a.seconds)))
        rows.append(("EchinusEnv, law, MuJoCo physics",
                     run_env(EchinusEnv(engine="mujoco", action_mode="law", action_period=a.period), a.seconds)))
    print(f"env steps of {a.period:g} s simulated; load average {os.getloadavg()[0]:.2f}")
    print("| row | env steps/s | simulated s per wall s |\n|---|---|---|")
    for name, r in rows:
        print(f"| {name} | {r:,.0f} | {r * a.period:,.0f} |")
    d = dict(rows)
    if not a.no_mujoco:
        mj = d["EchinusEnv, legs, MuJoCo physics"]
        print(f"echinus / MuJoCo, one env, legs: {d['EchinusEnv, legs, echinus physics'] / mj:.1f} x")
        print(f"vector env (all cores) / MuJoCo env: {d[f'EchinusVectorEnv({a.batch}), legs, all cores'] / mj:.1f} x")


if __name__ == "__main__":
    main()
