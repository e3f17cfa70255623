"""Does the IMU-to-camera yaw alignment hold the route when the IMU's yaw is off the camera frame? Closed
loop on the prototype plant with the IMU's yaw off by A, with and without the estimator; written up in
docs/control.md, "Yaw alignment".

    python studies/yaw_align_study.py                       # line + S, A = 0 10 30 90, 5 seeds
    python studies/yaw_align_study.py --paths s --angles 30 --seeds 2 --json out.json
    python studies/yaw_align_study.py --set process_deg=0.1   # a parameter of [yaw_align]

Prints one row per (path, A, estimator): reached / trials, mean cross-track [cm] (mean over the seeds of each
run's mean, and its std over seeds), mean duration [s] and, with the estimator, the mean |final estimate -
(A + the IMU's drift at the end)| [deg]. Runs on the compiled loop, all trials together on --threads.
The rows go to ``--json`` (default ``docs/results/yaw_align_study/yaw_align.json``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from echinus.control.loop import run_closed_loop_batch
from echinus.control.yaw_align import YawAlignParams
from echinus.eval.experiments.common import closed_spec, make_path
from echinus.eval.scoring import score_run
from echinus.util import cores
from echinus.util.files import write_json

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "yaw_align_study"  # the default --json's folder


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", nargs="+", default=["line", "s"])
    ap.add_argument("--angles", nargs="+", type=float, default=[0.0, 10.0, 30.0, 90.0], help="[deg]")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=0, help="default 0: all cores")
    ap.add_argument("--set", action="append", default=[], help="KEY=VALUE of [yaw_align] for the 'on' runs")
    ap.add_argument("--only", choices=["on", "off"], help="only the runs with / without the estimator")
    ap.add_argument("--json", default=str(RESULTS / "yaw_align.json"), help="write the rows here "
                    "(default: %(default)s)")
    a = ap.parse_args()
    a.threads = cores.jobs(a.threads, "--threads")
    over = {k: float(x) for k, x in (s.split("=", 1) for s in a.set)}
    on = dataclasses.replace(YawAlignParams(enabled=True), **over)
    modes = [m for m in ("off", "on") if a.only in (None, m)]
    cases = [(p, ang, m, s) for p in a.paths for ang in a.angles for m in modes for s in range(a.seeds)]
    specs = []
    for p, ang, m, s in cases:
        sp = closed_spec(make_path(p), "prototype", s, faults={"yaw_misalignment_deg": ang} if ang else None)
        sp.controller.yaw_align = on if m == "on" else YawAlignParams.off()
        specs.append(sp)
    t0 = time.time()
    runs = run_closed_loop_batch(specs, threads=a.threads)
    wall = time.time() - t0
    rows = []
    groups: dict[tuple[str, float, str], list[tuple[object, object, object]]] = {}
    for c, sp, r in zip(cases, specs, runs, strict=True):
        groups.setdefault(c[:3], []).append((sp, r, score_run(r, sp.controller.path, sp.controller.spec)))
    print(f"{len(runs)} runs in {wall:.1f} s wall on {a.threads} thread(s); [yaw_align] on = {on.to_dict()}")
    print("path  A[deg]  est  reached  xt mean [cm]  xt std  time [s]  |est err| [deg]")
    for (p, ang, m), items in groups.items():
        xt = np.array([sc.mean_cross_track for _, _, sc in items]) * 100
        dur = np.array([r.time[-1] for _, r, _ in items])
        ok = sum(r.outcome == "reached" for _, r, _ in items)
        err = []
        for sp, r, _ in items:
            y = r.yaw_estimate
            if y is not None and len(y) and np.isfinite(y[-1]):
                truth = math.radians(ang) + sp.sensors.imu_yaw_drift * float(r.time[-1])
                err.append(abs(math.degrees(math.remainder(float(y[-1]) - truth, 2 * math.pi))))
        e = f"{np.mean(err):.2f}" if err else "-"
        print(f"{p:5s} {ang:6.0f}  {m:3s}  {ok}/{len(items)}  {xt.mean():10.2f}  {xt.std():6.2f}  "
              f"{dur.mean():8.1f}  {e}")
        rows.append({"path": p, "angle_deg": ang, "estimator": m, "reached": ok, "trials": len(items),
                     "mean_cross_track_cm": xt.tolist(), "duration_s": dur.tolist(), "final_error_deg": err})
    write_json(a.json, {"yaw_align": on.to_dict(), "rows": rows, "wall_s": wall})


if __name__ == "__main__":
    main()
