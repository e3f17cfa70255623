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


def test_registered_ids_build_the_envs_with_kwargs_passed_through() -> None:
    from echinus.envs import ROLLING_ID

    env = gym.make(ROLLING_ID, action_mode="law", random_attitude=False)
    assert isinstance(env.unwrapped, EchinusEnv) and env.unwrapped.action_mode == "law"
    assert env.unwrapped.random_attitude is False and env.action_space.shape == (2,)
    # The module-prefixed id imports echinus.envs itself (Gymnasium 1.x loads no plugin entry points).
    assert isinstance(gym.make("echinus.envs:" + ROLLING_ID).unwrapped, EchinusEnv)
    venv = gym.make_vec(ROLLING_ID, num_envs=3, settle=0.1)
    assert isinstance(venv, EchinusVectorEnv) and venv.num_envs == 3 and venv.settle_steps == 200
    sync = gym.make_vec(ROLLING_ID, num_envs=2, vectorization_mode="sync", settle=0.1)
    obs, _ = sync.reset(seed=0)
    assert obs.shape == (2, 9) and obs.dtype == sync.single_observation_space.dtype


def test_observations_are_in_the_dtype_of_their_spaces() -> None:
    env = EchinusEnv(settle=0.1)
    check_env(env, skip_render_check=True)  # checks reset's and step's dtype against the space
    obs, _ = env.reset(seed=1)
    step_obs = env.step(env.action_space.sample())[0]
    assert obs.dtype == step_obs.dtype == env.observation_space.dtype == np.float32
    ve = EchinusVectorEnv(2, settle=0.1)
    obs, _ = ve.reset(seed=1)
    step_obs = ve.step(np.zeros((2, 12)))[0]
    assert obs.dtype == step_obs.dtype == ve.single_observation_space.dtype == ve.observation_space.dtype
    assert ve.observation_space.contains(step_obs)


def test_rgb_array_render_draws_the_robot_and_follows_its_state() -> None:
    from echinus.envs import ROLLING_ID
    from echinus.envs.render import FOOT_CONTACT

    assert EchinusEnv().render() is None  # render_mode=None
    env = EchinusEnv(render_mode="rgb_array", random_attitude=False, settle=0.2)
    assert "rgb_array" in env.metadata["render_modes"] and env.metadata["render_fps"] == pytest.approx(20.0)
    env.reset(seed=0)
    img = env.render()
    assert img is not None and img.shape == (240, 320, 3) and img.dtype == np.uint8
    assert np.array_equal(img, env.render())  # the same state, the same image
    # The settled robot stands on feet that touch the ground: their colour is in the image.
    contact = np.round(np.array(FOOT_CONTACT) * 255).astype(np.uint8)
    assert np.all(img == contact, axis=-1).sum() > 10
    for _ in range(10):
        env.step(np.ones(12, dtype=np.float32))  # every leg out: another state, another image
    moved = env.render()
    assert moved is not None and np.mean(np.any(moved != img, axis=-1)) > 0.01
    with pytest.raises(ValueError, match="render_mode"):
        EchinusEnv(render_mode="human")
    check_env(gym.make(ROLLING_ID, render_mode="rgb_array", settle=0.1).unwrapped)  # its render check too


def test_vector_env_renders_robot_zero() -> None:
    ve = EchinusVectorEnv(2, render_mode="rgb_array", settle=0.1)
    assert EchinusVectorEnv(2).render() is None
    ve.reset(seed=2)
    img = ve.render()
    assert img is not None and img.shape == (240, 320, 3) and img.dtype == np.uint8
    ve.step(np.ones((2, 12)))
    after = ve.render()
    assert after is not None and not np.array_equal(after, img)


def _still() -> object:
    """A scenario: the robot resting upright at the route's start on flat ground (no settling added)."""
    from echinus.model.robot import RobotSpec
    from echinus.model.terrain import Terrain
    from echinus.sim.world import World

    def make(rng: np.random.Generator) -> tuple[World, Terrain]:
        spec, terrain = RobotSpec.paper12(), Terrain.flat()
        w = World(spec, terrain)
        w.reset(position=(0.0, 0.0, spec.rest_height()))
        return w, terrain

    return make


def test_stuck_rule_ends_a_still_robot_after_stuck_time() -> None:
    # Zero leg speeds on flat ground: no progress, so the episode ends "stuck" on the first step past
    # stuck_time = 1 s (period 0.05 s: step 21, t = 1.05 s), terminated (not truncated), in both envs.
    task = RouteTask(length=1.0, stuck_time=1.0, imu_noise=0.0, camera_noise=0.0)
    env = EchinusEnv(task=task, scenario=_still())
    check_env(env, skip_render_check=True)
    env.reset(seed=0)
    ends = [env.step(np.zeros(12, dtype=np.float32)) for _ in range(21)]
    assert [e[2] for e in ends] == [False] * 20 + [True] and not any(e[3] for e in ends)
    assert ends[-1][4]["stuck"] and not ends[-1][4]["fell"] and ends[-1][4]["time"] == pytest.approx(1.05)
    ve = EchinusVectorEnv(2, task=task, scenario=_still(), settle=0.0)
    ve.reset(seed=0)
    steps = [ve.step(np.zeros((2, 12))) for _ in range(21)]
    assert [bool(s[2].all()) for s in steps] == [False] * 20 + [True] and steps[-1][4]["stuck"].all()
    with pytest.raises(ValueError, match="stuck_time"):
        RouteTask(stuck_time=0.0)


def test_same_step_autoreset_returns_the_new_start_and_the_final_observation() -> None:
    # A 6 cm route on a scenario start (reached at 1 cm of progress): episodes end often. Same-step
    # autoreset: the ending step returns the new episode's first observation (the robot back at the start),
    # the ended one's in final_obs, and pays its reward (no zero-reward placing step); the new robot then
    # runs as one World would.
    task = RouteTask(length=0.06, imu_noise=0.0, camera_noise=0.0)
    ve = EchinusVectorEnv(2, task=task, scenario=_still(), settle=0.0, autoreset_mode="same_step")
    assert ve.metadata["autoreset_mode"] is gym.vector.AutoresetMode.SAME_STEP
    ve.reset(seed=0)
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(200):
        act = rng.uniform(-1, 1, size=(2, 12))
        obs, r, term, trunc, info = ve.step(act)
        done = term | trunc
        if done.any():
            ends += int(done.sum())
            assert np.array_equal(info["_final_obs"], done) and info["final_obs"].shape == (2, 9)
            assert np.all(obs[done, 4] == 0.0) and np.all(info["final_obs"][done & term, 4] >= 0.01 - 1e-6)
            assert np.all(info["progress"][done & term] >= 0.01)
            assert np.all(r[done & term] > 5.0)  # the reach bonus (10) is paid on the ending step
            i = int(np.flatnonzero(done)[0])
            w = ve._batch.world(i)
            a2 = rng.uniform(-1, 1, size=(2, 12))
            ve.step(a2)
            w.step(np.clip(a2[i], -1, 1) * w.robot.leg_speed, ve.steps)
            assert np.array_equal(w.state.position, ve._batch.positions()[i])  # the new robot as one World
        else:
            assert "final_obs" not in info
    assert ends > 0
    with pytest.raises(Exception, match="autoreset_mode"):
        EchinusVectorEnv(1, autoreset_mode="sometimes")
