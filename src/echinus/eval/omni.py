"""The omnidirectional test (issue: control): from random attitudes and uniform headings on flat
ground, does the gait law roll the robot along the heading? Run with the compiled gait loop over a
batch of worlds on all cores, so the full 50 attitudes x 8 headings take seconds.

A start succeeds when the centre first gets ``distance`` [m] along the heading within ``duration``
[s], with its sideways drift at that moment under ``max_lateral`` times the distance travelled.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from echinus import _core
from echinus.control.controller import core_gait_params
from echinus.control.gait import DEFAULT_ALPHA_DEG, DEFAULT_BETA_DEG, LAWS, GaitParams, random_quaternions
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim.world import DEFAULT_DT, BatchWorld, World
from echinus.util.quat import quat_to_matrix


@dataclass
class OmniTrials:
    """Per start: heading [rad], success, time to the distance [s] (nan if never), along-heading
    and lateral displacement at that time (or at the end) [m]."""

    heading: NDArray[np.float64]
    success: NDArray[np.bool_]
    t_goal: NDArray[np.float64]
    along: NDArray[np.float64]
    lateral: NDArray[np.float64]
    wall_s: float
    # (starts, records, 2) centre x, y [m] relative to the settled start, every record_period [s]
    track: NDArray[np.float64] | None = None
    record_period: float = 0.0

    @property
    def rate(self) -> float:
        return float(np.mean(self.success))


def omni_trials(
    params: GaitParams | None = None,
    spec: RobotSpec | None = None,
    n_attitudes: int = 50,
    n_headings: int = 8,
    seed: int = 0,
    duration: float = 60.0,
    distance: float = 1.0,
    max_lateral: float = 0.15,
    dt: float = DEFAULT_DT,
    control_period: float = 0.01,
    settle: float = 1.0,
    drop: float = 0.03,
    record_period: float = 0.05,
    threads: int = 0,
) -> OmniTrials:
    """Drop the retracted robot ``drop`` [m] above the floor in each random attitude, let it settle
    ``settle`` [s], then run the gait law at ``control_period`` [s] with the heading fixed."""
    params = params if params is not None else GaitParams()
    spec = spec if spec is not None else RobotSpec.paper12()
    t0 = time.perf_counter()
    quats = random_quaternions(np.random.default_rng(seed), n_attitudes)
    worlds, heads = [], []
    for q in quats:
        z = spec.rest_height(quat_to_matrix(q)) + drop
        for m in range(n_headings):
            w = World(spec, Terrain.flat(), dt=dt)
            w.reset(position=(0.0, 0.0, z), orientation=q)
            worlds.append(w)
            heads.append(2.0 * math.pi * m / n_headings)
    psi = np.asarray(heads)
    b = BatchWorld(worlds, threads=threads)
    b.step(np.zeros((len(worlds), spec.n_legs)), n=int(round(settle / dt)))
    p0 = b.positions()[:, :2].copy()
    steps = int(round(control_period / dt))
    every = max(1, int(round(record_period / control_period)))
    ticks = int(round(duration / control_period)) // every * every
    states = [_core.GaitState() for _ in worlds]
    track = b._b.run_gait(states, core_gait_params(params, spec), np.ascontiguousarray(spec.leg_directions),
                          np.ascontiguousarray(psi), steps, ticks, every, b.threads)
    xy = np.asarray(track)[:, :, :2] - p0[:, None, :]
    j = judge(xy, psi, distance, max_lateral)
    t_goal = np.where(j.reached, (j.index + 1) * every * control_period, np.nan)
    return OmniTrials(psi, j.success, t_goal, j.along, j.lateral, time.perf_counter() - t0, xy,
                      every * control_period)


@dataclass
class Judged:
    """Per start: got ``distance`` along the heading, the record index where it first did (the last record
    if never), along-heading and lateral displacement there [m], and the start's success."""

    reached: NDArray[np.bool_]
    index: NDArray[np.int64]
    along: NDArray[np.float64]
    lateral: NDArray[np.float64]
    success: NDArray[np.bool_]

    @property
    def lateral_ratio(self) -> NDArray[np.float64]:
        return np.abs(self.lateral) / np.maximum(self.along, 1e-12)


def judge(xy: NDArray[np.float64], heading: NDArray[np.float64], distance: float = 1.0,
          max_lateral: float = 0.15) -> Judged:
    """The omni success rule, the one copy: ``xy`` (starts, records, 2) the centre relative to the start [m],
    ``heading`` (starts,) [rad]; a start succeeds when the centre first gets ``distance`` along the heading
    with |lateral| < ``max_lateral`` x the distance along at that record."""
    xy, psi = np.asarray(xy, dtype=np.float64), np.asarray(heading, dtype=np.float64)
    fwd = np.stack([np.cos(psi), np.sin(psi)], axis=1)
    left = np.stack([-np.sin(psi), np.cos(psi)], axis=1)
    along = np.einsum("bkd,bd->bk", xy, fwd)
    lat = np.einsum("bkd,bd->bk", xy, left)
    hit = along >= distance
    reached = hit.any(axis=1)
    k = np.where(reached, hit.argmax(axis=1), along.shape[1] - 1)
    rows = np.arange(len(psi))
    a_k, l_k = along[rows, k], lat[rows, k]
    success = reached & (np.abs(l_k) < max_lateral * np.maximum(a_k, 1e-12))
    return Judged(reached, k, a_k, l_k, success)


def _main(argv: Sequence[str] | None = None) -> None:  # pragma: no cover - a research helper
    """python -m echinus.eval.omni [--law omni|paper] [--alpha A] [--beta B] [--n 50] [--seed 0]"""
    import argparse

    ap = argparse.ArgumentParser(description=_main.__doc__)
    ap.add_argument("--law", default="omni", choices=LAWS)
    ap.add_argument("--alpha", type=float, default=DEFAULT_ALPHA_DEG)
    ap.add_argument("--beta", type=float, default=DEFAULT_BETA_DEG)
    ap.add_argument("--n", type=int, default=50, help="random attitudes (x 8 headings)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robot", default="paper12")
    a = ap.parse_args(argv)

    res = omni_trials(GaitParams(a.alpha, a.beta, law=a.law), RobotSpec.preset(a.robot), a.n, seed=a.seed)
    ok = res.success
    reached = ~np.isnan(res.t_goal)
    ratio = np.abs(res.lateral) / np.maximum(res.along, 1e-12)
    lat_ratio = float(np.median(ratio[ok])) if np.any(ok) else float("nan")
    worst = float(np.max(ratio[reached])) if np.any(reached) else float("nan")
    print(
        f"law={a.law} alpha={a.alpha:g} beta={a.beta:g} robot={a.robot} starts={ok.size} seed={a.seed}: "
        f"success {ok.sum()}/{ok.size} = {100 * res.rate:.1f} %, reached 1 m {reached.sum()}, median time to 1 m "
        f"{np.nanmedian(res.t_goal) if np.any(reached) else float('nan'):.1f} s, "
        f"|lateral|/along at 1 m median {lat_ratio:.3f} worst {worst:.3f}, "
        f"wall {res.wall_s:.1f} s"
    )


if __name__ == "__main__":  # pragma: no cover
    _main()
