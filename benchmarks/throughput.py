"""Throughput of the echinus core against MuJoCo on the same robot, terrain and dt, in one run.

The paper's robot (``RobotSpec.paper12()``) on flat ground, legs moving: every leg follows a fixed
pseudo-random pattern of +-leg_speed that changes every ``--period`` seconds (20 ms), the same
pattern for both engines (batch world b starts b rows into it). Steps/s counts simulated robot
steps of dt per wall-clock second (for batches: all worlds together).

    python benchmarks/throughput.py                 # defaults finish in well under a minute
    python benchmarks/throughput.py --json out.json --seconds 2 --repeats 5

Each measurement runs about ``--seconds`` of wall time, ``--repeats`` times from the same start;
the table shows the median (and the spread in the JSON). Other processes on the machine show up
as noise; compare rows of one run, not runs on different machines.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import echinus as ec
from echinus.sim.world import DEFAULT_DT
from echinus.util.files import write_json


def pattern(spec: ec.RobotSpec, rows: int, seed: int) -> np.ndarray:
    """(rows, N) leg speeds [m/s], each +-leg_speed, one row per period."""
    rng = np.random.default_rng(seed)
    return rng.choice([-1.0, 1.0], size=(rows, spec.n_legs)) * spec.leg_speed


def measure(run: Callable[[int], int], seconds: float, repeats: int) -> dict[str, Any]:
    """run(rows) simulates ``rows`` periods and returns the number of steps it took. Calibrates rows
    so that one repetition takes about ``seconds``; returns steps/s statistics."""
    rows = 1
    while True:  # calibrate
        t0 = time.perf_counter()
        run(rows)
        el = time.perf_counter() - t0
        if el > 0.1 or rows >= 1 << 20:
            break
        rows *= 4
    rows = max(1, int(rows * seconds / max(el, 1e-9)))
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        steps = run(rows)
        rates.append(steps / (time.perf_counter() - t0))
    return {"steps_per_s": statistics.median(rates), "min": min(rates), "max": max(rates), "rows": rows,
            "steps": steps}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dt", type=float, default=DEFAULT_DT, help="time step [s] (default: echinus' default)")
    ap.add_argument("--period", type=float, default=0.02, help="leg pattern period [s] (default 0.02)")
    ap.add_argument("--batch", type=int, default=32, help="worlds in the batch runs (default 32 = 2 x 16)")
    ap.add_argument("--threads", type=int, default=0, help="BatchWorld threads (0 = all cores)")
    ap.add_argument("--seconds", type=float, default=1.0, help="wall time per measurement [s]")
    ap.add_argument("--repeats", type=int, default=3, help="repetitions per measurement (median reported)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the leg pattern")
    ap.add_argument("--no-mujoco", action="store_true", help="skip the MuJoCo rows")
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    a = ap.parse_args(argv)

    spec = ec.RobotSpec.paper12()
    terrain = ec.Terrain.flat()
    contact = ec.ContactParams()
    dt = a.dt
    sub = max(1, int(round(a.period / dt)))
    cores = os.cpu_count() or 1
    rows_max = 1 << 16
    U = pattern(spec, rows_max, a.seed)
    B = a.batch

    def urow(k: int) -> np.ndarray:
        return U[k % rows_max]

    results: dict[str, dict[str, Any]] = {}

    def add(key: str, label: str, r: dict[str, Any], engine: str, threads: int) -> None:
        r.update(label=label, engine=engine, threads=threads)
        results[key] = r
        print(f"  {label:<52s} {r['steps_per_s']:>14,.0f}", flush=True)

    print(f"echinus {ec.__version__}, paper12 on flat ground, dt = {dt:g} s, command every {sub} steps, "
          f"{cores} cores, python {platform.python_version()}")
    print(f"  {'engine / call pattern':<52s} {'steps/s':>14s}")

    # ------------------------------------------------------------------ echinus, one thread
    w = ec.World(spec, terrain, contact, dt=dt, seed=0)

    def ec_rollout(rows: int) -> int:
        w.reset()
        k = 0
        while k < rows:
            n = min(rows - k, rows_max)
            w.rollout(U[:n], substeps=sub)
            k += n
        return rows * sub

    def ec_step_block(rows: int) -> int:
        w.reset()
        for k in range(rows):
            w.step(urow(k), sub)
        return rows * sub

    def ec_step_one(rows: int) -> int:
        w.reset()
        for k in range(rows):
            u = urow(k)
            for _ in range(sub):
                w.step(u, 1)
        return rows * sub

    add("echinus_rollout", f"echinus World.rollout(T x N, substeps={sub}), 1 thread",
        measure(ec_rollout, a.seconds, a.repeats), "echinus", 1)
    add("echinus_step_block", f"echinus World.step(u, n={sub}) per command, 1 thread",
        measure(ec_step_block, a.seconds, a.repeats), "echinus", 1)
    add("echinus_step_one", "echinus World.step(u, n=1) per step (Python loop)",
        measure(ec_step_one, a.seconds, a.repeats), "echinus", 1)

    # ------------------------------------------------------------------ echinus batch
    def batch_run(threads: int) -> Callable[[int], int]:
        w.reset()
        template = [w.copy() for _ in range(B)]
        idx = np.arange(B)

        def run(rows: int) -> int:
            b = ec.BatchWorld(template, threads=threads)  # from the same start every time
            for k in range(rows):
                b.step(U[(k + idx) % rows_max], sub)
            return rows * sub * B

        return run

    add("batch_1", f"echinus BatchWorld({B} worlds, threads=1).step(n={sub})",
        measure(batch_run(1), a.seconds, a.repeats), "echinus", 1)
    nt = a.threads if a.threads > 0 else cores
    add("batch_all", f"echinus BatchWorld({B} worlds, threads={a.threads}).step(n={sub})",
        measure(batch_run(a.threads), a.seconds, a.repeats), "echinus", nt)

    # ------------------------------------------------------------------ MuJoCo
    have_mujoco = False
    if not a.no_mujoco:
        try:
            import mujoco
            from mujoco import rollout as mj_rollout

            from echinus.sim import mujoco_world as em
            have_mujoco = True
        except ImportError as e:
            print(f"  (MuJoCo rows skipped: {e}; pip install 'echinus[mujoco]')")
    if have_mujoco:
        mw = em.MujocoWorld(spec, terrain, contact, dt=dt)
        m, d = mw.model, mw.data
        print(f"  (MuJoCo {mujoco.__version__}: {em.contact_mapping(m)['impedance']:.3f} impedance, "
              f"cone {('pyramidal', 'elliptic')[int(m.opt.cone)]}, integrator implicitfast)")
        lo, hi = -spec.leg_speed, spec.leg_speed

        def mj_block(rows: int) -> int:
            mw.reset()
            for k in range(rows):
                d.ctrl[:] = np.clip(urow(k), lo, hi)
                mujoco.mj_step(m, d, sub)
            return rows * sub

        def mj_one(rows: int) -> int:
            mw.reset()
            step = mujoco.mj_step
            for k in range(rows):
                d.ctrl[:] = np.clip(urow(k), lo, hi)
                for _ in range(sub):
                    step(m, d)
            return rows * sub

        add("mujoco_step_block", f"MuJoCo mj_step(m, d, nstep={sub}) per command",
            measure(mj_block, a.seconds, a.repeats), "mujoco", 1)
        add("mujoco_step_one", "MuJoCo mj_step(m, d) per step (Python loop)",
            measure(mj_one, a.seconds, a.repeats), "mujoco", 1)

        mw.reset()
        spec_full = mujoco.mjtState.mjSTATE_FULLPHYSICS
        x0 = np.zeros(mujoco.mj_stateSize(m, spec_full))
        mujoco.mj_getState(m, d, x0, spec_full)

        def mj_roll(nthread: int) -> Callable[[int], int]:
            datas = [mujoco.MjData(m) for _ in range(nthread)]

            def run(rows: int) -> int:
                nstep = rows * sub
                ctrl = np.empty((B, nstep, m.nu))
                for bi in range(B):
                    ctrl[bi] = np.repeat(U[(np.arange(rows) + bi) % rows_max], sub, axis=0)
                x = np.tile(x0, (B, 1))
                t0 = time.perf_counter()
                mj_rollout.rollout(m, datas, x, ctrl)
                run.elapsed = time.perf_counter() - t0  # type: ignore[attr-defined]
                return B * nstep

            return run

        for nthread in (1, min(2, cores)) if cores > 1 else (1,):
            r = mj_roll(nthread)
            add(f"mujoco_rollout_{nthread}", f"MuJoCo rollout({B} copies, {nthread} thread{'s' * (nthread > 1)})",
                _rollout_measure(r, a.seconds, a.repeats, B, sub), "mujoco", nthread)

    # ------------------------------------------------------------------ ratios
    print()
    base = results.get("mujoco_step_block")
    if base:
        ref = base["steps_per_s"]
        print(f"  ratios to MuJoCo mj_step ({ref:,.0f} steps/s, 1 thread):")
        for key in ("echinus_rollout", "echinus_step_block", "echinus_step_one", "batch_1", "batch_all"):
            print(f"    {results[key]['label']:<52s} {results[key]['steps_per_s'] / ref:8.1f} x")
        r2 = results.get(f"mujoco_rollout_{min(2, cores)}")
        if r2:
            print(f"  batch on all cores / MuJoCo rollout on {r2['threads']} threads: "
                  f"{results['batch_all']['steps_per_s'] / r2['steps_per_s']:.1f} x")
        for k in results:
            results[k]["ratio_to_mujoco_step"] = results[k]["steps_per_s"] / ref
    sc = results["batch_all"]["steps_per_s"] / results["batch_1"]["steps_per_s"]
    print(f"  batch scaling threads={a.threads} vs 1: {sc:.2f} x")

    if a.json:
        write_json(a.json, {
            "robot": "paper12", "terrain": "flat", "dt": dt, "steps_per_command": sub, "batch": B,
            "cores": cores, "python": platform.python_version(), "platform": platform.platform(),
            "echinus": ec.__version__,
            "mujoco": (sys.modules["mujoco"].__version__ if have_mujoco else None),
            "seconds": a.seconds, "repeats": a.repeats, "seed": a.seed, "results": results,
        })
        print(f"wrote {a.json}")
    return 0


def _rollout_measure(run: Any, seconds: float, repeats: int, batch: int, sub: int) -> dict[str, Any]:
    """As ``measure``, timing only ``mujoco.rollout`` itself (not building its control array)."""
    rows = 1
    while True:
        run(rows)
        if run.elapsed > 0.1 or rows >= 1 << 16:
            break
        rows *= 4
    rows = max(1, int(rows * seconds / max(run.elapsed, 1e-9)))
    rates = []
    for _ in range(repeats):
        steps = run(rows)
        rates.append(steps / run.elapsed)
    return {"steps_per_s": statistics.median(rates), "min": min(rates), "max": max(rates), "rows": rows,
            "steps": steps, "note": "timed inside mujoco.rollout only"}


if __name__ == "__main__":
    raise SystemExit(main())
