"""Does any setting of the gait law climb? The probe written up in docs/tuning.md, run 4 (escape included).

    python studies/slope_probe.py [N] [--out DIR]    # N slope seeds (default 60), ~1 min on 2 busy cores

Prototype plant, the 3 m line of ``echinus tune`` (stuck 30 s, timeout 300 s). Each setting (the defaults
with a few [gait] overrides) runs straight up 5, 6, 7, 8 and 10 deg (plant seed 20000 + angle) and the
``slope`` family of ``echinus.tuning.tune_trials`` on validation seeds 20000.. (5-20 deg, random uphill
direction), counted as climbing (the route has an uphill component) or descending, below and above 10 deg.
Prints one row per setting; the same counts go to ``DIR/slope_probe.json`` (default
``docs/results/slope_probe/``).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from echinus.control.gait import GaitParams
from echinus.control.loop import run_closed_loop_batch
from echinus.control.routes import Route
from echinus.eval.experiments.common import SPEC, closed_result, closed_spec
from echinus.model.terrain import Terrain
from echinus.model.terrain_gen import sunk_plane
from echinus.tuning import tune_trials as T
from echinus.util.files import write_json
from echinus.util.seeds import seeds

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "slope_probe"  # the default --out
RUN3 = {"alpha_deg": 17.16, "beta_deg": 75.72, "stall_time": 1.75, "kick_duration": 2.62, "kick_angle_deg": 59.8,
        "drift_gain": 0.922, "steer_max_deg": 7.2, "still_distance": 0.193}
SETTINGS: dict[str, dict[str, float]] = {
    "start (escape on)": {}, "escape off": {"escape_kicks": 0},
    "alpha 5 beta 88": {"alpha_deg": 5.0, "beta_deg": 88.0}, "alpha 30 beta 55": {"alpha_deg": 30.0, "beta_deg": 55.0},
    "alpha 30 beta 88": {"alpha_deg": 30.0, "beta_deg": 88.0}, "escape 45 deg": {"escape_angle_deg": 45.0},
    "escape 150 deg": {"escape_angle_deg": 150.0}, "escape 7 s": {"escape_duration": 7.0},
    "escape gain 0.3, 1 kick": {"escape_gain": 0.3, "escape_kicks": 1}, "escape gain 3": {"escape_gain": 3.0},
    "escape 7 s, 45 deg": {"escape_duration": 7.0, "escape_angle_deg": 45.0},
    "escape 7 s, 60 deg, 1 kick": {"escape_duration": 7.0, "escape_angle_deg": 60.0, "escape_kicks": 1},
    "run 3 + escape 7 s": {**RUN3, "escape_duration": 7.0}, "run 3 + escape": RUN3,
}


def probe(n: int) -> dict[str, dict[str, list[tuple[bool, float]]]]:
    setup, route = T.TrialSetup(plant="prototype"), Route.line(3.0)
    specs, info = [], []
    for name, over in SETTINGS.items():
        law = GaitParams.from_dict({**GaitParams().to_dict(), **over})
        trials: list[tuple[Terrain, int, str]] = []
        for a in (5.0, 6.0, 7.0, 8.0, 10.0):  # straight up along the route, sunk as the slope family is
            plane = sunk_plane(a)
            trials.append((plane, 20000 + int(a), f"up {a:g}"))
        for s in seeds("validation", n, purpose="tune"):
            t, drawn = T.terrain("slope", s, setup)
            up = math.cos(math.radians(drawn["uphill_deg"])) > 0
            trials.append((t, s, f"{'climb' if up else 'descend'} {'<' if drawn['angle_deg'] < 10 else '>='}10"))
        for t, s, kind in trials:
            sp = closed_spec(route, "prototype", s, 300.0, terrain=t, stuck_time=30.0, gait_params=law)
            sp.initial = {"position": (0.0, 0.0, SPEC.rest_height())}
            specs.append(sp)
            info.append((name, kind))
    t0 = time.time()
    runs = run_closed_loop_batch(specs, threads=2)
    print(f"{len(specs)} trials, {time.time() - t0:.0f} s wall")
    res: dict[str, dict[str, list[tuple[bool, float]]]] = {}
    for (name, kind), sp, r in zip(info, specs, runs, strict=True):
        sc = closed_result(sp, r).score
        res.setdefault(name, {}).setdefault(kind, []).append((sc["outcome"] == "reached", sc["completion"]))
    for name, d in res.items():
        cells = [f"{k}: {sum(ok for ok, _ in x)}/{len(x)}" + (f" ({x[0][1]:.2f})" if k.startswith("up") else "")
                 for k, x in sorted(d.items())]
        print(f"{name:27s} " + "  ".join(cells))
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", nargs="?", type=int, default=60, help="slope seeds of the validation split (default 60)")
    ap.add_argument("--out", default=str(RESULTS), help="folder of slope_probe.json (default: %(default)s)")
    a = ap.parse_args()
    res = probe(a.n)
    write_json(Path(a.out) / "slope_probe.json", {"n": a.n, "settings": SETTINGS, "reached_completion": res})


if __name__ == "__main__":
    main()
