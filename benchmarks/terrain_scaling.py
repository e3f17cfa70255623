"""Throughput of the echinus core against MuJoCo on terrain and with many legs, in one run.

Same protocol as ``benchmarks/throughput.py`` (one thread, every leg following a fixed pseudo-random
+-leg_speed pattern changing every 20 ms, dt = 0.5 ms, the same robot, terrain and pattern for both
engines; echinus ``World.rollout``, MuJoCo ``mj_step(m, d, nstep)`` per command). Terrain: the flat
ground and ``Terrain.boards(seed=1, max_height=0.2, count=K, area=(-3, 3, -3, 3))``, the robot starting
at the origin (kept clear of boards). Also echinus with ``broad_phase=False`` (every primitive
tested), whose trajectory is bit-identical.

    python benchmarks/terrain_scaling.py                       # about 3 minutes on 2 cores
    python benchmarks/terrain_scaling.py --seconds 0.5 --json out.json

Each number is the median of ``--repeats`` runs of about ``--seconds``; compare rows of one run.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from typing import Any

import numpy as np

import echinus as ec
from echinus.sim.world import DEFAULT_DT
from echinus.util.files import write_json

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from throughput import measure, pattern  # noqa: E402


def boards(count: int) -> ec.Terrain:
    return ec.Terrain.flat() if count == 0 else ec.Terrain.boards(seed=1, max_height=0.2, count=count,
                                                                  area=(-3, 3, -3, 3))


def run_pair(spec: ec.RobotSpec, terrain: ec.Terrain, a: argparse.Namespace, mujoco_ok: bool,
             exhaustive: bool) -> dict[str, Any]:
    dt = a.dt
    sub = max(1, int(round(a.period / dt)))
    rows_max = 1 << 12
    U = pattern(spec, rows_max, a.seed)
    out: dict[str, Any] = {"primitives": len(terrain), "legs": spec.n_legs}

    def ec_run(broad: bool) -> Any:
        w = ec.World(spec, terrain, dt=dt, broad_phase=broad)

        def run(rows: int) -> int:
            w.reset()
            k = 0
            while k < rows:
                n = min(rows - k, rows_max)
                w.rollout(U[:n], substeps=sub)
                k += n
            return rows * sub

        return run

    out["echinus"] = measure(ec_run(True), a.seconds, a.repeats)["steps_per_s"]
    if exhaustive:
        out["echinus_all"] = measure(ec_run(False), a.seconds, a.repeats)["steps_per_s"]
    if mujoco_ok:
        import mujoco

        from echinus.sim import mujoco_world as em
        mw = em.MujocoWorld(spec, terrain, dt=dt)
        m, d = mw.model, mw.data
        lo, hi = -spec.leg_speed, spec.leg_speed

        def mj_block(rows: int) -> int:
            mw.reset()
            for k in range(rows):
                d.ctrl[:] = np.clip(U[k % rows_max], lo, hi)
                mujoco.mj_step(m, d, sub)
            return rows * sub

        out["mujoco"] = measure(mj_block, a.seconds, a.repeats)["steps_per_s"]
        out["ratio"] = out["echinus"] / out["mujoco"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dt", type=float, default=DEFAULT_DT)
    ap.add_argument("--period", type=float, default=0.02)
    ap.add_argument("--seconds", type=float, default=1.0, help="wall time per measurement [s]")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--boards", type=int, nargs="*", default=[0, 24, 100, 400, 1750],
                    help="board piles per terrain (0 = flat; 1750 piles are ~10,000 primitives)")
    ap.add_argument("--legs", type=int, nargs="*", default=[12, 32, 128, 512])
    ap.add_argument("--no-mujoco", action="store_true")
    ap.add_argument("--json", metavar="PATH")
    a = ap.parse_args(argv)
    mujoco_ok = False
    if not a.no_mujoco:
        try:
            import mujoco  # noqa: F401 - only whether it is installed
            mujoco_ok = True
        except ImportError as e:
            print(f"(MuJoCo rows skipped: {e})")
    print(f"echinus {ec.__version__}"
          + (f", MuJoCo {sys.modules['mujoco'].__version__}" if mujoco_ok else "")
          + f", dt = {a.dt:g} s, one thread, {os.cpu_count()} cores, python {platform.python_version()}")

    def line(label: str, r: dict[str, Any]) -> None:
        allp = f"{r['echinus_all']:>14,.0f}" if "echinus_all" in r else f"{'':>14s}"
        mj = f"{r['mujoco']:>12,.0f} {r['ratio']:>8.1f} x" if "mujoco" in r else ""
        print(f"  {label:<22s} {r['primitives']:>7d} {r['echinus']:>14,.0f} {allp} {mj}", flush=True)

    head = f"  {'':<22s} {'prims':>7s} {'echinus':>14s} {'(all tested)':>14s} {'MuJoCo':>12s} {'ratio':>10s}"
    results: dict[str, Any] = {"terrain": [], "legs": []}
    print("\npaper12, steps/s by terrain")
    print(head)
    for k in a.boards:
        t = boards(k)
        r = run_pair(ec.RobotSpec.paper12(), t, a, mujoco_ok, exhaustive=len(t) <= 3000)
        r["boards"] = k
        results["terrain"].append(r)
        line("flat" if k == 0 else f"{k} boards", r)
    for k in (0, 24):
        print(f"\nRobotSpec.fibonacci(n), steps/s, {'flat' if k == 0 else f'{k} boards'}")
        print(head)
        for n in a.legs:
            r = run_pair(ec.RobotSpec.fibonacci(n), boards(k), a, mujoco_ok, exhaustive=False)
            r["boards"] = k
            results["legs"].append(r)
            line(f"{n} legs", r)
    if a.json:
        write_json(a.json, {"dt": a.dt, "seconds": a.seconds, "repeats": a.repeats, "python": platform.python_version(),
                            "platform": platform.platform(), "echinus": ec.__version__, "results": results})
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
