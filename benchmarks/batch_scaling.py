"""BatchWorld of 32 paper12 worlds, 40 steps per call: one thread vs all cores, alternated three times
(so that a busy moment of a shared machine shows as spread, not as a bias). Prints steps/s and ratios.

    python benchmarks/batch_scaling.py
"""

import time

import numpy as np

import echinus as ec

SPEC = ec.RobotSpec.paper12()


def rate(batch: ec.BatchWorld, commands: np.ndarray, seconds: float = 0.7) -> float:
    """Steps/s of all worlds together, 40 steps per call."""
    t0 = time.perf_counter()
    k = 0
    while time.perf_counter() - t0 < seconds:
        batch.step(commands[k % len(commands)], n=40)
        k += 1
    return k * len(batch) * 40 / (time.perf_counter() - t0)


def main() -> None:
    w = ec.World(SPEC)
    one = ec.BatchWorld([w.copy() for _ in range(32)], threads=1)
    every = ec.BatchWorld([w.copy() for _ in range(32)], threads=0)
    u = np.random.default_rng(0).choice([-1.0, 1.0], size=(200, 32, SPEC.n_legs)) * SPEC.leg_speed
    for _ in range(3):
        a, c = rate(one, u), rate(every, u)
        print(f"1 thread {a / 1e6:.2f} M steps/s, all cores {c / 1e6:.2f} M steps/s, x{c / a:.2f}")


if __name__ == "__main__":
    main()
