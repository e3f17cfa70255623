"""``EchinusVectorEnv``: B robots in one ``BatchWorld``, stepped by one compiled call per step.

The same task as ``EchinusEnv`` (``echinus.envs.task``) with leg-speed actions, batched: actions
(B, N) in [-1, 1] x leg_speed, observations (B, 9). Episodes that end are reset at the next
``step`` (Gymnasium's next-step autoreset: that step returns the reset observation, reward 0),
each from the vector environment's own seeded random stream; with ``autoreset_mode="same_step"``
(what stable-baselines3's VecEnv does) in the same step: the step returns the new episode's first
observation and, in ``info["final_obs"]`` (rows ``info["_final_obs"]``), the ended one's last.

``scenario``: a function ``scenario(rng) -> (world, terrain)`` that makes each new episode's robot
instead of the env's own draw: a World (or a plant of echinus.sim.plants, e.g. a prototype) on
``terrain``, already in its start state (no settling is added to it). A study's trials (terrain
family, plant and seed of echinus.util.seeds) become episodes this way (studies/ppo_vs_es.py).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from echinus.envs.render import check_render_mode, render_robot
from echinus.envs.rolling import start_pose
from echinus.envs.task import (
    MAX_NUM_ENVS,
    OBS_SIZE,
    FallCheck,
    RouteTask,
    check_action,
    check_robot,
    check_timing,
    not_reset,
    obs_bounds,
)
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.model.terrain_gen import FAMILIES, generate
from echinus.sim.world import DEFAULT_DT, BatchWorld, World
from echinus.util import validation as v


class EchinusVectorEnv(gym.vector.VectorEnv[NDArray[np.float32], NDArray[Any], NDArray[Any]]):
    """``num_envs`` robots on ``terrain`` (a Terrain, None = flat, or a benchmark family: one new
    terrain per episode and robot) stepped together on ``threads`` threads (0 = all cores)."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"],
                                "render_fps": 20}  # per instance: one frame per action

    def __init__(self, num_envs: int, terrain: Terrain | str | None = None, task: RouteTask | None = None,
                 robot: RobotSpec | None = None, action_period: float = 0.05, dt: float = DEFAULT_DT,
                 random_attitude: bool = True, settle: float = 0.5, threads: int = 0,
                 render_mode: str | None = None,
                 scenario: Callable[[np.random.Generator], tuple[World, Terrain]] | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP) -> None:
        v.integer(num_envs, "num_envs", 1, MAX_NUM_ENVS)
        modes = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        mode = autoreset_mode.name.lower() if isinstance(autoreset_mode, AutoresetMode) else autoreset_mode
        if mode not in modes:
            raise v.ConfigError(f"autoreset_mode = {autoreset_mode!r} is unknown; allowed: {', '.join(modes)}")
        self.autoreset_mode = modes[mode]
        if isinstance(terrain, str) and terrain not in FAMILIES:
            raise v.ConfigError(f"terrain = {terrain!r} is unknown; allowed: a Terrain or {', '.join(FAMILIES)}")
        self.num_envs = int(num_envs)
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self.robot = check_robot(robot)
        self.task = task if task is not None else RouteTask()
        self.dt, self.steps, self.settle_steps = check_timing(dt, action_period, settle)
        self.terrain_spec = terrain
        self.period = self.steps * self.dt
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.period, "autoreset_mode": self.autoreset_mode}
        self.random_attitude = bool(random_attitude)
        n = self.robot.n_legs
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        lo, hi = obs_bounds(self.task.length)
        self.single_observation_space = gym.spaces.Box(lo, hi, shape=(OBS_SIZE,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        fixed = terrain if isinstance(terrain, Terrain) else Terrain.flat()
        self._terrains = [fixed] * self.num_envs
        self._falls = [FallCheck(fixed)] * self.num_envs
        self._batch = BatchWorld([World(self.robot, fixed, dt=self.dt)], threads)  # replaced at reset
        self._threads = threads
        if scenario is not None and not callable(scenario):
            raise TypeError(f"scenario = {scenario!r} must be a function rng -> (World, Terrain)")
        self.scenario = scenario
        self._best = np.zeros(self.num_envs)
        self._mark, self._mark_t = np.zeros(self.num_envs), np.zeros(self.num_envs)  # the stuck rule's
        self._done = np.zeros(self.num_envs, dtype=bool)
        self._t = np.zeros(self.num_envs)  # [s] episode time (after the settling)
        self._np_random: np.random.Generator = np.random.default_rng()
        self._reset_done = False

    def _place(self, i: int) -> World:
        """A fresh world for robot i: the terrain (a new draw for a family), the start pose, settled; or
        the scenario's."""
        if self.scenario is not None:
            w, terrain = self.scenario(self._np_random)
            if w.robot.n_legs != self.robot.n_legs:
                raise ValueError(f"scenario made a robot of {w.robot.n_legs} legs; this env's has {self.robot.n_legs}")
            self._terrains[i], self._falls[i] = terrain, FallCheck(terrain)
            return w
        if isinstance(self.terrain_spec, str):
            self._terrains[i] = generate(self.terrain_spec, int(self._np_random.integers(0, 2**31 - 1))).terrain
            self._falls[i] = FallCheck(self._terrains[i])
        w = World(self.robot, self._terrains[i], dt=self.dt)
        pos, q = start_pose(self._np_random, self.robot, self._terrains[i], self.task.start, self.random_attitude)
        w.reset(position=pos, orientation=q.tolist())
        if self.settle_steps:
            w.step(np.zeros(self.robot.n_legs), self.settle_steps)
        return w

    def _observe(self) -> NDArray[np.float32]:
        obs = self.task.observe(self._np_random, self._batch.positions()[:, :2], self._batch.orientations())
        return obs.astype(self.single_observation_space.dtype, copy=False)  # the space's dtype, always

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None) -> tuple[
            NDArray[np.float32], dict[str, Any]]:
        if seed is not None:
            self._np_random = np.random.default_rng(seed)
        worlds = [self._place(i) for i in range(self.num_envs)]
        self._batch = BatchWorld(worlds, self._threads)
        self._best = np.clip(self.task.route_frame(self._batch.positions()[:, :2])[0], 0.0, None)
        self._mark, self._mark_t = self._best.copy(), np.zeros(self.num_envs)
        self._done[:] = False
        self._t = np.zeros(self.num_envs)
        self._reset_done = True
        return self._observe(), {}

    def step(self, actions: NDArray[Any]) -> tuple[NDArray[np.float32], NDArray[Any], NDArray[Any], NDArray[Any],
                                                  dict[str, Any]]:
        if not self._reset_done:
            raise not_reset("EchinusVectorEnv")
        a = check_action(actions, (self.num_envs, self.robot.n_legs), "actions")
        # Next-step autoreset: robots whose episode ended last step start a new one now.
        for i in np.flatnonzero(self._done):
            self._batch._b.set_world(int(i), self._place(int(i))._w)
        a[self._done] = 0.0
        self._batch.step(np.clip(a, -1.0, 1.0) * self.robot.leg_speed, self.steps)  # one compiled call, B robots
        pos = self._batch.positions()
        if isinstance(self.terrain_spec, str) or self.scenario is not None:
            fell = np.array([f(p)[0] for f, p in zip(self._falls, pos, strict=True)])
        else:  # one terrain: one query for the whole batch
            fell = self._falls[0](pos)
        r, best, reached = self.task.reward(self._best, pos[:, :2], fell, self.period)
        reset_now = self._done.copy()
        best[reset_now] = np.clip(self.task.route_frame(pos[reset_now, :2])[0], 0.0, None)
        r[reset_now] = 0.0
        self._best = best
        self._t = np.where(reset_now, 0.0, self._t) + self.period
        self._mark[reset_now], self._mark_t[reset_now] = best[reset_now], 0.0
        stuck, self._mark, self._mark_t = self.task.stuck(best, self._mark, self._mark_t, self._t)
        stuck &= ~(reached | fell) & ~reset_now
        term = (reached | fell | stuck) & ~reset_now
        trunc = (self._t >= self.task.max_time - 1e-9) & ~term & ~reset_now
        info: dict[str, Any] = {"progress": best.copy(), "fell": fell & ~reset_now, "stuck": stuck}
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            self._done = term | trunc
            return self._observe(), r, term, trunc, info
        obs, done = self._observe(), term | trunc  # same step: the ended robots start again now
        if done.any():
            info["final_obs"], info["_final_obs"] = obs.copy(), done.copy()
            for i in np.flatnonzero(done):
                self._batch._b.set_world(int(i), self._place(int(i))._w)
            self._best[done] = np.clip(self.task.route_frame(self._batch.positions()[done, :2])[0], 0.0, None)
            self._mark[done], self._mark_t[done], self._t[done] = self._best[done], 0.0, 0.0
            obs = self._observe()
        return obs, r, term, trunc, info

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """``render_mode="rgb_array"``: robot 0's image (echinus.envs.render), as ``EchinusEnv.render``; None: None."""
        if self.render_mode is None:
            return None
        if not self._reset_done:
            raise RuntimeError("EchinusVectorEnv.render() before reset(): call reset() first (Gymnasium's order)")
        return render_robot(self.robot, self._terrains[0], self._batch.world(0).state, self.task)


__all__ = ["EchinusVectorEnv"]
