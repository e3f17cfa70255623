"""The pile detour (echinus.control.detour, C++ detour.hpp): off by default, the compiled loop equal to the
Python reference bit for bit with it on (the law and the policy) and with its slope guard holding detours
back, the tracker's progress (what the stuck rule and the scoring measure) unchanged by it, and its waypoints
on a scripted stall."""

from __future__ import annotations

import dataclasses
import math
from importlib import resources

import numpy as np
import pytest

from echinus.control.detour import Detour, DetourParams, ground_rise
from echinus.control.gait import GaitParams
from echinus.control.law_files import load_policy
from echinus.control.loop import run_closed_loop
from echinus.control.routes import Route
from echinus.eval.scoring import path_progress
from echinus.tuning import policy_trials as P
from echinus.util.validation import ConfigError

DIFF = P.Difficulty(families=("boards",), boards_max_height=0.2)
ON = DetourParams(time=4.0)  # early, so that short runs hold detours


def _policy():  # type: ignore[no-untyped-def]
    with resources.as_file(resources.files("echinus") / "data" / "policy.toml") as p:
        return load_policy(str(p))


# the law with its traverse (docs/learning.md "Slopes: a traverse"): its ground estimate is the guard's
LAW_TRAVERSE = dataclasses.replace(GaitParams(), traverse_grade_deg=2.0, traverse_rate_deg=10.0, traverse_filter=6.0)


def _board(seed: int, policy: object, detour: DetourParams, timeout: float, gait: object = None,
           family: str = "boards") -> tuple[object, object]:
    sp, _ = P.trial_spec(policy, family, seed, DIFF, "prototype", timeout, 30.0, gait=gait)  # type: ignore[arg-type]
    sp.controller = dataclasses.replace(sp.controller, detour=detour)
    return sp, sp.controller


def _run(sp: object, fast: bool):  # type: ignore[no-untyped-def]
    return run_closed_loop(sp.plant, sp.controller, sp.sensors, sp.timeout, sp.seed, fast=fast,  # type: ignore[attr-defined]
                           events=sp.events)  # type: ignore[attr-defined]


