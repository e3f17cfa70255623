"""``echinus train`` (echinus.tuning.train): a tiny training end to end; resuming an interrupted training
gives what an uninterrupted one gives; a checkpoint of another config is refused (docs/learning.md)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path as FsPath

import numpy as np
import pytest

from echinus.cli import main
from echinus.control.law_files import load_policy
from echinus.tuning.train import TrainConfig, train
from echinus.util.validation import ConfigError

TINY = """
[train]
generations = 2
population = 3
trials = 1
validation = 1
candidates = 1
sigma0 = 0.3
[trials]
timeout = 8.0
stuck_time = 4.0
[[stage]]
families = ["flat"]
[[stage]]
from = 1
families = ["flat", "dead_leg"]
dead_at = [1.0, 2.0]
"""


def _cfg(tmp: FsPath, text: str = TINY, name: str = "t.toml") -> TrainConfig:
    (tmp / name).write_text(text)
    return TrainConfig.from_toml(tmp / name)


def test_tiny_training_end_to_end_and_resume_equals_uninterrupted(tmp_path: FsPath) -> None:
    cfg = _cfg(tmp_path)
    full = train(cfg, tmp_path / "a", jobs=2, progress=False)
    assert [h["families"] for h in full["history"]] == [["flat"], ["flat", "dead_leg"]]
    assert all(h["seeds"][0] >= 10000 and h["seeds"][1] < 20000 for h in full["history"])  # tuning seeds only
    assert 20000 <= full["validation"]["seeds"][0] <= full["validation"]["seeds"][1] < 30000
    for f in ("policy.toml", "train.json", "learning_curve.png", "train.toml"):
        assert (tmp_path / "a" / f).stat().st_size > 0
    assert train(cfg, tmp_path / "b", jobs=1, progress=False, stop_after=1) == {"stopped": 1}
    assert not (tmp_path / "b" / "policy.toml").exists()
    resumed = train(cfg, tmp_path / "b", jobs=1, progress=False)
    assert resumed["history"] == full["history"]
    assert resumed["validation"] == full["validation"]
    assert load_policy(tmp_path / "b" / "policy.toml") == load_policy(tmp_path / "a" / "policy.toml")
    # the CMA search moved off the start: the objectives of a generation differ
    assert len(set(full["history"][0]["objectives"])) > 1


def test_resume_refuses_a_changed_config(tmp_path: FsPath) -> None:
    train(_cfg(tmp_path), tmp_path / "a", progress=False, stop_after=1)
    other = _cfg(tmp_path, TINY.replace("sigma0 = 0.3", "sigma0 = 0.2"), "u.toml")
    with pytest.raises(ConfigError, match="checkpoint of another training config"):
        train(other, tmp_path / "a", progress=False)


def test_bad_training_files_name_the_key(tmp_path: FsPath) -> None:
    with pytest.raises(ConfigError, match="train.population"):
        _cfg(tmp_path, TINY.replace("population = 3", "population = 1"))
    with pytest.raises(ConfigError, match=r"stage\[0\].*families"):
        _cfg(tmp_path, TINY.replace('families = ["flat"]', 'families = ["lava"]', 1))
    with pytest.raises(ConfigError, match=r"stage\[1\]\.from"):
        _cfg(tmp_path, TINY.replace("from = 1", "from = 0"))


def test_cli_train_then_run_with_the_policy(tmp_path: FsPath) -> None:
    one = TINY.replace("generations = 2", "generations = 1").replace('[[stage]]\nfamilies = ["flat"]\n', "")
    (tmp_path / "t.toml").write_text(one.replace("from = 1\n", "from = 0\n"))
    assert main(["train", str(tmp_path / "t.toml"), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    assert main(["run", "--path", "line", "--timeout", "5", "--policy", str(tmp_path / "o" / "policy.toml"),
                 "--out", str(tmp_path / "r"), "--quiet", "--no-html"]) == 0
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    pol = tomllib.loads((tmp_path / "o" / "policy.toml").read_text())["policy"]
    assert summary["config"]["policy"]["a"] == pol["a"]  # the run records the policy that drove it


def test_held_out_evaluation_pairs_the_law_with_the_policy_on_test_seeds() -> None:
    """The law-imitating policy is the law: every paired outcome agrees (McNemar 0 / 0), on test seeds."""
    from echinus.control.policy import PolicyParams
    from echinus.tuning.evaluate import evaluate_policy, markdown

    law = PolicyParams(("one",), 1.0)
    res = evaluate_policy(law, boards=1, slopes=1, flat=1, jobs=2, log=lambda s: None, dead_legs=1,
                          other=PolicyParams(("one", "kick"), 1.0, mix=(1.0, 0.0)))  # the law too (M = 1)
    for name in ("boards", "uphill", "slope", "flat"):
        assert res[name]["seeds"][0] >= 30000
        for m in ("mcnemar", "mcnemar_other"):
            assert res[name][m]["gained"] == res[name][m]["lost"] == 0
        assert res[name]["law"] == res[name]["policy"] == res[name]["other"]
    assert res["dead_leg"]["law"] == res["dead_leg"]["policy"] == res["dead_leg"]["other"]
    md = markdown(res)
    assert "McNemar policy vs law" in md and "McNemar policy vs other" in md
    assert all(line.count("|") == md.splitlines()[0].count("|") for line in md.splitlines())  # a table


def test_bad_files_and_outputs_are_clear_errors(tmp_path: FsPath) -> None:
    # the one loading path (issue 24): a binary training file, a truncated checkpoint, a user's folder
    # under an output's name; nothing is computed before the check
    (tmp_path / "bin.toml").write_bytes(b"\x00\x01\x02[train]\n")
    with pytest.raises(ConfigError, match="bin.toml"):
        TrainConfig.from_toml(tmp_path / "bin.toml")
    cfg = _cfg(tmp_path)
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "checkpoint.pkl").write_bytes(b"\x80\x04\x95")  # a pickle cut short
    with pytest.raises(ConfigError, match="checkpoint"):
        train(cfg, tmp_path / "c", jobs=1, progress=False)
    (tmp_path / "d" / "policy.toml").mkdir(parents=True)  # a folder of the user's
    with pytest.raises(ConfigError, match="policy.toml"):
        train(cfg, tmp_path / "d", jobs=1, progress=False)
    assert (tmp_path / "d" / "policy.toml").is_dir()
    with pytest.raises(ConfigError, match="--jobs"):
        train(cfg, tmp_path / "e", jobs=100_000, progress=False)


def _rows(fam: str, ok: list[bool], t: float = 50.0) -> list[dict[str, object]]:
    return [{"family": fam, "seed": 20000 + i, "outcome": "reached" if o else "stuck", "duration_s": t,
             "completion": 1.0 if o else 0.5} for i, o in enumerate(ok)]


def test_pick_refuses_a_candidate_worse_than_the_law_on_any_family() -> None:
    """The guard: a faster candidate that loses 8 of 10 boards to the law (McNemar p = 0.008) is out however
    good its mean objective; one that is only faster wins; the law on a tie and when none is left."""
    from echinus.tuning.train import pick

    law = _rows("boards", [True] * 8 + [False] * 2) + _rows("flat", [True] * 10, t=80.0)
    fast_bad = _rows("boards", [False] * 10) + _rows("flat", [True] * 10, t=1.0)
    fast_ok = _rows("boards", [True] * 8 + [False] * 2) + _rows("flat", [True] * 10, t=70.0)
    lv = [1.0, 0.0]
    res = pick(law, [("bad", [0.0, 1.0], fast_bad), ("ok", [0.5, 1.0], fast_ok)], lv, 100.0, 10.0, 0.2)
    bad, ok = res["candidates"]
    assert bad["families"]["boards"]["lost"] == 8 and bad["families"]["boards"]["worse"] and not bad["passed"]
    assert bad["objective"] > ok["objective"] > res["law"]["objective"]  # bad is the best on the mean ...
    assert res["chosen"] == "ok" and res["vector"] == [0.5, 1.0]  # ... and still refused
    res = pick(law, [("bad", [0.0, 1.0], fast_bad), ("same", [0.2, 0.0], law)], lv, 100.0, 10.0, 0.2)
    assert res["chosen"] == "law" and res["vector"] == lv  # a tie goes to the law


def test_free_numbers_only_and_a_validation_table(tmp_path: FsPath) -> None:
    """train.free: CMA-ES moves only w_law and the shares, every other number stays the start's; the pick
    runs the validation table's families and counts, paired with the law."""
    text = (TINY.replace("generations = 2", "generations = 1").replace("validation = 1\n", "")
            .replace("candidates = 1", 'candidates = 1\nfree = ["w_law", "mix"]\nbaseline = true\n'
                     "validation = {flat = 2, dead_leg = 1}")
            + '[policy]\nsignals = ["one", "kick"]\nw_law = 0.5\ngain = 2.0\nkick_hold = 1.0\nmix = [0.0, 1.0]\n')
    cfg = _cfg(tmp_path, text.replace('[[stage]]\nfamilies = ["flat"]\n', "").replace("from = 1\n", "from = 0\n"))
    assert list(cfg.free_index()) == [0, 2 + 64, 2 + 64 + 1]
    res = train(cfg, tmp_path / "o", jobs=2, progress=False)
    start = cfg.start.vector()
    for h in res["history"]:
        for key in ("vector_best", "vector_mean"):
            x = h[key]
            assert [x[i] for i in range(len(x)) if i not in (0, 66, 67)] == [start[i] for i in range(len(x))
                                                                          if i not in (0, 66, 67)]
        assert "law_objective" in h
    val = res["validation"]
    assert val["families"] == {"flat": 2, "dead_leg": 1} and val["trials"] == 3
    assert all(set(c["families"]) == {"flat", "dead_leg"} for c in val["candidates"])
    assert val["chosen"] in ["law"] + [c["name"] for c in val["candidates"]]
    with pytest.raises(ConfigError, match="train.free"):
        _cfg(tmp_path, text.replace('free = ["w_law", "mix"]', 'free = ["legs"]'), "bad.toml")


