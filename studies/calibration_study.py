"""Does the calibration recover a robot's parameters? Proof by recovery, written up in docs/calibration.md
("Recovery"): calibrate prototypes never used elsewhere from two recorded closed-loop runs each and compare
the fitted mu_s and leg gains with the drawn ones.

    python studies/calibration_study.py --first 1000 --count 10 [--out DIR]

Writes the runs (``DIR/p<k>_s<s>/``), the fits (``DIR/p<k>_fit/``) and the rows with the recovery rates
(``DIR/recovery.json``) under ``--out`` (default ``docs/results/calibration_study/``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from echinus.calibration.report import calibrate
from echinus.control.routes import Route
from echinus.eval.runs import RunConfig, execute, write_run
from echinus.eval.stats import wilson_interval
from echinus.util.files import write_json

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "calibration_study"  # the default --out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--first", type=int, default=1000)
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--path", default="s")
    ap.add_argument("--windows", type=int, default=20)
    ap.add_argument("--iterations", type=int, default=4)
    ap.add_argument("--out", default=str(RESULTS), help="folder of the runs, fits and recovery.json "
                    "(default: %(default)s)")
    a = ap.parse_args()
    rows = []
    for k in range(a.first, a.first + a.count):
        dirs: list[str | Path] = []
        for s in (1, 2):
            cfg = RunConfig(controller="closed", plant="prototype", prototype=k, seed=s, path=Route.preset(a.path))
            run, score, extra = execute(cfg, progress=False)
            d = Path(a.out) / f"p{k}_s{s}"
            write_run(d, cfg, run, score, extra, html=False)
            dirs.append(d)
        truth = extra["prototype"]
        res, made = calibrate(dirs, Path(a.out) / f"p{k}_fit", window_s=2.0, per_run=a.windows, max_iter=a.iterations,
                           progress=False)
        g = np.array(truth["leg_gains"])
        row = {"prototype": k, "mu_true": truth["mu_s"], "mu_fit": res.params.mu_s,
               "mu_err": res.params.mu_s / truth["mu_s"] - 1, "k_n_true": truth["k_n"], "k_n_fit": res.params.k_n,
               "gain_rms_err": float(np.sqrt(np.mean((res.params.gains - g) ** 2))),
               "gain_rms_nominal": float(np.sqrt(np.mean((1 - g) ** 2))), "cost0": res.cost0, "cost": res.cost}
        fj = json.loads(made[1].read_text())
        row["windows"], row["dropped"] = fj["windows"], fj.get("windows_dropped_start_sensitive", 0)
        rows.append(row)
        print(json.dumps(row), flush=True)
    ok_mu = sum(abs(r["mu_err"]) <= 0.05 for r in rows)
    ok_g = sum(r["gain_rms_err"] <= 0.01 for r in rows)
    ok = sum(abs(r["mu_err"]) <= 0.05 and r["gain_rms_err"] <= 0.01 for r in rows)
    rates = {}
    for name, kk in (("mu_s within 5 %", ok_mu), ("gains within 1 % RMS", ok_g), ("both", ok)):
        lo, hi = wilson_interval(kk, len(rows))
        print(f"{name}: {kk}/{len(rows)} (95 % Wilson interval {100 * lo:.0f}-{100 * hi:.0f} %)")
        rates[name] = {"count": kk, "of": len(rows), "wilson_95": [lo, hi]}
    write_json(Path(a.out) / "recovery.json", {"rows": rows, "rates": rates})


if __name__ == "__main__":
    main()
