"""The fit problem of ``echinus calibrate`` (docs/calibration.md): the parameters and the multiple-shooting
residual.

Multiple shooting: every window (calibration.logs) is simulated from its measured start with the
recorded commands; the residual is the predicted minus the recorded attitude (IMU, [rad] / SIGMA_ATT)
and position (camera, [m] / SIGMA_POS) at the window's samples. The parameter vector theta is

    [ln(mu_s / mu_s0), ln(k_n / k_n0), g_1 - 1 .. g_N - 1, yaw0 [rad], yaw_rate [rad/s]]

(c_n moves with k_n at fixed restitution, k_s with k_n at a fixed ratio; the yaw terms align the
IMU's heading to the camera's frame). Restitution and the k_s ratio are assessed at the optimum
(their Jacobian columns) and fitted only where identifiable. Every population (a CMA-ES generation,
a finite-difference Jacobian) is simulated at once on ``BatchWorld`` (all cores).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from echinus.calibration.logs import RunLog, Window, integrate_legs, measured_start
from echinus.model.contact import ContactParams, damping_ratio_from_restitution
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim.model_table import gained_world
from echinus.sim.world import BatchWorld
from echinus.util.quat import quat_exp, quat_mul, quat_to_matrix

SIGMA_ATT = math.radians(1.0)  # [rad] residual unit for attitude (the prototype IMU's noise)


SIGMA_POS = 0.01  # [m] residual unit for camera positions


ATT_EVERY = 5  # attitude samples used: every 5th tick of a window


SETTLE = 0.2  # [s] legs held before a window, so the re-initialised robot rests on its feet first


RESTITUTION0 = 0.3  # the nominal contact's restitution (model/contact.py)


START_SIGMA = math.radians(0.5)  # [rad] start tilt error assumed by the sensitivity screen (rest-phase IMU line)


FLIP = math.radians(5.0)  # [rad] attitude change between start tilts -START_SIGMA..+START_SIGMA that marks a flip


# -------------------------------------------------------------------------- parameters
@dataclass
class Params:
    """The physical values a theta stands for."""

    mu_s: float
    k_n: float
    gains: NDArray[np.float64]
    yaw0: float  # [rad]
    yaw_rate: float  # [rad/s]
    restitution: float = RESTITUTION0
    k_s_ratio: float = 1.0  # k_s / (k_s0 k_n / k_n0)

    def contact(self, c0: ContactParams) -> ContactParams:
        f = self.k_n / c0.k_n
        z = damping_ratio_from_restitution(self.restitution) / damping_ratio_from_restitution(RESTITUTION0)
        return ContactParams(k_n=self.k_n, c_n=c0.c_n * math.sqrt(f) * z, k_s=c0.k_s * f * self.k_s_ratio,
                             c_s=c0.c_s * math.sqrt(f) * z, mu_s=self.mu_s)


def decode(theta: NDArray[np.float64], c0: ContactParams, n: int) -> Params:
    """theta = fit block (n + 4) [+ ln(e / e0), ln(k_s ratio)]."""
    th = np.asarray(theta, dtype=np.float64)
    e = RESTITUTION0 * math.exp(th[n + 4]) if len(th) > n + 4 else RESTITUTION0
    ks = math.exp(th[n + 5]) if len(th) > n + 5 else 1.0
    return Params(c0.mu_s * math.exp(th[0]), c0.k_n * math.exp(th[1]), 1.0 + th[2:2 + n], float(th[2 + n]),
                  float(th[3 + n]), min(e, 0.99), ks)


def param_names(n: int, extra: bool = False) -> list[str]:
    return (["mu_s", "k_n"] + [f"leg_gain_{i}" for i in range(n)] + ["imu_yaw_offset", "imu_yaw_rate"]
            + (["restitution", "k_s_ratio"] if extra else []))


def value_of(p: Params, name: str) -> float:
    """The physical value of parameter ``name`` (a name of ``param_names``) in ``p``."""
    if name.startswith("leg_gain_"):
        return float(p.gains[int(name[9:])])
    return float({"mu_s": p.mu_s, "k_n": p.k_n, "imu_yaw_offset": p.yaw0, "imu_yaw_rate": p.yaw_rate,
                  "restitution": p.restitution, "k_s_ratio": p.k_s_ratio}[name])


# -------------------------------------------------------------------------- the residual
@dataclass
class Problem:
    """Runs, windows and the sample indices of the residual (fixed, so the residual has a fixed size)."""

    logs: list[RunLog]
    windows: list[Window]
    contact0: ContactParams
    threads: int = 0
    dropped: int = 0  # windows left out by the start-sensitivity screen (calibration.report.calibrate)
    still_xy: bool = False  # camera start from the frames of the rest phase only (calibration.logs.measured_start)
    settle_s: float = SETTLE  # [s] legs held before each window (0: the window starts from the start state itself)

    def __post_init__(self) -> None:
        self.robot = self.logs[0].robot
        self.n = self.robot.n_legs
        self.att_k = [np.arange(ATT_EVERY - 1, w.length, ATT_EVERY) for w in self.windows]
        self.cam_k: list[NDArray[np.int64]] = []
        self.cam_rows: list[NDArray[np.int64]] = []
        for w in self.windows:
            log = self.logs[w.run]
            t0 = w.start * log.tick
            rows = np.flatnonzero(np.isfinite(log.camera_time) & (log.camera_time > t0 + log.tick)
                                  & (log.camera_time <= t0 + w.length * log.tick))
            self.cam_rows.append(rows)
            self.cam_k.append(np.round((log.camera_time[rows] - t0) / log.tick).astype(np.int64) - 1)
        self.starts = [measured_start(self.logs[w.run], w, self.still_xy) for w in self.windows]
        # the ground under each window's measured start (a bisection on the terrain: once, not per simulation)
        self.ground = [self._ground(self.logs[w.run].terrain, xy) for w, (_, xy) in zip(self.windows, self.starts,
                                                                                       strict=True)]
        self.sim_seconds = sum(w.length * self.logs[w.run].tick for w in self.windows)

    @staticmethod
    def _ground(terrain: Terrain, xy: NDArray[np.float64]) -> float:
        return terrain.ground_height(float(xy[0]), float(xy[1])) if len(terrain) else 0.0

    def start_attitude(self, j: int, tilt: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """Window j's start attitude (IMU frame): the measured one, tilted by ``tilt`` (x, y) [rad] about
        the world axes where given (``calibrate --fit-starts``: the start as a nuisance parameter)."""
        q = self.starts[j][0]
        return q if tilt is None else quat_mul(quat_exp(np.array([tilt[0], tilt[1], 0.0])), q)

    def start_xy(self, j: int, start: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """Window j's start x, y [m]: the measured one (camera frames), moved by ``start[2:4]`` [m] where
        given (``calibrate --fit-starts``: the camera's averaged start as a nuisance too)."""
        xy = self.starts[j][1]
        return xy if start is None or len(start) < 4 else xy + np.asarray(start[2:4])

    def window_start(self, j: int, legs: NDArray[np.float64], q: NDArray[np.float64],
                     contact: ContactParams) -> tuple[NDArray[np.float64], float]:
        """Window j's leg lengths and centre height at its start: the legs integrated from the commands, the
        rest height on the ground under the measured start (studies/calibration_bias.py puts the truth here)."""
        return legs, _rest_height(self.robot, q, legs, self.ground[j], contact.k_n)

    def simulate(self, params: list[Params], tilts: NDArray[np.float64] | None = None,
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Every window for every parameter set at once: (positions (P, W, L + 1, 3), orientations
        (P, W, L + 1, 4)): index 0 after the settling (SETTLE, legs held), then after each tick.
        ``tilts`` (P, W, 2 or 4): start tilts [rad] (and x-y shifts [m]) per parameter set and window
        (``start_attitude``, ``start_xy``)."""
        W, L = len(self.windows), max(w.length for w in self.windows)
        settle = int(round(self.settle_s / self.logs[0].tick))
        legs = [integrate_legs(self.logs[r], np.array([p.gains for p in params]),
                               [w.start for w in self.windows if w.run == r]) for r in range(len(self.logs))]
        worlds, cmds = [], np.zeros((len(params) * W, L, self.n))
        seen = [0] * len(self.logs)
        order = []
        for w in self.windows:
            order.append(seen[w.run])
            seen[w.run] += 1
        for i, p in enumerate(params):
            contact = p.contact(self.contact0)
            base = gained_world(self.robot, self.logs[0].terrain, contact, p.gains, self.logs[0].dt)
            for j, w in enumerate(self.windows):
                log = self.logs[w.run]
                q_imu = self.start_attitude(j, None if tilts is None else tilts[i, j])
                xy = self.start_xy(j, None if tilts is None else tilts[i, j])
                q = quat_mul(_qz(-(p.yaw0 + p.yaw_rate * w.start * log.tick)), q_imu)
                lg, z = self.window_start(j, legs[w.run][i, order[j]], q, contact)
                wd = base.copy()
                wd.reset((xy[0], xy[1], z), q, lg)
                worlds.append(wd)
                cmds[i * W + j, :w.length] = log.commands[w.start:w.start + w.length]
        batch = BatchWorld(worlds, threads=self.threads)
        steps = int(round(self.logs[0].tick / self.logs[0].dt))
        if settle:
            batch.step(np.zeros(self.n), steps * settle)
        pos, ori = np.empty((len(worlds), L + 1, 3)), np.empty((len(worlds), L + 1, 4))
        pos[:, 0], ori[:, 0] = batch.positions(), batch.orientations()
        for k in range(L):
            batch.step(cmds[:, k], steps)
            pos[:, k + 1], ori[:, k + 1] = batch.positions(), batch.orientations()
        return pos.reshape(len(params), W, L + 1, 3), ori.reshape(len(params), W, L + 1, 4)

    def start_sensitive(self, params: Params, sigma: float = START_SIGMA) -> NDArray[np.bool_]:
        """Per window: True where the prediction with ``params`` changes its attitude by more than FLIP
        at some sample when the start is tilted by +-``sigma`` [rad] about the world x or y axis, i.e.
        where the robot tips or not on the start's measurement error. Such a window's residual says
        more about that error than about the parameters, and a fit to it trades k_n, restitution and
        k_s for it (docs/calibration.md)."""
        base = self.starts
        _, o0 = self.simulate([params])
        d0 = [quat_mul(conj(o0[0, j, 0]), o0[0, j, 1:w.length + 1]) for j, w in enumerate(self.windows)]
        flip = np.zeros(len(self.windows), dtype=bool)
        try:
            for axis in ((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0)):
                tilt = quat_exp(sigma * np.array(axis))
                self.starts = [(quat_mul(tilt, q), xy) for q, xy in base]
                _, o = self.simulate([params])
                for j, w in enumerate(self.windows):
                    d = quat_mul(conj(o[0, j, 0]), o[0, j, 1:w.length + 1])
                    flip[j] |= bool(np.max(np.linalg.norm(rotvec_between(d0[j], d), axis=1)) > FLIP)
        finally:
            self.starts = base
        return flip

    def residuals(self, params: list[Params], tilts: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """(P, M) residuals, in units of SIGMA_ATT and SIGMA_POS: the attitude change since the window's
        start (body frame, so the IMU's start error and yaw reference cancel) and the camera position
        change, predicted minus recorded. ``tilts`` (P, W, 2 or 4): corrected starts (``start_attitude``,
        ``start_xy``), used for the simulation and as the reference of the recorded change alike. Sets
        ``row_window``: the window of each residual row."""
        pos, ori = self.simulate(params, tilts)
        out = []
        for i in range(len(params)):
            parts, owner = [], []
            for j, w in enumerate(self.windows):
                log = self.logs[w.run]
                k = self.att_k[j]
                rows = w.start + k + 1  # the reading at the next tick's start sees the state after tick k
                ok = rows < log.ticks
                q0m = self.start_attitude(j, None if tilts is None else tilts[i, j])
                xy0 = self.start_xy(j, None if tilts is None else tilts[i, j])
                d_meas = quat_mul(conj(q0m), log.imu[rows[ok]])
                d_pred = quat_mul(conj(ori[i, j, 0]), ori[i, j, k[ok] + 1])
                parts.append(rotvec_between(d_pred, d_meas).ravel() / SIGMA_ATT)
                kc, rc = self.cam_k[j], self.cam_rows[j]
                parts.append(((pos[i, j, kc + 1, :2] - pos[i, j, :1, :2]) - (log.camera[rc] - xy0)).ravel()
                             / SIGMA_POS)
                owner.append(np.full(len(parts[-1]) + len(parts[-2]), j))
            out.append(np.concatenate(parts))
            self.row_window = np.concatenate(owner)
        return np.array(out)


def _qz(yaw: float) -> NDArray[np.float64]:
    return np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])


def conj(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """The conjugate (inverse of a unit quaternion), rows (w, x, y, z)."""
    return np.asarray(q * np.array([1.0, -1.0, -1.0, -1.0]))


def rotvec_between(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Body-frame rotation vectors [rad] taking rows of a to rows of b (small-angle: 2 x vector part)."""
    d = quat_mul(conj(a), b)
    d *= np.where(d[:, :1] < 0, -1.0, 1.0)
    return np.asarray(2.0 * d[:, 1:])


def _rest_height(robot: RobotSpec, q: NDArray[np.float64], legs: NDArray[np.float64], ground: float,
                 k_n: float) -> float:
    """Centre height [m] with the lowest foot on the ground (at height ``ground``), sunk by its share of
    the weight."""
    R, u = quat_to_matrix(q), robot.leg_directions
    dz = u[:, 0] * R[2, 0] + u[:, 1] * R[2, 1] + u[:, 2] * R[2, 2]  # (u @ R.T)[:, 2] without BLAS: same bits anywhere
    low = float(np.max(-dz * (legs - robot.foot_radius))) + robot.foot_radius
    return ground + low - robot.mass * 9.81 / (3.0 * k_n)


__all__ = ["Params", "Problem", "conj", "decode", "param_names", "rotvec_between", "value_of"]
