"""The pile move (echinus.control.pile_move, C++ pile_move.hpp): off by default and then the loop without it
bit for bit, the compiled loop equal to the Python reference bit for bit with moves running (the law and the
policy), the move's leg speeds on a scripted stall (the field in the heading frame, the side rule, the watch
restarting at the move's end), and the run file's [pile_move] table validated and refused where it cannot run."""

from __future__ import annotations

import dataclasses
import math
from importlib import resources

import numpy as np
import pytest

from echinus.control.law_files import load_policy
from echinus.control.loop import run_closed_loop
from echinus.control.pile_move import PileMove, PileMoveParams
from echinus.control.routes import Route
from echinus.model.robot import RobotSpec
from echinus.tuning import policy_trials as P
from echinus.util.validation import ConfigError

DIFF = P.Difficulty(families=("boards",), boards_max_height=0.2)
ON = PileMoveParams(time=4.0, phase=0.7, moves=((0.2, 1.0, -0.5, 0.3), (-1.0, 0.0, 1.0, 0.0)))  # early: short runs


def _policy():  # type: ignore[no-untyped-def]
    with resources.as_file(resources.files("echinus") / "data" / "policy.toml") as p:
        return load_policy(str(p))


def _board(seed: int, policy: object, move: PileMoveParams, timeout: float) -> tuple[object, object]:
    sp, _ = P.trial_spec(policy, "boards", seed, DIFF, "prototype", timeout, 30.0)  # type: ignore[arg-type]
    sp.controller = dataclasses.replace(sp.controller, pile_move=move)
    return sp, sp.controller


def _run(sp: object, fast: bool):  # type: ignore[no-untyped-def]
    return run_closed_loop(sp.plant, sp.controller, sp.sensors, sp.timeout, sp.seed, fast=fast,  # type: ignore[attr-defined]
                           events=sp.events)  # type: ignore[attr-defined]