def test_free_rows_of_one_signal(tmp_path: FsPath) -> None:
    """train.free "a.lateral", "b.lateral", "mix.lateral": exactly that signal's rows move (a, b: 16 numbers
    each, mix: one), in the vector's order; a row of a signal not in policy.signals, of a block that has no
    rows, or beside its whole block is refused naming the key."""
    pol = '[policy]\nsignals = ["one", "uphill", "lateral"]\nw_law = 1.0\n'
    text = TINY.replace("candidates = 1", 'candidates = 1\nfree = ["mix.lateral", "b.lateral", "a.lateral"]')
    cfg = _cfg(tmp_path, text + pol)
    n = 16 * 3
    assert list(cfg.free_index()) == [*range(2 + 32, 2 + 48), *range(2 + n + 32, 2 + n + 48), 2 + 2 * n + 2]
    x = cfg.full_vector(np.arange(33.0) + 1.0)
    pol_x = cfg.start.with_vector(x)
    assert pol_x.a[32:] == tuple(np.arange(16.0) + 1.0) and pol_x.b[32:] == tuple(np.arange(16.0) + 17.0)
    assert pol_x.mix == (0.0, 0.0, 33.0) and pol_x.a[:32] == cfg.start.a[:32] and pol_x.w_law == 1.0
    for bad in ('["a.turn"]', '["gain.lateral"]', '["a", "a.lateral"]', '["a.lateral", "a.lateral"]'):
        with pytest.raises(ConfigError, match="train.free"):
            _cfg(tmp_path, TINY.replace("candidates = 1", f"candidates = 1\nfree = {bad}") + pol, "bad.toml")


