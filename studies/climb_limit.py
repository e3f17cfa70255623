"""What is the steepest slope the robot can climb steadily, with ANY leg commands? (a study)

    python studies/climb_limit.py                                      # paper12, mu_s 0.6, 0-20 deg
    python studies/climb_limit.py --slopes 10 15 20 --mu 1.0 --json mu1.json          # counterfactual: friction
    python studies/climb_limit.py --slopes 10 15 20 --leg-max 0.50592 --json long.json # counterfactual: 0.3 m stroke
    python studies/climb_limit.py --eval docs/results/climb_limit/climb.json   # re-validate saved policies
    python studies/climb_limit.py --static                             # only the static analysis (seconds)

Writes every number to ``--json`` (default ``docs/results/climb_limit/climb.json``; with ``--eval``,
``eval.json`` there, so a re-validation never replaces the policies it reads), atomically after each slope.
The answer is written up in docs/tuning.md, "What the robot can climb".

Issue 11's slopes (up to 20 deg) asked of the robot, not of the gait law. A slope of a deg is flat ground
under tilted gravity, ``World(gravity=(-g sin a, 0, -g cos a))``: uphill is +x and the ground frame is the world
frame (the physics of ``Terrain.slope`` with the world turned). Every start: the robot at rest, retracted, one
face down, turned by a yaw about the ground normal, settled ``--settle`` s. Score of a run: the uphill distance
KEPT, min(x at ``--horizon``, min x while every leg holds for ``--hold`` s more) - x at the start; its sustained
speed: x gained over the last half of the horizon / that time; a start "climbs" if that exceeds 2 mm/s.

1. **Policy search.** CMA-ES (``cma``) over a stationary feedback policy: leg n, pointing along d_n (world =
   ground frame, from the attitude) with length L_n, is driven at
   ``u_n = v * clip(G (L*(d_n) - L_n) / stroke + s(d_n), -1, 1)``; the target length
   ``L*(d) = L_min + stroke * sigmoid(a . phi(d))`` and the speed bias ``s(d) = b . phi(d)`` are fields on the
   sphere, ``phi`` the 16 real polynomials of degree <= 3 (spherical harmonics l <= 3): 32 parameters,
   G = ``--gain``. The gait law (Eq. 19) is such a field (s = +-1 by region, a = 0); so is any fixed shape the
   robot rolls "through" (L* alone), i.e. steady rolling. Each generation all ``--popsize`` candidates run from
   the same ``--n-yaws`` fresh start yaws U(0, 120) deg (the face's 3-fold symmetry); objective: mean kept
   distance. Per slope ``--restarts`` runs of ``--generations``: the first from the previous (gentler) slope's
   pick (or ``--init``), the others from a = b = 0. The pick among the CMA means and the last 5 generations' bests
   is made on ``--select-yaws``, and reported on other starts, ``--val-yaws``.
2. **Open-loop beam search** (``--beam-*``): every 0.5 s each of 8 states tries 16 commands (its last one with
   each leg redrawn from -v, 0, +v with probability 0.25), the 8 children that keep the most distance go on.
3. **The gait law** on the same worlds (``World.run_gait``, heading fixed uphill, the law fed the attitude in the
   gravity frame through its IMU-error input, so it sees the slope as on a real one): ``defaults.toml`` and
   ``tuned.toml`` from the ``--val-yaws`` starts, same horizon, hold and score; ``--law-headings`` adds the law
   driving a traverse (a fixed heading that many degrees off the fall line), scored by its uphill gain as well.
4. **Static** (always printed; ``--static`` alone): per support triple of legs, over a grid of the three leg
   lengths (the other legs retracted, their feet on or above the ground): the largest angle past one of the
   triangle's edges of the centre (as seen from that edge, from the ground normal) = the steepest slope on which
   the robot, that edge facing uphill, can tip uphill from that support; and the steepest slope on which the
   same triple offers both a stable stance and a tip over an edge, uphill at phi = 0, 30, 60 deg from the edge's
   normal (a tip then gains cos(phi) of its length uphill).

Counterfactuals: ``--mu`` (Coulomb friction, ``ContactParams.mu_s``), ``--leg-max`` (a longer stroke,
``RobotSpec.leg_length_max``, mass and inertia unchanged), ``--force-limit`` (the leg's stall load). A policy
whose run raises SimulationError scores -1 m (listed under "failed" in ``--json``). Seeded (``--seed``);
progress printed. Run it with ``nice``; ``--threads`` (BatchWorld) <= 2 on a shared box. ~2.5 min per slope on
2 busy cores with the defaults. Results: docs/tuning.md, "What the robot can climb".
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import itertools
import json
import math
import os
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus import _core
from echinus.control.controller import core_gait_params
from echinus.control.gait import GaitParams
from echinus.control.law_files import load_gait
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.sim.world import BatchWorld, SimulationError, World
from echinus.util.files import write_json
from echinus.util.quat import quat_to_matrix

G = 9.81
TICK = 0.02  # [s] control period of the policy and of the law
CLIMB = 0.002  # [m/s] sustained speed above which a start counts as climbing (3 cm in the last 15 s of 30 s)
NB = 16  # basis functions per field
TUNED = resources.files("echinus").joinpath("data/tuned.toml")  # the packaged tuned law (run 4 of docs/tuning.md)
RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "climb_limit"  # this study's write-up folder


def basis(d: NDArray[np.float64]) -> NDArray[np.float64]:
    """The real polynomials of degree <= 3 on the unit sphere (spherical harmonics l <= 3, unnormalised)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    one = np.ones_like(x)
    return np.stack([one, x, y, z, x * y, x * z, y * z, x * x - y * y, 3 * z * z - 1, x * (x * x - 3 * y * y),
                     y * (3 * x * x - y * y), z * (x * x - y * y), x * y * z, x * (5 * z * z - 1),
                     y * (5 * z * z - 1), z * (5 * z * z - 3)], axis=-1)


