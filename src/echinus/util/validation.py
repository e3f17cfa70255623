"""Validation helpers: every bad value fails with its name, its value and the allowed range."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray


class ConfigError(ValueError):
    """A bad value in a file or an argument; the message names the source, key, value and range."""


def where(source: str | None, key: str) -> str:
    return f"{source}: {key}" if source else key


def show(value: Any) -> str:
    """repr of a value as a user wrote it (numpy scalars shown as plain numbers)."""
    if isinstance(value, np.generic):
        value = value.item()
    return repr(value)


def finite(value: Any, key: str, source: str | None = None) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where(source, key)} = {show(value)} is not a number") from None
    if not math.isfinite(x):
        raise ConfigError(f"{where(source, key)} = {show(value)} must be finite")
    return x


def in_range(
    value: Any,
    key: str,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    source: str | None = None,
    unit: str = "",
) -> float:
    """Return float(value) or raise ConfigError naming key, value and the allowed interval."""
    x = finite(value, key, source)
    bad = (
        (lo is not None and (x < lo or (lo_open and x == lo)))
        or (hi is not None and (x > hi or (hi_open and x == hi)))
    )
    if bad:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        u = f" {unit}" if unit else ""
        raise ConfigError(
            f"{where(source, key)} = {show(value)} is outside the allowed range {left}{lo_s}, {hi_s}{right}{u}"
        )
    return x


def positive(value: Any, key: str, source: str | None = None, unit: str = "") -> float:
    return in_range(value, key, 0.0, None, lo_open=True, source=source, unit=unit)


def nonneg(value: Any, key: str, source: str | None = None, unit: str = "") -> float:
    return in_range(value, key, 0.0, None, source=source, unit=unit)


def vector(
    value: Any, key: str, length: int | None = None, source: str | None = None
) -> NDArray[np.float64]:
    """A finite float vector of the given length."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{where(source, key)} = {show(value)} is not a numeric array") from None
    if a.ndim != 1 or (length is not None and a.shape[0] != length):
        want = f"length {length}" if length is not None else "a 1-D array"
        raise ConfigError(f"{where(source, key)} has shape {a.shape}; expected {want}")
    if not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise ConfigError(f"{where(source, key)}[{bad}] = {a[bad]} must be finite")
    return a


def matrix(
    value: Any, key: str, cols: int | None = None, source: str | None = None
) -> NDArray[np.float64]:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{where(source, key)} is not a numeric array") from None
    if a.ndim != 2 or (cols is not None and a.shape[1] != cols):
        raise ConfigError(f"{where(source, key)} has shape {a.shape}; expected (n, {cols})")
    if not np.all(np.isfinite(a)):
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise ConfigError(f"{where(source, key)}{list(idx)} = {a[idx]} must be finite")
    return a


def unit_quaternion(
    value: Sequence[float] | NDArray[np.float64], key: str = "orientation", tol: float = 1e-6
) -> NDArray[np.float64]:
    """A (w, x, y, z) quaternion whose norm is 1 within tol; returned normalised."""
    q = vector(value, key, 4)
    # not np.linalg.norm: OpenBLAS's ddot sums in a kernel-dependent order (Prescott pairs the terms), and
    # every World.reset passes here; left to right is what Haswell's and Sandybridge's kernels give
    n = math.sqrt(float(((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3]))
    if abs(n - 1.0) > tol:
        raise ConfigError(
            f"{key} = {tuple(float(v) for v in q)} has norm {n:.9g}; a unit quaternion "
            f"(w, x, y, z) within {tol:g} is required"
        )
    return q / n


def load_toml(path: Any, what: str = "file") -> dict[str, Any]:
    """Parse a TOML file; a missing file or bad TOML is a ConfigError naming the file."""
    import tomllib
    from pathlib import Path

    p = Path(path)
    text = read_text(p, what, "TOML")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML: {e}") from None


MAX_TEXT_BYTES = 256 * 2**20  # a configuration or log text file larger than this is refused before reading


def read_text(path: Any, what: str = "file", kind: str = "text") -> str:
    """The text of a file every loader reads through: a missing file, a folder, an unreadable or
    too-long path, a binary file (NUL bytes) or one that is not UTF-8 is a ConfigError naming the file."""
    from pathlib import Path

    p = Path(path)
    try:
        if not p.is_file():
            raise ConfigError(f"{p}: no such {what}" + (" (it is a folder)" if p.is_dir() else ""))
        if p.stat().st_size > MAX_TEXT_BYTES:
            raise ConfigError(f"{p}: {p.stat().st_size / 2**20:.0f} MiB is too large for a {what} (the limit is "
                              f"{MAX_TEXT_BYTES / 2**20:.0f} MiB)")
        raw = p.read_bytes()
    except OSError as e:
        raise ConfigError(f"{str(p)[:200]}: cannot read: {e.strerror or e}") from None
    if b"\0" in raw:
        raise ConfigError(f"{p}: a binary file, not a text (UTF-8) {kind} {what}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{p}: not a text (UTF-8) {kind} file: {e}") from None


def load_json(path: Any, what: str = "JSON file") -> Any:
    """Parse a JSON file through read_text; bad JSON is a ConfigError naming the file and the line."""
    import json

    text = read_text(path, what, "JSON")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"{path}: not valid JSON ({e})") from None


