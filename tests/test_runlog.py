"""echinus.hw.runlog: a bridged robot run as the run folder `echinus calibrate` reads. Clock fits and the
telemetry grid on synthetic records (offset, drift, delays, gaps, a silent IMU), the bad-log errors, and
end to end: the real firmware in simavr driven by the host bridge in lock step on the robot's simulated
clock (deterministic), recorded, compared with the simulator's true state, and calibrated (skips without
avr-gcc or libsimavr)."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

import echinus as ec
from echinus.calibration.logs import choose_windows, integrate_legs, load_run
from echinus.calibration.problem import Params, Problem
from echinus.control.gait import GaitParams
from echinus.control.routes import Route
from echinus.eval.runs import RunConfig
from echinus.hw import runlog
from echinus.hw.bridge import BridgeResult
from echinus.util.files import read_csv, write_csv
from echinus.util.quat import quat_angle, quat_exp

ROOT = pathlib.Path(__file__).resolve().parents[1]
SPEC = ec.RobotSpec.paper12()
A_R, B_R = 3.0, 2e-3  # host = A_R + (1 + B_R) robot + delay: 3 s apart, a 0.2 % fast resonator
A_S, B_S = -40.0, -1e-4  # source clock = A_S + (1 + B_S) robot


def _host(tau: np.ndarray, delay: np.ndarray) -> np.ndarray:
    return A_R + (1.0 + B_R) * tau + delay


def test_clock_line_finds_offset_and_drift_below_every_sample() -> None:
    rng = np.random.default_rng(3)
    tau = 0.5 + 0.02 * np.arange(3000)  # 60 s of 50 Hz frames
    delay = rng.exponential(0.005, len(tau))  # serial + host polling: >= 0, mean 5 ms
    a, b = runlog.clock_line(tau, _host(tau, delay))
    # 250 frames per 5 s chunk: the least delay of each is ~0.02 ms, so the line is within 0.1 ms
    assert abs(b - B_R) < 1e-5 and abs(a - A_R) < 1e-4
    assert np.all(a + (1.0 + b) * tau <= _host(tau, delay) + 1e-12)  # no sample arrives before it was sent
    a0, b0 = runlog.clock_line(tau[:200], _host(tau[:200], delay[:200]))  # 4 s: too short for a drift
    assert b0 == 0.0 and a0 == pytest.approx(float(np.min(_host(tau[:200], delay[:200]) - tau[:200])))


def _synthetic(rng: np.random.Generator, drop: frozenset[int] = frozenset(), silent: frozenset[int] = frozenset(),
               latency: float = 0.05) -> tuple[list[dict], np.ndarray, np.ndarray, np.ndarray]:
    """20 s of telemetry (frames j at robot time 0.5 + 0.02 j; duty +-1 / 0 in a pattern; attitude a slow
    tilt) with frames ``drop`` lost and ``silent`` reporting IMU_SILENT; camera captures at 30 Hz on the
    robot clock stamped by a source clock, sent ``latency`` later. Returns (telemetry, positions rows
    (host, source t, x, y), the true capture times [robot s], the true attitudes per frame)."""
    n = 1000
    tau = 0.5 + 0.02 * np.arange(n)
    host = _host(tau, rng.exponential(0.004, n))
    q = np.array([quat_exp([0.01 * math.sin(0.3 * t), 0.0, 0.0]) for t in tau])
    tel = []
    for j in range(n):
        if j in drop:
            continue
        duty = [float(((j // 25 + i) % 3) - 1) for i in range(12)]
        tel.append({"time_ms": int(round(tau[j] * 1000)), "host_time": float(host[j]), "attitude": q[j].tolist(),
                    "duty": duty, "heading": 0.1, "mode": "run", "leg_extension_m": [0.01] * 12,
                    "faults": ["imu_silent"] if j in silent else []})
    cap = 0.6 + np.arange(560) / 30.0
    src = A_S + (1.0 + B_S) * cap
    arrive = _host(cap + latency, rng.exponential(0.003, len(cap)))
    pos = np.column_stack([arrive, src, 0.01 * cap, np.zeros_like(cap)])
    return tel, pos, cap, q


def test_robot_log_grid_gaps_and_camera_times() -> None:
    rng = np.random.default_rng(5)
    tel, pos, cap, q = _synthetic(rng, drop=frozenset({100, 101, *range(300, 310)}),
                                   silent=frozenset({500}))
    cols, info = runlog.robot_log(tel, pos, SPEC, camera_latency=0.05)
    rows = info["rows"]
    # 10 ms log ticks on 20 ms frames: log tick 2j starts at frame j
    assert info["tick_s"] == 0.01 and info["telemetry_period_s"] == 0.02 and rows == 1999 and len(cols["t"]) == rows
    np.testing.assert_allclose(cols["t"][:3], [0.01, 0.02, 0.03])
    # attitude: the newest frame at the tick's start; duty: the newest at its start + 10 ms (a duty first
    # reported by frame j was set in the 20 ms before it, so it is taken from 10 ms before it)
    np.testing.assert_allclose(cols["imu_quat"][100], q[50], atol=1e-12)
    np.testing.assert_allclose(cols["imu_quat"][101], q[50], atol=1e-12)
    np.testing.assert_array_equal(cols["cmd"][100], np.array(tel[50]["duty"]) * SPEC.leg_speed)
    np.testing.assert_array_equal(cols["cmd"][101], np.array(tel[51]["duty"]) * SPEC.leg_speed)
    # 2 lost frames are bridged by the frame before (log ticks 200-203 hold frame 99's attitude) ...
    np.testing.assert_allclose(cols["imu_quat"][203], q[99], atol=1e-12)
    # ... 10 lost frames leave no attitude once the newest frame (299, at tick 598) is more than MAX_HOLD
    # periods old (ticks 605-619), and a frame that reports a silent IMU has none (ticks 1000-1001)
    nan = np.flatnonzero(np.isnan(cols["imu_quat"][:, 0]))
    np.testing.assert_array_equal(nan, [*range(598 + 2 * runlog.MAX_HOLD + 1, 620), 1000, 1001])
    assert info["held_rows"] == 3 + 19 and info["rows_without_attitude"] == 17
    assert np.all(np.isfinite(cols["cmd"]))  # the duty is held across every gap
    # camera: capture times on the robot clock (log time 0 = frame 0 at 0.5 s) within 0.2 ms (the 50 ms
    # latency is taken off on the host's clock, 0.2 % fast: 0.1 ms; the least delays ~0.02 ms), each
    # frame in the first row whose tick starts after it arrived
    have = np.flatnonzero(np.isfinite(cols["camera_t"]))
    assert info["camera_rows"] == len(have) == len(cap)
    np.testing.assert_allclose(np.sort(cols["camera_t"][have]) + 0.5, cap, atol=2e-4)
    arrive_robot = (pos[:, 0] - A_R) / (1.0 + B_R)
    start = 0.5 + have * 0.01
    assert np.all(start + 1e-4 >= np.sort(arrive_robot)[: len(have)])


def _result(tel: list[dict], pos: np.ndarray) -> BridgeResult:
    return BridgeResult(pos[:, 0], pos[:, 2:4], np.zeros(len(pos)), tel, "timeout", 0.5, 0, 100, 0, pos[:, 1], 0.0)


def test_robot_folder_is_read_by_calibrate_and_windows_avoid_gaps(tmp_path: pathlib.Path) -> None:
    tel, pos, _, _ = _synthetic(np.random.default_rng(7), drop=frozenset(range(300, 320)))
    made = runlog.write_robot_run(tmp_path / "r", _result(tel, pos), SPEC, Route.line(2.0), GaitParams(),
                                  camera_latency=0.05)
    assert [p.name for p in made] == ["trajectory.csv", "summary.json", "telemetry.csv", "positions.csv"]
    summary = json.loads(made[1].read_text())
    assert summary["plant"] == "robot" and len(summary["config"]["robot"]["leg_directions"]) == 12
    log = load_run(tmp_path / "r")
    assert log.tick == pytest.approx(0.01) and log.ticks == 1999
    # the legs start where the firmware's estimate says (10 mm out), not retracted
    np.testing.assert_allclose(log.leg_start, SPEC.leg_length_min + 0.01, atol=1e-9)
    np.testing.assert_allclose(integrate_legs(log, np.ones((1, 12)), [0])[0, 0], SPEC.leg_length_min + 0.01, atol=1e-9)
    gap = np.flatnonzero(np.isnan(log.imu[:, 0]))
    assert len(gap) == 2 * 20 - (2 * runlog.MAX_HOLD - 1)  # ticks 605-639: the newest frame > MAX_HOLD periods old
    ws = choose_windows([log], 2.0, 40)
    assert ws and any(w.start > gap[-1] for w in ws) and any(w.start + w.length < gap[0] for w in ws)
    for w in ws:  # no window over the gap; the rest phase before one stops at it
        assert not np.any((gap >= w.start) & (gap <= w.start + w.length))
    pb = Problem([log], ws, ec.ContactParams())
    assert all(np.all(np.isfinite(q)) and np.all(np.isfinite(xy)) for q, xy in pb.starts)
    assert np.all(np.isfinite(pb.residuals([Params(0.6, 2e4, np.ones(12), 0.0, 0.0)])))


def test_bad_robot_logs_are_named(tmp_path: pathlib.Path) -> None:
    tel, pos, _, _ = _synthetic(np.random.default_rng(9))
    with pytest.raises(ec.ConfigError, match="2 telemetry frames; a run log needs at least 3"):
        runlog.write_robot_run(tmp_path / "few", _result(tel[:2], pos), SPEC, Route.line(2.0), GaitParams())
    assert (tmp_path / "few" / "telemetry.csv").is_file() and not (tmp_path / "few" / "trajectory.csv").exists()
    with pytest.raises(ec.ConfigError, match="trajectory.csv: no such file"):
        load_run(tmp_path / "few")
    runlog.write_robot_run(tmp_path / "ok", _result(tel, pos), SPEC, Route.line(2.0), GaitParams())
    names, data = read_csv(tmp_path / "ok" / "trajectory.csv")
    col = {n: i for i, n in enumerate(names)}

    def variant(name: str, change: object) -> pathlib.Path:
        d = tmp_path / name
        d.mkdir()
        x = data.copy()
        change(x)  # type: ignore[operator]
        write_csv(d / "trajectory.csv", {n: x[:, i] for n, i in col.items()}, {})
        (d / "summary.json").write_text((tmp_path / "ok" / "summary.json").read_text())
        return d

    first = int(np.flatnonzero(np.isfinite(data[:, col["camera_t"]]))[0])

    def late(x: np.ndarray) -> None:
        x[first, col["camera_t"]] = x[first, col["t"]] + 1.0

    with pytest.raises(ec.ConfigError, match=rf"column 'camera_t' at row {first} is .* a frame cannot arrive"):
        load_run(variant("late", late))

    def blind(x: np.ndarray) -> None:
        x[:, [col[f"imu_quat_{i}"] for i in range(4)]] = np.nan

    with pytest.raises(ec.ConfigError, match="'imu_quat_0' is not finite at row 0 and in 1999 of 1999 rows"):
        load_run(variant("blind", blind))

    def no_time(x: np.ndarray) -> None:
        x[first, col["camera_t"]] = np.nan

    with pytest.raises(ec.ConfigError, match=rf"'camera_t' is not finite at row {first}, where camera_0 has a frame"):
        load_run(variant("no_time", no_time))


def test_robot_cli_checks_its_flags_before_opening_anything(tmp_path: pathlib.Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    from echinus.cli import main

    rc = main(["robot", "--port", str(tmp_path / "none"), "--position-source", "csv:" + str(tmp_path / "none.csv"),
               "--camera-latency", "-0.1", "--out", str(tmp_path / "o")])
    assert rc == 2 and "--camera-latency" in capsys.readouterr().err


class _LockStep:
    """The SIL robot (the real firmware in simavr on the nominal plant, as PtyRobot serves it) driven in
    lock step by the bridge: its serial port (``write``/``read``) and position feed (``poll``) are in
    process, ``time`` is the bridge's clock and ``sleep`` advances the robot by that much simulated time
    (whole 5 ms chunks, as PtyRobot's loop). No thread, pseudo-terminal, socket or wall clock: the run is
    the same to the last bit on every host and load. The feed sends what PtyRobot sends over UDP (the
    capture time and position rounded to 0.1 ms and 10 um) at camera_rate, latency after capture."""

    def __init__(self, elf: pathlib.Path, lib: pathlib.Path, seed: int, camera_rate: float = 30.0) -> None:
        from echinus.control.sensors import SensorConfig
        from echinus.hw import firmware as fwm
        from echinus.hw.sil import SilRobot
        from echinus.sim.plants import make_plant

        self.plant = make_plant("nominal", seed=seed)
        self.sensors = SensorConfig()
        imu, self.camera = self.sensors.build(seed)
        self.robot = SilRobot(self.plant, fwm.Firmware(elf, lib), imu)
        self.robot.reset(position=(0.0, 0.0, self.plant.robot.rest_height()))
        self.chunk = max(1, int(round(0.005 / self.plant.dt)))
        self.rate, self.next_cam = camera_rate, 0.0
        self.rx = bytearray()
        self.feed: list[tuple[float, float, float]] = []
        self.attitudes: list[tuple[float, float, float, float, float]] = []  # (t, w, x, y, z) true, at camera_rate

    def time(self) -> float:
        return self.robot.time

    def write(self, data: bytes) -> int:
        self.robot.firmware.write(0, bytes(data))
        return len(data)

    def read(self, n: int) -> bytes:
        out = bytes(self.rx[:n])
        del self.rx[:n]
        return out

    def poll(self) -> tuple[float, float, float] | None:  # UdpSource: the newest sample since the last call
        out = self.feed[-1] if self.feed else None
        self.feed.clear()
        return out

    def close(self) -> None:
        self.robot.firmware.close()

    def sleep(self, seconds: float) -> None:
        end = self.robot.time + seconds
        while self.robot.time < end:
            self.robot.step(self.chunk)
            self.rx += self.robot.firmware.read(0)
            t = self.robot.time
            if t >= self.next_cam:
                self.next_cam += 1.0 / self.rate
                st = self.robot.state
                self.attitudes.append((t, *(float(c) for c in st.orientation)))
                r = self.camera.read(t, st.position)
                if r is not None:
                    self.feed.append((float(f"{r.time:.4f}"), float(f"{r.value[0]:.5f}"), float(f"{r.value[1]:.5f}")))


def test_bridged_sil_run_is_recorded_true_to_the_robot_and_calibrates(
        tmp_path: pathlib.Path, firmware_build: tuple[pathlib.Path, pathlib.Path]) -> None:
    from echinus.cli import main
    from echinus.hw import bridge

    path = Route.line(2.0)
    robot = _LockStep(*firmware_build, seed=2)
    try:
        res = bridge.run_robot(robot, path, robot, timeout=14.0, clock=robot.time, sleep=robot.sleep)
        legs_true = robot.plant.state.leg_lengths.copy()
        truth_q = np.array(robot.attitudes)
        latency = robot.sensors.camera_latency
    finally:
        robot.close()
    out = tmp_path / "robot_run"
    runlog.write_robot_run(out, res, SPEC, path, GaitParams(), camera_latency=latency)
    info = json.loads((out / "summary.json").read_text())["robot_log"]
    # In lock step the run is deterministic (the same numbers on every run, measured twice): every 100 Hz
    # frame of the ~14 s is read, none lost to a full buffer (1399 measured).
    assert info["rows_without_attitude"] == 0 and info["telemetry_frames"] >= 1390
    log = load_run(out)
    # IMU column vs the simulator's true attitude at each tick's start (robot clock): the IMU's noise is
    # 0.5 deg per axis (0.87 deg RMS of the angle), the reading up to one 10 ms IMU period old. Measured
    # 1.07 deg; with the log's time axis shifted by 50 ms: 1.96 deg.
    tau0 = info["robot_clock_start_s"]

    def rms_att(shift: float) -> float:
        tk = tau0 + np.arange(log.ticks) * log.tick + shift
        j = np.clip(np.searchsorted(truth_q[:, 0], tk), 0, len(truth_q) - 1)
        ok = np.flatnonzero(np.abs(truth_q[j, 0] - tk) < 0.02)
        return math.degrees(float(np.sqrt(np.mean([quat_angle(log.imu[k], truth_q[j[k], 1:]) ** 2 for k in ok]))))

    assert rms_att(0.0) < 1.1 and rms_att(0.05) > rms_att(0.0) + 0.5
    # camera capture times vs the source's own stamps (in SIL, the robot's clock): the least delay of the
    # feed and the bridge's polling is taken as zero; in lock step every sample has the same delay,
    # measured 11.65 ms (the bridge's 2 ms polls run 5 ms chunks of the robot), spread 2e-8 s
    names, raw = read_csv(out / "positions.csv")
    have = np.isfinite(log.camera_time)
    placed = int(np.count_nonzero(have))  # a sample that arrived after the last telemetry frame has no row
    assert placed == info["camera_rows"] == info["camera_samples"]
    err = np.sort(log.camera_time[have] + tau0) - np.sort(raw[:, names.index("source_time")])[:placed]
    assert np.all(np.abs(err) < 0.012) and float(np.ptp(err)) < 1e-4  # 1e-4: the feed's 0.1 ms stamps
    # leg lengths integrated from the command column (protocol 5's 100 Hz frames) vs the true ones at the end:
    # measured 1.48 mm, the same on every run in lock step (before it the host's polling decided which frame a
    # switch was seen in: 2.8-5.3 mm over runs at 50 Hz, bound 8 mm). 2.5 mm: the 1.48 mm and less than two
    # more late switches (0.56 mm each: 10 ms at 5.6 cm/s).
    est = integrate_legs(log, np.ones((1, SPEC.n_legs)), [log.ticks - 1])[0, 0]
    assert float(np.max(np.abs(est - legs_true))) < 0.0025
    fit_dir = tmp_path / "fit"
    rc = main(["calibrate", str(out), "--out", str(fit_dir), "--windows", "4", "--window", "1.0", "--iterations", "1",
               "--quiet"])
    assert rc == 0
    fit = json.loads((fit_dir / "fit.json").read_text())
    assert fit["windows"] >= 3 and fit["cost"] <= fit["cost_nominal"] * (1 + 1e-9)
    model = RunConfig.from_toml(fit_dir / "model.toml").make_plant("nominal")  # as `echinus gait --config` reads it
    assert model.contact.mu_s == pytest.approx(fit["parameters"]["mu_s"]["value"])
