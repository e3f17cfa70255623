"""The Gymnasium environments: the checker, seeding, the reward's bookkeeping, the law action and
the vector environment against one World per robot."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the environments need the envs extra: pip install 'echinus[envs]'")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from echinus.envs import EchinusEnv, EchinusVectorEnv, RouteTask  # noqa: E402
from echinus.envs.rolling import law_params  # noqa: E402


@pytest.mark.parametrize("kw", [{}, {"action_mode": "law"}, {"terrain": "heightfield", "random_heading": True}])
def test_env_passes_gymnasiums_checker(kw: dict[str, object]) -> None:
    check_env(EchinusEnv(**kw), skip_render_check=True)


def test_mujoco_env_passes_the_checker() -> None:
    pytest.importorskip("mujoco", reason="the MuJoCo engine needs the mujoco extra")
    check_env(EchinusEnv(engine="mujoco", settle=0.1), skip_render_check=True)
    check_env(EchinusEnv(engine="mujoco", action_mode="law", settle=0.1), skip_render_check=True)


def test_seeded_reset_replays_exactly_and_rewards_add_up_to_progress() -> None:
    task = RouteTask(length=1.0, cross_weight=0.0, reach_bonus=0.0, fall_penalty=0.0)
    runs = []
    for _ in range(2):
        env = EchinusEnv(task=task)
        obs, _ = env.reset(seed=11)
        env.action_space.seed(5)
        best0, total, seq = env._best, 0.0, [obs]
        for _ in range(60):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            total += r
            seq.append(obs)
        runs.append(np.array(seq))
        # With only the progress term, the rewards sum to 100 x the best progress gained [m].
        assert total == pytest.approx(100.0 * (info["progress"] - best0), abs=1e-9)
    assert np.array_equal(runs[0], runs[1])
    other, _ = EchinusEnv(task=task).reset(seed=12)
    assert not np.array_equal(other, runs[0][0])


def test_law_action_rolls_the_robot_along_the_route() -> None:
    # The default law (alpha 15, beta 75 deg) as an action rolls ~2-4 cm/s (docs/control.md).
    a = np.array([(15 - 5) / 35 * 2 - 1, (75 - 50) / 35 * 2 - 1], dtype=np.float32)
    p = law_params(a)
    assert (p.alpha_deg, p.beta_deg) == (pytest.approx(15.0), pytest.approx(75.0))
    env = EchinusEnv(action_mode="law", random_attitude=False)
    env.reset(seed=0)
    for _ in range(400):  # 20 s
        obs, r, term, trunc, info = env.step(a)
    assert info["progress"] > 0.2 and not info["fell"] and abs(obs[5]) < 0.15


def test_vector_env_is_one_world_per_robot_and_resets_next_step() -> None:
    ve = EchinusVectorEnv(3, task=RouteTask(length=0.05, imu_noise=0.0, camera_noise=0.0), settle=0.1)
    obs, _ = ve.reset(seed=3)
    assert obs.shape == (3, 9) and ve.observation_space.contains(obs)
    singles = [ve._batch.world(i) for i in range(3)]
    rng = np.random.default_rng(0)
    done_seen = False
    for _ in range(40):
        act = rng.uniform(-1, 1, size=(3, 12))
        was_done = ve._done.copy()
        obs, r, term, trunc, _info = ve.step(act)
        for i, w in enumerate(singles):
            if was_done[i]:  # autoreset: this step only placed a new robot
                singles[i] = ve._batch.world(i)
                assert r[i] == 0.0 and not term[i]
            else:
                w.step(np.clip(act[i], -1, 1) * w.robot.leg_speed, ve.steps)
                assert np.array_equal(w.state.position, ve._batch.positions()[i])  # bit-identical
        done_seen |= bool(term.any())
    assert done_seen  # a 5 cm route is reached: episodes ended and restarted