@dataclasses.dataclass(frozen=True)
class Setup:
    spec: RobotSpec
    contact: ContactParams
    threads: int
    settle: float
    horizon: float
    hold: float
    gain: float

    def start(self, slope_deg: float, yaw_deg: float) -> World:
        """The robot at rest on the slope (retracted, its default face down, turned yaw_deg about the normal)."""
        a = math.radians(slope_deg)
        w = World(self.spec, contact=self.contact, gravity=(-G * math.sin(a), 0.0, -G * math.cos(a)))
        h = math.radians(yaw_deg) / 2
        w.reset(orientation=(math.cos(h), 0.0, 0.0, math.sin(h)))
        w.step(np.zeros(self.spec.n_legs), int(round(self.settle / w.dt)))
        return w


def policy_speeds(theta: NDArray[np.float64], phi: NDArray[np.float64], L: NDArray[np.float64], spec: RobotSpec,
                  gain: float) -> NDArray[np.float64]:
    """theta (B, 32), phi (B, N, 16), L (B, N) -> leg speeds (B, N) [m/s]."""
    a, b = theta[:, None, :NB], theta[:, None, NB:]
    target = spec.leg_length_min + spec.stroke / (1.0 + np.exp(-np.clip((phi * a).sum(-1), -30, 30)))
    u = gain * (target - L) / spec.stroke + (phi * b).sum(-1)
    return np.ascontiguousarray(spec.leg_speed * np.clip(u, -1.0, 1.0))


FAILED: list[dict[str, Any]] = []  # policies whose run raised a SimulationError (kept -1 m), saved in --json


def rollout(setup: Setup, thetas: NDArray[np.float64], starts: list[World]) -> dict[str, NDArray[np.float64]]:
    """``_rollout``; a batch that raises SimulationError is rerun policy by policy, a failing one scored -1 m."""
    try:
        return _rollout(setup, thetas, starts)
    except SimulationError:
        pass
    parts = []
    for th in thetas:
        try:
            parts.append(_rollout(setup, th[None], starts))
        except SimulationError as e:
            FAILED.append({"theta": np.asarray(th).tolist(), "error": str(e),
                           "gravity": starts[0].gravity.tolist(), "mu_s": setup.contact.mu_s})
            print(f"  a policy's run raised SimulationError ({str(e)[:90]}...): scored -1 m", flush=True)
            ticks = int(round(setup.horizon / TICK)) + int(round(setup.hold / TICK))
            parts.append({"kept": np.full((1, len(starts)), -1.0), "speed": np.zeros((1, len(starts))),
                          "x": np.full((1, len(starts), ticks), -1.0), "direction": np.zeros((1, len(starts)))})
    return {k: np.concatenate([p[k] for p in parts]) for k in ("kept", "speed", "x", "direction")}


