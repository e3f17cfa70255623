"""The terrain benchmark: seeded generators, the fixed seed split and its guard, Wilson intervals."""

from __future__ import annotations

import math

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


def test_trial_takes_the_law_parameters_and_the_escape_frees_a_board_dead_point() -> None:
    # Validation seed 14 (boards, nominal, with the host's yaw alignment on, the default): the law
    # without its escape stalls 1.2 m along the 3 m line (a dead point its kicks do not get it out of,
    # docs/gait.md "Escape") and the stuck watchdog ends the run; with the default escape it reaches
    # the end. (Seed 2, the case the escape was built on, is reached either way once the yaw
    # alignment is on.)
    from echinus.control.gait import GaitParams

    off = b.trial("boards", 14, "nominal", gait=GaitParams(escape_kicks=0))
    on = b.trial("boards", 14, "nominal")
    assert off["outcome"] == "stuck" and 0.3 < off["completion"] < 0.6
    assert on["outcome"] == "reached" and on["completion"] > 0.95


def test_trial_with_the_law_imitating_policy_is_the_law_trial() -> None:
    # The learned policy with w_law = 1 and no field is the law (docs/learning.md): the same benchmark row.
    from echinus.control.policy import PolicyParams

    law = b.trial("boards", 14, "nominal")
    pol = b.trial("boards", 14, "nominal", policy=PolicyParams(("one",), 1.0))
    assert pol == law
