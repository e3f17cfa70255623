"""Robust open-loop gait generation: the proposed gait picked over an ensemble of plants
(docs/gait.md, "Robust generation over an ensemble of plants").

The proposed gait is the closed loop run inside one model (control.loop.generate_gait); deployed open
loop it is a fixed sequence of bang-bang rolls, and once one roll tips onto another face than in the
model every later command acts on the wrong face. Which law parameters make the rolls land on the same
faces on robots a little off the model is not something one model can tell: here each candidate law
(a grid of Eq. 19's critical angles alpha and beta around the configured law) generates its gait on the
model, the gait is deployed open loop on N plants drawn from an ensemble (the prototype prior, or the
posterior of ``echinus calibrate``'s fit.json), and the candidate with the lowest MEAN centroid error over
the ensemble wins. Every candidate is deployed on the same N plants (common random numbers), so the
comparison between candidates carries no draw-to-draw noise. The prior's plants are the prototype robots
of the TUNING seeds (echinus.util.seeds, purpose "tune"): a gait picked here is never picked on a
validation or test robot.
"""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from echinus.control.controller import ClosedLoopController
from echinus.control.gait import GaitParams
from echinus.control.gaitfile import GaitFile
from echinus.control.loop import generate_gait, replay_gait
from echinus.control.routes import Route
from echinus.eval.scoring import score_run
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim.model_table import ModelTable
from echinus.sim.plants import _rescale_contact, make_plant
from echinus.sim.world import DEFAULT_DT, SimulationError
from echinus.util import validation as v
from echinus.util.seeds import seeds

KINDS = ("prior", "posterior")
# The default candidate grid (docs/gait.md): Eq. 19's alpha and beta around the defaults 15 / 75 deg.
ALPHAS_DEG = (12.5, 15.0, 17.5, 20.0, 22.5)
BETAS_DEG = (65.0, 70.0, 75.0)  # 60 deg: most candidates roll slowly or stall (docs/gait.md)
Z95 = 1.959963984540054  # the normal's 97.5 % point: a 95 % interval is +-Z95 sigma
# The prototype prior's spread (sim/plants.py), used for a posterior parameter the fit could not identify.
PRIOR_MU_REL, PRIOR_KN_LOG, PRIOR_GAIN_SD, PRIOR_GAIN_CLIP = 0.1, math.log(1.5), 0.02, 0.06
PLACEMENT_SD_RAD = math.radians(1.0)  # the placement's yaw, as the prototype's deployments


@dataclass(frozen=True)
class EnsembleSpec:
    """``KIND:N``: N plants of the prototype prior (``prior``) or of a fit.json posterior (``posterior``)."""

    kind: str
    size: int

    @classmethod
    def parse(cls, text: str, flag: str = "--ensemble") -> EnsembleSpec:
        kind, _, n = str(text).partition(":")
        if kind not in KINDS or not n.strip().isdigit():
            raise v.ConfigError(f"{flag} = {text!r}: expected KIND:N with KIND one of {', '.join(KINDS)} and N the "
                                "number of plants, e.g. prior:16")
        return cls(kind, v.integer(int(n), f"{flag} N", 1, 1000))


def prior_plants(spec: RobotSpec, contact: ContactParams, n: int, start: int = 0, terrain: Terrain | None = None,
                 dt: float = DEFAULT_DT) -> list[Any]:
    """The prototype prior: prototype plants of tuning seeds ``start`` .. ``start + n - 1`` (each with its
    own drawn parameters and placement yaw)."""
    return [make_plant("prototype", spec, terrain, contact=contact, dt=dt, seed=s)
            for s in seeds("tuning", n, start, purpose="tune")]


def _interval_sd(entry: dict[str, Any], name: str, source: str) -> float | None:
    """The normal sigma of a fit.json parameter's 95 % interval; None where the fit could not identify it."""
    ci = entry.get("ci95")
    if not entry.get("identifiable", True) or not isinstance(ci, (list, tuple)) or len(ci) != 2:
        return None
    lo, hi = (float(x) for x in ci)
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
        return None
    value = float(entry["value"])
    if not lo - 1e-12 <= value <= hi + 1e-12:
        raise v.ConfigError(f"{source}: parameters.{name}.value = {value:g} is outside its ci95 [{lo:g}, {hi:g}]")
    return (hi - lo) / (2.0 * Z95)


