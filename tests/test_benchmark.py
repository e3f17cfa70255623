"""The terrain benchmark: seeded generators, the fixed seed split and its guard, Wilson intervals."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from echinus.eval import benchmark as b
from echinus.eval.stats import format_rate, mcnemar, wilson_interval
from echinus.model import terrain_gen as tg
from echinus.util.validation import ConfigError


@pytest.mark.parametrize(("k", "n", "lo", "hi"), [
    (8, 20, 0.2188, 0.6134),  # hand-computed from the formula with z = 1.96
    (0, 10, 0.0, 0.2775),  # the textbook zero-success case (Wald would give [0, 0])
    (10, 10, 0.7225, 1.0),
    (50, 100, 0.4038, 0.5962),
])
def test_wilson_interval_known_values(k: int, n: int, lo: float, hi: float) -> None:
    a, c = wilson_interval(k, n)
    assert a == pytest.approx(lo, abs=1e-4) and c == pytest.approx(hi, abs=1e-4)


def test_wilson_interval_is_symmetric_contains_the_rate_and_shrinks_with_n() -> None:
    for n in (5, 37, 100):
        for k in range(n + 1):
            lo, hi = wilson_interval(k, n)
            lo2, hi2 = wilson_interval(n - k, n)
            assert lo == pytest.approx(1 - hi2, abs=1e-12) and lo <= k / n <= hi
    assert np.diff([np.subtract(*wilson_interval(n // 2, n)[::-1]) for n in (10, 100, 1000)]).max() < 0
    assert format_rate(87, 100).startswith("87/100 = 87 % (95 % CI")
    with pytest.raises(ConfigError, match="successes"):
        wilson_interval(11, 10)


def test_normal_quantile_and_wilson_match_scipy_without_importing_it() -> None:
    import subprocess
    import sys

    stats = pytest.importorskip("scipy.stats")
    from echinus.eval.stats import normal_quantile_upper

    for q in (0.5, 0.3, 0.05, 0.025, 0.005, 1e-6, 1e-17, 1e-300, 0.7, 0.975, 1 - 1e-9):
        assert normal_quantile_upper(q) == pytest.approx(float(stats.norm.isf(q)), rel=1e-14, abs=1e-15)
    for c in (0.5, 0.9, 0.95, 0.99, 0.9999):
        z = float(stats.norm.ppf(0.5 + 0.5 * c))
        for k, n in ((0, 7), (3, 10), (50, 100), (99, 100), (400, 400)):
            p = k / n  # the Wilson bounds from scipy's z, by the textbook formula
            centre, half = (p + z * z / (2 * n)) / (1 + z * z / n), z / (1 + z * z / n) * math.sqrt(
                p * (1 - p) / n + z * z / (4 * n * n))
            lo, hi = wilson_interval(k, n, c)
            assert lo == pytest.approx(0.0 if k == 0 else centre - half, abs=1e-13)
            assert hi == pytest.approx(1.0 if k == n else centre + half, abs=1e-13)
    for g, lo_ in ((0, 1), (7, 3), (30, 31), (1, 40), (12, 0)):
        want = float(stats.binomtest(g, g + lo_, 0.5).pvalue)
        assert mcnemar([False] * g + [True] * lo_, [True] * g + [False] * lo_)[2] == pytest.approx(want, rel=1e-12)
    # a confidence interval and McNemar's test start fast: no scipy import behind them
    code = ("import sys; from echinus.eval.stats import format_rate, mcnemar; format_rate(3, 10); "
            "mcnemar([True], [False]); print('scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
    with pytest.raises(ConfigError, match="tail probability"):
        normal_quantile_upper(0.0)


def test_mcnemar_counts_discordant_pairs_and_matches_the_binomial() -> None:
    # 6 pairs all gained: two-sided exact p = 2 / 2^6; concordant pairs do not count.
    a = [False] * 6 + [True, False] * 5
    b = [True] * 6 + [True, False] * 5
    assert mcnemar(a, b) == (6, 0, pytest.approx(2 / 64, rel=1e-12))
    assert mcnemar(b, a) == (0, 6, pytest.approx(2 / 64, rel=1e-12))  # symmetric in the two methods
    g, lo, p = mcnemar([True, False, True, False], [False, True, True, False])  # one each way
    assert (g, lo, p) == (1, 1, pytest.approx(1.0))
    assert mcnemar([True, False], [True, False]) == (0, 0, 1.0)
    # 73 gained vs 35 lost (docs/tuning.md, 300 boards): sum of the binomial tail, by hand
    tail = sum(math.comb(108, i) for i in range(36)) / 2**108
    assert mcnemar([False] * 73 + [True] * 35, [True] * 73 + [False] * 35)[2] == pytest.approx(2 * tail, rel=1e-9)
    with pytest.raises(ConfigError, match="same trials"):
        mcnemar([True], [True, False])


@pytest.mark.parametrize("family", tg.FAMILIES)
def test_generators_are_reproducible_and_start_clear(family: str) -> None:
    a, c = tg.generate(family, 7), tg.generate(family, 7)
    assert a.terrain.to_dict() == c.terrain.to_dict() and a.params == c.params
    assert tg.generate(family, 8).terrain.to_dict() != a.terrain.to_dict()
    # The start is open ground: 5 cm above the surface there is outside every solid (by at most 5 cm:
    # less on a slope, whose normal is tilted), 5 cm below is inside one.
    z0 = a.terrain.ground_height(0.0, 0.0)
    d = a.terrain.signed_distance([[0.0, 0.0, z0 + 0.05], [0.0, 0.0, z0 - 0.05]])[0]
    assert 0.04 < d[0] <= 0.05 + 1e-6 and d[1] < 0


def test_slope_and_steps_have_the_drawn_geometry() -> None:
    for s in range(5):
        d = tg.slope(s)
        assert 5.0 <= d.params["angle_deg"] <= 25.0
        n = d.terrain.primitives[0].normal
        assert math.degrees(math.acos(n[2])) == pytest.approx(d.params["angle_deg"], abs=1e-9)
        up, ta = math.radians(d.params["uphill_deg"]), math.tan(math.radians(d.params["angle_deg"]))
        # A level landing of 0.35 m each way, then the slope rising uphill and falling downhill.
        for dist, want in ((0.0, 0.0), (0.3, 0.0), (-0.3, 0.0), (1.0, 0.65 * ta), (-1.5, -1.15 * ta)):
            h = d.terrain.ground_height(dist * math.cos(up), dist * math.sin(up))
            assert h == pytest.approx(want, abs=1e-5)
        st = tg.steps(s)
        h0, h1 = st.terrain.ground_height(0.0, 0.0), st.terrain.ground_height(3.0, 0.0)
        total = st.params["total_rise_m"]
        assert (h1 - h0) == pytest.approx(total if st.params["up"] else -total, abs=1e-5)


def test_smooth_noise_has_the_set_rms_and_correlation_length() -> None:
    # Gaussian-smoothed white noise of kernel s has autocorrelation exp(-d^2 / (4 s^2)): exp(-1) at d = 2 s.
    cell, ell = 0.05, 0.3
    z = tg.smooth_noise(np.random.default_rng(0), (400, 400), cell, 0.02, ell)
    assert float(np.sqrt(np.mean(z**2))) == pytest.approx(0.02, rel=1e-12) and abs(z.mean()) < 1e-15
    lag = int(round(2 * ell / cell))
    r = float(np.mean(z[:-lag] * z[lag:]) / np.mean(z * z))
    assert r == pytest.approx(math.exp(-1), abs=0.05)
    assert tg.heightfield(3).terrain.ground_height(0.0, 0.0) == pytest.approx(0.0, abs=1e-5)


def test_unknown_family_and_bad_seed_are_clear_errors() -> None:
    with pytest.raises(ConfigError, match="unknown; allowed: boards"):
        tg.generate("lava", 0)
    with pytest.raises(ConfigError, match="seed"):
        tg.generate("slope", -1)


def test_trial_takes_the_law_parameters_and_the_escape_frees_board_dead_points() -> None:
    # Ten validation seeds (boards, nominal, the host's yaw alignment on, the default): without its escape
    # the law stalls at dead points its kicks do not get it out of (docs/gait.md "Escape") and the stuck
    # watchdog ends the run; with the default escape more reach the end. A rate, not one seed's outcome:
    # a seed's chaotic roll may end otherwise on another machine's terrain (Terrain.box's rotation is a
    # BLAS product), a rate over ten barely moves. Measured 1 of 10 reached without, 5 with (4 gained,
    # none lost; the terrain benchmark's 100 held-out boards: 20 -> 51 %); asserted: at least 2 more and
    # 3 in all, which one seed's flip either way leaves true.
    from echinus.control.gait import GaitParams
    from echinus.util.seeds import seeds

    runs = [(b.trial("boards", s, "nominal", gait=GaitParams(escape_kicks=0)), b.trial("boards", s, "nominal"))
            for s in seeds("validation", 10)]
    off = sum(a["outcome"] == "reached" for a, _ in runs)
    on = sum(c["outcome"] == "reached" for _, c in runs)
    assert on >= off + 2 and on >= 3, (off, on)
    assert all(a["outcome"] in ("stuck", "reached") for a, _ in runs)  # without it: the watchdog, not a fall
    assert all(c["completion"] > 0.95 for _, c in runs if c["outcome"] == "reached")


@pytest.mark.parametrize(("family", "seed"), [("boards", 20003), ("steps", 20001)])
def test_trial_recording_only_what_the_score_reads_gives_the_same_score(family: str, seed: int) -> None:
    # The benchmark records time and position only; recording every column (the same engine, the same
    # ticks) must give the same score, bit for bit, in this process.
    full = b.trial(family, seed, "prototype", records="all")
    lean = b.trial(family, seed, "prototype")
    assert lean == full and full["outcome"] in ("reached", "stuck", "timeout", "fell")


def test_benchmark_command_writes_parquet_rows_and_summary(tmp_path: Any, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    pq = pytest.importorskip("pyarrow.parquet")
    from echinus.cli import main

    out = tmp_path / "bench"
    assert main(["benchmark", "--plant", "nominal", "--split", "validation", "--families", "slope,steps", "--n", "2",
                 "--jobs", "2", "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["rows.parquet", "summary.json", "summary.md"]
    rows = pq.read_table(out / "rows.parquet").to_pylist()
    # the rows are the trials themselves (run on two processes there, one by one here), in order
    want = [b.trial(f, s, "nominal") for f in ("slope", "steps") for s in (20000, 20001)]
    assert [{k: x for k, x in r.items() if x is not None} for r in rows] == want
    summ = json.loads((out / "summary.json").read_text())
    assert [s["family"] for s in summ["summary"]] == ["slope", "steps", "all"] and summ["jobs"] == 2
    k = sum(r["outcome"] == "reached" for r in want)
    assert summ["summary"][-1]["successes"] == k and summ["summary"][-1]["wilson95"] == list(wilson_interval(k, 4))
    assert "nominal all" in capsys.readouterr().out
    assert main(["benchmark", "--families", "lava", "--n", "1", "--out", str(tmp_path / "x")]) == 2
    assert main(["benchmark", "--policy", str(tmp_path / "p.toml"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "family = 'lava' is unknown" in err and "p.toml" in err and not (tmp_path / "x").exists()


def test_trial_with_the_law_imitating_policy_is_the_law_trial() -> None:
    # The learned policy with w_law = 1 and no field is the law (docs/learning.md): the same benchmark row.
    from echinus.control.policy import PolicyParams

    law = b.trial("boards", 14, "nominal")
    pol = b.trial("boards", 14, "nominal", policy=PolicyParams(("one",), 1.0))
    assert pol == law
