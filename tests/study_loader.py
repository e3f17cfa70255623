"""Load a research script of studies/ for a test: a study is a script, not a module of the package
(studies/README.md), so it is loaded from its file."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def load_study(path: str | Path) -> ModuleType:
    """studies/NAME.py (a name, or a path) as module ``_study_NAME``."""
    p = Path(path)
    p = p if p.suffix == ".py" else STUDIES / f"{p}.py"
    spec = importlib.util.spec_from_file_location(f"_study_{p.stem}", p)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up while the class is made
    spec.loader.exec_module(mod)
    return mod