def test_off_by_default_and_off_is_the_loop_without_it() -> None:
    assert not DetourParams().enabled
    sp, ctl = _board(20004, None, DetourParams(), 60.0)
    assert ctl.detour == DetourParams()  # type: ignore[attr-defined]
    a = _run(sp, True)
    assert ctl.detours == 0  # type: ignore[attr-defined]
    sp2, _ = _board(20004, None, DetourParams(time=-5.0, offset=0.9), 60.0)  # off whatever the other settings
    b = _run(sp2, True)
    for key in ("position", "commands", "heading"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


@pytest.mark.fp_sensitive
@pytest.mark.parametrize("who", ["law", "policy"])
def test_compiled_loop_equals_the_reference_with_detours(who: str) -> None:
    pol = _policy() if who == "policy" else None
    sp, ctl = _board(20003, pol, ON, 40.0)
    a = _run(sp, True)
    n_fast = ctl.detours  # type: ignore[attr-defined]
    b = _run(sp, False)
    assert n_fast >= 1 and ctl.detours == n_fast  # type: ignore[attr-defined]
    for key in ("time", "position", "orientation", "leg_lengths", "commands", "heading", "camera"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.outcome == b.outcome and a.progress == b.progress
    # the detour steered: some heading is more than 30 deg off the line's (0), beyond any kick of the tracker
    assert np.max(np.abs(a.heading)) > math.radians(30.0)


@pytest.mark.fp_sensitive
@pytest.mark.parametrize("who", ["law", "policy"])
def test_compiled_loop_equals_the_reference_with_the_slope_guard(who: str) -> None:
    """With the guard holding detours back on a pile's tilt (the policy's own ground estimate; the law's
    traverse estimate) and letting one through, the compiled loop is the Python reference bit for bit."""
    pol = _policy() if who == "policy" else None
    seed = 20012 if who == "policy" else 20003
    guard = dataclasses.replace(ON, slope=2.0, slope_filter=2.0)
    sp, ctl = _board(seed, pol, guard, 40.0, gait=None if pol else LAW_TRAVERSE)
    a = _run(sp, True)
    n_fast, held = ctl.detours, ctl.detour_state.guarded  # type: ignore[attr-defined]
    b = _run(sp, False)
    assert n_fast >= 1 and held >= 1
    assert ctl.detours == n_fast and ctl.detour_state.guarded == held  # type: ignore[attr-defined]
    for key in ("time", "position", "orientation", "leg_lengths", "commands", "heading", "camera"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    # and the guard changed the run: without it the detours start earlier
    sp2, _ = _board(seed, pol, ON, 40.0, gait=None if pol else LAW_TRAVERSE)
    c = _run(sp2, True)
    assert not np.array_equal(a.heading, c.heading)


def test_a_guard_that_holds_nothing_back_is_the_detour_without_it() -> None:
    """The premise of board_detour.py guard's copied rows: until the guard first holds a detour back, the run
    is the unguarded one bit for bit (a 45 deg guard on flat-ish boards never does)."""
    pol = _policy()
    sp, ctl = _board(20012, pol, dataclasses.replace(ON, slope=45.0, slope_filter=5.0), 40.0)
    a = _run(sp, True)
    assert ctl.detours >= 1 and ctl.detour_state.guarded == 0  # type: ignore[attr-defined]
    sp2, _ = _board(20012, pol, ON, 40.0)
    b = _run(sp2, True)
    for key in ("position", "commands", "heading"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_the_guard_needs_a_ground_estimate() -> None:
    """The law keeps a ground estimate only with its traverse on: a guard without one is refused."""
    with pytest.raises(ConfigError, match="detour.slope.*traverse"):
        _board(20003, None, dataclasses.replace(ON, slope=3.0), 10.0)
    assert ground_rise((0.0, 0.0, 0.0)) == (0.0, 0.0)
    x = ground_rise((-math.sin(0.1), 0.0, math.cos(0.1)))  # a plane rising along +x by 0.1 rad
    assert x == pytest.approx((math.sin(0.1), 0.0), abs=1e-15)


def test_progress_is_still_the_routes_progress() -> None:
    """The stuck rule reads the tracker's progress: with detours it is still the forward-only progress
    along the route of the camera frames it saw (the scoring's path_progress, window = the tracker's)."""
    sp, ctl = _board(20012, None, ON, 80.0)
    run = _run(sp, True)
    assert ctl.detours >= 1  # type: ignore[attr-defined]
    frames = run.camera[~np.isnan(run.camera[:, 0])]
    s = path_progress(ctl.tracker.path, frames, float(ctl.tracker.window))  # type: ignore[attr-defined]
    assert s[-1] == run.progress


def test_waypoints_on_a_scripted_stall() -> None:
    line = Route.line(3.0)
    d = Detour(DetourParams(time=5.0, offset=0.4, ahead=0.3, rejoin=0.6, reach=0.1, limit=30.0, grow=0.5))
    p = (1.0, 0.05)  # left of the route (y > 0)
    assert d.update(line, 1.0, 0.0, p) is None  # the first frame starts the watch
    assert d.update(line, 1.0, 5.0, p) is None  # not yet longer than `time`
    h = d.update(line, 1.0, 5.1, p)
    assert d.active and d.side == 1 and d.wp == pytest.approx((1.3, 0.4)) and d.rp == pytest.approx((1.6, 0.0))
    assert h == pytest.approx(math.atan2(0.4 - 0.05, 0.3))
    h = d.update(line, 1.3, 10.0, (1.3, 0.35))  # within reach of the side waypoint: on to the rejoin point
    assert d.leg == 1 and h == pytest.approx(math.atan2(-0.35, 0.3))
    # the 30 s limit: abandoned; the progress gained since the stall restarts the watch there
    assert d.update(line, 1.4, 40.0, (1.4, 0.3)) is None
    assert not d.active
    assert d.update(line, 1.4, 40.1, (1.4, 0.3)) is None and not d.active
    # stalled again before the rejoin point: the other side, 1.5 x the offset
    d.update(line, 1.4, 45.2, (1.4, 0.3))
    assert d.active and d.side == -1 and d.wp == pytest.approx((1.7, -0.6)) and d.count == 2
    # abandoned without progress since the stall: the next detour starts at the next frame, side flipped
    assert d.update(line, 1.4, 75.3, (1.4, 0.3)) is None and not d.active
    d.update(line, 1.4, 75.4, (1.4, 0.3))
    assert d.active and d.side == 1 and d.wp == pytest.approx((1.7, 0.8)) and d.count == 3
    assert d.update(line, 1.95, 80.0, (1.95, 0.0)) is None  # progress past the rejoin point: done
    assert not d.active and d.tries == 0
    assert d.update(line, 1.95, 80.1, (1.95, 0.0)) is None  # and the watch restarts there


def test_guard_on_a_scripted_climb() -> None:
    """The guard low-passes the rise as a vector and holds a start back while it reads steeper; readings
    of opposite directions cancel; a detour under way goes on (as cpp/tests/test_detour.cpp)."""
    line = Route.line(3.0)
    d = Detour(DetourParams(time=5.0, offset=0.4, ahead=0.3, rejoin=0.6, reach=0.1, limit=30.0, grow=0.5,
                            slope=math.degrees(math.asin(0.06)), slope_filter=2.0))
    p = (1.0, 0.05)
    assert d.update(line, 1.0, 0.0, p, (0.06, 0.08)) is None and d.incline == pytest.approx(0.1, abs=1e-15)
    assert d.update(line, 1.0, 5.5, p, (0.06, 0.08)) is None and not d.active and d.guarded == 1
    assert d.update(line, 1.0, 6.5, p, (0.024, 0.032)) is None and d.incline == pytest.approx(0.07, abs=1e-15)
    assert d.guarded == 2
    assert d.update(line, 1.0, 7.0, p, (-0.06, -0.08)) is not None and d.incline == pytest.approx(0.0275, abs=1e-15)
    assert d.count == 1
    assert d.update(line, 1.0, 7.5, p, (0.06, 0.08)) is not None
    off = Detour(DetourParams(time=5.0))  # the guard off: the reading is ignored
    assert off.update(line, 1.0, 0.0, p, (0.6, 0.8)) is None
    assert off.update(line, 1.0, 5.5, p, (0.6, 0.8)) is not None and off.incline == 0.0


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="detour.rejoin"):
        DetourParams(time=10.0, ahead=0.5, rejoin=0.4)
    with pytest.raises(ConfigError, match="detour.offset"):
        DetourParams(time=10.0, offset=0.0)
    with pytest.raises(ConfigError, match="unknown|ofset"):
        DetourParams.from_dict({"ofset": 0.3})
    assert DetourParams.from_dict({"time": 12, "offset": 0.5}) == DetourParams(time=12.0, offset=0.5)
    with pytest.raises(ConfigError, match="detour.slope"):
        DetourParams(time=10.0, slope=50.0)
    with pytest.raises(ConfigError, match="detour.slope_filter"):
        DetourParams(time=10.0, slope=3.0, slope_filter=-1.0)
    assert not DetourParams(time=10.0).guarded and DetourParams(time=10.0, slope=3.0).guarded
    assert not DetourParams(slope=3.0).guarded  # the detour off: no guard either
    assert "slope" not in DetourParams(time=10.0).to_dict()  # summaries without the guard as before
    g = DetourParams(time=10.0, slope=3.0, slope_filter=5.0)
    assert DetourParams.from_dict(g.to_dict()) == g


def test_run_file_detour_table(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """`echinus run --config` takes a [detour] table: it reaches the controller, round-trips through
    summary.json's [detour], is absent from the summary when off (old summaries unchanged), and a bad key or
    the SIL plant is refused naming the file and key."""
    from echinus.eval.runs import RunConfig

    p = tmp_path / "run.toml"
    p.write_text("[run]\npath = 'line'\n[detour]\ntime = 15.0\nlimit = 8.0\ngrow = 0.0\n")
    cfg = RunConfig.from_toml(p)
    assert cfg.make_controller().detour == DetourParams(time=15.0, limit=8.0, grow=0.0)
    assert DetourParams.from_dict(cfg.to_dict()["detour"]) == cfg.detour
    assert "detour" not in RunConfig().to_dict()
    p.write_text("[run]\npath = 'line'\n[detour]\ntime = 15.0\nslope = 3.0\nslope_filter = 5.0\n")
    assert RunConfig.from_toml(p).detour == DetourParams(time=15.0, slope=3.0, slope_filter=5.0)
    p.write_text("[detour]\ntime = 15.0\nslope = 60.0\n")
    with pytest.raises(ConfigError, match=rf"{p}.*detour.slope = 60"):
        RunConfig.from_toml(p)
    p.write_text("[detour]\ntime = 15.0\nwait = 3\n")
    with pytest.raises(ConfigError, match=rf"{p}.*detour.*wait"):
        RunConfig.from_toml(p)
    p.write_text("[run]\nplant = 'sil'\n[detour]\ntime = 15.0\n")
    with pytest.raises(ConfigError, match=rf"{p}.*detour.time"):
        RunConfig.from_toml(p)
