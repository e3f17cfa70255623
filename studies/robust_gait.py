"""Does the gait picked over the prototype prior hold on robots it never saw? (docs/gait.md, "Robust
generation over an ensemble of plants".) For each path, the law is picked as ``echinus gait --ensemble
prior:N`` picks it (N prototypes of the tuning seeds, the default grid), then the picked gait, the default
law's gait generated on the nominal model alone ("one model"), the discrete and the IK gait are deployed
open loop on held-out prototypes: the test seeds 30000.. (echinus.util.seeds, purpose "evaluate"; no pick
ever sees them) and experiment 3's seeds 0..4.

    python studies/robust_gait.py --plants 16 --test 16 [--out FILE]

Prints every candidate's mean over the ensemble and the held-out table; the numbers go to ``--out``
(default ``docs/results/robust_gait/rows.json``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from echinus.control.controller import ClosedLoopController, default_timeout
from echinus.control.gait import GaitParams
from echinus.control.loop import generate_gait
from echinus.control.routes import Route
from echinus.eval import robust_gait as rg
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.planners import baseline_gait
from echinus.sim.plants import make_plant
from echinus.util.files import write_json
from echinus.util.seeds import seeds

SPEC = RobotSpec.paper12()
RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "robust_gait"  # the default --out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=16, help="ensemble size (tuning seeds 10000..)")
    ap.add_argument("--test", type=int, default=16, help="held-out test robots (seeds 30000..)")
    ap.add_argument("--paths", default="line,s,o")
    ap.add_argument("--out", default=str(RESULTS / "rows.json"), help="write the numbers as JSON here "
                    "(default: %(default)s)")
    a = ap.parse_args()
    held = {"test": [make_plant("prototype", SPEC, seed=s) for s in seeds("test", a.test, purpose="evaluate")],
            "exp3": [make_plant("prototype", SPEC, seed=s) for s in range(5)]}
    plants = rg.prior_plants(SPEC, ContactParams(), a.plants)
    out: dict[str, dict] = {}
    for q in a.paths.split(","):
        path = Route.preset(q)
        t0 = time.process_time()
        res = rg.robust_gait(lambda: make_plant("nominal", SPEC), lambda gp, p=path: ClosedLoopController(SPEC, p, gp),
                             rg.candidate_grid(GaitParams()), plants, default_timeout(path))
        cpu = time.process_time() - t0
        for i, c in enumerate(res.candidates):
            m = c.get("mean_error_m")
            print(f"{q} candidate {i}: alpha {c['alpha_deg']:g} beta {c['beta_deg']:g}: {c['generation_outcome']}, "
                  f"{c['duration_s']:.0f} s" + (f", ensemble mean {100 * m:.2f} cm" if m is not None else ""),
                  flush=True)
        one, _ = generate_gait(make_plant("nominal", SPEC), ClosedLoopController(SPEC, path, GaitParams()),
                               default_timeout(path))
        gaits = {"proposed (ensemble)": res.gait, "one model": one, "discrete": baseline_gait("discrete", SPEC, path),
                 "ik": baseline_gait("ik", SPEC, path)}
        rows = {}
        for name, g in gaits.items():
            e = {k: rg.expected_errors(g, path, ps, SPEC) for k, ps in held.items()}
            rows[name] = {k: {"mean_m": float(np.mean(x)), "median_m": float(np.median(x)), "max_m": float(np.max(x)),
                              "errors_m": x} for k, x in e.items()}
            rows[name]["duration_s"] = g.ticks * g.tick_period
        out[q] = {"picked": res.gait.meta["ensemble"], "search_cpu_s": cpu, "candidates": res.candidates,
                  "held_out": rows}
        print(f"{q}: picked alpha {res.gait.meta['ensemble']['alpha_deg']:g} beta "
              f"{res.gait.meta['ensemble']['beta_deg']:g} (search {cpu:.1f} s CPU)", flush=True)
    print(f"| path | method | test robots ({a.test}) mean (median, max) [cm] | experiment 3's 5 robots mean [cm] | "
          "gait duration [s] |")
    print("|---|---|---|---|---|")
    for q, d in out.items():
        for name, r in d["held_out"].items():
            t = r["test"]
            print(f"| {q} | {name} | {100 * t['mean_m']:.2f} ({100 * t['median_m']:.2f}, {100 * t['max_m']:.1f}) | "
                  f"{100 * r['exp3']['mean_m']:.2f} | {r['duration_s']:.0f} |")
    write_json(a.out, {"plants": a.plants, "test_seeds": seeds("test", a.test, purpose="evaluate"), "paths": out})


if __name__ == "__main__":
    main()
