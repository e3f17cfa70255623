"""Bad input (issue 13): unstable simulations, unbounded sizes, malformed files, silently wrong values."""

from __future__ import annotations

import json
import math
import signal
from pathlib import Path

import numpy as np
import pytest

import echinus as ec
from echinus import _core
from echinus.cli import main
from echinus.control.routes import Route
from echinus.eval.runs import RunConfig
from echinus.hw.wire import FrameDecoder, ProtocolError, gait_frame
from echinus.sim import stability
from echinus.sim.scenario import Scenario
from echinus.sim.world import MAX_STEPS, World, _robot_core
from echinus.util.files import read_csv

ZERO = np.zeros(12)


# ---------------------------------------------------------------- stability
def test_critical_step_matches_the_symplectic_euler_limit() -> None:
    # Undamped, one spring on m: the one-step map's eigenvalues leave the unit circle at w dt = 2.
    spec = ec.RobotSpec.paper12()
    c = ec.ContactParams(k_n=1e4, c_n=0.0, k_s=0.0, c_s=0.0)
    m = spec.mass / stability.STANCE_FEET
    assert stability.critical_dt(spec, c) == pytest.approx(2 * math.sqrt(m / 1e4), rel=1e-12)
    for h, stable in ((1.99, True), (2.01, False)):
        A = np.array([[1 - h * h, h], [-h, 1.0]])  # (x, v/w) after one step of semi-implicit Euler
        assert (max(abs(np.linalg.eigvals(A))) <= 1 + 1e-12) == stable


def test_stiff_contact_at_the_default_dt_is_refused_with_the_safe_dt() -> None:
    with pytest.raises(ec.ConfigError, match=r"dt = 0.0005 s is above the stable limit 9.69e-05 s"):
        World(contact=ec.ContactParams(k_n=1e7))
    World(contact=ec.ContactParams(k_n=1e7), dt=9e-5)  # below it: accepted


def test_scenario_file_with_a_stiff_contact_names_the_file(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text("[contact]\nk_n = 1e7\n")
    with pytest.raises(ec.ConfigError, match=f"{f}: dt = 0.0005 s is above the stable limit"):
        Scenario.from_toml(f)


def test_energy_blow_up_is_detected(monkeypatch: pytest.MonkeyPatch) -> None:
    # The case: k_n = 1e7 at dt = 5e-4 (finite but unstable), the dt check bypassed.
    w = World()
    bad = ec.ContactParams(k_n=1e7, c_n=ec.ContactParams().c_n)
    w._w = _core.World(_robot_core(w.robot), w.terrain._to_core(), bad._to_core(), w.dt, w.gravity)
    w.reset(position=(0, 0, 0.5))
    e0 = w.energy()
    with pytest.raises(ec.SimulationError, match="more than the actuators can supply") as err:
        for _ in range(200):
            w.step(ZERO, 100)
    assert w.energy() > e0 + stability.slack(w.robot, w.gravity)  # it really had grown
    assert "initial velocity" not in str(err.value)


def test_stable_drop_keeps_within_the_energy_budget() -> None:
    w = World()
    w.reset(position=(0, 0, 0.5))
    w.step(ZERO, 4000)  # lands and settles: energy only falls (damping), no error
    assert w.energy() < 0.5 * w.robot.mass * 9.81 * 0.5


@pytest.mark.parametrize("position", [(0, 0, -1.0), (0, 0, 0.05)])
def test_start_inside_the_terrain_is_refused(position: tuple[float, float, float]) -> None:
    w = World()
    with pytest.raises(ec.ConfigError, match="inside the terrain|into the terrain"):
        w.reset(position=position)


def test_a_huge_initial_velocity_is_blamed_on_the_start() -> None:
    w = World()
    w.reset(position=(0, 0, 0.5), velocity=(0, 0, -500.0))
    with pytest.raises(ec.SimulationError, match="initial velocity") as e:
        w.step(ZERO, 10)
    assert "reduce dt" not in str(e.value)


# ---------------------------------------------------------------- sizes
def test_step_count_is_bounded_and_named() -> None:
    w = World()
    for n, msg in ((MAX_STEPS + 1, "outside the allowed range"), (float("nan"), "not an integer"),
                   ("abc", "not an integer"), (10**20, "outside the allowed range")):
        with pytest.raises(ec.ConfigError, match=f"^n = .*{msg}"):
            w.step(ZERO, n)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="outside the allowed range"):
        w._w.step(ZERO, MAX_STEPS + 1)  # the core refuses too


def test_a_long_step_stops_on_ctrl_c() -> None:
    w = World()

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, 0.3)
    try:
        with pytest.raises(KeyboardInterrupt):
            w.step(ZERO, MAX_STEPS)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert 0 < w.time < MAX_STEPS * w.dt  # stopped part way, the state is a whole step's


def test_recording_size_is_refused_before_simulating() -> None:
    with pytest.raises(ec.ConfigError, match=r"1000000000 records, .* GiB of memory"):
        Scenario.from_dict({"sim": {"duration": 1e6, "record_every": 1e-3}})
    with pytest.raises(ec.ConfigError, match=r"5000 m long, so its default timeout .* 1.5e\+06 s"):
        RunConfig(path=Route([[0, 0], [5e3, 0]]))  # a path within Route's 10 km limit (test_command_inputs)


