"""Faults as data (docs/formats.md, "[faults]"): what breaks during a run, on any plant.

Leg faults act on the plant (``plant.set_leg_fault(leg, factor, force_limit)``: the leg moves at
factor x its command and stalls above force_limit [N]); sensor faults act in the sensor models of the
closed loop (echinus.control.sensors and engine.hpp), identically in the compiled loop and the Python
reference. Times in s, angles in rad (the TOML table takes degrees where the key says so).

- ``LegStuck(leg, at)``: from ``at`` the leg does not move (factor 0): stuck at its length.
- ``LegSlow(leg, gain, at)``: from ``at`` the leg moves at ``gain`` (in [0, 1]) x its speed.
- ``LegForceLimited(leg, force, at)``: from ``at`` the leg stalls above ``force`` [N] (> 0).
- ``LegIntermittent(leg, period, duty, at)``: from ``at`` the leg works for duty x period of every
  period [s] and is stuck the rest (duty in (0, 1)).
- ``ImuOutage(start, duration)``: no IMU reading: the law runs on the last one for the firmware's
  100 ms failsafe, then every leg stops until the IMU is back.
- ``ImuFrozen(start, duration)``: the IMU repeats its last reading.
- ``CameraBlackout(start, duration)``: every camera capture in the window is lost.
- ``YawMisalignment(angle)``: the IMU's yaw is off the camera's frame by ``angle`` for the whole run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from echinus.util import validation as v

IMU_FROZEN, IMU_OUTAGE = 0, 1  # engine.hpp ImuFaultKind
IMU_FAILSAFE = 0.1  # [s] the firmware's IMU timeout (docs/firmware.md)
MAX_TOGGLES = 100_000  # intermittent-leg switchings per run, at most


def _leg(leg: Any, key: str) -> int:
    # an integer here; its range comes from the robot in use (Faults.check: [0, n_legs - 1])
    return v.integer(leg, key, -2**31, 2**31 - 1)


@dataclass(frozen=True)
class LegStuck:
    leg: int
    at: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "leg", _leg(self.leg, "faults.legs.leg"))
        v.nonneg(self.at, "faults.legs.at", unit="s")


@dataclass(frozen=True)
class LegSlow:
    leg: int
    gain: float
    at: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "leg", _leg(self.leg, "faults.legs.leg"))
        v.in_range(self.gain, "faults.legs.gain", 0.0, 1.0)
        v.nonneg(self.at, "faults.legs.at", unit="s")


@dataclass(frozen=True)
class LegForceLimited:
    leg: int
    force: float
    at: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "leg", _leg(self.leg, "faults.legs.leg"))
        v.positive(self.force, "faults.legs.force", unit="N")
        v.nonneg(self.at, "faults.legs.at", unit="s")


@dataclass(frozen=True)
class LegIntermittent:
    leg: int
    period: float
    duty: float
    at: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "leg", _leg(self.leg, "faults.legs.leg"))
        v.positive(self.period, "faults.legs.period", unit="s")
        v.in_range(self.duty, "faults.legs.duty", 0.0, 1.0, lo_open=True, hi_open=True)
        v.nonneg(self.at, "faults.legs.at", unit="s")


@dataclass(frozen=True)
class _Window:
    start: float
    duration: float

    def __post_init__(self) -> None:
        v.nonneg(self.start, f"faults.{self._key}.start", unit="s")
        v.positive(self.duration, f"faults.{self._key}.duration", unit="s")

    _key = "window"

    @property
    def end(self) -> float:
        return self.start + self.duration


@dataclass(frozen=True)
class ImuOutage(_Window):
    _key = "imu"


@dataclass(frozen=True)
class ImuFrozen(_Window):
    _key = "imu"


@dataclass(frozen=True)
class CameraBlackout(_Window):
    _key = "camera"


@dataclass(frozen=True)
class YawMisalignment:
    angle: float  # [rad]

    def __post_init__(self) -> None:
        v.in_range(self.angle, "faults.yaw_misalignment", -math.pi, math.pi, unit="rad")


LEG_FAULTS = (LegStuck, LegSlow, LegForceLimited, LegIntermittent)
LEG_KINDS = {"stuck": LegStuck, "slow": LegSlow, "force": LegForceLimited, "intermittent": LegIntermittent}


class Faults:
    """A run's faults: ``Faults([LegStuck(3), CameraBlackout(10, 3)])``; ``Faults.from_dict`` reads a
    [faults] table. Empty = a healthy robot."""

    def __init__(self, items: Any = ()) -> None:
        self.items = tuple(items)
        for f in self.items:
            if not isinstance(f, (*LEG_FAULTS, ImuOutage, ImuFrozen, CameraBlackout, YawMisalignment)):
                raise v.ConfigError(f"faults: {f!r} is not a fault (echinus.sim.faults)")
        if sum(isinstance(f, YawMisalignment) for f in self.items) > 1:
            raise v.ConfigError("faults: at most one yaw_misalignment")

    def __bool__(self) -> bool:
        return bool(self.items)

    def __repr__(self) -> str:
        return f"Faults({list(self.items)!r})"

    @property
    def legs(self) -> tuple[Any, ...]:
        return tuple(f for f in self.items if isinstance(f, LEG_FAULTS))

    @property
    def yaw_offset(self) -> float:
        """[rad] IMU yaw relative to the camera frame."""
        return sum(f.angle for f in self.items if isinstance(f, YawMisalignment))

    def camera_windows(self) -> list[tuple[float, float]]:
        return [(f.start, f.end) for f in self.items if isinstance(f, CameraBlackout)]

    def imu_windows(self) -> list[tuple[float, float, int]]:
        """(start, end, kind) [s], IMU_FROZEN or IMU_OUTAGE; the first window holding t applies."""
        return [(f.start, f.end, IMU_OUTAGE if isinstance(f, ImuOutage) else IMU_FROZEN) for f in self.items
                if isinstance(f, (ImuOutage, ImuFrozen))]

    def check(self, n_legs: int, plant_kind: str = "") -> None:
        """Refuse a fault the robot or plant cannot have, naming it."""
        for f in self.legs:
            if not 0 <= f.leg < n_legs:
                raise v.ConfigError(f"faults.legs.leg = {f.leg} is outside the allowed range [0, {n_legs - 1}] (the "
                                    f"robot's {n_legs} legs)")
        if plant_kind == "sil" and any(isinstance(f, ImuOutage) for f in self.items):
            raise v.ConfigError("faults: imu outage with plant = 'sil' (or any drive in place of the gait law): the "
                                "firmware's own failsafe answers a silent IMU there; use plant = 'nominal' or "
                                "'prototype' (or an imu 'frozen' fault)")
        if plant_kind == "scenario":
            bad = [f for f in self.items if not isinstance(f, LEG_FAULTS) or isinstance(f, LegIntermittent)
                   or f.at > 0]
            if bad:
                raise v.ConfigError(f"faults: {bad[0]!r} in a scenario: a passive simulation has no sensors and "
                                    "no events; only leg faults from t = 0 (stuck, slow, force) apply there")

    def leg_state(self, leg: int, t: float, force_limit: float) -> tuple[float, float]:
        """(speed factor, force limit [N]) of ``leg`` at time t: the faults active then, combined."""
        factor, force = 1.0, force_limit
        for f in self.legs:
            if f.leg != leg or t < f.at:
                continue
            if isinstance(f, LegStuck):
                factor = 0.0
            elif isinstance(f, LegSlow):
                factor *= f.gain
            elif isinstance(f, LegForceLimited):
                force = min(force, f.force)
            else:
                phase = math.fmod(t - f.at, f.period)
                if phase >= f.duty * f.period - 1e-12:
                    factor = 0.0
        return factor, force

    def leg_events(self, force_limit: float, horizon: float) -> list[tuple[float, int, float, float]]:
        """(time, leg, factor, force limit) at every time a leg's state may change, up to ``horizon`` [s]."""
        times: dict[int, set[float]] = {}
        for f in self.legs:
            ts = times.setdefault(f.leg, set())
            ts.add(f.at)
            if isinstance(f, LegIntermittent):
                k = int(math.ceil(max(horizon - f.at, 0.0) / f.period)) + 1
                if 2 * k > MAX_TOGGLES:
                    raise v.ConfigError(f"faults.legs.period = {f.period:g} s switches the leg {2 * k} times in "
                                        f"{horizon:g} s (at most {MAX_TOGGLES}); give a longer period")
                for j in range(k):
                    ts.add(f.at + j * f.period)
                    ts.add(f.at + (j + f.duty) * f.period)
        out = []
        for leg, ts in times.items():
            for t in sorted(ts):
                if t <= horizon:
                    out.append((t, leg, *self.leg_state(leg, t + 1e-9, force_limit)))
        return sorted(out, key=lambda e: e[0])

    def apply_now(self, plant: Any, t: float = 0.0) -> None:
        """Set every faulty leg's state at time t on the plant (a passive scenario: no events)."""
        for leg in sorted({f.leg for f in self.legs}):
            plant.set_leg_fault(leg, *self.leg_state(leg, t, float(plant.robot.force_limit)))

    @classmethod
    def from_dict(cls, table: Any, source: str | None = None) -> Faults:
        """A [faults] table: ``legs = [{leg, kind = "stuck" | "slow" | "force" | "intermittent", at, gain,
        force, period, duty}]``, ``imu = [{kind = "outage" | "frozen", start, duration}]``,
        ``camera = [{start, duration}]`` (blackouts), ``yaw_misalignment_deg``."""
        where = v.where(source, "faults")
        if not isinstance(table, dict):
            raise v.ConfigError(f"{where} must be a table")
        v.known_keys(table, {"legs", "imu", "camera", "yaw_misalignment_deg"}, "faults", source)
        items: list[Any] = []
        try:
            for key in ("legs", "imu", "camera"):
                rows = table.get(key, [])
                if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
                    raise v.ConfigError(f"faults.{key} must be an array of tables")
                for r in rows:
                    r = dict(r)
                    if key == "camera":
                        v.known_keys(r, {"start", "duration"}, "faults.camera", source)
                        items.append(CameraBlackout(**r))
                        continue
                    kind = r.pop("kind", None)
                    kinds: dict[str, Any] = LEG_KINDS if key == "legs" else {"outage": ImuOutage, "frozen": ImuFrozen}
                    if kind not in kinds:
                        raise v.ConfigError(f"faults.{key}.kind = {kind!r} is unknown; allowed: {', '.join(kinds)}")
                    fields = set(kinds[kind].__dataclass_fields__) - {"_key"}
                    v.known_keys(r, fields, f"faults.{key} ({kind})", source)
                    items.append(kinds[kind](**r))
            if "yaw_misalignment_deg" in table:
                items.append(YawMisalignment(math.radians(v.in_range(  # checked in the unit it is given in
                    table["yaw_misalignment_deg"], "faults.yaw_misalignment_deg", -180.0, 180.0, unit="deg"))))
            return cls(items)
        except TypeError as e:
            raise v.ConfigError(f"{where}: {e}") from None
        except v.ConfigError as e:
            msg = str(e)
            raise v.ConfigError(msg if source is None or msg.startswith(str(source)) else f"{source}: {msg}") from None

    def to_dict(self) -> dict[str, Any]:
        names = {cls: k for k, cls in LEG_KINDS.items()}
        out: dict[str, Any] = {}
        legs = [{"kind": names[type(f)], **f.__dict__} for f in self.legs]
        imu = [{"kind": "outage" if isinstance(f, ImuOutage) else "frozen", "start": f.start, "duration": f.duration}
               for f in self.items if isinstance(f, (ImuOutage, ImuFrozen))]
        cam = [{"start": s, "duration": e - s} for s, e in self.camera_windows()]
        for k, val in (("legs", legs), ("imu", imu), ("camera", cam)):
            if val:
                out[k] = val
        if any(isinstance(f, YawMisalignment) for f in self.items):
            out["yaw_misalignment_deg"] = math.degrees(self.yaw_offset)
        return out


__all__ = ["CameraBlackout", "Faults", "ImuFrozen", "ImuOutage", "LegForceLimited", "LegIntermittent", "LegSlow",
           "LegStuck", "YawMisalignment"]
