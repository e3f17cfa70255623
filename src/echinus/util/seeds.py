"""The one seed rule: which seeds tune a controller, which pick it, which judge it (docs/tuning.md).

Every command and study that hands out seeds for trials (``echinus tune``, ``echinus sweep``, the
terrain benchmark, training, the studies) asks this module, so a seed means the same everywhere:

| split | seeds | used for |
|---|---|---|
| ``tuning`` | 10000-19999 | what an optimiser or trainer sees |
| ``validation`` | 20000-29999 | picking among candidates (early stopping, the best generation) |
| ``test`` | 30000-39999 | held-out claims; never given to a tuner |
| (other) | 0-9999, >= 40000 | development, experiments of Sec. 4 (experiment 5's boards are 0-19) |

A seed s also draws the prototype plant and the sensor noise of its trial, so "held out" covers the
terrain, the robot and the noise at once. Ranges, not a hash: a reader sees a seed's split at a
glance, and drawing more seeds never moves a seed between splits.
"""

from __future__ import annotations

from collections.abc import Iterable

from echinus.util import validation as v

SPLITS: dict[str, int] = {"tuning": 10_000, "validation": 20_000, "test": 30_000}  # first seed of each split

SPLIT_SIZE = 10_000

PURPOSES = ("tune", "evaluate")


def split_of(seed: int) -> str:
    """The split ``seed`` belongs to: 'tuning', 'validation', 'test' or 'other'."""
    s = v.integer(seed, "seed", 0)
    for name, first in SPLITS.items():
        if first <= s < first + SPLIT_SIZE:
            return name
    return "other"


def seeds(split: str, n: int, start: int = 0, purpose: str = "evaluate") -> list[int]:
    """Seeds ``start`` .. ``start + n - 1`` of ``split`` (``start`` counts from the split's first seed).

    ``purpose="tune"`` is what an optimiser choosing parameters asks with: it may have tuning and
    validation seeds only, and asking it for test seeds is an error."""
    if split not in SPLITS:
        raise v.ConfigError(f"split = {split!r} is unknown; allowed: {', '.join(SPLITS)}")
    if purpose not in PURPOSES:
        raise v.ConfigError(f"purpose = {purpose!r} is unknown; allowed: {', '.join(PURPOSES)}")
    if purpose == "tune" and split == "test":
        raise v.ConfigError("the test seeds are never used for tuning: use split 'tuning' or 'validation'")
    n, start = v.integer(n, "n", 0, SPLIT_SIZE), v.integer(start, "start", 0, SPLIT_SIZE)
    if start + n > SPLIT_SIZE:
        raise v.ConfigError(f"seeds {start}..{start + n - 1} of split {split!r}: it has only {SPLIT_SIZE}")
    return [SPLITS[split] + start + i for i in range(n)]


def check_tuning_seeds(used: Iterable[int]) -> None:
    """Raise if any of ``used`` (seeds an optimiser evaluated) is a test seed."""
    bad = [int(s) for s in used if split_of(s) == "test"]
    if bad:
        raise v.ConfigError(f"seeds {bad[:5]} are test seeds; tuning may use tuning and validation seeds only")


__all__ = ["PURPOSES", "SPLITS", "SPLIT_SIZE", "check_tuning_seeds", "seeds", "split_of"]
