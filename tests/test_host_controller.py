"""The learned policy on the host (issue 25 item 1, issue 23 item 1 "on the host through the leg-command
frame"): hw.host_controller.HostController runs the tracker and PolicyLaw as a leg controller of
hw.leg_stream.run_legs. In lock step with the simulated plant it commands exactly what the simulated loop's
reference commands; through the real bridge on the SIL robot (the firmware on simavr, LEGS frames on a
pseudo-terminal, positions over UDP) it rolls to the end of a line as the same policy does on the simulated
plant. Skips the SIL part without avr-gcc, libsimavr or pyserial."""

from __future__ import annotations

import pathlib
import time
from importlib import resources

import numpy as np
import pytest

from echinus.control.controller import ClosedLoopController
from echinus.control.engine import build_sensors, tick_steps
from echinus.control.law_files import load_policy
from echinus.control.loop import run_closed_loop
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.control.yaw_align import YawAlignParams
from echinus.hw import wire as P
from echinus.hw.host_controller import HostController
from echinus.hw.leg_stream import StreamState
from echinus.model.robot import RobotSpec
from echinus.sim.plants import make_plant

SPEC = RobotSpec.paper12()
LINE = 0.5  # [m]


@pytest.fixture(scope="module")
def policy():  # type: ignore[no-untyped-def]
    """The packaged learned policy (data/policy.toml, `echinus train`'s)."""
    return load_policy(resources.files("echinus") / "data" / "policy.toml")


def _telemetry(k: int, q: np.ndarray) -> P.Telemetry:
    return P.Telemetry(k & 0xFF, 10 * k, 0, P.MODE_LEGS, 0, np.asarray(q, dtype=np.float64), 0.0, np.zeros(12),
                       np.zeros(12), 0, 0, 0)


def test_in_lock_step_with_the_plant_it_commands_what_the_simulated_loop_does(policy) -> None:  # type: ignore[no-untyped-def]
    """The host's policy fed the simulated loop's own IMU readings (as TELEMETRY) and camera fixes (as the
    stream's position) gives the reference loop's leg commands bit for bit, tick for tick, to the end."""
    sensors, seed, route = SensorConfig(), 3, Route.line(LINE)
    off = YawAlignParams.off()
    ref = run_closed_loop(make_plant("nominal", SPEC), ClosedLoopController(SPEC, route, policy.gait, yaw_align=off,
                                                                           policy=policy),
                          sensors, 40.0, seed, fast=False)
    assert ref.outcome == "reached"
    plant = make_plant("nominal", SPEC)
    tick, steps = tick_steps(sensors, plant.dt)
    plant.reset(**ref.initial)  # the loop's start: resting on the ground at the path's start
    host = HostController(SPEC, route, policy=policy, rate=1.0 / tick, yaw_align=off, tick_dt=steps * plant.dt,
                          wait_for_fix=False)
    imu, camera = build_sensors(sensors, seed, None)
    fix = None
    cmds = []
    for k in range(len(ref.time) + 1):
        t = k * tick
        st = plant.state
        frame = camera.read(t, st.position)
        if frame is not None:
            fix = (frame.time, float(frame.value[0]), float(frame.value[1]))
        reading = imu.read(t, st.orientation)
        u = host(StreamState(k, t, _telemetry(k, reading.value), fix))
        if u is None:
            break
        cmds.append(u)
        plant.step(u, steps)
    assert host.outcome == "reached" and len(cmds) == len(ref.time)
    np.testing.assert_array_equal(np.array(cmds), ref.commands)
    c = host.cost()
    print(f"\nhost policy, lock step, {len(cmds)} ticks: {c['mean_us']:.0f} us CPU a tick (median "
          f"{c['median_us']:.0f}, p99 {c['p99_us']:.0f}, max {c['max_us']:.0f})")


def test_host_controller_stands_still_without_a_fix_or_attitude(policy) -> None:  # type: ignore[no-untyped-def]
    host = HostController(SPEC, Route.line(LINE), policy=policy)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    assert np.all(host(StreamState(0, 0.0, _telemetry(0, q), None)) == 0)  # no fix yet
    assert np.all(host(StreamState(1, 0.01, None, (0.0, 0.0, 0.0))) == 0)  # no telemetry yet
    silent = P.Telemetry(2, 20, P.FAULT_IMU_SILENT, P.MODE_LEGS, 0, q, 0.0, np.zeros(12), np.zeros(12), 0, 0, 0)
    assert np.all(host(StreamState(2, 0.02, silent, (0.0, 0.0, 0.0))) == 0)  # the IMU is silent
    fix = (0.01, 0.0, 0.0)
    assert np.any(host(StreamState(3, 0.03, _telemetry(3, q), fix)) != 0)  # both: the policy drives
    assert np.all(host(StreamState(60, 0.6, _telemetry(60, q), fix)) == 0)  # fixes stale for 0.57 s: stop


