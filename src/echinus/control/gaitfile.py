"""Gait files: the open-loop actuator commands A(t) = [v_1 .. v_N] and leg lengths L(t) (Fig. 7).

A gait is two files side by side (docs/formats.md, "Gait files"):

- ``NAME.csv``: one row per control tick k, columns ``t [s]`` (tick start, k * tick_period),
  ``cmd_0 .. cmd_{N-1} [m/s]`` (held over [t, t + tick_period)), ``leg_0 .. leg_{N-1} [m]`` (leg
  lengths at the end of the tick). Numbers are written with 17 significant digits, so a replay
  reproduces the generating run bit for bit.
- ``NAME.json``: the sidecar: format and version, the robot, tick period, dt, gait parameters, path,
  seed, generating plant, the initial state, the row count and the CSV's SHA-256 (a truncated or
  edited CSV is refused).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.model.robot import RobotSpec
from echinus.util import validation as v
from echinus.util.files import atomic_open, staged_dir, write_json
from echinus.util.meta import __version__

FORMAT = "echinus-gait"


VERSION = 1


@dataclass
class GaitFile:
    """An open-loop gait: commands (K, N) [m/s] and leg lengths (K, N) [m] per tick."""

    robot: RobotSpec
    tick_period: float  # [s]
    commands: NDArray[np.float64]
    leg_lengths: NDArray[np.float64]
    initial: dict[str, Any]  # position, orientation, leg_lengths of the generating run
    meta: dict[str, Any] = field(default_factory=dict)  # gait params, path, seed, plant, dt, outcome

    @property
    def ticks(self) -> int:
        return int(self.commands.shape[0])

    @property
    def duration(self) -> float:
        return self.ticks * self.tick_period

    def times(self) -> NDArray[np.float64]:
        return np.arange(self.ticks, dtype=np.float64) * self.tick_period

    def sidecar_path(self, csv_path: Path) -> Path:
        return csv_path.with_suffix(".json")

    def write(self, csv_path: str | os.PathLike[str]) -> tuple[Path, Path]:
        """Write NAME.csv and NAME.json together: staged inside their folder and moved in as a pair
        (files.staged_dir), so a failure leaves the old pair or none; returns both paths."""
        p = Path(csv_path)
        if p.suffix != ".csv":
            raise v.ConfigError(f"gait file {p}: the name must end in .csv (the sidecar is .json)")
        if p.is_dir():
            raise v.ConfigError(f"gait file {p}: is a folder")
        with staged_dir(p.parent, "gait file folder") as stage:
            self._write(stage / p.name)
        return p, self.sidecar_path(p)

    def _write(self, p: Path) -> None:
        n = self.robot.n_legs
        header = ["t [s]"] + [f"cmd_{i} [m/s]" for i in range(n)] + [f"leg_{i} [m]" for i in range(n)]
        data = np.hstack([self.times()[:, None], self.commands, self.leg_lengths])
        lines = [",".join(header)] + [",".join(repr(float(x)) for x in row) for row in data]
        text = "\n".join(lines) + "\n"
        with atomic_open(p) as f:
            f.write(text)
        side = {
            **self.meta,  # first, so that it can never overwrite the keys the reader checks
            "format": FORMAT,
            "version": VERSION,
            "echinus": __version__,
            "robot": self.robot.to_dict(),
            "n_legs": n,
            "tick_period_s": self.tick_period,
            "rows": self.ticks,
            "csv_sha256": hashlib.sha256(text.encode()).hexdigest(),
            "initial": {k: np.asarray(val).tolist() for k, val in self.initial.items()},
        }
        write_json(self.sidecar_path(p), side)

    @classmethod
    def read(cls, csv_path: str | os.PathLike[str], robot: RobotSpec | None = None) -> GaitFile:
        """Read and check a gait file; with ``robot`` given, refuse a gait made for another robot."""
        p = Path(csv_path)
        side_p = p.with_suffix(".json")
        if not p.is_file():
            raise v.ConfigError(f"gait file {p}: no such file")
        if not side_p.is_file():
            raise v.ConfigError(f"gait file {p}: its sidecar {side_p.name} is missing")
        side = v.load_json(side_p, "gait sidecar")
        if not isinstance(side, dict) or side.get("format") != FORMAT:
            raise v.ConfigError(f"{side_p}: format = {side.get('format') if isinstance(side, dict) else None!r}; "
                                f"expected {FORMAT!r}")
        if side.get("version") != VERSION:
            raise v.ConfigError(f"{side_p}: version = {side.get('version')!r}; this echinus reads version {VERSION}")
        try:
            text = v.read_text(p, "file", "CSV")
        except v.ConfigError as e:
            raise v.ConfigError(f"gait file {e}") from None
        if hashlib.sha256(text.encode()).hexdigest() != side.get("csv_sha256"):
            raise v.ConfigError(f"gait file {p}: contents do not match the checksum in {side_p.name} "
                                "(truncated or edited)")
        for key in ("robot", "rows", "tick_period_s", "initial"):
            if key not in side:
                raise v.ConfigError(f"{side_p}: the key {key!r} is missing")
        if not isinstance(side["rows"], int) or side["rows"] < 0:
            raise v.ConfigError(f"{side_p}: rows = {side['rows']!r} must be an integer >= 0")
        if not isinstance(side["initial"], dict) or set(side["initial"]) - {
                "position", "orientation", "leg_lengths", "velocity", "angular_velocity"}:
            raise v.ConfigError(f"{side_p}: initial = {side['initial']!r} must be a table of position, "
                                "orientation, leg_lengths, velocity, angular_velocity")
        spec = RobotSpec.from_dict(side["robot"], str(side_p))
        n = spec.n_legs
        initial = _check_initial(side["initial"], spec, str(side_p))
        lines = text.splitlines()
        want = ["t [s]"] + [f"cmd_{i} [m/s]" for i in range(n)] + [f"leg_{i} [m]" for i in range(n)]
        if not lines or lines[0].split(",") != want:
            raise v.ConfigError(f"gait file {p}: header does not match a {n}-leg gait")
        try:
            data = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]], dtype=np.float64)
        except ValueError as e:
            raise v.ConfigError(f"gait file {p}: malformed number: {e}") from None
        data = data.reshape(-1, 1 + 2 * n) if data.size == 0 else data
        rows = int(side.get("rows", -1))
        if data.shape != (rows, 1 + 2 * n):
            raise v.ConfigError(f"gait file {p}: {data.shape[0]} rows of {data.shape[1] if data.ndim == 2 else 0} "
                                f"columns; the sidecar says {rows} rows of {1 + 2 * n}")
        if not np.all(np.isfinite(data)):
            r, c = (int(a) for a in np.argwhere(~np.isfinite(data))[0])
            raise v.ConfigError(f"gait file {p}: row {r + 1}, column {want[c]!r} is not finite")
        tick = v.positive(side.get("tick_period_s"), "tick_period_s", str(side_p), "s")
        steps = np.diff(data[:, 0])
        off = np.flatnonzero(np.abs(steps - tick) > 0.5 * tick)  # the rows are ticks: t goes up by one each
        if off.size:
            r = int(off[0]) + 1
            raise v.ConfigError(f"gait file {p}: row {r + 1}, t = {data[r, 0]:g} s after {data[r - 1, 0]:g} s; the "
                                f"rows must be ticks {tick:g} s apart in time order (t running backwards or rows lost)")
        cmds = data[:, 1 : 1 + n]
        if np.any(np.abs(cmds) > spec.leg_speed * (1 + 1e-9)):
            r, c = (int(a) for a in np.argwhere(np.abs(cmds) > spec.leg_speed * (1 + 1e-9))[0])
            raise v.ConfigError(f"gait file {p}: row {r + 1}, cmd_{c} = {cmds[r, c]:g} is outside the allowed "
                                f"range [{-spec.leg_speed:g}, {spec.leg_speed:g}] m/s")
        if robot is not None and robot != spec:
            raise v.ConfigError(
                f"gait file {p} was made for robot {spec.name!r} ({spec.n_legs} legs); the plant's robot is "
                f"{robot.name!r} ({robot.n_legs} legs) with different parameters")
        meta = {k: val for k, val in side.items() if k not in
                {"format", "version", "robot", "n_legs", "tick_period_s", "rows", "csv_sha256", "initial", "echinus"}}
        return cls(spec, tick, cmds.copy(), data[:, 1 + n :].copy(), initial, meta)


def _check_initial(table: dict[str, Any], spec: RobotSpec, source: str) -> dict[str, Any]:
    """The sidecar's initial state, each value checked and named (``FILE: initial.position``)."""
    out: dict[str, Any] = {}
    for key, val in table.items():
        name = v.where(source, f"initial.{key}")
        if key == "orientation":
            try:
                q = v.unit_quaternion(val, "orientation")
            except v.ConfigError as e:
                raise v.ConfigError(f"{source}: initial.{e}") from None
            out[key] = q.tolist()
        elif key == "leg_lengths":
            try:
                legs = v.leg_lengths(val, n=spec.n_legs, lo=spec.leg_length_min, hi=spec.leg_length_max)
            except v.ConfigError as e:
                raise v.ConfigError(f"{source}: initial.{e}") from None
            out[key] = legs.tolist()
        else:
            out[key] = v.vector(val, name, 3).tolist()
    return out