def test_a_training_start_with_the_turn_signal_keeps_its_settings(tmp_path: FsPath) -> None:
    """[policy] may start from the turn signal: turn_tau and turn_dead are settings every candidate keeps;
    "turn" without a turn_tau is refused naming the training file."""
    turn = '[policy]\nsignals = ["one", "turn"]\nw_law = 1.0\nmix = [0.0, 5.0]\nturn_tau = 4.0\nturn_dead = 0.1\n'
    cfg = _cfg(tmp_path, TINY + turn)
    cand = cfg.start.with_vector(cfg.start.vector() + 0.01)
    assert (cand.turn_tau, cand.turn_dead, cand.signals) == (4.0, 0.1, ("one", "turn"))
    with pytest.raises(ConfigError, match=r"bad\.toml.*policy\.turn_tau"):
        _cfg(tmp_path, TINY + turn.replace("turn_tau = 4.0\n", ""), "bad.toml")


def test_a_training_start_with_the_start_signal_runs_to_its_pick(tmp_path: FsPath) -> None:
    """The packaged policy's signals include "start", which needs its window: the pick's law (w_law = 1, all
    else 0) keeps the start's settings, so a training from it reaches its pick (it once stopped there with
    "policy.start_time = 0.0"); the policy it writes keeps the window."""
    one = TINY.replace("generations = 2", "generations = 1").replace('[[stage]]\nfamilies = ["flat"]\n', "")
    start = ('[policy]\nsignals = ["one", "start"]\nw_law = 1.0\nmix = [0.0, 3.0]\nstart_time = 20.0\n'
             'start_dead = 0.1\n')
    cfg = _cfg(tmp_path, one.replace("from = 1\n", "from = 0\n") + start)
    res = train(cfg, tmp_path / "o", jobs=2, progress=False)
    assert res["validation"]["chosen"] in ["law"] + [c["name"] for c in res["validation"]["candidates"]]
    assert "objective" in res["validation"]["law"]
    assert load_policy(tmp_path / "o" / "policy.toml").start_time == 20.0
