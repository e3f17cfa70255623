"""Small statistics helpers for reporting success rates."""

from __future__ import annotations

import math
from collections.abc import Sequence

from echinus.util import validation as v


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (Wilson 1927) for a binomial proportion: (low, high) in [0, 1].

    Unlike the normal ("Wald") interval it stays inside [0, 1] and is sensible at 0 or n successes;
    for 95 % it uses z = 1.959964 (the two-sided normal quantile).
    """
    if isinstance(trials, bool) or int(trials) != trials or trials < 1:
        raise v.ConfigError(f"trials = {trials!r} must be an integer >= 1")
    if isinstance(successes, bool) or int(successes) != successes or not 0 <= successes <= trials:
        raise v.ConfigError(f"successes = {successes!r} must be an integer in [0, {trials}]")
    c = v.in_range(confidence, "confidence", 0.0, 1.0, lo_open=True, hi_open=True)
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + 0.5 * c))
    n, p = float(trials), successes / trials
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    # At 0 or n successes the bound is exactly 0 or 1 (the formula gives it up to round-off).
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == trials else min(1.0, centre + half)
    return lo, hi


def format_rate(successes: int, trials: int) -> str:
    """'87/100 = 87 % (95 % CI 79-92 %)'."""
    lo, hi = wilson_interval(successes, trials)
    return f"{successes}/{trials} = {100 * successes / trials:.0f} % (95 % CI {100 * lo:.0f}-{100 * hi:.0f} %)"


def mcnemar(a: Sequence[bool], b: Sequence[bool]) -> tuple[int, int, float]:
    """Exact McNemar test of two methods on the same trials: (gained, lost, p), gained = trials b gets
    and a misses; p two-sided, from the binomial of the discordant pairs at 1/2 (1.0 with none)."""
    if len(a) != len(b):
        raise v.ConfigError(f"paired outcomes: {len(a)} and {len(b)} trials; both need the same trials")
    gained = sum(bool(y) and not x for x, y in zip(a, b, strict=True))
    lost = sum(bool(x) and not y for x, y in zip(a, b, strict=True))
    if gained + lost == 0:
        return 0, 0, 1.0
    from scipy.stats import binomtest

    return gained, lost, float(binomtest(gained, gained + lost, 0.5).pvalue)


__all__ = ["format_rate", "mcnemar", "wilson_interval"]
