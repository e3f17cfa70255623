"""Scene files for ``benchmarks/step_count.cpp``: the paper robot's legs, the terrain's planes and
boxes, and the start (resting at the origin), one primitive a line.

    python benchmarks/step_scene.py OUT_DIR          # writes flat.scene, b24.scene, b400.scene

Boards as in ``terrain_scaling.py``: ``Terrain.boards(seed=1, max_height=0.2, count=K, area=(-3, 3, -3, 3))``.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterable

import echinus as ec


def num(xs: Iterable[float]) -> str:
    return " ".join(f"{float(x):.17g}" for x in xs)


def write(path: str, spec: ec.RobotSpec, terrain: ec.Terrain) -> None:
    with open(path, "w") as f:
        for d in spec.leg_directions:
            f.write("leg " + num(d) + "\n")
        for p in terrain.primitives:
            if p.kind == "plane":
                f.write("plane " + num([*p.normal, p.offset]) + "\n")
            elif p.kind == "box":
                vals = [*p.center, *p.half_extents, *p.rotation().ravel()]
                f.write("box " + num(vals) + "\n")
            else:
                raise SystemExit("step_count reads planes and boxes only")
        f.write("start 0 0 " + num([spec.rest_height()]) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", help="directory for the scene files")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    spec = ec.RobotSpec.paper12()
    write(os.path.join(a.out, "flat.scene"), spec, ec.Terrain.flat())
    for k in (24, 400):
        t = ec.Terrain.boards(seed=1, max_height=0.2, count=k, area=(-3, 3, -3, 3))
        write(os.path.join(a.out, f"b{k}.scene"), spec, t)


if __name__ == "__main__":
    main()
