"""Why does the packaged policy miss 1 or 2 of 400 omni starts? The starts of tuning and validation seeds traced.

    python studies/omni_misses.py --n 400 --jobs 2      # tuning + validation seeds, both plants (~75 s wall)
    python studies/omni_misses.py --reference 20190     # one start in the Python reference: the law's kicks,
                                                        # still time and the centre before its first 1 m

The starts are studies/policy_heldout.py's ``omni_specs`` (docs/learning.md, "More held-out measurements"),
judged by the one success rule, ``echinus.eval.omni.judge`` (the centre's first 1 m along the heading with
|lateral| < 15 % of it). For each start, besides the judge's lateral ratio, this records the largest sideways
move within any 1 s before that first 1 m, and whether one of more than 8 cm ended within 2 s of it. Test
seeds are never run here. Written up in docs/learning.md, "The last omni starts"; rows in
docs/results/omni_misses/tips.json.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from echinus.util import files

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "omni_misses"
JUMP, WINDOW, NEAR = 0.08, 1.0, 2.0  # [m] a fast sideways move, [s] its window, [s] "near" the 1 m crossing


def trace(split: str, plant: str, n: int, jobs: int) -> list[dict[str, Any]]:
    """One row per start of policy_heldout.omni_specs on ``split`` seeds, the packaged policy."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import policy_heldout as H

    from echinus.control.loop import run_closed_loop_batch
    from echinus.eval.omni import judge

    if split == "test":
        raise ValueError("omni_misses looks for causes on tuning and validation seeds only")
    specs = H.omni_specs(H.packaged_policy(), n, plant, 0.005, 60.0, split)
    rows = []
    for i, (sp, r) in enumerate(zip(specs, run_closed_loop_batch(specs, threads=jobs), strict=True)):
        psi = 2.0 * math.pi * (i % 8) / 8
        xy = np.asarray(r.position)[:, :2] - np.asarray(r.initial["position"][:2])[None, :]
        t = np.asarray(r.time)
        j = judge(xy[None], np.array([psi]))
        k = int(j.index[0])
        lat = xy @ np.array([-math.sin(psi), math.cos(psi)])
        w = int(round(WINDOW / float(t[1] - t[0])))
        jump = np.abs(lat[w:k + 1] - lat[:k + 1 - w]) if k + 1 > w else np.zeros(1)
        big = np.nonzero(jump > JUMP)[0]
        end = float(t[big[-1] + w]) if len(big) else None
        rows.append({"seed": sp.seed, "heading_deg": math.degrees(psi), "success": bool(j.success[0]),
                     "lateral_ratio": float(j.lateral_ratio[0]), "t_1m_s": float(t[k]),
                     "max_sideways_1s_m": float(jump.max()), "last_fast_move_end_s": end,
                     "fast_move_near_1m": end is not None and float(t[k]) - end < NEAR})
    return rows


