"""Does experiment 9's calibrated gait beat the nominal one on each path, robot by robot? (docs/experiments.md,
experiment 9, "Calibrated by the designed plan".) Reads the results.json of ``echinus reproduce --only
calibrated`` and writes, per path, each method's mean over the robots with its 95 % t interval and the
paired differences (by robot: the unit of experiment 9's statistics) with their 95 % t interval and an
exact sign test (robots lower / higher, two-sided binomial p); with ``--before`` (the same robots and
deployments under another calibration, e.g. ``calibration = "s_runs"``) the calibrated columns paired
against it as well.

    python studies/calibrated_paired.py OUT/results.json \
        --before docs/results/calibration_design/experiment9_10_robots.json

Writes ``docs/results/calibrated_paired/paired.json`` (``--out``); prints it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from echinus.eval.experiments.calibrated import mean_ci
from echinus.util.files import write_json
from echinus.util.validation import load_json

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "calibrated_paired"
METHODS = ("proposed", "calibrated", "calibrated ensemble", "prior ensemble", "discrete", "true model", "ik")
PAIRS = (("calibrated", "proposed"), ("calibrated ensemble", "proposed"), ("prior ensemble", "proposed"),
         ("calibrated ensemble", "discrete"), ("calibrated", "discrete"), ("calibrated ensemble", "prior ensemble"),
         ("calibrated", "calibrated ensemble"))


def paired(a: Any, b: Any) -> dict[str, Any]:
    """a - b by robot [cm]: mean, 95 % t interval, robots lower / higher and the exact sign test's p."""
    from scipy.stats import binomtest

    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    m, lo, hi = mean_ci(d)
    lower, higher = int(np.sum(d < 0)), int(np.sum(d > 0))
    p = float(binomtest(lower, lower + higher).pvalue) if lower + higher else 1.0
    return {"mean_cm": round(100 * m, 2), "ci95_cm": [round(100 * lo, 2), round(100 * hi, 2)],
            "robots_lower": lower, "robots_higher": higher, "sign_test_p": round(p, 4)}


def summary(n: dict[str, Any], before: dict[str, Any] | None) -> dict[str, Any]:
    paths = [k[: -len("/proposed")] for k in n if k.endswith("/proposed")]
    out: dict[str, Any] = {"robots": n["robots"], "deploy_seeds": n["deploy_seeds"], "goal": n["goal"],
                           "calibration_protocol": {k: x for k, x in n.get("calibration_protocol", {}).items()
                                                    if k != "plan"},
                           "plan": {k: x for k, x in n.get("calibration_protocol", {}).get("plan", {}).items()
                                    if k != "cramer_rao_sd"}, "wall_s": n.get("wall_s")}
    for q in paths:
        pr = {m: n[f"{q}/{m}"]["per_robot_m"] for m in METHODS if f"{q}/{m}" in n}
        row: dict[str, Any] = {
            "mean_cm": {m: round(100 * n[f"{q}/{m}"]["mean_error_m"], 2) for m in pr},
            "ci95_cm": {m: [round(100 * x, 2) for x in n[f"{q}/{m}"]["ci95_m"]] for m in pr},
            "per_robot_cm": {m: [round(100 * x, 2) for x in v] for m, v in pr.items()},
            "no_mismatch_cm": round(100 * n[f"{q}/no mismatch"]["mean_error_m"], 2),
            "paired": {f"{a} - {b}": paired(pr[a], pr[b]) for a, b in PAIRS if a in pr and b in pr}}
        if before is not None:
            for m in ("calibrated", "calibrated ensemble"):
                if m in pr and f"{q}/{m}" in before:
                    row["paired"][f"{m}: this - before"] = paired(pr[m], before[f"{q}/{m}"]["per_robot_m"])
                    row.setdefault("before_mean_cm", {})[m] = round(100 * before[f"{q}/{m}"]["mean_error_m"], 2)
        out[q] = row
    cal = n["calibration"]
    g = [100 * f["gain_rms_error_fit"] for f in cal.values()]
    mu = [100 * (f["mu_s"][1] / f["mu_s"][0] - 1) for f in cal.values()]
    out["calibration"] = {
        "gain_rms_error_pct": [round(x, 2) for x in g],
        "gain_rms_error_nominal_pct": [round(100 * f["gain_rms_error_nominal"], 2) for f in cal.values()],
        "gain_rms_error_mean_pct": round(float(np.mean(g)), 3), "gains_within_0.5pct": int(sum(x <= 0.5 for x in g)),
        "mu_s_error_pct": [round(x, 2) for x in mu],
        "mu_s_rms_error_pct": round(float(np.sqrt(np.mean(np.square(mu)))), 2),
        "mu_s_within_2pct": int(sum(abs(x) <= 2 for x in mu)),
        "k_n_error_pct": [round(100 * (f["k_n"][1] / f["k_n"][0] - 1), 1) for f in cal.values()],
        "fit_cpu_s": [f.get("fit_cpu_s") for f in cal.values()]}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="results.json of echinus reproduce --only calibrated")
    ap.add_argument("--before", default=None, help="experiment 9's numbers under another calibration (the same "
                    "robots): a results.json or the calibrated section's numbers alone")
    ap.add_argument("--note", default="", help="recorded with the numbers (machine, load, CPU)")
    ap.add_argument("--out", default=str(RESULTS / "paired.json"), help="default: %(default)s")
    a = ap.parse_args()
    res = load_json(a.results)
    before = None
    if a.before:
        b = load_json(a.before)
        before = b["calibrated"]["numbers"] if "calibrated" in b else b
    out = {"command": res.get("meta", {}).get("command"), "note": a.note,
           **summary(res["calibrated"]["numbers"], before)}
    write_json(Path(a.out), out)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