# ------------------------------------------------------------- malformed files
def test_binary_garbage_is_a_clear_error(tmp_path: Path) -> None:
    junk = bytes(range(256)) * 4
    for name, load in (("g.toml", Scenario.from_toml), ("w.csv", Route.from_csv), ("r.toml", RunConfig.from_toml),
                       ("p.toml", Route.from_toml), ("t.csv", read_csv)):
        f = tmp_path / name
        f.write_bytes(junk)
        with pytest.raises(ec.ConfigError, match=str(f)):
            load(f)


def test_header_only_waypoint_csv(tmp_path: Path) -> None:
    f = tmp_path / "w.csv"
    f.write_text("x,y\n")
    with pytest.raises(ec.ConfigError, match=f"{f}: path.points has 0 point"):
        Route.from_csv(f)


@pytest.mark.parametrize("seed", ["-3", '"x"', "1.5", "true"])
def test_boards_seed_must_be_an_integer(tmp_path: Path, seed: str) -> None:
    f = tmp_path / "s.toml"
    f.write_text(f'[terrain]\npreset = "boards"\nseed = {seed}\n')
    with pytest.raises(ec.ConfigError, match=f"{f}: terrain: terrain.seed = .* must be an integer"):
        Scenario.from_toml(f)


def test_closed_must_be_a_toml_boolean(tmp_path: Path) -> None:
    f = tmp_path / "p.toml"
    f.write_text('[path]\npoints = [[0, 0], [1, 0], [1, 1]]\nclosed = "no"\n')
    with pytest.raises(ec.ConfigError, match=f"{f}: path.closed = 'no' must be true or false"):
        Route.from_toml(f)


def test_robot_preset_and_imu_rate_errors_name_the_file(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text('[robot]\npreset = "fibonacci3"\n')
    with pytest.raises(ec.ConfigError, match=f"{f}: robot.preset: fibonacci: n = 3"):
        Scenario.from_toml(f)
    f.write_text("[sensors]\nimu_rate = 333\n")
    with pytest.raises(ec.ConfigError, match=f"{f}: sensors.imu_rate = 333 Hz: its period"):
        RunConfig.from_toml(f)


def test_gait_sidecar_initial_values_are_named(tmp_path: Path) -> None:
    from echinus.control.gaitfile import GaitFile

    spec = ec.RobotSpec.paper12()
    g = GaitFile(spec, 0.01, np.zeros((3, 12)), np.full((3, 12), spec.leg_length_min),
                 {"position": [0, 0, 0.2], "orientation": [1, 0, 0, 0]})
    csv_p, side_p = g.write(tmp_path / "g.csv")
    assert GaitFile.read(csv_p).initial["position"] == [0, 0, 0.2]
    side = json.loads(side_p.read_text())
    side["initial"]["position"] = [0, "a", 1]
    side_p.write_text(json.dumps(side))
    with pytest.raises(ec.ConfigError, match=f"{side_p}: initial.position"):
        GaitFile.read(csv_p)
    csv_p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ec.ConfigError, match=f"gait file {csv_p}"):
        GaitFile.read(csv_p)


def test_zero_row_gait_is_refused_by_replay(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from echinus.control.gaitfile import GaitFile
    from echinus.eval.replay_html import replay_html

    spec = ec.RobotSpec.paper12()
    csv_p, _ = GaitFile(spec, 0.01, np.zeros((0, 12)), np.zeros((0, 12)), {}).write(tmp_path / "g.csv")
    assert main(["replay", str(csv_p), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "0 rows, nothing to replay" in capsys.readouterr().err
    with pytest.raises(ec.ConfigError, match="no samples"):
        replay_html(spec, np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 12)))


# ------------------------------------------------------------ silently wrong
@pytest.mark.parametrize("args, msg", [
    (["simulate", "--duration", "-3"], "sim.duration = -3.0 is outside the allowed range"),
    (["simulate", "--seed", "-2"], "sim.seed = -2 must be an integer"),
    (["reproduce", "--only", ""], "selects no experiment"),
    (["reproduce", "--only", "1", "--jobs", "-1"], "jobs = -1 is outside the allowed range"),
    (["run", "--seed", "-2"], "run.seed = -2 must be an integer"),
])
def test_command_line_overrides_get_the_file_checks(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                    args: list[str], msg: str) -> None:
    assert main([*args, "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err


def test_wire_refuses_nan_and_non_bytes() -> None:
    with pytest.raises(ProtocolError, match="alpha = nan must be finite"):
        gait_frame(1, float("nan"), 0.5, 0.01)
    d = FrameDecoder()
    with pytest.raises(TypeError, match="must be bytes, not int"):
        d.feed(5)  # type: ignore[arg-type]
    assert d.feed(gait_frame(1, 0.3, 0.5, 0.01))  # still decodes


def test_world_argument_types_are_named() -> None:
    with pytest.raises(TypeError, match="robot = 'paper12' must be a RobotSpec"):
        World("paper12")  # type: ignore[arg-type]
    with pytest.raises(ec.ConfigError, match="seed = 'abc' must be an integer"):
        World(seed="abc")  # type: ignore[arg-type]
