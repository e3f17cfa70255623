"""Atomic file output: a result file is either the old one or the complete new one, never half."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any


@contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; rename it over ``path`` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        f: IO[Any]
        with (os.fdopen(fd, mode) if "b" in mode else os.fdopen(fd, mode, encoding="utf-8", newline="")) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_text(path: str | os.PathLike[str], text: str) -> None:
    with atomic_open(path) as f:
        f.write(text)


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Strict JSON: NaN and infinities are written as null (not the NaN token other parsers reject)."""
    write_text(path, json.dumps(_finite(obj), indent=2, sort_keys=False, default=_json_default,
                                allow_nan=False) + "\n")


def _finite(o: Any) -> Any:
    import math

    import numpy as np

    if isinstance(o, float | np.floating):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite(val) for k, val in o.items()}
    if isinstance(o, list | tuple):
        return [_finite(val) for val in o]
    if isinstance(o, np.ndarray):
        return _finite(o.tolist())
    return o


def write_with(path: str | os.PathLike[str], writer: Callable[[str], None]) -> None:
    """Atomically produce ``path`` with a writer that takes a file name (matplotlib, plotly)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        writer(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"cannot write {type(o).__name__} to JSON")


def write_csv(path: str | os.PathLike[str], columns: dict[str, Any], units: dict[str, str]) -> None:
    """Write equal-length columns as CSV; the header names each column with its unit, ``x [m]``.

    A column may be 2-D (T, k): it expands to ``name_0 .. name_{k-1}``.
    """
    import numpy as np

    names: list[str] = []
    blocks = []
    length = None
    for name, col in columns.items():
        a = np.asarray(col, dtype=np.float64)
        if a.ndim == 1:
            a = a[:, None]
            cols = [name]
        else:
            cols = [f"{name}_{i}" for i in range(a.shape[1])]
        if length is None:
            length = a.shape[0]
        elif a.shape[0] != length:
            raise ValueError(f"column {name!r} has {a.shape[0]} rows, expected {length}")
        u = units.get(name, "")
        names += [f"{c} [{u}]" if u else c for c in cols]
        blocks.append(a)
    data = np.hstack(blocks) if blocks else np.zeros((0, 0))
    with atomic_open(path) as f:
        f.write(",".join(names) + "\n")
        np.savetxt(f, data, delimiter=",", fmt="%.9g")


def read_csv(path: str | os.PathLike[str]) -> tuple[list[str], Any]:
    """Read a CSV written by ``write_csv``: (column names without units, (T, k) array)."""
    import numpy as np

    p = Path(path)
    with open(p, encoding="utf-8") as f:
        header = f.readline().strip()
    if not header:
        raise ValueError(f"{p}: empty file (no header)")
    names = [h.split(" [")[0] for h in header.split(",")]
    data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
    if data.size and data.shape[1] != len(names):
        raise ValueError(f"{p}: {data.shape[1]} columns of data but {len(names)} in the header")
    return names, data
