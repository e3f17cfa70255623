"""studies/board_escape.py (docs/learning.md, "A move off the pile"): its search's encoding round-trips every
candidate it stores, every candidate is a valid [pile_move] table, and a cheap held-out family run pairs the
move with the policy and finds the runs without a move identical."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from echinus.control.pile_move import PileMoveParams
from study_loader import load_study


def test_candidates_are_valid_tables_and_the_search_box_round_trips() -> None:
    mod = load_study("board_escape")
    for name, c in mod.CANDIDATES.items():
        p = PileMoveParams.from_dict(c)
        assert p.enabled, name
        if len(c["moves"]) == mod.PHASES and 6.0 <= c["time"] <= 20.0 and 0.3 <= c["phase"] <= 3.0:
            back = mod.decode(mod.encode(c))
            assert back["time"] == pytest.approx(c["time"], abs=1e-4)
            np.testing.assert_allclose(back["moves"], c["moves"], atol=1e-4)


def test_flat_family_pairs_and_untriggered_runs_are_identical(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    mod = load_study("board_escape")
    monkeypatch.setattr(sys, "argv", ["board_escape.py", "family", "--family", "flat", "--n", "2", "--jobs", "1",
                                      "--pick", "s1", "--out", str(tmp_path)])
    mod.main()
    res = json.loads((tmp_path / "flat.json").read_text())
    assert res["policy"]["trials"] == 2 and res["vs_policy"]["gained"] + res["vs_policy"]["lost"] <= 2
    assert res["identical_untriggered"] == 2 - res["triggered"]