def test_off_by_default_and_off_is_the_loop_without_it() -> None:
    assert not PileMoveParams().enabled
    sp, ctl = _board(20004, None, PileMoveParams(), 60.0)
    a = _run(sp, True)
    assert ctl.pile_moves == 0  # type: ignore[attr-defined]
    sp2, _ = _board(20004, None, dataclasses.replace(ON, time=-1.0), 60.0)  # off whatever the other settings
    b = _run(sp2, True)
    for key in ("position", "commands", "heading"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


@pytest.mark.fp_sensitive
@pytest.mark.parametrize("who", ["law", "policy"])
def test_compiled_loop_equals_the_reference_with_moves(who: str) -> None:
    pol = _policy() if who == "policy" else None
    sp, ctl = _board(20003, pol, ON, 40.0)
    a = _run(sp, True)
    n_fast = ctl.pile_moves  # type: ignore[attr-defined]
    b = _run(sp, False)
    assert n_fast >= 1 and ctl.pile_moves == n_fast  # type: ignore[attr-defined]
    for key in ("time", "position", "orientation", "leg_lengths", "commands", "heading", "camera"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.outcome == b.outcome and a.progress == b.progress
    # the move drove: some tick commands the law's speed scaled by a clipped field value strictly inside (-1, 1)
    v = sp.controller.pile_move_speed  # type: ignore[attr-defined]
    inner = (np.abs(a.commands) > 1e-9) & (np.abs(a.commands) < v - 1e-9)
    assert np.any(inner)


def test_the_field_on_a_scripted_stall() -> None:
    spec = RobotSpec.paper12()
    line = Route.line(3.0)
    cfg = PileMoveParams(time=5.0, phase=0.5, moves=((0.1, 2.0, 0.0, 0.0), (0.0, 0.0, -1.0, 0.5)))
    m = PileMove(cfg, spec.leg_directions, speed=0.02)
    level = np.array([1.0, 0.0, 0.0, 0.0])
    assert m.command(level, 0.0, 0.01) is None  # no stall: the law drives
    m.update(line, 1.0, 0.0, (1.0, -0.05))  # the first frame starts the watch
    m.update(line, 1.0, 5.0, (1.0, -0.05))
    assert not m.active  # not yet longer than `time`
    m.update(line, 1.0, 5.1, (1.0, -0.05))  # right of the route: side -1
    assert m.active and m.count == 1 and m.watch_t == pytest.approx(6.1)
    d = np.asarray(spec.leg_directions)
    u = m.command(level, 0.0, 0.01)
    assert u is not None  # phase 0: 0.1 + 2 down, level and heading 0: down = -d_z
    np.testing.assert_allclose(u, 0.02 * np.clip(0.1 - 2.0 * d[:, 2], -1.0, 1.0), rtol=0, atol=1e-15)
    for _ in range(49):
        m.command(level, 0.0, 0.01)
    h = math.pi / 2  # phase 1 at heading +90 deg: ahead = world y = d_y, lateral (left) = -world x
    u = m.command(level, h, 0.01)
    assert u is not None
    want = np.clip(-1.0 * (math.cos(h) * d[:, 0] + math.sin(h) * d[:, 1])
                   + (-0.5) * (-math.sin(h) * d[:, 0] + math.cos(h) * d[:, 1]), -1.0, 1.0)
    np.testing.assert_allclose(u, 0.02 * want, rtol=0, atol=1e-12)
    for _ in range(49):
        assert m.command(level, h, 0.01) is not None
    assert m.command(level, h, 0.01) is None and not m.active  # two phases of 0.5 s at 0.01 s: 100 ticks
    m.update(line, 1.0, 6.0, (1.0, 0.0))
    m.update(line, 1.0, 11.0, (1.0, 0.0))  # the watch restarted at the move's end (6.1 s): not yet
    assert not m.active
    m.update(line, 1.0, 11.2, (1.0, 0.0))
    assert m.active and m.count == 2 and m.w[1][3] == 0.5  # on the route counts as left: side +1


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="pile_move.phase"):
        PileMoveParams(time=10.0, phase=0.0)
    with pytest.raises(ConfigError, match=r"pile_move.moves\[1\].down"):
        PileMoveParams(time=10.0, moves=((0.0, 1.0, 0.0, 0.0), (0.0, 99.0, 0.0, 0.0)))
    with pytest.raises(ConfigError, match="pile_move.moves"):
        PileMoveParams.from_dict({"moves": [[1.0, 2.0]]})
    with pytest.raises(ConfigError, match="pile_move.moves has 7 phases"):
        PileMoveParams(moves=((0.0, 0.0, 0.0, 0.0),) * 7)
    with pytest.raises(ConfigError, match="unknown|wait"):
        PileMoveParams.from_dict({"wait": 3})
    got = PileMoveParams.from_dict({"time": 12, "moves": [[0, 1, 0, 0], [1, 0, 0, 0]]})
    assert got == PileMoveParams(time=12.0, moves=((0.0, 1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
    assert PileMoveParams.from_dict(got.to_dict()) == got


def test_run_file_pile_move_table(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """`echinus run --config` takes a [pile_move] table: it reaches the controller, round-trips through the
    summary, is absent from the summary when off, and a bad key, the SIL plant and `echinus robot` refuse it
    naming the file and key."""
    from echinus.eval.robot_config import RobotRunConfig
    from echinus.eval.runs import RunConfig

    p = tmp_path / "run.toml"
    p.write_text("[run]\npath = 'line'\n[pile_move]\ntime = 15.0\nphase = 1.5\nmoves = [[0, 1, 0, 0]]\n")
    cfg = RunConfig.from_toml(p)
    want = PileMoveParams(time=15.0, phase=1.5, moves=((0.0, 1.0, 0.0, 0.0),))
    assert cfg.make_controller().pile_move == want
    assert PileMoveParams.from_dict(cfg.to_dict()["pile_move"]) == want
    assert "pile_move" not in RunConfig().to_dict()
    with pytest.raises(ConfigError, match="pile_move"):
        RobotRunConfig.from_toml(p)
    p.write_text("[pile_move]\ntime = 15.0\nwait = 3\n")
    with pytest.raises(ConfigError, match=rf"{p}.*pile_move.*wait"):
        RunConfig.from_toml(p)
    p.write_text("[run]\nplant = 'sil'\n[pile_move]\ntime = 15.0\n")
    with pytest.raises(ConfigError, match=rf"{p}.*pile_move.time"):
        RunConfig.from_toml(p)
