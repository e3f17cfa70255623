"""The omnidirectional acceptance test of the control issue, on the compiled batch loop."""

from __future__ import annotations

import numpy as np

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
    stalled = np.isnan(r.t_goal)
    assert np.all(np.abs(r.along[stalled]) < 1.0)
