"""The prototype's sensors (paper Sec. 2.2, Fig. 7): an IMU for attitude and an external camera for x, y.

The controller sees only what these return, at their rates. Both are polled with the simulation time
and the true value: ``read(t, truth) -> Reading | None`` (None when no new sample is available).
All randomness comes from a ``numpy.random.Generator`` passed in by the caller (seeded per run), so
the same seed and the same call sequence give the same readings.

- ``Imu``: samples at ``rate`` [Hz] (times k / rate). The reading is
  q_meas = q_z(yaw_drift * t_k) * q_true * exp(n / 2), with n ~ N(0, noise^2 I3) [rad] a small
  body-frame rotation vector and q_z a rotation about world z (the slow yaw drift [rad/s]).
- ``Camera``: captures at ``rate`` [Hz]; x, y plus N(0, noise^2) [m] per axis; a capture is lost with
  probability ``dropout``; a kept capture is delivered ``latency`` [s] after its capture time.
  Reading.time is the capture time, Reading.received the delivery time. Dropout and noise come from
  two sub-streams of their own (one uniform and two normals per capture, drawn or not), so that the
  compiled loop can draw them for a whole run at once (``Camera.draws``) and get the same numbers.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.util import defaults as D
from echinus.util import validation as v
from echinus.util.quat import quat_exp_rows, quat_mul


@dataclass(frozen=True)
class Reading:
    """A sensor sample: ``time`` it describes [s], ``value`` (quaternion (4,) or x, y (2,)), and
    ``received`` the time the controller gets it [s] (= time + latency)."""

    time: float
    value: NDArray[np.float64]
    received: float


class _Clock:
    """Sample times k / rate; ``due(t)`` returns the newest not yet taken sample time <= t, or None."""

    def __init__(self, rate: float, key: str) -> None:
        self.rate = v.positive(rate, key, unit="Hz")
        self.k = 0

    def due(self, t: float) -> float | None:
        kt = math.floor(t * self.rate + 1e-9)
        if kt < self.k:
            return None
        self.k = kt + 1
        return kt / self.rate


@dataclass
class Imu:
    """Attitude sensor. rate [Hz] > 0, noise [rad] >= 0 (std of each rotation-vector component),
    yaw_drift [rad/s] (any sign), rng: the caller's Generator."""

    rng: np.random.Generator
    rate: float = 100.0
    noise: float = 0.0
    yaw_drift: float = 0.0
    yaw_offset: float = 0.0  # [rad] IMU yaw off the camera frame (faults.YawMisalignment)
    _clock: _Clock = field(init=False, repr=False)
    _last: float = field(init=False, repr=False, default=0.0)

    def __post_init__(self) -> None:
        if not isinstance(self.rng, np.random.Generator):
            raise v.ConfigError(f"imu.rng = {self.rng!r} must be a numpy.random.Generator (seeded by the caller)")
        self._clock = _Clock(self.rate, "imu.rate")
        self.rate = self._clock.rate
        self.noise = v.nonneg(self.noise, "imu.noise", unit="rad")
        self.yaw_drift = v.finite(self.yaw_drift, "imu.yaw_drift")

    def read(self, t: float, true_orientation: Any) -> Reading | None:
        """The sample due at time t [s] of the true attitude (w, x, y, z), or None if none is due."""
        e = self.error(t)
        if e is None:
            return None
        q = np.asarray(true_orientation, dtype=np.float64)
        m = quat_mul(quat_mul(e[0], q), e[1])
        m = m / math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2] + m[3] * m[3])  # engine.hpp's norm, term for term
        return Reading(self._last, m, self._last)

    def errors(self, times: Any) -> NDArray[np.float64]:
        """``error`` for a run of sample times at once, as (K, 8) = left | right quaternions: the same
        random draws in the same order as K calls (vectorised for the compiled loop). Every time must
        have a sample due (times spaced by at least the IMU period)."""
        t = np.asarray(times, dtype=np.float64)
        kt = np.floor(t * self._clock.rate + 1e-9)
        if len(kt) and (kt[0] < self._clock.k or np.any(np.diff(kt) < 1)):
            raise ValueError("Imu.errors: every time needs a new sample (spacing >= the IMU period)")
        if len(kt):
            self._clock.k = int(kt[-1]) + 1
            self._last = float(kt[-1] / self._clock.rate)
        tk = kt / self._clock.rate
        n = self.rng.normal(0.0, self.noise, (len(t), 3)) if self.noise > 0 else np.zeros((len(t), 3))
        drift = np.zeros((len(t), 3))
        drift[:, 2] = self.yaw_drift * tk + self.yaw_offset
        return np.hstack([quat_exp_rows(drift), quat_exp_rows(n)])

    def error(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The sample due at time t as its error quaternions (left = yaw drift, right = noise), so that
        the reading is left * q_true * right; consumes the same random draws as ``read``. The compiled
        control loop applies them itself."""
        tk = self._clock.due(float(t))
        if tk is None:
            return None
        self._last = tk
        n = self.rng.normal(0.0, self.noise, 3) if self.noise > 0 else np.zeros(3)
        # the row-wise exp of ``errors`` (NumPy's sin/cos), so that one sample equals the batched one bit for bit
        rows = quat_exp_rows(np.array([[0.0, 0.0, self.yaw_drift * tk + self.yaw_offset], n]))
        return rows[0], rows[1]


@dataclass
class Camera:
    """Overhead camera for the centre's x, y. rate [Hz] > 0, noise [m] >= 0 (std per axis),
    latency [s] >= 0, dropout in [0, 1): probability that a capture is lost; rng: the caller's Generator
    (split into a dropout and a noise sub-stream)."""

    rng: np.random.Generator
    rate: float = 30.0
    noise: float = 0.0
    latency: float = 0.0
    dropout: float = 0.0
    blackouts: tuple[tuple[float, float], ...] = ()  # [s] (start, end): every capture inside is lost
    _clock: _Clock = field(init=False, repr=False)
    _queue: deque[Reading] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.rng, np.random.Generator):
            raise v.ConfigError(f"camera.rng = {self.rng!r} must be a numpy.random.Generator (seeded by the caller)")
        self._clock = _Clock(self.rate, "camera.rate")
        self.rate = self._clock.rate
        self.noise = v.nonneg(self.noise, "camera.noise", unit="m")
        self.latency = v.nonneg(self.latency, "camera.latency", unit="s")
        self.dropout = v.in_range(self.dropout, "camera.dropout", 0.0, 1.0, hi_open=True)
        self._queue = deque()
        self._drop_rng, self._noise_rng = self.rng.spawn(2)
        self._drawn = 0

    def draws(self, n: int) -> tuple[NDArray[np.uint8], NDArray[np.float64]]:
        """The random part of the next n captures at once: lost (n,) 0/1 and noise (n, 2) [m]; the same
        numbers as n captures by ``read`` (for the compiled loop)."""
        u = self._drop_rng.random(n)
        noise = self._noise_rng.normal(0.0, self.noise, (n, 2)) if self.noise > 0 else np.zeros((n, 2))
        lost = u < self.dropout
        tk = (self._drawn + np.arange(n, dtype=np.float64)) / self._clock.rate
        for start, end in self.blackouts:
            lost |= (tk >= start) & (tk < end)
        self._drawn += n
        return lost.astype(np.uint8), noise

    def work_due(self, t: float) -> bool:
        """Whether the camera has something to do at time t [s]: a capture or a delivery."""
        return (math.floor(t * self._clock.rate + 1e-9) >= self._clock.k
                or bool(self._queue and self._queue[0].received <= t + 1e-12))

    def read(self, t: float, true_position: Any) -> Reading | None:
        """Capture (if one is due at t) the true position (x, y[, z]) [m]; return the newest capture
        whose delivery time is <= t and that was not returned before, or None.

        With latency > 0 the truth passed at capture time is what is delivered later, so call this
        at least at the camera rate."""
        t = float(t)
        tk = self._clock.due(t)
        if tk is not None:
            p = np.asarray(true_position, dtype=np.float64)[:2]
            lost = float(self._drop_rng.random()) < self.dropout
            lost = lost or any(start <= tk < end for start, end in self.blackouts)
            n = self._noise_rng.normal(0.0, self.noise, 2) if self.noise > 0 else np.zeros(2)
            if not lost:
                self._queue.append(Reading(tk, p + n, tk + self.latency))
        out = None
        while self._queue and self._queue[0].received <= t + 1e-12:
            out = self._queue.popleft()
        return out


@dataclass(frozen=True)
class SensorConfig:
    """Sensor figures of the prototype (Sec. 2.2): a 9-axis IMU on a serial port and overhead cameras.

    imu_rate [Hz], imu_noise [rad] (std per axis), imu_yaw_drift [rad/s]; camera_rate [Hz],
    camera_noise [m] (std per axis), camera_latency [s], camera_dropout [-] (probability per frame).
    """

    # defaults: [sensors] of the packaged echinus/data/defaults.toml (the one source)
    imu_rate: float = D.SENSORS["imu_rate"]
    imu_noise: float = math.radians(D.SENSORS["imu_noise_deg"])
    imu_yaw_drift: float = math.radians(D.SENSORS["imu_yaw_drift_deg_per_min"]) / 60.0
    camera_rate: float = D.SENSORS["camera_rate"]
    camera_noise: float = D.SENSORS["camera_noise"]
    camera_latency: float = D.SENSORS["camera_latency"]
    camera_dropout: float = D.SENSORS["camera_dropout"]

    def __post_init__(self) -> None:
        v.positive(self.imu_rate, "imu_rate", unit="Hz")
        v.nonneg(self.imu_noise, "imu_noise", unit="rad")
        v.finite(self.imu_yaw_drift, "imu_yaw_drift")
        v.positive(self.camera_rate, "camera_rate", unit="Hz")
        v.nonneg(self.camera_noise, "camera_noise", unit="m")
        v.nonneg(self.camera_latency, "camera_latency", unit="s")
        v.in_range(self.camera_dropout, "camera_dropout", 0.0, 1.0, hi_open=True)

    @classmethod
    def ideal(cls) -> SensorConfig:
        """Perfect, instantaneous sensors (the nominal model used for open-loop gait generation)."""
        return cls(imu_noise=0.0, imu_yaw_drift=0.0, camera_noise=0.0, camera_latency=0.0, camera_dropout=0.0)

    def scaled(self, k: float) -> SensorConfig:
        """Noise, drift and dropout multiplied by k (rates and latency unchanged)."""
        return SensorConfig(self.imu_rate, self.imu_noise * k, self.imu_yaw_drift * k, self.camera_rate,
                            self.camera_noise * k, self.camera_latency, min(0.5, self.camera_dropout * k))

    def build(self, seed: int) -> tuple[Imu, Camera]:
        rng = np.random.default_rng([0x53454E53, int(seed)])
        imu_rng, cam_rng = rng.spawn(2)
        return (Imu(imu_rng, self.imu_rate, self.imu_noise, self.imu_yaw_drift),
                Camera(cam_rng, self.camera_rate, self.camera_noise, self.camera_latency, self.camera_dropout))

    def to_dict(self) -> dict[str, float]:
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, table: dict[str, Any], source: str | None = None) -> SensorConfig:
        v.known_keys(table, set(cls.__dataclass_fields__), "sensors", source)
        vals = {k: v.finite(x, f"sensors.{k}", source) for k, x in table.items()}
        try:
            return cls(**vals)
        except v.ConfigError as e:
            raise v.ConfigError(f"{source}: sensors.{e}" if source else str(e)) from None