def test_policy_on_the_host_through_the_bridge_on_sil(pty_firmware: tuple[pathlib.Path, pathlib.Path],
                                                      policy) -> None:  # type: ignore[no-untyped-def]
    """The SIL robot (nominal plant, seed 0, the firmware on simavr following the LEGS stream) driven by the
    host's policy through hw.leg_stream.run_legs, positions from the robot's UDP feed (30 Hz, 50 ms late),
    attitude from its 100 Hz telemetry, against the same policy in the simulated loop on the nominal plant.
    Measured (0.5 m line, AMD EPYC 2 vCPUs, load 12-14, two runs): SIL 5.19 and 4.98 s, simulated 4.85 s;
    largest |y| 3.8 and 3.4 cm, simulated 3.7 cm; host CPU 995-1013 us a tick (mean). Tolerances: both
    reach the end, times within 25 % (the real-time bridge's tick jitter, the Q15 / PWM-step commands and
    the quantised attitude change the details of every roll), the SIL robot's largest |y| within 2 cm of
    the simulated one's."""
    from echinus.hw import firmware as fwm
    from echinus.hw import leg_stream as LS
    from echinus.hw import sil, sources

    route = Route.line(LINE)
    sim = run_closed_loop(make_plant("nominal", SPEC), ClosedLoopController(SPEC, route, policy.gait, policy=policy),
                          SensorConfig(), 60.0, 0, fast=True)
    assert sim.outcome == "reached"
    feed = sources.UdpSource("127.0.0.1", 0)
    robot = sil.PtyRobot(udp_target=feed.address, firmware=fwm.Firmware(*pty_firmware), seed=0)
    host = HostController(SPEC, route, policy=policy)
    try:
        with robot:
            end = time.monotonic() + 300.0

            def clock() -> float:  # the bridge on the robot's simulated time, however loaded the host is
                assert robot.error is None and time.monotonic() < end, robot.error
                return robot.time

            res = LS.run_legs(robot.port, host, SPEC, rate=100.0, timeout=60.0, position_source=feed, clock=clock)
            pos = np.array(robot.positions)
    finally:
        feed.close()
    c = host.cost()
    t_sil = float(res.time[-1]) if len(res.time) else float("nan")
    t_sim = float(sim.time[-1])
    print(f"\nhost policy on SIL: {res.outcome} in {t_sil:.2f} s (simulated {t_sim:.2f} s), max |y| "
          f"{1e2 * np.max(np.abs(pos[:, 2])):.1f} cm (simulated {1e2 * np.max(np.abs(sim.position[:, 1])):.1f} cm); "
          f"{c['ticks']} ticks, {c['mean_us']:.0f} us CPU a tick (median {c['median_us']:.0f}, p99 {c['p99_us']:.0f},"
          f" max {c['max_us']:.0f}); {len(res.telemetry)} telemetry frames, bad frames {res.bad_frames}")
    assert res.outcome == "reached" and host.outcome == "reached"
    assert abs(t_sil - t_sim) <= 0.25 * t_sim
    assert np.max(np.abs(pos[:, 2])) < np.max(np.abs(sim.position[:, 1])) + 0.02
    assert res.bad_frames == 0 and {t["mode"] for t in res.telemetry[50:]} == {"legs"}


def test_robot_cli_with_a_policy_on_sil(pty_firmware: tuple[pathlib.Path, pathlib.Path], tmp_path: pathlib.Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """`echinus robot --policy policy.toml --config run.toml --position-source udp:PORT` on the SIL robot:
    the run folder says the policy ran on the host, its cost, and the outcome. The stream runs on the
    robot's simulated clock (simavr under load runs slower than the wall clock, which a real robot does
    not: on the wall clock the host's ticks would be shorter than the robot's)."""
    import functools
    import json
    import socket

    from echinus.cli import main
    from echinus.hw import firmware as fwm
    from echinus.hw import leg_stream as LS
    from echinus.hw import sil

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # a free port for the CLI's UDP source
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    run = tmp_path / "run.toml"
    run.write_text(f"[run]\ntimeout = 60.0\n[path]\npoints = [[0.0, 0.0], [{LINE}, 0.0]]\n")
    pol = resources.files("echinus") / "data" / "policy.toml"
    with sil.PtyRobot(udp_target=("127.0.0.1", port), firmware=fwm.Firmware(*pty_firmware), seed=0) as robot:
        end = time.monotonic() + 300.0

        def clock() -> float:
            assert robot.error is None and time.monotonic() < end, robot.error
            return robot.time

        monkeypatch.setattr(LS, "run_legs", functools.partial(LS.run_legs, clock=clock))
        rc = main(["robot", "--port", robot.port, "--config", str(run), "--policy", str(pol), "--position-source",
                   f"udp:{port}", "--out", str(tmp_path / "robot")])
    assert rc == 0
    s = json.loads((tmp_path / "robot" / "summary.json").read_text())
    assert s["outcome"] == "reached" and s["host_law"] == "policy" and s["policy_file"] == str(pol)
    assert s["host_cpu_us_per_tick"]["ticks"] > 100 and s["host_cpu_us_per_tick"]["mean_us"] > 0
    assert s["tracker_progress_m"] > LINE - 0.1 and (tmp_path / "robot" / "trajectory.csv").is_file()
    assert main(["robot", "--port", "/dev/null", "--gait", "g.csv", "--policy", str(pol),  # exclude each other
                 "--out", str(tmp_path / "x")]) == 2
