"""The omnidirectional acceptance test of the control issue, on the compiled batch loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from echinus.control.gait import GaitParams
from echinus.eval.omni import omni_trials


def test_default_law_rolls_along_every_heading_from_every_attitude() -> None:
    # 50 uniform random attitudes x 8 headings, flat ground, 60 s each: at least 1 m along the
    # heading with the sideways drift under 15 % of the distance travelled.
    r = omni_trials(GaitParams(), n_attitudes=50, n_headings=8, seed=0)
    assert r.success.size == 400
    failed = np.flatnonzero(~r.success)
    assert failed.size == 0, (
        f"{failed.size} of 400 starts failed: headings {np.degrees(r.heading[failed]).round()} "
        f"along {r.along[failed].round(2)} lateral {r.lateral[failed].round(2)}")


def test_paper_law_stalls_at_dead_points() -> None:
    # Eq. (19) as written (law="paper"): about half the starts stall (docs/gait.md), far from 100 %.
    r = omni_trials(GaitParams(law="paper"), n_attitudes=10, n_headings=8, seed=0, duration=40.0)
    assert 0.2 < r.rate < 0.8
    # From the recorded centres, not from the success rule: every start that never reached 1 m is at
    # rest (a stall, not a slow roll): its centre moved under 1 mm over the last 10 s, while the
    # rolling robot covers ~0.6 m in 10 s.
    stalled = np.isnan(r.t_goal)
    assert r.track is not None and r.track.shape == (80, int(round(40.0 / r.record_period)), 2)
    last = r.track[:, -int(round(10.0 / r.record_period)):, :]
    moved = np.max(np.linalg.norm(last - last[:, -1:, :], axis=2), axis=1)
    assert np.all(moved[stalled] < 1e-3), moved[stalled].max()
    assert np.all(moved[~stalled] > 0.1)  # and the starts that rolled past 1 m were still rolling
    # ... after one tip over a support edge (0.11 m) or two (0.25 m), as measured in docs/gait.md.
    dist = np.linalg.norm(r.track[stalled, -1, :], axis=1)
    tips = np.minimum(np.abs(dist - 0.11), np.abs(dist - 0.25))
    assert np.all(tips < 0.015), dist[tips >= 0.015]


def test_judge_the_one_success_rule() -> None:
    """Constructed tracks: along the heading with a lateral offset of 10 % (success), 20 % (the drift rule
    fails it) and a track that stops short of the distance (never reached: the last record is judged)."""
    from echinus.eval.omni import judge

    s = (np.arange(13) / 10.0)[:, None]  # 10 / 10 is exactly 1.0
    psi = np.array([0.0, math.pi / 2, 0.0])
    xy = np.stack([np.hstack([s, 0.1 * s]),                    # heading +x, 10 % to the left
                   np.hstack([0.2 * s, s]),                    # heading +y, 20 % to its right
                   np.hstack([0.5 * s, 0.0 * s])])             # gets only 0.6 m
    j = judge(xy, psi)
    assert j.reached.tolist() == [True, True, False]
    assert j.index.tolist() == [10, 10, 12]
    assert j.success.tolist() == [True, False, False]
    assert j.lateral_ratio[:2] == pytest.approx([0.1, 0.2])
    assert j.along[2] == pytest.approx(0.6)
