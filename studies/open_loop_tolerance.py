"""How exactly must echinus's model match the robot for the proposed open-loop gait to stay precise?
(docs/experiments.md, experiment 9.) For each prototype robot the gait is generated on the robot's own
drawn parameters (the "true model" of experiment 9) and on copies with one parameter off by a known
amount, and each gait is deployed on the robot (deployments 3 and 4, as in experiment 9).

    python studies/open_loop_tolerance.py --first 3000 --count 8 [--out FILE]

Prints the per-robot rows and the table of docs/experiments.md (experiment 9, "how exact"); the rows go to
``--out`` (default ``docs/results/open_loop_tolerance/rows.json``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from echinus.control.controller import ClosedLoopController, default_timeout
from echinus.control.gait import GaitParams
from echinus.control.loop import generate_gait, replay_gait
from echinus.control.routes import Route
from echinus.eval.scoring import score_run
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.sim.model_table import ModelTable
from echinus.sim.plants import _rescale_contact, draw_prototype, make_plant
from echinus.util.files import write_json

SPEC = RobotSpec.paper12()
RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "open_loop_tolerance"  # the default --out


def _model(k_n: float, mu_s: float, gains: np.ndarray) -> ModelTable:
    """echinus's model with these parameters (c_n, k_s, c_s follow k_n as on the prototype plant)."""
    return ModelTable(_rescale_contact(ContactParams(), k_n, mu_s), gains)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--first", type=int, default=3000)
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--out", default=str(RESULTS / "rows.json"), help="write the per-robot rows as JSON here "
                    "(default: %(default)s)")
    a = ap.parse_args()
    paths = {q: Route.preset(q) for q in ("line", "s", "o")}
    table: dict[tuple[str, str], list[float]] = {}
    rows = []
    for k in range(a.first, a.first + a.count):
        d = draw_prototype(SPEC, ContactParams(), k)
        g = np.asarray(d.leg_gains)
        rng = np.random.default_rng(k)
        z = rng.normal(0.0, 1.0, SPEC.n_legs)
        z /= np.sqrt(np.mean(z ** 2))  # a direction of unit RMS: gains off by s RMS below
        sign = float(rng.choice([-1.0, 1.0]))

        models = {"true model": _model(d.k_n, d.mu_s, g)}
        for s in (0.001, 0.0025, 0.005, 0.01):
            models[f"gains {100 * s:g} % RMS"] = _model(d.k_n, d.mu_s, g + s * z)
        for s in (0.01, 0.02, 0.05):
            models[f"mu_s {100 * s:g} %"] = _model(d.k_n, d.mu_s * (1 + sign * s), g)
        for s in (1.1, 1.25):
            models[f"k_n x{s:g}"] = _model(d.k_n * s ** sign, d.mu_s, g)
        row: dict[str, float | int] = {"robot": k}
        for name, m in models.items():
            for q, p in paths.items():
                gait, _ = generate_gait(m.make_plant(SPEC, None, 5e-4, 0), ClosedLoopController(SPEC, p, GaitParams()),
                                        default_timeout(p), 0)
                e = [score_run(replay_gait(make_plant("prototype", SPEC, seed=dep, prototype=k), gait), p,
                               SPEC).centroid_error for dep in (3, 4)]
                row[f"{q}/{name}"] = float(np.mean(e))
                table.setdefault((q, name), []).append(float(np.mean(e)))
        rows.append(row)
        print(json.dumps(row), flush=True)
    print("| model the gait was generated on | line mean (median) [cm] | S mean (median) | O mean (median) |")
    print("|---|---|---|---|")
    for name in dict.fromkeys(n for _, n in table):
        cells = [f"{100 * np.mean(table[(q, name)]):.1f} ({100 * np.median(table[(q, name)]):.1f})" for q in paths]
        print(f"| {name} | " + " | ".join(cells) + " |")
    write_json(a.out, rows)


if __name__ == "__main__":
    main()
