"""The one seed rule (``echinus.util.seeds``): every entry point that hands out trial seeds uses it,
and none of them gives a test seed to an optimiser."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from echinus.util import seeds as S
from echinus.util.validation import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_the_rule_is_three_disjoint_ranges() -> None:
    assert S.seeds("tuning", 3) == [10_000, 10_001, 10_002]
    assert S.seeds("test", 2, start=5) == [30_005, 30_006]
    assert [S.split_of(s) for s in (0, 19, 9_999, 10_000, 29_999, 30_000, 39_999, 40_000)] == [
        "other", "other", "other", "tuning", "validation", "test", "test", "other"]
    assert S.seeds("test", 10) == S.seeds("test", 50)[:10]  # drawing more never moves a seed
    for split in S.SPLITS:
        assert all(S.split_of(s) == split for s in S.seeds(split, 200, start=S.SPLIT_SIZE - 200))
    with pytest.raises(ConfigError, match="never used for tuning"):
        S.seeds("test", 1, purpose="tune")
    with pytest.raises(ConfigError, match="test seeds"):
        S.check_tuning_seeds([10_000, 30_000])
    with pytest.raises(ConfigError, match="it has only"):
        S.seeds("tuning", 2, start=S.SPLIT_SIZE - 1)
    with pytest.raises(ConfigError, match="unknown"):
        S.seeds("train", 1)


def test_no_other_module_defines_a_seed_split() -> None:
    # One rule: a second split_of/seeds function anywhere (package, studies, benchmarks) is a second rule.
    allowed = ROOT / "src" / "echinus" / "util" / "seeds.py"
    offenders = []
    for p in [*(ROOT / "src").rglob("*.py"), *(ROOT / "benchmarks").rglob("*.py"), *(ROOT / "studies").rglob("*.py")]:
        if p == allowed:
            continue
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.FunctionDef) and node.name in ("split_of", "seeds", "check_tuning_seeds"):
                offenders.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name}")
    assert not offenders


def test_tuning_entry_points_refuse_test_seeds_and_use_the_rule() -> None:
    from echinus.tuning import tune_trials as T
    from echinus.tuning.sweep import _seeds
    from echinus.tuning.tune import TuneConfig

    # tune: its generations draw from the tuning split, its pick from validation
    pairs = T.trial_list(["boards", "slope"], "tuning", 5, 0, purpose="tune")
    assert {S.split_of(s) for _, s in pairs} == {"tuning"}
    with pytest.raises(ConfigError, match="never used for tuning"):
        T.trial_list(["boards"], "test", 1, purpose="tune")
    # tune's config refuses more generations x trials than the tuning split holds
    with pytest.raises(ConfigError, match="tuning seeds"):
        TuneConfig({"tune": {"generations": 1000, "trials": 11}, "params": {"k_p": [0.1, 2.0]}})
    # train (the learned policy): the same rule, the same refusal
    from echinus.tuning import policy_trials as P

    assert {S.split_of(s) for _, s in P.trial_list(["flat", "boards"], "tuning", 3, 6, purpose="tune")} == {"tuning"}
    with pytest.raises(ConfigError, match="never used for tuning"):
        P.trial_list(["boards"], "test", 1, purpose="tune")
    # sweep: {split, n, purpose} tables go through the same rule
    assert _seeds({"split": "validation", "n": 3}, None) == S.seeds("validation", 3)
    with pytest.raises(ConfigError, match="never used for tuning"):
        _seeds({"split": "test", "n": 3, "purpose": "tune"}, None)


def test_held_out_evaluations_draw_test_seeds_of_the_rule() -> None:
    from echinus.eval import benchmark as b
    from echinus.tuning import tune_trials as T

    assert [s for _, s in T.trial_list(["boards"], "test", 4)] == S.seeds("test", 4)
    assert b.seeds is S.seeds  # the terrain benchmark hands out the rule's seeds, not its own