def posterior_draws(fit: dict[str, Any], n_legs: int, n: int, source: str = "fit.json",
                    start: int = 0) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(point, draws): the fitted values and ``n`` parameter sets drawn from fit.json's posterior, each
    parameter independently normal with the sigma of its 95 % interval (fit.json gives intervals, not a
    covariance); a parameter the fit marks unidentifiable is drawn from the prototype prior around its
    fitted value. Each draw also has a placement yaw (as a deployment's). Draw i comes from tuning seed
    ``start + i``: the same fit.json gives the same plants."""
    params = fit.get("parameters")
    if not isinstance(params, dict):
        raise v.ConfigError(f"{source}: no 'parameters' table (is it a fit.json written by echinus calibrate?)")
    names = ["mu_s", "k_n"] + [f"leg_gain_{i}" for i in range(n_legs)]
    missing = [k for k in names if k not in params or "value" not in params[k]]
    if missing:
        raise v.ConfigError(f"{source}: parameters {', '.join(missing)} missing (the robot has {n_legs} legs)")
    mu0, kn0 = float(params["mu_s"]["value"]), float(params["k_n"]["value"])
    g0s = [float(params[f"leg_gain_{i}"]["value"]) for i in range(n_legs)]
    if not (mu0 > 0 and kn0 > 0):
        raise v.ConfigError(f"{source}: parameters.mu_s = {mu0:g}, parameters.k_n = {kn0:g}: both must be > 0")
    point: dict[str, Any] = {"mu_s": mu0, "k_n": kn0, "leg_gains": g0s}
    sd = {k: _interval_sd(params[k], k, source) for k in names}
    out = []
    for s in seeds("tuning", n, start, purpose="tune"):
        rng = np.random.default_rng([0x706F7374, s])  # a stream of its own ("post")
        z = rng.normal(size=len(names))
        u = rng.uniform(-1.0, 1.0, size=2)
        s_mu, s_kn = sd["mu_s"], sd["k_n"]
        mu = mu0 + s_mu * z[0] if s_mu is not None else mu0 * (1 + PRIOR_MU_REL * u[0])
        kn = kn0 + s_kn * z[1] if s_kn is not None else kn0 * math.exp(PRIOR_KN_LOG * u[1])
        gains = []
        for i in range(n_legs):
            g0, s_i = g0s[i], sd[f"leg_gain_{i}"]
            g = g0 + (s_i if s_i is not None else PRIOR_GAIN_SD) * z[2 + i]
            gains.append(float(np.clip(g, g0 - PRIOR_GAIN_CLIP, g0 + PRIOR_GAIN_CLIP)))
        out.append({"seed": s, "mu_s": float(max(mu, 1e-3)), "k_n": float(max(kn, 1.0)), "leg_gains": gains,
                    "yaw_offset_rad": float(rng.normal(0.0, PLACEMENT_SD_RAD))})
    return point, out


def model_plant(spec: RobotSpec, contact: ContactParams, mu_s: float, k_n: float, gains: Sequence[float],
                terrain: Terrain | None = None, dt: float = DEFAULT_DT, yaw_offset_rad: float = 0.0) -> Any:
    """echinus's model with these parameters (c_n, k_s, c_s follow k_n as calibrate's model.toml has them)."""
    p = ModelTable(_rescale_contact(contact, k_n, mu_s), np.asarray(gains, dtype=np.float64)).make_plant(
        spec, terrain, dt, 0)
    p.yaw_offset = float(yaw_offset_rad)
    return p


def posterior_plants(fit: dict[str, Any], spec: RobotSpec, contact: ContactParams, n: int, source: str = "fit.json",
                     terrain: Terrain | None = None, dt: float = DEFAULT_DT) -> tuple[Any, list[Any]]:
    """(the fitted point's model plant, ``n`` plants drawn from the posterior)."""
    point, draws = posterior_draws(fit, spec.n_legs, n, source)
    return (model_plant(spec, contact, point["mu_s"], point["k_n"], point["leg_gains"], terrain, dt),
            [model_plant(spec, contact, d["mu_s"], d["k_n"], d["leg_gains"], terrain, dt, d["yaw_offset_rad"])
             for d in draws])


def candidate_grid(base: GaitParams, alphas: Sequence[float] = ALPHAS_DEG,
                   betas: Sequence[float] = BETAS_DEG) -> list[GaitParams]:
    """The law ``base`` with each (alpha, beta) of the grid (alpha < beta); ``base`` itself first if absent."""
    out = [base]
    for a in alphas:
        for b in betas:
            if a < b and (a, b) != (base.alpha_deg, base.beta_deg):
                out.append(replace(base, alpha_deg=float(a), beta_deg=float(b)))
    return out


@dataclass
class EnsembleResult:
    """The picked gait and every candidate's record (mean, median, max over the ensemble and per plant)."""

    gait: GaitFile
    best: int
    candidates: list[dict[str, Any]]
    plants: int
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"best": self.best, "plants": self.plants, "candidates": self.candidates, **self.extra}


