"""Run a scenario with the legs held still (drops, settling, terrain checks) and write its outputs."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from echinus.eval.plots import plot_drop
from echinus.sim.scenario import Scenario
from echinus.sim.world import World
from echinus.util import files


def run_scenario(sc: Scenario, out: Path, progress: bool = True) -> list[Path]:
    """Simulate ``sc`` for sc.duration [s] recording every sc.record_every [s]; write
    trajectory.csv, summary.json and trajectory.png into ``out``. Returns the paths written."""
    from tqdm import tqdm

    w = sc.world()  # a bad start fails before the folder is made
    files.check_out_dir(out)  # before simulating: a bad folder fails now, not after the run
    n_rec = sc.records
    sub = max(1, int(round(sc.record_every / sc.dt)))
    zero = np.zeros((n_rec, sc.robot.n_legs))
    chunks = []
    bar = tqdm(total=n_rec, unit="rec", desc="simulate", disable=not (progress and sys.stderr.isatty()))
    step = max(1, n_rec // 100)
    for i in range(0, n_rec, step):
        chunks.append(w.rollout(zero[i : i + step], sub))
        bar.update(min(step, n_rec - i))
    bar.close()
    rec = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
    with files.staged_dir(out) as tmp:
        _write(tmp, sc, w, rec)
    return [out / "trajectory.csv", out / "summary.json", out / "trajectory.png"]


def _write(out: Path, sc: Scenario, w: World, rec: dict[str, np.ndarray]) -> None:
    csv_path, json_path, png_path = out / "trajectory.csv", out / "summary.json", out / "trajectory.png"
    files.write_csv(
        csv_path,
        {"t": rec["time"], "pos": rec["position"], "quat": rec["orientation"], "vel": rec["velocity"],
         "omega": rec["angular_velocity"], "leg": rec["leg_lengths"], "load": rec["leg_loads"]},
        {"t": "s", "pos": "m", "quat": "-", "vel": "m/s", "omega": "rad/s", "leg": "m", "load": "N"},
    )
    final = w.state
    files.write_json(json_path, {
        "kind": "simulate",
        "duration_s": float(final.time),
        "final_position_m": final.position,
        "final_speed_m_s": float(np.linalg.norm(final.velocity)),
        "stance_legs": [int(i) for i in np.flatnonzero(np.linalg.norm(final.contact_forces, axis=1) > 1e-9)],
        "energy_J": w.energy(),
        "seed": sc.seed,
        "scenario": sc.to_dict(),
    })
    files.write_with(png_path, lambda p: plot_drop(rec, sc.terrain, p))