def reference(seed: int, plant: str) -> None:
    """One tuning or validation start in the Python reference (bit-equal to the compiled loop): when the law's
    kicks started, and its still time and the centre (along, lateral) every 0.5 s over the 6 s before 1 m."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import policy_heldout as H

    from echinus.control.controller import ClosedLoopController
    from echinus.control.loop import run_closed_loop
    from echinus.eval.omni import judge
    from echinus.util.seeds import split_of

    split = split_of(seed)
    if split not in ("tuning", "validation"):
        raise ValueError("omni_misses looks for causes on tuning and validation seeds only")
    i = seed - {"tuning": 10000, "validation": 20000}[split]
    sp = H.omni_specs(H.packaged_policy(), i + 1, plant, 0.005, 60.0, split)[i]
    log: list[tuple[float, float, float]] = []
    step = ClosedLoopController.on_imu

    def on_imu(self: Any, reading: Any, dt: float) -> Any:
        u = step(self, reading, dt)
        st = self.law.state
        log.append((float(reading.time), float(st.kick_time[0]), float(st.still_time[0])))
        return u

    ClosedLoopController.on_imu = on_imu  # type: ignore[method-assign]
    try:
        r = run_closed_loop(sp.plant, sp.controller, sp.sensors, sp.timeout, sp.seed, fast=False, events=sp.events,
                            initial=sp.initial)
    finally:
        ClosedLoopController.on_imu = step  # type: ignore[method-assign]
    psi = 2.0 * math.pi * (i % 8) / 8
    xy = np.asarray(r.position)[:, :2] - np.asarray(r.initial["position"][:2])[None, :]
    t = np.asarray(r.time)
    j = judge(xy[None], np.array([psi]))
    t1 = float(t[int(j.index[0])])
    kicks = [round(a[0], 2) for a, b in zip(log[1:], log[:-1], strict=True) if a[1] > 0.0 >= b[1]]
    print(f"{seed} ({split}, {plant}): success {bool(j.success[0])}, ratio {float(j.lateral_ratio[0]):.3f} at "
          f"{t1:.2f} s; law kicks started at {kicks or 'none'}")
    for tt in np.arange(max(0.0, t1 - 6.0), t1 + 0.5, 0.5):
        m = int(np.searchsorted(t, tt))
        q = min(range(len(log)), key=lambda n: abs(log[n][0] - tt))
        print(f"  t {tt:5.1f} s: along {xy[m] @ np.array([math.cos(psi), math.sin(psi)]):+.3f} m, lateral "
              f"{xy[m] @ np.array([-math.sin(psi), math.cos(psi)]):+.3f} m, still_time {log[q][2]:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--reference", type=int, help="one tuning / validation seed in the Python reference")
    ap.add_argument("--plant", default="prototype", choices=["prototype", "nominal"], help="with --reference")
    a = ap.parse_args()
    if a.reference is not None:
        reference(a.reference, a.plant)
        return
    t0, c0 = time.time(), time.process_time()
    out: dict[str, Any] = {"sets": {}}
    every: list[dict[str, Any]] = []
    for split in ("tuning", "validation"):
        for plant in ("prototype", "nominal"):
            rows = trace(split, plant, a.n, a.jobs)
            every += rows
            miss = [r for r in rows if not r["success"]]
            near = [r for r in rows if r["fast_move_near_1m"]]
            out["sets"][f"{split}/{plant}"] = {"starts": len(rows), "successes": len(rows) - len(miss),
                                               "misses": miss, "fast_move_near_1m": len(near), "rows": rows}
            print(f"{split} {plant}: {len(rows) - len(miss)}/{len(rows)}; a > {100 * JUMP:.0f} cm sideways move in "
                  f"{WINDOW:g} s ending < {NEAR:g} s before 1 m: {len(near)}; misses "
                  + ", ".join(f"{r['seed']} (ratio {r['lateral_ratio']:.3f}, sideways {r['max_sideways_1s_m']:.3f} m "
                              f"in 1 s, ending {r['t_1m_s'] - (r['last_fast_move_end_s'] or 0):.2f} s before 1 m)"
                              for r in miss), flush=True)
    ratio = np.array([r["lateral_ratio"] for r in every])
    side = np.array([r["max_sideways_1s_m"] for r in every])
    out["all"] = {"starts": len(every), "ratio_above": {str(x): int((ratio > x).sum()) for x in (0.10, 0.12, 0.14)},
                  "misses": int(sum(not r["success"] for r in every)),
                  "ratio_percentiles_50_90_99": np.percentile(ratio, [50, 90, 99]).tolist(),
                  "max_sideways_1s_percentiles_50_90_99": np.percentile(side, [50, 90, 99]).tolist()}
    out.update({"wall_s": time.time() - t0, "cpu_s": time.process_time() - c0,
                "load": [round(x, 2) for x in os.getloadavg()], "cpu": "AMD EPYC (Zen 2), 2 vCPUs, no AVX-512"})
    print(out["all"], flush=True)
    files.write_json(a.out / "tips.json", out)


if __name__ == "__main__":
    main()