def _rollout(setup: Setup, thetas: NDArray[np.float64], starts: list[World]) -> dict[str, NDArray[np.float64]]:
    """Every policy (P, 32) from every start (Y worlds): P x Y worlds, policy p on worlds p*Y..p*Y+Y-1.
    Returns kept (P, Y) [m], speed over the last half (P, Y) [m/s], x trace (P, Y, ticks)."""
    spec = setup.spec
    P, Y = len(thetas), len(starts)
    worlds = [w.copy() for _ in range(P) for w in starts]
    bw = BatchWorld(worlds, threads=setup.threads)
    x0 = np.array([w.state.position[0] for w in worlds])
    y0 = np.array([w.state.position[1] for w in worlds])
    th = np.repeat(np.asarray(thetas, dtype=np.float64), Y, axis=0)
    steps = int(round(TICK / worlds[0].dt))
    ticks, hold = int(round(setup.horizon / TICK)), int(round(setup.hold / TICK))
    dirs = spec.leg_directions
    xs = np.empty((len(worlds), ticks + hold))
    zero = np.zeros((len(worlds), spec.n_legs))
    for k in range(ticks + hold):
        if k < ticks:
            R = quat_to_matrix(bw.orientations())
            d = np.einsum("bij,nj->bni", R, dirs)
            bw.step(policy_speeds(th, basis(d), bw.leg_lengths(), spec, setup.gain), steps)
        else:
            bw.step(zero, steps)
        xs[:, k] = bw.positions()[:, 0] - x0
    kept = np.minimum(xs[:, ticks - 1], xs[:, ticks - 1:].min(axis=1))
    # direction of travel over the horizon [deg off straight uphill, either side]
    drift = np.degrees(np.arctan2(np.abs(bw.positions()[:, 1] - y0), xs[:, -1]))
    half = ticks // 2
    speed = (xs[:, ticks - 1] - xs[:, half - 1]) / (setup.horizon - half * TICK)
    return {"kept": kept.reshape(P, Y), "speed": speed.reshape(P, Y), "x": xs.reshape(P, Y, -1),
            "direction": drift.reshape(P, Y)}


def search(setup: Setup, slope: float, x0: NDArray[np.float64] | None, args: argparse.Namespace,
           seed: int) -> tuple[NDArray[np.float64], float]:
    """CMA-ES restarts; each generation draws args.n_yaws fresh start yaws in [0, 120) deg (the face's 3-fold
    symmetry), the same for every candidate. The pick: the CMA mean and the best of each of the last 5
    generations of every restart, scored on the fixed --select-yaws. Returns (theta, its selection score)."""
    import cma

    rng = np.random.default_rng([seed, int(round(100 * slope))])
    cands = []
    for r in range(args.restarts):
        m0 = np.clip(x0, -5.9, 5.9) if (r == 0 and x0 is not None) else np.zeros(2 * NB)
        es = cma.CMAEvolutionStrategy(m0, args.sigma, {"popsize": args.popsize, "seed": seed + 1000 * r + 1,
                                                      "verbose": -9, "bounds": [-6, 6]})
        t0 = time.time()
        for g in range(args.generations):
            X = np.array(es.ask())
            yaws = rng.uniform(0.0, 120.0, args.n_yaws)
            f = rollout(setup, X, [setup.start(slope, y) for y in yaws])["kept"].mean(axis=1)
            es.tell(list(X), list(-f))
            i = int(np.argmax(f))
            if g >= args.generations - 5:
                cands.append(X[i].copy())
            if g % 10 == 9 or g == args.generations - 1:
                print(f"  {slope:4.1f} deg restart {r} gen {g + 1:3d}: gen best {f[i]:.3f} m, gen mean {f.mean():.3f}"
                      f"  ({time.time() - t0:.0f} s)", flush=True)
        cands.append(np.asarray(es.result.xfavorite, dtype=np.float64).copy())  # the mean, inside the bounds
    sel = rollout(setup, np.array(cands), [setup.start(slope, y) for y in args.select_yaws])["kept"].mean(axis=1)
    i = int(np.argmax(sel))
    print(f"  {slope:4.1f} deg pick: {sel[i]:.3f} m on the selection yaws (candidates {np.round(sel, 2).tolist()})",
          flush=True)
    return cands[i], float(sel[i])


