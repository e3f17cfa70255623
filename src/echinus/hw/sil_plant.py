"""The SIL plant: the robot's firmware on simavr between a controller's leg commands and the simulated legs.

``SilPlant`` is a ``echinus.sim.plant.Plant``: ``step(leg_speeds, n)`` streams the speeds to the chip as
LEGS frames (protocol 5, docs/protocol.md; a new command as soon as the last frame is off the wire, a
held one again every 1/``rate`` s, as the bridge's ``run_legs`` streams a real robot), and the chip's
pins (PWM duty x direction, read back by firmware/sil/harness.c) are the leg speeds of each plant step.
What the firmware adds to an ideal plant is what the robot's would: the frame's 2.86 ms on the UART
before the chip acts, the speed quantised to 1/799 of full duty (PWM counts) and its end-of-stroke
cut-off. The body, terrain, faults and pushes are the echinus simulator's (``plant``, default the
nominal one).

This is the SIL plant that a controller of its own drives (``replay --plant sil`` streams a gait the
same way, echinus.hw.leg_stream.replay_sil); ``run --plant sil`` instead runs the firmware's own gait
law as the loop's Drive (echinus.hw.sil.run_sil).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.hw import wire as P
from echinus.hw.firmware import Firmware
from echinus.hw.sil import SilRobot
from echinus.model.robot import RobotSpec
from echinus.sim.plant import check_step
from echinus.sim.world import State
from echinus.util.validation import ConfigError

WIRE = (7 + P.LEGS_LEN) * 10 / 115200  # [s] a LEGS frame on the 115200 baud 8N1 line: 2.86 ms
SETTLE = 0.01  # [s] the chip runs alone at reset: its boot (~5 ms) and the STOP frame's 0.6 ms on the wire


class SilPlant:
    """The firmware in the loop as a plant (module doc). ``plant``: the simulator under it (a World or
    SimPlant; default ``make_plant("nominal", seed=seed)``); ``firmware``: a fresh ``Firmware`` (default:
    the built one, closed by ``close``); ``rate`` [Hz]: how often a held command is sent again (at most
    100, the law's rate; the chip stops a stream silent for 200 ms). Use as a context manager."""

    kind = "sil"
    noise_scale = 1.0

    def __init__(self, plant: Any = None, firmware: Firmware | None = None, seed: int = 0,
                 rate: float = 100.0) -> None:
        from echinus.sim.plants import make_plant

        self.plant = plant if plant is not None else make_plant("nominal", seed=seed)
        if self.plant.robot.n_legs != P.N_LEGS:
            raise ConfigError(f"robot has {self.plant.robot.n_legs} legs; the firmware drives {P.N_LEGS}")
        if not 0 < rate <= 100.0:
            raise ConfigError(f"rate = {rate!r} Hz is outside the allowed range (0, 100] (the law's rate)")
        self._own = firmware is None
        self.firmware = firmware if firmware is not None else Firmware()
        self.sil = SilRobot(self.plant, self.firmware, None)  # no IMU: mode legs does not read it
        self._every = max(1, int(round(1.0 / (rate * self.plant.dt))))  # steps between frames of a held command
        self._gap = max(1, math.ceil(WIRE / self.plant.dt))  # steps a frame takes on the wire
        self._seq = 0  # frames sent (the header's seq and the stream's stream_seq, wrapped)
        self.last: NDArray[np.float64] = np.zeros(P.N_LEGS)  # the speeds the pins gave at the last step [m/s]
        self._since = self._every  # steps since the last LEGS frame
        self._sent: NDArray[np.float64] | None = None  # the speeds it carried [m/s]
        self.firmware.run_for(SETTLE)  # the chip boots (the plant held)

    # ------------------------------------------------------------------ the Plant protocol
    @property
    def robot(self) -> RobotSpec:
        return self.plant.robot

    @property
    def dt(self) -> float:
        return float(self.plant.dt)

    @property
    def terrain(self) -> Any:
        return getattr(self.plant, "terrain", None)

    @property
    def state(self) -> State:
        return self.plant.state

    @property
    def time(self) -> float:
        return self.sil.time

    def reset(self, position: Sequence[float] | None = None, orientation: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
              leg_lengths: Sequence[float] | NDArray[np.float64] | None = None,
              velocity: Sequence[float] = (0.0, 0.0, 0.0),
              angular_velocity: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """The simulator's reset (its checks, sim/plant.py), then STOP to the chip: the legs stop and the
        next LEGS frame starts a new stream; the chip runs SETTLE alone to take it. It is not restarted
        (nor its leg-length estimate, which assumes the legs it drove: a reset to other leg_lengths moves
        its end-of-stroke cut-off)."""
        self.sil.reset(position=position, orientation=orientation, leg_lengths=leg_lengths, velocity=velocity,
                       angular_velocity=angular_velocity)
        self.sil.send(P.stop_frame(self._seq & 0xFF))
        self._seq = 0
        # the chip alone (the plant held) until it has booted and taken the STOP: time 0 finds it idle
        self.firmware.run_for(SETTLE)
        self.sil.receive()
        self._since, self._sent = self._every, None  # the first command goes at once

    def step(self, leg_speeds: Sequence[float] | NDArray[np.float64], n: int = 1) -> None:
        """n plant steps of dt with leg_speeds [m/s] (clamped to +-leg_speed) streamed to the chip."""
        u, n = check_step(self.robot.n_legs, leg_speeds, n)
        s = self.robot.leg_speed
        u = np.clip(u, -s, s)
        done = 0
        while done < n:
            # a new command goes as soon as the last frame is off the wire; a held one again every 1/rate
            changed = self._sent is None or not np.array_equal(u, self._sent)
            if (changed and self._since >= self._gap) or self._since >= self._every:
                self._seq += 1
                self.sil.send(P.legs_frame(self._seq & 0xFF, self._seq & 0xFFFF, u, s))
                self._sent, self._since, changed = u, 0, False
            due = (self._gap if changed else self._every) - self._since  # steps to the next frame
            k = min(max(due, 1), n - done)
            self.last = self.sil.tick(None, k)
            self._since += k
            done += k
        self.sil.receive()  # telemetry, not read here: drained so that the chip's TX ring never fills

    def set_leg_fault(self, leg: int, factor: float, force_limit: float) -> None:
        """A fault of the leg itself (the motor or the mechanics, not the chip): the simulator's."""
        self.plant.set_leg_fault(leg, factor, force_limit)

    def set_external_wrench(self, force: Sequence[float] = (0, 0, 0), torque: Sequence[float] = (0, 0, 0)) -> None:
        self.plant.set_external_wrench(force, torque)

    def apply_impulse(self, impulse: Sequence[float], angular_impulse: Sequence[float] = (0, 0, 0)) -> None:
        self.plant.apply_impulse(impulse, angular_impulse)

    # ------------------------------------------------------------------ the firmware
    def close(self) -> None:
        if self._own:
            self.firmware.close()

    def __enter__(self) -> SilPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"SilPlant({self.plant!r}, firmware={self.firmware.elf})"


__all__ = ["SilPlant"]