def expected_errors(gait: GaitFile, path: Route, plants: Sequence[Any], spec: RobotSpec) -> list[float]:
    """The gait's centroid error [m] deployed open loop on each plant (inf where a replay diverged)."""
    out = []
    for p in plants:
        try:
            out.append(float(score_run(replay_gait(p, gait), path, spec).centroid_error))
        except SimulationError:
            out.append(math.inf)
    return out


def evaluate_candidate(model: Any, controller: ClosedLoopController, plants: Sequence[Any], timeout: float,
                       seed: int = 0) -> tuple[GaitFile | None, dict[str, Any]]:
    """One candidate law (``controller``'s): its gait generated on the plant ``model`` and its record
    (the centroid error on each of ``plants``; none when the generation did not reach the path's end)."""
    gait, run = generate_gait(model, controller, timeout, seed)
    gp = controller.gait
    row: dict[str, Any] = {"alpha_deg": gp.alpha_deg, "beta_deg": gp.beta_deg, "generation_outcome": run.outcome,
                           "duration_s": gait.ticks * gait.tick_period}
    if run.outcome != "reached":
        return None, row
    e = expected_errors(gait, controller.path, plants, controller.spec)
    row.update(mean_error_m=float(np.mean(e)), median_error_m=float(np.median(e)), max_error_m=float(np.max(e)),
               errors_m=e)
    return gait, row


def pick(gaits: Sequence[GaitFile | None], rows: list[dict[str, Any]], candidates: Sequence[GaitParams],
         plants: int, timeout: float) -> EnsembleResult:
    """The candidate with the lowest mean error (the first of equals); its gait's meta records the pick."""
    ok = [i for i, g in enumerate(gaits) if g is not None]
    if not ok:
        raise v.ConfigError(f"robust_gait: none of the {len(candidates)} candidate laws reached the path's end in the "
                            f"model within {timeout:g} s; raise the timeout or change the [gait] table")
    best = min(ok, key=lambda i: (rows[i]["mean_error_m"], i))
    gait = gaits[best]
    assert gait is not None
    gait.meta["ensemble"] = {"candidate": best, "alpha_deg": rows[best]["alpha_deg"],
                             "beta_deg": rows[best]["beta_deg"], "mean_error_m": rows[best]["mean_error_m"],
                             "plants": plants}
    gait.meta["gait"] = candidates[best].to_dict()
    return EnsembleResult(gait, best, rows, plants)


def robust_gait(model: Callable[[], Any], controller: Callable[[GaitParams], ClosedLoopController],
                candidates: Sequence[GaitParams], plants: Sequence[Any], timeout: float, seed: int = 0,
                progress: Any = None) -> EnsembleResult:
    """Generate each candidate's gait on ``model()`` (a fresh plant per candidate), deploy it on every one
    of ``plants`` (the same plants for every candidate) and return the gait with the lowest mean centroid
    error. A candidate whose generation does not reach the path's end in the model is not a gait and is
    skipped (recorded); if none reaches, that is an error."""
    if not candidates or not plants:
        raise v.ConfigError("robust_gait: give at least one candidate and one plant")
    gaits, rows = [], []
    for gp in candidates:
        g, row = evaluate_candidate(model(), controller(gp), plants, timeout, seed)
        gaits.append(g)
        rows.append(row)
        if progress is not None:
            progress.update(1)
    return pick(gaits, rows, candidates, len(plants), timeout)


__all__ = ["ALPHAS_DEG", "BETAS_DEG", "KINDS", "EnsembleResult", "EnsembleSpec", "candidate_grid",
           "evaluate_candidate", "expected_errors", "model_plant", "pick", "posterior_draws", "posterior_plants",
           "prior_plants", "robust_gait"]
