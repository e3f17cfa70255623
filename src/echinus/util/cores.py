"""How many cores a command that runs many trials uses by default: every core this process may run on."""

from __future__ import annotations

import os

from echinus.util import validation as v


def available() -> int:
    """The cores this process may run on (its CPU affinity, e.g. under taskset or a container's cpuset),
    else the machine's count; at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return max(1, os.cpu_count() or 1)


MAX_PER_CORE = 4  # more local workers than this many per core only thrash (and fork without end)


def jobs(value: int | None, name: str = "--jobs") -> int:
    """Local worker processes or threads: ``value``, or every available core when it is None or 0; an
    integer in [1, MAX_PER_CORE x the cores], else a clear error before anything is started (``--jobs
    100000`` once forked 100000 workers)."""
    if value is None or (not isinstance(value, bool) and isinstance(value, int) and value == 0):
        return available()
    n = available()
    return v.integer(value, name, 0, MAX_PER_CORE * n, unit=f"(0 = every core; at most {MAX_PER_CORE} x the {n} "
                     "cores)") or n


__all__ = ["MAX_PER_CORE", "available", "jobs"]