def leg_lengths(value: Any, n: int, lo: float, hi: float, key: str = "leg_lengths") -> NDArray[np.float64]:
    """N leg lengths [m] within the stroke [lo, hi] (1e-12 slack, then clipped)."""
    legs = vector(value, key, n)
    bad = np.flatnonzero((legs < lo - 1e-12) | (legs > hi + 1e-12))
    if bad.size:
        i = int(bad[0])
        raise ConfigError(f"{key}[{i}] = {legs[i]:g} is outside the allowed range [{lo:g}, {hi:g}] m")
    return np.clip(legs, lo, hi)


class UnknownKeyError(ConfigError):
    """A key that no table of the format has (a typo, most often): the message suggests the nearest."""


def suggest(name: str, allowed: Any) -> str:
    """`` (did you mean 'x'?)`` for the allowed name nearest to ``name`` (difflib), or ``""``."""
    import difflib

    close = difflib.get_close_matches(str(name), [str(a) for a in allowed], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def known_keys(table: dict[str, Any], allowed: set[str], section: str, source: str | None) -> None:
    if not isinstance(table, dict):
        raise ConfigError(f"{where(source, section)} = {show(table)[:60]} must be a table")
    extra = sorted(set(table) - allowed, key=str)
    if extra:
        raise UnknownKeyError(
            f"{where(source, section)}: unknown key(s) {extra}{suggest(extra[0], allowed)}; "
            f"allowed: {sorted(allowed)}"
        )


def table(data: dict[str, Any], name: str, source: str | None = None) -> dict[str, Any]:
    """The sub-table ``data[name]`` (a copy; {} when absent); anything but a table is a ConfigError."""
    t = data.get(name, {})
    if not isinstance(t, dict):
        raise ConfigError(f"{where(source, name)} = {show(t)[:60]} must be a table ([{name}])")
    return dict(t)


def tables(data: dict[str, Any], loaders: dict[str, Any], source: str | None) -> dict[str, Any]:
    """The tables of a TOML document that are present, each built by its loader ``(table, source)``."""
    return {name: load(data[name], source) for name, load in loaders.items() if name in data}


def seed(value: Any, key: str = "seed", source: str | None = None) -> int:
    """A random seed: an integer in [0, 2**63) (numpy's generators take any such; bools are refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not 0 <= int(value) < 2**63:
        raise ConfigError(f"{where(source, key)} = {show(value)} must be an integer in [0, 2**63)")
    return int(value)


def integer(value: Any, key: str, lo: int | None = None, hi: int | None = None, source: str | None = None,
            unit: str = "") -> int:
    """An integer (a float with an integer value is accepted; bools, NaN and strings are not) in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(f"{where(source, key)} = {show(value)} is not an integer")
    if isinstance(value, float | np.floating) and not (math.isfinite(value) and float(value).is_integer()):
        raise ConfigError(f"{where(source, key)} = {show(value)} is not an integer")
    n = int(value)
    if (lo is not None and n < lo) or (hi is not None and n > hi):
        u = f" {unit}" if unit else ""
        raise ConfigError(f"{where(source, key)} = {show(value)} is outside the allowed range "
                          f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]{u}")
    return n


def boolean(value: Any, key: str, source: str | None = None) -> bool:
    """A TOML boolean: ``true`` or ``false`` (a string such as "no" is refused, not read as true)."""
    if not isinstance(value, bool | np.bool_):
        raise ConfigError(f"{where(source, key)} = {show(value)} must be true or false (a TOML boolean)")
    return bool(value)
