"""Scene files of the terrain benchmark's own trials for ``benchmarks/replay_count.cpp``: everything the
core's World is built from (robot, contact, dt, gravity, the terrain's primitives in order, the plant's
leg gains and faults), the start, each tick's recorded leg commands and the final position the closed
loop reached, so that callgrind counts the instructions of the steps the benchmark actually takes
(feet on and against the boards), not a robot parked clear of them (``step_scene.py``).

    python benchmarks/trial_scene.py /tmp/b6.scene --family boards --split test --n 6

Each trial runs once on the compiled engine (``loop_cost.py``'s ``engine``, every record) for its
commands; ``replay_count`` then checks that its replay ends at the recorded final position bit for bit.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable
from typing import TextIO

import numpy as np
from loop_cost import _spec, engine

from echinus.model.terrain import Box, Plane
from echinus.util.seeds import seeds


def num(xs: Iterable[float]) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(np.asarray(list(xs), dtype=np.float64)))


def write_trial(f: TextIO, family: str, seed: int, plant: str) -> int:
    """Appends one trial's scene to the open file ``f``; returns its tick count."""
    _, _, lr, init = engine(family, seed, plant, "all")
    rec = lr.finish()
    p = _spec(family, seed, plant).plant
    p.reset(**init)
    s, w, c = p.robot, p._w, p.contact
    out = [f"robot {s.n_legs} " + num([s.leg_length_min, s.leg_length_max, s.foot_radius, s.leg_speed,
                                       s.force_limit, s.backdrive_force, s.backdrive_damping, s.mass, *s.inertia])]
    out += ["leg " + num(d) for d in s.leg_directions]
    out += ["contact " + num([c.k_n, c.c_n, c.k_s, c.c_s, c.mu_s]), "dt " + num([p.dt, *p.gravity])]
    prims = p.terrain.primitives
    out.append(f"prims {len(prims)}")
    for q in prims:  # the order Terrain._build_core adds them in
        if isinstance(q, Plane):
            out.append("plane " + num([*q.normal, q.offset]))
        elif isinstance(q, Box):
            out.append("box " + num([*q.center, *q.half_extents, *np.ravel(q.rotation())]))
        else:
            h = np.ascontiguousarray(q.heights, dtype=np.float64)
            out.append(f"hf {h.shape[0]} {h.shape[1]} " + num([q.cell_size, *q.origin]) + " " + num(h))
    out.append("gains " + num(w.leg_gains))
    out.append("faults " + num(w.leg_fault_gains) + " " + num(w.leg_force_limits))
    out.append("init " + num([*w.position, *w.orientation, *w.velocity, *w.angular_velocity, *w.leg_lengths]))
    cmd = np.asarray(rec["commands"])
    out.append(f"commands {cmd.shape[0]} {lr.steps}")
    out += [num(row) for row in cmd]
    out.append("expect " + num(np.asarray(rec["position"])[-1]))
    f.write("\n".join(out) + "\n")
    return int(cmd.shape[0])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="the scene file to write")
    ap.add_argument("--family", default="boards")
    ap.add_argument("--split", default="test")
    ap.add_argument("--n", type=int, default=6)
    ap.add_argument("--plant", default="prototype")
    a = ap.parse_args()
    ss = seeds(a.split, a.n)
    with open(a.out, "w") as f:
        f.write(f"nscenes {len(ss)}\n")
        for s in ss:
            k = write_trial(f, a.family, int(s), a.plant)
            print(f"{a.family} seed {s}: {k} ticks")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
