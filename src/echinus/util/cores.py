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


def jobs(value: int | None, name: str = "--jobs") -> int:
    """``value`` workers, or every available core when it is None or 0; a clear error otherwise."""
    if value is None:
        return available()
    n = v.integer(value, name, 0, 1024)
    return n or available()


__all__ = ["available", "jobs"]
