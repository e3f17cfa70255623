"""Small statistics helpers for reporting success rates."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from echinus.util import validation as v


def normal_quantile_upper(q: float) -> float:
    """z with P(Z > z) = q for a standard normal Z, q in (0, 1): Newton's method on the log of the
    upper tail, log(0.5 erfc(z / sqrt 2)) = log q, with math only (no scipy import for a confidence
    interval). That log is concave and decreasing, and the start sqrt(-2 log q) lies right of the root
    (the tail is below exp(-z^2 / 2) for z > 0), so the iterates fall monotonically to it, in a few
    steps even for q = 1e-300; q > 1/2 by symmetry. Agrees with scipy.stats.norm.isf to ~1e-15
    (tests/test_benchmark.py)."""
    if not 1e-300 <= q < 1.0:
        raise v.ConfigError(f"tail probability = {q!r} must be in [1e-300, 1)")
    if q > 0.5:
        return -normal_quantile_upper(1.0 - q)
    log_q = math.log(q)
    z = math.sqrt(-2.0 * log_q)
    for _ in range(100):
        tail = 0.5 * math.erfc(z / math.sqrt(2.0))
        density = math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)
        step = (math.log(tail) - log_q) * tail / density
        z += step
        if abs(step) <= 1e-16 * max(1.0, z):
            break
    return z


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
    z = normal_quantile_upper(0.5 * (1.0 - c))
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
    # the binomial at 1/2 is symmetric: two-sided p = 2 P(X <= min), exactly in integers, at most 1
    n, k = gained + lost, min(gained, lost)
    p = 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return gained, lost, min(1.0, p)


def rate_summary(ok: Sequence[bool]) -> dict[str, Any]:
    """A success rate as the studies store it: successes, trials, rate, wilson95 and its text (NaN and
    '0/0' with no trials)."""
    k, n = sum(bool(x) for x in ok), len(ok)
    if n == 0:
        return {"successes": 0, "trials": 0, "rate": math.nan, "wilson95": [math.nan, math.nan], "text": "0/0"}
    return {"successes": k, "trials": n, "rate": k / n, "wilson95": list(wilson_interval(k, n)),
            "text": format_rate(k, n)}


def paired_summary(a: Sequence[bool], b: Sequence[bool]) -> dict[str, Any]:
    """mcnemar(a, b) as the studies store it: gained (b over a), lost, p."""
    g, lo, p = mcnemar(a, b)
    return {"gained": g, "lost": lo, "p": p}


__all__ = ["format_rate", "mcnemar", "normal_quantile_upper", "paired_summary", "rate_summary", "wilson_interval"]