def beam(setup: Setup, slope: float, yaw: float, args: argparse.Namespace, seed: int) -> dict[str, Any]:
    """Open-loop beam search: every --beam-phase s, each of --beam-width states tries --beam-children commands,
    its last command with each leg redrawn (-v, 0 or +v) with probability --beam-mutate; a child scores the
    uphill x it KEEPS (min of x after the phase and during a --hold s hold from there); the best --beam-width
    children with distinct scores go on. Returns the best lineage's kept x after each phase, its last value
    and its speed over the last half."""
    rng = np.random.default_rng([seed, int(round(100 * slope)), int(round(10 * yaw))])
    w0 = setup.start(slope, yaw)
    x0, n_legs, vmax = w0.state.position[0], setup.spec.n_legs, setup.spec.leg_speed
    steps = int(round(args.beam_phase / w0.dt))
    hold = int(round(setup.hold / TICK))
    tick = int(round(TICK / w0.dt))
    phases = int(round(setup.horizon / args.beam_phase))
    states, hist, last = [w0], [np.zeros(0)], [rng.choice([-vmax, 0.0, vmax], size=n_legs)]
    for _ in range(phases):
        kids = [w for w in states for _ in range(args.beam_children)]
        prev = np.repeat(np.array(last), args.beam_children, axis=0)
        fresh = rng.choice([-vmax, 0.0, vmax], size=(len(kids), n_legs))
        cmds = np.where(rng.random((len(kids), n_legs)) < args.beam_mutate, fresh, prev)
        bw = BatchWorld([w.copy() for w in kids], threads=setup.threads)
        bw.step(np.ascontiguousarray(cmds), steps)
        after = [bw.world(i) for i in range(len(kids))]
        x = bw.positions()[:, 0] - x0
        hb = BatchWorld([w.copy() for w in after], threads=setup.threads)
        xh = x.copy()
        zero = np.zeros((len(kids), n_legs))
        for _ in range(hold):
            hb.step(zero, tick)
            xh = np.minimum(xh, hb.positions()[:, 0] - x0)
        order = np.argsort(-xh)
        keep: list[int] = []
        for i in order:  # distinct scores only: clones of one state do not fill the beam
            if all(abs(xh[i] - xh[j]) > 1e-6 for j in keep):
                keep.append(int(i))
            if len(keep) == args.beam_width:
                break
        parent = [i // args.beam_children for i in keep]
        states = [after[i] for i in keep]
        last = [cmds[i] for i in keep]
        hist = [np.r_[hist[p], xh[i]] for p, i in zip(parent, keep, strict=True)]
    best = hist[0]
    half = phases // 2
    return {"x": best, "kept": float(best[-1]),
            "speed": float((best[-1] - best[half - 1]) / (setup.horizon - half * args.beam_phase))}


def support_stats(setup: Setup, slope: float, theta: NDArray[np.float64], yaws: list[float]) -> dict[str, float]:
    """How a policy climbs, over the horizon from the given starts: the share of control ticks on each kind of
    support (three feet: the triple's pairwise leg angles; else the number of feet down), the share with some leg
    loaded above its force limit, and the uphill and cross-slope travel [m] (means)."""
    spec, over, dx, dy = setup.spec, 0, [], []
    tally: collections.Counter[str] = collections.Counter()
    ticks = int(round(setup.horizon / TICK))
    for yaw in yaws:
        w = setup.start(slope, yaw)
        p0 = w.state.position.copy()
        steps = int(round(TICK / w.dt))
        for _ in range(ticks):
            s = w.state
            d = (quat_to_matrix(s.orientation) @ spec.leg_directions.T).T
            w.step(policy_speeds(theta[None], basis(d[None]), s.leg_lengths[None], spec, setup.gain)[0], steps)
            s = w.state
            down = tuple(int(i) for i in np.flatnonzero(s.contact_forces[:, 2] > 1e-3))
            tally[triple_kind(spec, (down[0], down[1], down[2])) if len(down) == 3 else f"{len(down)} feet"] += 1
            over += int(s.leg_loads.max() > spec.force_limit)
        dx.append(w.state.position[0] - p0[0])
        dy.append(abs(w.state.position[1] - p0[1]))
    n = sum(tally.values())
    out = {f"support {k}": v / n for k, v in tally.most_common()}
    out.update({"overloaded": over / n, "uphill": float(np.mean(dx)), "across": float(np.mean(dy))})
    return out


def run_law(setup: Setup, slope: float, yaws: list[float], law: GaitParams,
            heading_deg: float = 0.0) -> dict[str, NDArray[np.float64]]:
    """The gait law at a fixed heading (heading_deg from straight uphill, towards +y), fed the attitude in the
    gravity frame, same score as rollout (uphill distance)."""
    a = math.radians(slope)
    tilt = np.array([math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0])  # ground frame -> gravity frame
    ticks, hold = int(round(setup.horizon / TICK)), int(round(setup.hold / TICK))
    err = np.ascontiguousarray(np.tile(np.r_[tilt, 1.0, 0.0, 0.0, 0.0], (ticks, 1)))
    kept, speed = [], []
    for y in yaws:
        w = setup.start(slope, y)
        x0 = w.state.position[0]
        steps = int(round(TICK / w.dt))
        rec = w.run_gait(_core.GaitState(), core_gait_params(law, setup.spec), math.radians(heading_deg), steps,
                         ticks, err)
        x = np.asarray(rec["position"])[:, 0] - x0
        xh = [x[-1]]
        try:
            for _ in range(hold):
                w.step(np.zeros(setup.spec.n_legs), steps)
                xh.append(w.state.position[0] - x0)
        except SimulationError:  # rolling away downhill faster than the step allows (tens of m/s): keep x so far
            print(f"  {slope:g} deg, law, start yaw {y:g}: the hold raised SimulationError at x = {xh[-1]:.1f} m "
                  "(rolling away downhill)", flush=True)
        kept.append(min(xh))
        half = ticks // 2
        speed.append((x[-1] - x[half - 1]) / (setup.horizon - half * TICK))
    return {"kept": np.array(kept), "speed": np.array(speed)}


# ----------------------------------------------------------------------------- static analysis
def _triple_geometry(spec: RobotSpec, tri: tuple[int, int, int], LL: NDArray[np.float64]) -> dict[str, Any]:
    """For leg-length rows LL (M, 3) of the triple: height hz [m] of the centre above the ground, the feasible
    rows (the other legs retracted, their feet on or above the ground), and per edge e the in-plane outward unit
    normal (M, 3, 3) and the signed distance [m] of the centre's foot point past it (M, 3)."""
    U, r, lo = spec.leg_directions, spec.foot_radius, spec.leg_length_min
    P = (LL[:, :, None] - r) * U[list(tri)][None]  # foot-sphere centres (M, 3, 3), body frame
    n = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    nn = np.linalg.norm(n, axis=1)
    n = n / np.maximum(nn, 1e-12)[:, None]
    n *= -np.sign((n * P[:, 0]).sum(1))[:, None]  # towards the centre
    h = -(n * P[:, 0]).sum(1)  # centre above the plane of the sphere centres
    ok = (h > 0) & (nn > 1e-9)
    for m in range(spec.n_legs):
        if m not in tri:
            ok &= ((n * ((lo - r) * U[m])).sum(1) + h) >= -1e-9
    c = -h[:, None] * n  # the centre's foot point, in the plane of the sphere centres
    out_n = np.empty((len(LL), 3, 3))
    past = np.empty((len(LL), 3))
    for e, (e0, e1, e2) in enumerate(((0, 1, 2), (1, 2, 0), (2, 0, 1))):
        ab = P[:, e1] - P[:, e0]
        t = np.cross(ab, n)  # in-plane, perpendicular to the edge
        t /= np.maximum(np.linalg.norm(t, axis=1), 1e-12)[:, None]
        t *= -np.sign(((P[:, e2] - P[:, e0]) * t).sum(1))[:, None]  # away from the third foot
        out_n[:, e] = t
        past[:, e] = ((c - P[:, e0]) * t).sum(1)
    return {"h": h + r, "ok": ok, "out": out_n, "past": past, "normal": n}


def static_margins(spec: RobotSpec, n_grid: int = 21) -> list[tuple[tuple[int, int, int], float, list[float]]]:
    """Per support triple (i, j, k): the largest angle [deg] between the ground normal and the line from the
    triple's nearest edge to the centre, with the centre past that edge (outside the support triangle), over a
    grid of the three legs' lengths (the others retracted, their feet on or above the ground). On a slope below
    this angle, turned so that the edge faces uphill, the robot on the triple tips uphill over it (or, with a
    fourth foot already down ahead, can lift the rear one). Sorted, largest first."""
    g = np.linspace(spec.leg_length_min, spec.leg_length_max, n_grid)
    LL = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    out = []
    for tri in itertools.combinations(range(spec.n_legs), 3):
        q = _triple_geometry(spec, tri, LL)
        beta = np.degrees(np.arctan2(q["past"].max(axis=1), q["h"]))
        beta[~q["ok"]] = -90.0
        i = int(np.argmax(beta))
        out.append((tri, float(beta[i]), [float(x) for x in LL[i]]))
    out.sort(key=lambda t: -t[1])
    return out


def static_usable(spec: RobotSpec, slopes: NDArray[np.float64], phi_deg: float = 0.0,
                  n_grid: int = 21) -> dict[str, NDArray[np.bool_]]:
    """Per triple class (pairwise leg angles) and slope a: is there a triple and an edge of it such that, with
    uphill at phi_deg from that edge's outward normal (0: the edge faces straight uphill; a tip then gains
    cos(phi) of its length uphill), the robot can BOTH stand on the triple (gravity line inside the triangle,
    other feet clear) and, with other lengths, have its gravity line past that edge (tip over it)? A necessary
    condition for a quasi-static step from that support (not checked: that the two stances are connected through
    stances on the same triple; and the edge's direction is taken as the same in both)."""
    g = np.linspace(spec.leg_length_min, spec.leg_length_max, n_grid)
    LL = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    res: dict[str, NDArray[np.bool_]] = {}
    cp, sp = math.cos(math.radians(phi_deg)), math.sin(math.radians(phi_deg))
    for tri in itertools.combinations(range(spec.n_legs), 3):
        q = _triple_geometry(spec, tri, LL)
        ok, hz, out, past = q["ok"], q["h"][q["ok"]], q["out"][q["ok"]], q["past"][q["ok"]]
        kind = triple_kind(spec, tri)
        usable = res.setdefault(kind, np.zeros(len(slopes), dtype=bool))
        if not ok.any():
            continue
        normal = q["normal"][ok]
        for e in range(3):
            along = np.cross(normal, out[:, e])  # in-plane, along edge e
            up = cp * out[:, e] + sp * along  # uphill, in the support plane
            cosf = (out * up[:, None, :]).sum(-1)  # (M, 3): each edge's outward normal against uphill
            for k, a in enumerate(slopes):
                if usable[k]:
                    continue
                shift = hz * math.tan(math.radians(a))  # the gravity point lies this far downhill of the centre's
                tip = (past[:, e] - shift * cosf[:, e] > 0).any()
                stand = (past - shift[:, None] * cosf <= 0).all(axis=1).any()
                usable[k] = bool(tip and stand)
    return res


def triple_kind(spec: RobotSpec, tri: tuple[int, int, int]) -> str:
    U = spec.leg_directions
    angles = sorted(round(math.degrees(math.acos(np.clip(U[i] @ U[j], -1, 1)))) for i, j in
                    itertools.combinations(tri, 2))
    return "/".join(str(a) for a in angles)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--slopes", type=float, nargs="+", default=[0, 4, 6, 8, 10, 12, 15, 20], help="[deg]")
    ap.add_argument("--mu", type=float, default=0.6, help="Coulomb friction mu_s (default 0.6, ContactParams)")
    ap.add_argument("--leg-max", type=float, default=None, help="leg_length_max [m] (default paper12's 0.40592)")
    ap.add_argument("--force-limit", type=float, default=None, help="leg stall and back-drive load [N] (25)")
    ap.add_argument("--horizon", type=float, default=30.0, help="[s] driven")
    ap.add_argument("--hold", type=float, default=1.5, help="[s] legs held at the end")
    ap.add_argument("--settle", type=float, default=1.0, help="[s] at rest before the start")
    ap.add_argument("--gain", type=float, default=8.0, help="G: the target-length feedback gain")
    ap.add_argument("--n-yaws", type=int, default=3, help="fresh start yaws per generation, U(0, 120) deg")
    ap.add_argument("--select-yaws", type=float, nargs="+", default=[0.0, 20.0, 40.0, 60.0, 80.0, 100.0],
                    help="start yaws [deg] that pick the result among the candidates")
    ap.add_argument("--val-yaws", type=float, nargs="+", default=[10.0, 30.0, 50.0, 70.0, 90.0, 110.0],
                    help="validation start yaws [deg] (also the law's)")
    ap.add_argument("--popsize", type=int, default=16)
    ap.add_argument("--generations", type=int, default=40)
    ap.add_argument("--restarts", type=int, default=2)
    ap.add_argument("--sigma", type=float, default=1.0, help="CMA-ES initial step (parameters in [-6, 6])")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=0, help="BatchWorld threads (default 0: all cores)")
    ap.add_argument("--no-law", action="store_true", help="skip the gait law rows")
    ap.add_argument("--law-headings", type=float, nargs="+", default=[0.0],
                    help="the law's headings [deg from straight uphill]: a traverse, e.g. 0 60 70")
    ap.add_argument("--beam-width", type=int, default=8, help="open-loop beam search: states kept (0: no beam)")
    ap.add_argument("--beam-children", type=int, default=16, help="random commands tried per state and phase")
    ap.add_argument("--beam-mutate", type=float, default=0.25, help="per leg and phase, P(a new command)")
    ap.add_argument("--beam-phase", type=float, default=0.5, help="[s] one command of the beam search")
    ap.add_argument("--beam-yaws", type=float, nargs="+", default=[10.0, 70.0], help="its start yaws [deg]")
    ap.add_argument("--static", action="store_true", help="only the static analysis")
    ap.add_argument("--json", default=None, help="write every number here (default: docs/results/climb_limit/"
                    "climb.json, with --eval eval.json)")
    ap.add_argument("--init", default=None, help="start the first search from the policy saved in this --json file "
                    "for the steepest slope <= the first --slopes")
    ap.add_argument("--eval", default=None, help="re-validate the policies saved in this --json file (no search)")
    ap.add_argument("--stats", action="store_true", help="also print how each policy climbs (supports, loads)")
    args = ap.parse_args()

    base = RobotSpec.paper12()
    over: dict[str, Any] = {}
    if args.leg_max is not None:
        over["leg_length_max"] = args.leg_max
    if args.force_limit is not None:
        over["force_limit"] = over["backdrive_force"] = args.force_limit
        over["backdrive_damping"] = args.force_limit / base.leg_speed
    spec = dataclasses.replace(base, **over) if over else base
    contact = ContactParams(mu_s=args.mu)
    t_all = time.time()
    print(f"robot: stroke {spec.leg_length_min:.4f}-{spec.leg_length_max:.4f} m, leg speed {spec.leg_speed} m/s, "
          f"force limit {spec.force_limit} N; mu_s {args.mu}; load {os.getloadavg()[0]:.2f}", flush=True)

    st = static_margins(spec)
    print("static: best uphill tip-over margin per support triple (pairwise leg angles), top 6:")
    for tri, beta, L in st[:6]:
        print(f"  legs {tri} ({triple_kind(spec, tri)} deg): {beta:5.1f} deg at L = {np.round(L, 3).tolist()}")
    adj = [b for tri, b, _ in st if triple_kind(spec, tri) == "63/63/63"]
    print(f"  adjacent triples (a face, 63/63/63 deg): best {max(adj):.1f} deg", flush=True)
    grid = np.arange(0.0, 40.01, 0.5)
    use = {phi: static_usable(spec, grid, phi) for phi in (0.0, 30.0, 60.0)}
    print("static: steepest slope with a stable stance AND a tip over an edge of the same triple, uphill at phi "
          "from the edge's normal:")
    for kind in sorted(use[0.0], key=lambda k: -use[0.0][k].sum()):
        cells = [f"phi {phi:2.0f}: {grid[np.flatnonzero(u[kind]).max()]:4.1f} deg" if u[kind].any() else
                 f"phi {phi:2.0f}: none" for phi, u in use.items()]
        if any(u[kind].any() for u in use.values()):
            print(f"  {kind} deg triples: " + ", ".join(cells), flush=True)
    result: dict[str, Any] = {"args": vars(args), "static": [(list(t), b, L) for t, b, L in st], "slopes": [],
                              "static_usable": {f"phi {phi:g}": {k: grid[x].tolist() for k, x in u.items()}
                                                for phi, u in use.items()}}
    if args.static:
        return

    setup = Setup(spec, contact, args.threads, args.settle, args.horizon, args.hold, args.gain)
    laws: dict[str, tuple[GaitParams, float]] = {}
    with resources.as_file(TUNED) as tuned_file:
        tuned = None if args.no_law else load_gait(tuned_file)
    for name, law in ({} if tuned is None else {"defaults": GaitParams(), "tuned": tuned}).items():
        for hd in args.law_headings:
            laws[name if hd == 0 else f"{name} @{hd:g}"] = (law, hd)
    old = {r["slope"]: r for r in json.load(open(args.eval))["slopes"]} if args.eval else {}
    rows = []
    x0 = None
    if args.init:
        saved = [r for r in json.load(open(args.init))["slopes"] if r["slope"] <= args.slopes[0]]
        if saved:
            x0 = np.asarray(max(saved, key=lambda r: r["slope"])["theta"])
    for a in (list(old) if args.eval else args.slopes):
        t0 = time.time()
        if args.eval:  # the saved policy (and beam result) of a previous run, re-validated
            row = {k: old[a][k] for k in ("slope", "select", "theta", "wall", "beam_kept", "beam_speed", "beam_x")
                   if k in old[a]}
            theta = np.asarray(row["theta"])
        else:
            theta, f = search(setup, a, x0, args, args.seed + int(round(10 * a)))
            x0 = theta
            row = {"slope": a, "select": f, "theta": theta.tolist()}
        val = rollout(setup, theta[None], [setup.start(a, y) for y in args.val_yaws])
        row.update(kept_yaws=val["kept"][0].tolist(), speed_yaws=val["speed"][0].tolist(),
                   direction_yaws=val["direction"][0].tolist())
        if args.beam_width > 0 and not args.eval:
            tb = time.time()
            bs = [beam(setup, a, y, args, args.seed) for y in args.beam_yaws]
            row["beam_kept"] = float(np.mean([b["kept"] for b in bs]))
            row["beam_speed"] = float(np.mean([b["speed"] for b in bs]))
            row["beam_x"] = [b["x"].tolist() for b in bs]
            print(f"  {a:4.1f} deg beam: kept {[round(b['kept'], 3) for b in bs]} m, sustained "
                  f"{[round(b['speed'] * 1000, 1) for b in bs]} mm/s  ({time.time() - tb:.0f} s)", flush=True)
        for name, (law, hd) in laws.items():
            r = run_law(setup, a, args.val_yaws, law, hd)
            row[f"{name}_kept_yaws"], row[f"{name}_speed_yaws"] = r["kept"].tolist(), r["speed"].tolist()
        if not args.eval:
            row["wall"] = time.time() - t0
        if args.stats:
            row["stats"] = support_stats(setup, a, theta, args.val_yaws)
            print(f"  {a:4.1f} deg policy: " + ", ".join(f"{k} {v:.2f}" for k, v in row["stats"].items()), flush=True)
        rows.append(row)
        print(f"{a:4.1f} deg: " + "  ".join(f"{n}: {c}" for n, c in row_cells(row, laws, args.horizon)) +
              f"  [{time.time() - t0:.0f} s, load {os.getloadavg()[0]:.2f}]", flush=True)
        result["slopes"], result["failed"] = rows, FAILED
        write_json(args.json or RESULTS / ("eval.json" if args.eval else "climb.json"), result)

    n = len(args.val_yaws)
    names = ["search"] + (["beam"] if rows and "beam_kept" in rows[0] else []) + [f"law {m}" for m in laws]
    print(f"\nkept [m] in {args.horizon:g} s (mean over starts), sustained [mm/s] over the last {args.horizon / 2:g} "
          f"s, starts climbing (sustained > {CLIMB * 1000:g} mm/s) of {n} (beam: of {len(args.beam_yaws)}); search: "
          "mean direction of travel of the climbing starts, deg off straight uphill")
    print("| slope [deg] | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for row in rows:
        print(f"| {row['slope']:g} | " + " | ".join(c for _, c in row_cells(row, laws, args.horizon)) + " |")
    print(f"wall {time.time() - t_all:.0f} s, load {os.getloadavg()[0]:.2f}")


def row_cells(row: dict[str, Any], laws: dict[str, Any], horizon: float) -> list[tuple[str, str]]:
    """(name, "kept, sustained, climbing/starts") for the search, the beam and each law."""
    def cell(kept: list[float], speed: list[float]) -> str:
        sp = np.asarray(speed)
        return f"{np.mean(kept):.3f}, {1000 * sp.mean():.1f}, {int((sp > CLIMB).sum())}/{len(sp)}"

    climbs = np.asarray(row["speed_yaws"]) > CLIMB
    dirs = np.asarray(row.get("direction_yaws", np.full(len(climbs), np.nan)))[climbs]
    way = f", {np.mean(dirs):.0f} deg off" if len(dirs) else ""
    out = [("search", cell(row["kept_yaws"], row["speed_yaws"]) + way)]
    if "beam_x" in row:
        h = [np.asarray(x) for x in row["beam_x"]]  # kept x after each phase of the horizon
        bsp = [float(x[-1] - x[len(x) // 2 - 1]) / (horizon * (len(x) - len(x) // 2) / len(x)) for x in h]
        out.append(("beam", cell([float(x[-1]) for x in h], bsp)))
    out += [(f"law {n}", cell(row[f"{n}_kept_yaws"], row[f"{n}_speed_yaws"])) for n in laws]
    return out


if __name__ == "__main__":
    main()
