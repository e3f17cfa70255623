"""The learned policy (echinus.control.policy, cpp/include/echinus/policy.hpp): the compiled policy equals
its Python reference bit for bit, the law-imitating policy is the law, the zero policy stops, and the
shared per-leg function makes it permutation-equivariant and leg-count free (docs/learning.md)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import pytest

import echinus as ec
from echinus import _core
from echinus.control.controller import ClosedLoopController
from echinus.control.gait import Gait, GaitParams
from echinus.control.law_files import load_policy
from echinus.control.loop import run_closed_loop
from echinus.control.policy import NB, PolicyLaw, PolicyParams, core_policy_params, save_policy
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.sim.plants import make_plant
from echinus.util.validation import ConfigError

SPEC = ec.RobotSpec.paper12()


def _random_policy(rng: np.random.Generator, signals: tuple[str, ...] = ("one", "uphill", "lateral", "stall"),
                   scale: float = 0.6, gait: GaitParams | None = None, mix: tuple[float, ...] = (),
                   kick_hold: float = 0.0, turn_tau: float = 0.0, start_time: float = 0.0) -> PolicyParams:
    n = NB * len(signals)
    return PolicyParams(signals, float(rng.uniform(0.0, 1.0)), float(rng.uniform(0.0, 3.0)),
                        tuple(rng.normal(0, scale, n)), tuple(rng.normal(0, scale, n)), gait or GaitParams(), mix,
                        kick_hold, turn_tau, start_time=start_time)


def _walk(rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
    """A random walk of attitudes (so the law's odometry, kicks and the ground estimate all move) and headings."""
    q = np.empty((k, 4))
    cur = rng.normal(size=4)
    for i in range(k):
        cur = cur + rng.normal(0, 0.02, 4) * (0.0 if 100 < i < 500 else 1.0)  # a still spell: the law kicks
        q[i] = cur / np.linalg.norm(cur)
    return q, rng.uniform(-math.pi, math.pi) + np.cumsum(rng.normal(0, 0.01, k))


def _python_rollout(spec: ec.RobotSpec, pol: PolicyParams, q: np.ndarray, h: np.ndarray,
                    dt: float) -> tuple[np.ndarray, np.ndarray]:
    law = PolicyLaw(spec, pol)
    u, g = [], []
    for qi, hi in zip(q, h, strict=True):
        u.append(law(qi, hi, dt))
        g.append(law.slope)
    return np.array(u), np.array(g)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_compiled_policy_equals_the_python_reference_bit_for_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    # seed 3: the law's share by signal (mix, the kick signal with its fall) in the game too; seed 4: all five
    # signal slots with the turn signal, on headings that wind through +-pi many times
    pol = (_random_policy(rng) if seed < 3 else
           _random_policy(rng, ("one", "uphill", "stall", "kick"), mix=(0.1, 2.0, 0.3, 0.6), kick_hold=1.5)
           if seed == 3 else
           _random_policy(rng, ("one", "uphill", "stall", "kick", "turn"), mix=(0.1, 2.0, 0.3, 0.6, 1.5),
                          kick_hold=1.5, turn_tau=0.7))
    q, h = _walk(rng, 800)
    if seed == 4:
        h = h + np.cumsum(rng.normal(0.05, 0.1, len(h)))  # turning both ways, ~6 turns in all
    uc, gc = _core.policy_rollout(core_policy_params(pol, SPEC), np.ascontiguousarray(SPEC.leg_directions), q, h, 0.01)
    up, gp = _python_rollout(SPEC, pol, q, h, 0.01)
    np.testing.assert_array_equal(uc, up)
    np.testing.assert_array_equal(gc, gp)
    assert np.ptp(uc) > 0 and np.any(np.abs(uc) < SPEC.leg_speed)  # graded speeds, not only the law's +-v
    assert np.ptp(gc[:, 0]) > 0.0  # the ground estimate moves


def test_law_imitating_policy_commands_exactly_the_law() -> None:
    rng = np.random.default_rng(5)
    q, h = _walk(rng, 800)
    pol = PolicyParams(("one",), 1.0, 0.0)
    uc, _ = _core.policy_rollout(core_policy_params(pol, SPEC), np.ascontiguousarray(SPEC.leg_directions), q, h, 0.01)
    law = Gait(SPEC, GaitParams())
    ul = np.array([law(qi, hi, 0.01) for qi, hi in zip(q, h, strict=True)])
    np.testing.assert_array_equal(uc, ul)


def test_mix_hands_the_legs_to_the_law_while_it_kicks() -> None:
    """The kick row's share 1: while the law's kick runs (and its kick_hold fall keeps M at 1), every command
    is the law's whatever the fields; afterwards the field drives again."""
    rng = np.random.default_rng(11)
    q, h = _walk(rng, 800)
    pol = _random_policy(rng, ("one", "kick"), mix=(0.0, 4.0), kick_hold=2.0)  # M = 1 until 1.5 s after a kick
    uc, _ = _core.policy_rollout(core_policy_params(pol, SPEC), np.ascontiguousarray(SPEC.leg_directions), q, h, 0.01)
    law = Gait(SPEC, GaitParams())
    ul, kicking = [], []
    for qi, hi in zip(q, h, strict=True):
        ul.append(law(qi, hi, 0.01))
        kicking.append(float(law.state.kick_time[0]) > 0.0)
    k = np.array(kicking)
    assert k.any() and not k.all()
    np.testing.assert_array_equal(uc[k], np.array(ul)[k])
    assert np.any(uc[~k] != np.array(ul)[~k])


def test_turn_signal_is_the_turn_rate_times_tau_and_wraps() -> None:
    """A steady turn at w rad/s: the twice low-passed heading lags the once low-passed by w x turn_tau (each
    first-order lag of a ramp: e' = w - e / tau), the same through the +-pi seam and either way round; a
    still heading gives 0, a step of the heading at most 1/e of it."""
    w, tau, dt = 0.2, 1.5, 0.01
    for sign, psi0 in ((1.0, 0.3), (-1.0, 3.0), (1.0, -3.1)):
        law = PolicyLaw(SPEC, PolicyParams(("one", "turn"), 1.0, turn_tau=tau))
        sig = [law.turn_signal(psi0 + sign * w * dt * k, dt) for k in range(4000)]  # 40 s: 27 time constants
        assert sig[0] == 0.0
        # each stage read after its update: e* = (1 - dt / tau) w dt / (dt / tau) = w (tau - dt), approached as
        # ~ k (1 - dt / tau)^k: < 1e-7 of it from tick 3500 on
        np.testing.assert_allclose(sig[-500:], w * (tau - dt), rtol=1e-6)
    law = PolicyLaw(SPEC, PolicyParams(("one", "turn"), 1.0, turn_tau=tau))
    assert max(law.turn_signal(2.0, dt) for _ in range(100)) == 0.0
    # the dead zone takes turn_dead off the lag, and a wander within it reads 0
    law = PolicyLaw(SPEC, PolicyParams(("one", "turn"), 1.0, turn_tau=tau, turn_dead=0.1))
    sig = [law.turn_signal(0.3 + w * dt * k, dt) for k in range(4000)]
    np.testing.assert_allclose(sig[-500:], w * (tau - dt) - 0.1, rtol=1e-6)
    law = PolicyLaw(SPEC, PolicyParams(("one", "turn"), 1.0, turn_tau=tau))
    step = [law.turn_signal(0.0 if k < 10 else 0.5, dt) for k in range(3000)]
    assert 0.99 * 0.5 / math.e < max(step) <= 0.5 / math.e  # the cascade's step response peaks at t = tau
    law = PolicyLaw(SPEC, PolicyParams(("one", "turn"), 1.0, turn_tau=tau, turn_dead=0.1))
    assert max(law.turn_signal(0.09 * math.sin(0.05 * k), dt) for k in range(3000)) == 0.0


def test_a_zero_turn_row_changes_nothing_and_its_share_hands_turns_to_the_law() -> None:
    """Files without the turn signal run as before: a turn row of zeros (fields and share) commands exactly
    what the policy without it commands. With a share, the law drives while the heading turns fast and the
    field on a straight heading."""
    rng = np.random.default_rng(12)
    base = _random_policy(rng, ("one", "uphill", "stall", "kick"), mix=(0.1, 0.0, 0.3, 0.6), kick_hold=1.5)
    q, h = _walk(rng, 800)
    h = 0.4 + np.cumsum(np.where(np.arange(len(h)) % 200 < 100, 0.0, 0.01))  # straight 1 s, then 1 s at 1 rad/s
    d = np.ascontiguousarray(SPEC.leg_directions)
    z = (0.0,) * NB
    turn0 = PolicyParams(base.signals + ("turn",), base.w_law, base.gain, base.a + z, base.b + z, base.gait,
                         base.mix + (0.0,), base.kick_hold, turn_tau=1.0)
    u0, _ = _core.policy_rollout(core_policy_params(base, SPEC), d, q, h, 0.01)
    u1, _ = _core.policy_rollout(core_policy_params(turn0, SPEC), d, q, h, 0.01)
    np.testing.assert_array_equal(u0, u1)
    # share 20 per rad of turn signal and turn_tau 0.1 s: 1 rad/s turns give a signal of 0.1, M = 1
    pol = PolicyParams(("one", "turn"), 0.0, 2.0, tuple(rng.normal(0, 0.5, 2 * NB)), tuple(rng.normal(0, 0.5, 2 * NB)),
                       mix=(0.0, 20.0), turn_tau=0.1)
    uc, _ = _core.policy_rollout(core_policy_params(pol, SPEC), d, q, h, 0.01)
    law = Gait(SPEC, GaitParams())
    ul = np.array([law(qi, hi, 0.01) for qi, hi in zip(q, h, strict=True)])
    turning = (np.arange(len(h)) % 200 >= 150)  # settled into the turn: 5 time constants
    straight = (np.arange(len(h)) % 200 < 100) & (np.arange(len(h)) >= 200)
    np.testing.assert_array_equal(uc[turning], ul[turning])
    assert np.any(uc[straight] != ul[straight])


def test_zero_policy_stops_every_leg() -> None:
    rng = np.random.default_rng(6)
    q, h = _walk(rng, 50)
    pol = PolicyParams(("one", "stall"), 0.0, 0.0)
    uc, _ = _core.policy_rollout(core_policy_params(pol, SPEC), np.ascontiguousarray(SPEC.leg_directions), q, h, 0.01)
    assert np.all(uc == 0.0)


def test_permuting_the_legs_permutes_the_commands() -> None:
    """One function shared by every leg: the legs' order is no input (Sec. 3.2's symmetry, learned)."""
    rng = np.random.default_rng(7)
    pol = _random_policy(rng)
    q, h = _walk(rng, 600)
    perm = rng.permutation(SPEC.n_legs)
    d = np.ascontiguousarray(SPEC.leg_directions)
    u, _ = _core.policy_rollout(core_policy_params(pol, SPEC), d, q, h, 0.01)
    up, _ = _core.policy_rollout(core_policy_params(pol, SPEC), np.ascontiguousarray(d[perm]), q, h, 0.01)
    np.testing.assert_array_equal(up, u[:, perm])


def _both(spec: ec.RobotSpec, pol: PolicyParams, plant_kind: str, timeout: float, seed: int,
          route: Route | None = None) -> list[Any]:
    runs = []
    for fast in (True, False):
        plant = make_plant(plant_kind, spec, seed=seed)
        ctl = ClosedLoopController(spec, route or Route.line(1.0), policy=pol)
        runs.append(run_closed_loop(plant, ctl, SensorConfig().scaled(getattr(plant, "noise_scale", 1.0)), timeout,
                                    seed, fast=fast))
    a, b = runs
    for key in ("time", "position", "orientation", "leg_lengths", "commands", "heading", "imu", "camera"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.outcome == b.outcome
    return runs


def test_policy_in_the_compiled_loop_equals_the_python_controller() -> None:
    a, _ = _both(SPEC, _random_policy(np.random.default_rng(8), scale=0.3), "prototype", 6.0, 3)
    assert np.ptp(a.commands) > 0


def test_turn_policy_on_the_s_path_in_the_compiled_loop_equals_the_python_controller() -> None:
    pol = dataclasses.replace(_random_policy(np.random.default_rng(13), ("one", "stall", "kick", "turn"), scale=0.3,
                                             mix=(0.0, 0.0, 1.0, 3.0), kick_hold=2.0, turn_tau=1.0), turn_dead=0.05)
    a, _ = _both(SPEC, pol, "prototype", 8.0, 3, Route.preset("s"))
    assert np.ptp(a.heading) > 0.1  # the tracker turned


def test_route_turn_policy_on_the_s_path_in_the_compiled_loop_equals_the_python_controller() -> None:
    """turn_source "route": the turn signal low-passes the route tangent's heading at the tracker's progress
    (loop::PolicyDrive::route, ClosedLoopController.on_camera), bit for bit in both loops, and it drives
    differently from the same policy on the tracker's heading."""
    pol = dataclasses.replace(_random_policy(np.random.default_rng(13), ("one", "stall", "kick", "turn"), scale=0.3,
                                             mix=(0.0, 0.0, 1.0, 3.0), kick_hold=2.0, turn_tau=1.0), turn_dead=0.05)
    a, _ = _both(SPEC, dataclasses.replace(pol, turn_source="route"), "prototype", 8.0, 3, Route.preset("s"))
    b, _ = _both(SPEC, pol, "prototype", 8.0, 3, Route.preset("s"))
    assert not np.array_equal(a.commands, b.commands)


def test_route_turn_signal_reads_zero_on_a_straight_route() -> None:
    """On a straight route the route turn signal stays 0 whatever the robot's corrections, so a turn row with a
    large share runs exactly the policy without it; the same row on the tracker's heading does not (the
    corrections, a new yaw estimate, read as turns)."""
    base = _random_policy(np.random.default_rng(15), ("one", "stall"), scale=0.3, mix=(0.1, 0.0))
    z = (0.0,) * NB
    row = PolicyParams(base.signals + ("turn",), base.w_law, base.gain, base.a + z, base.b + z, base.gait,
                       base.mix + (30.0,), turn_tau=3.0, turn_source="route")
    runs = {}
    for name, pol in (("base", base), ("route", row), ("heading", dataclasses.replace(row, turn_source="heading"))):
        plant = make_plant("prototype", SPEC, seed=5)
        runs[name] = run_closed_loop(plant, ClosedLoopController(SPEC, Route.line(1.0, 0.7), policy=pol),
                                     SensorConfig(), 8.0, 5)
    np.testing.assert_array_equal(runs["route"].commands, runs["base"].commands)
    assert not np.array_equal(runs["heading"].commands, runs["base"].commands)


def test_zero_rows_and_the_start_signal_equal_the_python_reference_bit_for_bit() -> None:
    """policy.hpp skips the rows that add +-0 (an all-zero field row, a signal of 0: the AVR's cost) and the
    Python reference sums every row: the same bits. With the start signal (the heading's gap to the route
    beyond start_dead, for start_time seconds; the route handed to set_route each step) in the game too."""
    rng = np.random.default_rng(21)
    pol = _random_policy(rng, ("one", "uphill", "stall", "kick", "lateral", "start"),
                         mix=(0.1, 0.0, 0.3, 0.6, 0.0, 4.0), kick_hold=1.5, start_time=5.0)
    a, b = np.array(pol.a), np.array(pol.b)
    a[NB:2 * NB] = 0.0  # uphill: its target row zero
    b[2 * NB:3 * NB] = np.where(np.arange(NB) % 2, -0.0, 0.0)  # stall: its bias row signed zeros
    a[4 * NB:5 * NB] = b[4 * NB:5 * NB] = 0.0  # lateral: both zero
    pol = dataclasses.replace(pol, a=tuple(a), b=tuple(b), start_time=5.0, start_dead=0.15)
    q, h = _walk(rng, 800)
    route = h + 0.4 * np.sin(np.arange(len(h)) / 40.0)  # the gap in and out of the dead zone
    uc, gc = _core.policy_rollout(core_policy_params(pol, SPEC), np.ascontiguousarray(SPEC.leg_directions), q, h, 0.01,
                                  route)
    law = PolicyLaw(SPEC, pol)
    up = []
    for qi, hi, ri in zip(q, h, route, strict=True):
        law.route(float(ri))
        up.append(law(qi, hi, 0.01))
    np.testing.assert_array_equal(uc, np.array(up))
    # the row acts: without it the commands differ within the window
    base = dataclasses.replace(pol, signals=pol.signals[:-1], a=pol.a[:-NB], b=pol.b[:-NB], mix=pol.mix[:-1])
    ub, _ = _core.policy_rollout(core_policy_params(base, SPEC), np.ascontiguousarray(SPEC.leg_directions), q, h, 0.01,
                                 route)
    assert np.any(uc[:499] != ub[:499])


def test_start_policy_in_the_compiled_loop_equals_the_python_controller() -> None:
    """The start signal's gap between the tracker's heading and the route's (loop::PolicyDrive::route, in the
    heading's frame; ClosedLoopController.on_imu) bit for bit in both loops, from a tilted drop as in the omni
    test; the row changes the run."""
    from echinus.util.quat import quat_to_matrix

    base = _random_policy(np.random.default_rng(16), ("one", "stall"), scale=0.3, mix=(0.0, 0.0))
    pol = PolicyParams(base.signals + ("start",), base.w_law, base.gain, base.a + (0.0,) * NB, base.b + (0.0,) * NB,
                       base.gait, base.mix + (5.0,), start_time=4.0, start_dead=0.05)
    q = np.array([0.9, 0.3, -0.2, 0.25])
    q = q / np.linalg.norm(q)
    init = {"position": (0.0, 0.0, SPEC.rest_height(quat_to_matrix(q)) + 0.005), "orientation": tuple(q)}
    runs = {}
    for name, p in (("start", pol), ("base", base)):
        out = []
        for fast in (True, False):
            plant = make_plant("prototype", SPEC, seed=6)
            ctl = ClosedLoopController(SPEC, Route.line(1.0, 0.7), policy=p)
            out.append(run_closed_loop(plant, ctl, SensorConfig().scaled(getattr(plant, "noise_scale", 1.0)), 6.0, 6,
                                       fast=fast, initial=init))
        for key in ("time", "position", "commands", "heading"):
            np.testing.assert_array_equal(getattr(out[0], key), getattr(out[1], key), err_msg=f"{name} {key}")
        runs[name] = out[0]
    assert not np.array_equal(runs["start"].commands, runs["base"].commands)


def test_same_policy_runs_on_nozaki32_and_equals_its_reference() -> None:
    spec = ec.RobotSpec.nozaki32()
    a, _ = _both(spec, _random_policy(np.random.default_rng(9), scale=0.3), "nominal", 3.0, 1)
    assert a.commands.shape[1] == 32


def test_law_imitating_policy_in_the_loop_is_the_law_run() -> None:
    plant = make_plant("prototype", SPEC, seed=4)
    law = run_closed_loop(plant, ClosedLoopController(SPEC, Route.line(1.0)), SensorConfig(), 8.0, 4)
    plant = make_plant("prototype", SPEC, seed=4)
    pol = run_closed_loop(plant, ClosedLoopController(SPEC, Route.line(1.0), policy=PolicyParams(("one",), 1.0)),
                          SensorConfig(), 8.0, 4)
    np.testing.assert_array_equal(law.position, pol.position)
    np.testing.assert_array_equal(law.commands, pol.commands)


def test_policy_file_round_trips_and_bad_files_are_refused(tmp_path: FsPath) -> None:
    pol = _random_policy(np.random.default_rng(10), signals=("one", "uphill"))
    save_policy(tmp_path / "p.toml", pol, {"note": "test"})
    back = load_policy(tmp_path / "p.toml")
    assert back == pol
    (tmp_path / "bad.toml").write_text('[policy]\nsignals = ["one"]\na = [1.0]\n')
    with pytest.raises(ConfigError, match=r"bad\.toml.*policy\.a has 1 values; it needs 16"):
        load_policy(tmp_path / "bad.toml")
    (tmp_path / "sig.toml").write_text('[policy]\nsignals = ["wind"]\n')
    with pytest.raises(ConfigError, match="policy.signals"):
        load_policy(tmp_path / "sig.toml")
    (tmp_path / "turn.toml").write_text('[policy]\nsignals = ["one", "turn"]\n')
    with pytest.raises(ConfigError, match=r"turn\.toml.*policy\.turn_tau = 0\.0.*\(0, 3600\] s"):
        load_policy(tmp_path / "turn.toml")
    (tmp_path / "tau.toml").write_text('[policy]\nsignals = ["one", "turn"]\nturn_tau = -1.0\n')
    with pytest.raises(ConfigError, match=r"tau\.toml.*policy\.turn_tau"):
        load_policy(tmp_path / "tau.toml")
    (tmp_path / "dead.toml").write_text('[policy]\nsignals = ["one", "turn"]\nturn_tau = 1.0\nturn_dead = 4.0\n')
    with pytest.raises(ConfigError, match=r"dead\.toml.*policy\.turn_dead"):
        load_policy(tmp_path / "dead.toml")
    turn = dataclasses.replace(_random_policy(np.random.default_rng(14), ("one", "turn"), mix=(0.0, 2.0), turn_tau=0.8),
                               turn_dead=0.2)
    save_policy(tmp_path / "t.toml", turn)
    assert load_policy(tmp_path / "t.toml") == turn
    assert "turn_tau" not in (tmp_path / "p.toml").read_text()  # files without the signal are written as before
    assert "turn_source" not in (tmp_path / "t.toml").read_text()  # the tracker's heading, as before
    route = dataclasses.replace(turn, turn_source="route")
    save_policy(tmp_path / "r.toml", route)
    assert load_policy(tmp_path / "r.toml") == route
    (tmp_path / "src.toml").write_text('[policy]\nsignals = ["one", "turn"]\nturn_tau = 1.0\nturn_source = "yaw"\n')
    with pytest.raises(ConfigError, match=r"src\.toml.*policy\.turn_source = 'yaw'.*heading, route"):
        load_policy(tmp_path / "src.toml")
    start = dataclasses.replace(_random_policy(np.random.default_rng(17), ("one", "start"), mix=(0.0, 3.0),
                                               start_time=20.0), start_dead=0.1)
    save_policy(tmp_path / "s.toml", start)
    assert load_policy(tmp_path / "s.toml") == start
    assert "start_time" not in (tmp_path / "t.toml").read_text()  # files without the signal are written as before
    (tmp_path / "st.toml").write_text('[policy]\nsignals = ["one", "start"]\n')
    with pytest.raises(ConfigError, match=r"st\.toml.*policy\.start_time = 0\.0.*\(0, 3600\] s"):
        load_policy(tmp_path / "st.toml")
    (tmp_path / "sd.toml").write_text('[policy]\nsignals = ["one", "start"]\nstart_time = 1.0\nstart_dead = -0.1\n')
    with pytest.raises(ConfigError, match=r"sd\.toml.*policy\.start_dead"):
        load_policy(tmp_path / "sd.toml")
    with pytest.raises(ConfigError, match="no such policy file"):
        load_policy(tmp_path / "none.toml")


def test_policy_on_the_mujoco_plant_equals_the_python_controller() -> None:
    pytest.importorskip("mujoco")
    _both(SPEC, _random_policy(np.random.default_rng(11), scale=0.3), "mujoco", 1.0, 2)
