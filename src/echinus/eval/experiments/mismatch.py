"""Experiment 7 (extension): open- and closed-loop accuracy against the prototype's model mismatch.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from echinus.eval.experiments.common import (
    Context,
    Section,
    _cm,
    _mean_std,
    make_path,
    trial_closed,
    trial_replay_spread,
)


def gaits(p: dict[str, Any]) -> list[tuple[str, str]]:
    """The (method, path) gaits this experiment deploys."""
    return [("proposed", str(p["path"])), ("discrete", str(p["path"]))]


def exp_mismatch(ctx: Context, p: dict[str, Any]) -> Section:
    q, reps, spreads = str(p["path"]), int(p["repeats"]), [float(s) for s in p["spreads"]]
    ctx.gaits_for(gaits(p), "mismatch: gaits")
    path = make_path(q)
    keys = [(m, s, seed) for s in spreads for m in ("proposed", "discrete", "closed") for seed in range(reps)]
    jobs: list[tuple[Callable[..., Any], tuple[Any, ...], dict[str, Any]]] = [
        (trial_closed, (path, "prototype", seed), {"spread": s}) if m == "closed"
        else (trial_replay_spread, (ctx.gaits[(m, q)], path, seed, s), {}) for m, s, seed in keys]
    res = ctx.run(jobs, "mismatch")
    table: dict[tuple[str, float], list[float]] = {}
    for (m, s, _), r in zip(keys, res, strict=True):
        table.setdefault((m, s), []).append(r.score["centroid_error_m"])
    rows, nums = [], {}
    for s in spreads:
        row: list[Any] = [s]
        for m in ("proposed", "discrete", "closed"):
            mean, std = _mean_std(table[(m, s)])
            row += [_cm(mean), _cm(std)]
            nums[f"{m}@{s:g}"] = {"mean_error_m": mean, "std_error_m": std}
        rows.append(row)

    def draw(fig: Any) -> None:
        a = fig.subplots(1, 1)
        for m, style in (("proposed", "b-o"), ("discrete", "g-s"), ("closed", "k-^")):
            mean = [100 * nums[f"{m}@{s:g}"]["mean_error_m"] for s in spreads]
            std = [100 * nums[f"{m}@{s:g}"]["std_error_m"] for s in spreads]
            label = {"proposed": "proposed, open loop", "discrete": "discrete, open loop", "closed": "closed loop"}[m]
            a.errorbar(spreads, mean, yerr=std, fmt=style, capsize=3, label=label)
        a.set_xlabel("prototype spread (1 = the default residual mismatch)")
        a.set_ylabel("centroid error [cm]")
        a.set_title(f"{q} path, {reps} seeds per point")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)

    fig = ctx.figure("fig_mismatch.png", draw, (7, 4.2))
    return Section(
        "mismatch",
        f"Not in the paper. The gaits of experiment 3 for the {q} path (proposed, discrete) deployed open loop, and "
        f"the closed loop, on prototype plants whose parameter spread (docs/control.md) is scaled by the factor in "
        f"the first column (0 = the nominal model itself), seeds 0..{reps - 1}. Centroid error, mean and std [cm].",
        ["spread", "proposed mean", "proposed std", "discrete mean", "discrete std", "closed mean", "closed std"],
        rows,
        "The paper calibrates its model against the prototype (Sec. 3.1) and reports the proposed open-loop gait "
        "as the most accurate; it does not vary the mismatch.", [fig],
        notes="Reading: the proposed open-loop gait is the most accurate when the model matches the robot closely, "
              "and degrades as the mismatch grows, while the discrete gait (which comes to rest after every step) "
              "barely changes and the closed loop stays accurate throughout.", numbers=nums)
