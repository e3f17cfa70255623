"""Robust generation over an ensemble of plants (echinus.eval.robust_gait, `echinus gait --ensemble`)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from echinus.cli import main
from echinus.control.controller import ClosedLoopController
from echinus.control.gait import GaitParams
from echinus.control.routes import Route
from echinus.eval import robust_gait as rg
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.sim.plants import make_plant
from echinus.util.seeds import split_of
from echinus.util.validation import ConfigError

SPEC = RobotSpec.paper12()


def _fit(n_legs: int = 12, sd_gain: float = 0.004, identifiable_kn: bool = True) -> dict:
    """A fit.json as calibrate writes it (parameters: value, ci95, identifiable)."""
    def entry(value: float, sd: float, ok: bool = True) -> dict:
        return {"value": value, "ci95": [value - rg.Z95 * sd, value + rg.Z95 * sd], "identifiable": ok,
                "nominal": value, "reason": ""}

    p = {"mu_s": entry(0.55, 0.01), "k_n": entry(9000.0, 500.0, identifiable_kn)}
    p.update({f"leg_gain_{i}": entry(1.0 + 0.01 * (i % 3 - 1), sd_gain) for i in range(n_legs)})
    p["imu_yaw_offset"] = entry(0.0, 0.01)
    return {"parameters": p}


def test_ensemble_spec_parses_kind_and_size() -> None:
    assert rg.EnsembleSpec.parse("prior:16") == rg.EnsembleSpec("prior", 16)
    assert rg.EnsembleSpec.parse("posterior:3") == rg.EnsembleSpec("posterior", 3)
    for bad in ("prior", "prior:", "prior:x", "post:4", "prior:0", "prior:-2"):
        with pytest.raises(ConfigError, match="--ensemble"):
            rg.EnsembleSpec.parse(bad)


def test_prior_plants_are_the_prototypes_of_the_tuning_seeds() -> None:
    plants = rg.prior_plants(SPEC, ContactParams(), 3)
    seeds = [p.draw.seed for p in plants]
    assert seeds == [10000, 10001, 10002] and all(split_of(s) == "tuning" for s in seeds)
    for p, s in zip(plants, seeds, strict=True):  # the same robot and placement as the prototype plant of seed s
        ref = make_plant("prototype", SPEC, seed=s)
        assert p.draw.to_dict() == ref.draw.to_dict()
        assert p.yaw_offset == ref.yaw_offset


def test_candidate_grid_puts_the_base_law_first_and_keeps_alpha_below_beta() -> None:
    base = GaitParams()
    grid = rg.candidate_grid(base, (15.0, 20.0, 80.0), (70.0, 75.0))
    assert grid[0] == base
    pairs = [(g.alpha_deg, g.beta_deg) for g in grid]
    assert len(set(pairs)) == len(pairs)  # the base (15, 75) is not repeated
    assert all(a < b for a, b in pairs) and (80.0, 75.0) not in pairs
    assert sorted(pairs[1:]) == [(15.0, 70.0), (20.0, 70.0), (20.0, 75.0)]
    assert all(g.law == base.law and g.drift_gain == base.drift_gain for g in grid)


def test_posterior_draws_follow_the_intervals_and_the_prior_where_unidentifiable() -> None:
    fit = _fit(identifiable_kn=False)
    point, draws = rg.posterior_draws(fit, 12, 400)
    assert point["mu_s"] == 0.55 and point["leg_gains"][0] == pytest.approx(0.99)
    again = rg.posterior_draws(fit, 12, 400)[1]
    assert again == draws  # the same fit.json, the same plants
    assert all(split_of(d["seed"]) == "tuning" for d in draws)
    mu = np.array([d["mu_s"] for d in draws])
    g0 = np.array([d["leg_gains"][0] for d in draws])
    # sample sd of 400 normal draws: within 15 % of sigma (its standard error is 3.5 %)
    assert abs(np.std(mu, ddof=1) / 0.01 - 1) < 0.15 and abs(np.mean(mu) - 0.55) < 4 * 0.01 / 20
    assert abs(np.std(g0, ddof=1) / 0.004 - 1) < 0.15
    kn = np.array([d["k_n"] for d in draws])  # unidentifiable: the prior's x exp(U(-ln 1.5, ln 1.5))
    assert kn.min() >= 9000.0 / 1.5 - 1e-6 and kn.max() <= 9000.0 * 1.5 + 1e-6
    assert kn.max() / kn.min() > 1.8  # spread over most of the prior, not the (ignored) interval
    yaw = np.array([d["yaw_offset_rad"] for d in draws])
    assert abs(np.std(yaw) / math.radians(1.0) - 1) < 0.15


def test_posterior_refuses_a_fit_without_the_parameters() -> None:
    with pytest.raises(ConfigError, match="parameters"):
        rg.posterior_draws({"windows": 3}, 12, 2, "x/fit.json")
    fit = _fit()
    del fit["parameters"]["leg_gain_7"]
    with pytest.raises(ConfigError, match="leg_gain_7"):
        rg.posterior_draws(fit, 12, 2)
    fit = _fit()
    fit["parameters"]["mu_s"]["value"] = 2.0  # outside its own interval: not a fit.json
    with pytest.raises(ConfigError, match="outside its ci95"):
        rg.posterior_draws(fit, 12, 2)


def test_robust_gait_picks_the_lowest_mean_over_the_same_plants() -> None:
    path = Route.line(0.5)
    plants = rg.prior_plants(SPEC, ContactParams(), 2)
    grid = rg.candidate_grid(GaitParams(), (15.0, 22.5), (65.0, 75.0))
    res = rg.robust_gait(lambda: make_plant("nominal", SPEC), lambda gp: ClosedLoopController(SPEC, path, gp),
                         grid, plants, 60.0)
    means = [r.get("mean_error_m", math.inf) for r in res.candidates]
    assert res.best == int(np.argmin(means)) and math.isfinite(means[res.best])
    row = res.candidates[res.best]
    assert res.gait.meta["ensemble"]["alpha_deg"] == row["alpha_deg"] == grid[res.best].alpha_deg
    assert res.gait.meta["gait"]["beta_deg"] == grid[res.best].beta_deg
    # common random numbers: the picked gait on the same plants gives the recorded errors exactly
    assert rg.expected_errors(res.gait, path, plants, SPEC) == row["errors_m"]
    # the first candidate is the base law: its gait is the plain generation's
    from echinus.control.loop import generate_gait

    g0, _ = generate_gait(make_plant("nominal", SPEC), ClosedLoopController(SPEC, path, GaitParams()), 60.0)
    assert res.candidates[0]["duration_s"] == g0.ticks * g0.tick_period
    assert rg.expected_errors(g0, path, plants, SPEC) == res.candidates[0]["errors_m"]


def test_robust_gait_refuses_when_no_candidate_reaches() -> None:
    path = Route.line(0.5)
    with pytest.raises(ConfigError, match="none of the 1 candidate"):
        rg.robust_gait(lambda: make_plant("nominal", SPEC), lambda gp: ClosedLoopController(SPEC, path, gp),
                       [GaitParams()], rg.prior_plants(SPEC, ContactParams(), 1), 1.0)


def _line_file(tmp_path: Path) -> str:
    f = tmp_path / "line.csv"
    f.write_text("x,y\n0,0\n0.5,0\n", encoding="utf-8")
    return str(f)


def test_cli_gait_over_the_prior_writes_the_pick_and_its_record(tmp_path: Path) -> None:
    out = tmp_path / "g"
    assert main(["gait", "--path", _line_file(tmp_path), "--ensemble", "prior:2", "--alphas", "15,22.5", "--betas",
                 "65,75", "--timeout", "60", "--out", str(out), "--quiet"]) == 0
    rec = json.loads((out / "ensemble.json").read_text(encoding="utf-8"))
    meta = json.loads((out / "gait.json").read_text(encoding="utf-8"))
    assert rec["ensemble"] == {"kind": "prior", "seeds": [10000, 10001]} and rec["plants"] == 2
    best = rec["candidates"][rec["best"]]
    assert best["mean_error_m"] == min(c["mean_error_m"] for c in rec["candidates"] if "mean_error_m" in c)
    assert meta["ensemble"]["alpha_deg"] == best["alpha_deg"] and meta["gait"]["alpha_deg"] == best["alpha_deg"]
    # a plain `gait` into the same folder removes the old ensemble.json (one run's outputs only)
    assert main(["gait", "--path", _line_file(tmp_path), "--timeout", "60", "--out", str(out), "--quiet"]) == 0
    assert not (out / "ensemble.json").exists()


def test_cli_gait_over_a_posterior(tmp_path: Path) -> None:
    fit = tmp_path / "fit.json"
    fit.write_text(json.dumps(_fit()), encoding="utf-8")
    out = tmp_path / "g"
    assert main(["gait", "--path", _line_file(tmp_path), "--ensemble", "posterior:2", "--posterior", str(fit),
                 "--alphas", "20", "--betas", "70", "--timeout", "60", "--out", str(out), "--quiet"]) == 0
    rec = json.loads((out / "ensemble.json").read_text(encoding="utf-8"))
    assert rec["ensemble"]["kind"] == "posterior" and len(rec["ensemble"]["draws"]) == 2
    assert rec["ensemble"]["point"]["mu_s"] == 0.55


@pytest.mark.parametrize("args, msg", [
    (["--posterior", "fit.json"], "needs --ensemble posterior"),
    (["--ensemble", "posterior:2"], "needs --posterior"),
    (["--ensemble", "prior:2", "--posterior", "fit.json"], "use --ensemble posterior"),
    (["--ensemble", "posterior:2", "--posterior", "missing.json"], "cannot read"),
    (["--alphas", "15,20"], "grid of --ensemble")])
def test_cli_gait_ensemble_refuses_mismatched_flags(tmp_path: Path, args: list[str], msg: str,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["gait", "--path", "line", "--out", str(tmp_path / "g"), "--quiet", *args])
    assert rc != 0
    assert msg in capsys.readouterr().err
