"""studies/ppo_vs_es.py's pieces: `train`'s trials as env episodes (the closed loop's plant, terrain and start
state), the scoring through the env, and (with the ``rl`` extra: stable-baselines3 and torch) a tiny PPO on
them: shapes, finite numbers, the same parameters from the same seed."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from study_loader import load_study

pytest.importorskip("gymnasium", reason="the environments need the envs extra: pip install 'echinus[envs]'")

ROOT = Path(__file__).resolve().parents[1]


def _study() -> ModuleType:
    return load_study("ppo_vs_es")


def test_an_episode_starts_where_trains_closed_loop_trial_starts() -> None:
    # The env's episode for (boards, s) is the plant the closed loop drives (the prototype of seed s: its
    # leg gains, contact, yaw offset), on the same terrain, in the same start state (loop._start).
    from echinus.control.loop import _start
    from echinus.tuning import policy_trials as P

    pv = _study()
    diff = pv.STAGES[1]
    for family in pv.FAMILIES:
        w, terrain = pv.trial_world(family, 20050, diff)
        sp, _ = P.trial_spec(None, family, 20050, diff, "prototype", pv.TIMEOUT, pv.STUCK)
        _start(sp.plant, sp.controller, sp.initial)
        assert np.array_equal(w.state.position, sp.plant.state.position)
        assert np.array_equal(w.state.orientation, sp.plant.state.orientation)  # the prototype's yaw offset
        assert w.robot.leg_speed == sp.plant.robot.leg_speed and w.contact == sp.plant.contact
        probe = np.array([[0.5, 0.1, 0.0], [1.5, -0.2, 0.05]])
        assert np.array_equal(terrain.signed_distance(probe)[0], sp.plant.terrain.signed_distance(probe)[0])


def test_scoring_through_the_env_is_trains_objective() -> None:
    # Zero leg speeds: no progress, so each trial ends stuck on the first 0.05 s step past 30 s, completion 0,
    # hence objective 0 (reached would be >= 1).
    pv = _study()
    trials = pv.val_trials(1, pv.VAL_START)
    rows = pv.score_env(lambda o: np.zeros((o.shape[0], 12)), trials, pv.STAGES[1])
    assert [(r["family"], r["seed"]) for r in rows] == trials
    assert all(r["outcome"] == "stuck" and r["duration_s"] == pytest.approx(30.05) for r in rows)
    assert all(abs(r["completion"]) < 0.01 for r in rows) and pv.objective(rows) < 0.01


def test_a_tiny_ppo_runs_on_the_trials_and_replays_under_its_seed() -> None:
    pytest.importorskip("stable_baselines3", reason="PPO needs the rl extra: pip install 'echinus[rl]'")
    import torch

    pv = _study()

    def train() -> tuple[object, dict[str, torch.Tensor]]:
        vec = pv.sb3_vec_env(pv.make_env(2, pv.Trials(pv.STAGES[0], start=5000)))
        model = pv.make_ppo(vec, seed=3, n_steps=64, batch_size=32)
        model.learn(256)  # 2 updates of 2 x 64 steps
        return model, {k: x.detach().clone() for k, x in model.policy.state_dict().items()}

    model, a = train()
    _, b = train()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)  # the same seed, the same policy
    assert all(torch.isfinite(x).all() for x in a.values())
    obs = np.zeros((2, 9), dtype=np.float32)
    act, _ = model.predict(obs, deterministic=True)
    assert act.shape == (2, 12) and np.all(np.isfinite(act)) and np.all(np.abs(act) <= 1.0)
    assert model.num_timesteps == 256
