"""Reading controller files (docs/formats.md): a gait law's ``[gait]`` table and a learned policy.toml.
Every command, experiment and study that takes a gait or policy file reads it here."""

from __future__ import annotations

import os
from typing import Any

from echinus.control.gait import GaitParams
from echinus.control.policy import PolicyParams
from echinus.util import validation as v


def load_gait(file: str | os.PathLike[str]) -> GaitParams:
    """The ``[gait]`` table of a TOML file (``echinus tune``'s gait.toml, or a run TOML), checked as
    ``run --config`` checks that table; a run TOML's other tables are not read here."""
    data = v.load_toml(file, "gait file")
    if not isinstance(data.get("gait"), dict):
        raise v.ConfigError(f"{file}: no [gait] table (the gait law's parameters)")
    return GaitParams.from_dict(data["gait"], str(file))


def load_policy(path: Any) -> PolicyParams:
    """A policy.toml (``echinus train``'s output; docs/formats.md)."""
    return PolicyParams.from_dict(v.load_toml(path, "policy file"), str(path))


__all__ = ["load_gait", "load_policy"]
