"""``EchinusEnv``: a Gymnasium environment of the radial-skeleton robot following a straight route.

    import gymnasium as gym
    from echinus.envs import EchinusEnv
    env = EchinusEnv(terrain="heightfield", action_mode="legs")   # or engine="mujoco", action_mode="law"
    obs, info = env.reset(seed=0)

Observation, reward, termination: ``echinus.envs.task`` (9 numbers: IMU quaternion, camera
position in the route frame, desired heading, heading error). Actions, held for ``action_period``
[s] (default 0.05 s = 100 steps of 0.5 ms):

- ``action_mode="legs"``: Box([-1, 1]^N): each leg's extension speed as a fraction of leg_speed;
- ``action_mode="law"``: Box([-1, 1]^2): the gait law's critical angles, alpha in [5, 40] deg and
  beta in [50, 85] deg (mapped linearly), the law itself (gait.hpp, C++) running at 100 Hz towards
  the observed desired heading: learn the law's parameters per situation instead of the legs.

``terrain``: a ``Terrain``, None (flat), or a benchmark family name (``echinus.model.terrain_gen``):
then every reset draws a new terrain of that family from the episode's random stream.
``engine="mujoco"`` runs the same robot, terrain and contact in MuJoCo (``MujocoWorld``).
``scenario``: a function ``scenario(rng) -> (world, terrain)`` making each episode's robot instead (a World
or a plant of echinus.sim.plants on ``terrain``, in its start state: no start pose or settling is added).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from echinus import _core
from echinus.control.controller import core_gait_params
from echinus.control.gait import GaitParams, random_quaternions
from echinus.envs.render import check_render_mode, render_robot
from echinus.envs.task import (
    OBS_SIZE,
    FallCheck,
    RouteTask,
    check_action,
    check_robot,
    check_timing,
    not_reset,
    obs_bounds,
    pose,
)
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.model.terrain_gen import FAMILIES, generate
from echinus.sim.world import DEFAULT_DT, SimulationError, World
from echinus.util import validation as v
from echinus.util.quat import quat_to_matrix

ALPHA_RANGE = (5.0, 40.0)  # [deg] law mode: action -1 .. 1
BETA_RANGE = (50.0, 85.0)  # [deg]
LAW_TICK = 0.01  # [s] the law's control period (100 Hz IMU)


def law_params(action: NDArray[Any]) -> GaitParams:
    """The gait parameters a law-mode action in [-1, 1]^2 stands for."""
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    alpha = ALPHA_RANGE[0] + 0.5 * (a[0] + 1.0) * (ALPHA_RANGE[1] - ALPHA_RANGE[0])
    beta = BETA_RANGE[0] + 0.5 * (a[1] + 1.0) * (BETA_RANGE[1] - BETA_RANGE[0])
    return GaitParams(float(alpha), float(beta))


def start_pose(rng: np.random.Generator, spec: RobotSpec, terrain: Terrain, xy: tuple[float, float],
               random_attitude: bool, drop: float = 0.02) -> tuple[tuple[float, float, float], NDArray[np.float64]]:
    """A starting position [m] and attitude: a uniformly random attitude (or a random yaw), the
    retracted robot ``drop`` [m] above the ground under ``xy``."""
    if random_attitude:
        q = random_quaternions(rng, 1)[0]
    else:
        h = 0.5 * float(rng.uniform(-math.pi, math.pi))
        q = np.array([math.cos(h), 0.0, 0.0, math.sin(h)])
    z = terrain.ground_height(*xy) + spec.rest_height(quat_to_matrix(q)) + drop
    return (float(xy[0]), float(xy[1]), float(z)), q


class EchinusEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """The robot on a terrain following ``task``'s route; see the module docstring."""

    # render_fps: one frame per action (set per instance from action_period; 20 at the default 0.05 s)
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, terrain: Terrain | str | None = None, action_mode: str = "legs", engine: str = "echinus",
                 task: RouteTask | None = None, robot: RobotSpec | None = None, action_period: float = 0.05,
                 dt: float = DEFAULT_DT, random_attitude: bool = True, random_heading: bool = False,
                 settle: float = 0.5, render_mode: str | None = None,
                 scenario: Callable[[np.random.Generator], tuple[Any, Terrain]] | None = None) -> None:
        if scenario is not None and not callable(scenario):
            raise TypeError(f"scenario = {scenario!r} must be a function rng -> (World, Terrain)")
        self.scenario = scenario
        if action_mode not in ("legs", "law"):
            raise v.ConfigError(f"action_mode = {action_mode!r} is unknown; allowed: legs, law")
        if engine not in ("echinus", "mujoco"):
            raise v.ConfigError(f"engine = {engine!r} is unknown; allowed: echinus, mujoco")
        if isinstance(terrain, str) and terrain not in FAMILIES:
            raise v.ConfigError(f"terrain = {terrain!r} is unknown; allowed: a Terrain or {', '.join(FAMILIES)}")
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self.spec_robot = check_robot(robot)
        self.task = task if task is not None else RouteTask()
        self.terrain_spec = terrain
        self.dt, self.steps, self.settle_steps = check_timing(dt, action_period, settle)
        self.action_mode, self.engine = action_mode, engine
        self.period = self.steps * self.dt
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.period}
        if action_mode == "law" and abs(self.period / LAW_TICK - round(self.period / LAW_TICK)) > 1e-9:
            raise v.ConfigError(f"action_period = {action_period!r}: law mode needs a multiple of {LAW_TICK} s")
        self.random_attitude, self.random_heading = bool(random_attitude), bool(random_heading)
        n = self.spec_robot.n_legs
        shape = (n,) if action_mode == "legs" else (2,)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=shape, dtype=np.float32)
        lo, hi = obs_bounds(self.task.length)
        self.observation_space = gym.spaces.Box(lo, hi, shape=(OBS_SIZE,), dtype=np.float32)
        self._world: Any = None
        self._terrain: Terrain = terrain if isinstance(terrain, Terrain) else Terrain.flat()
        self._best = 0.0
        self._obs = np.zeros(OBS_SIZE, dtype=np.float32)
        self._gstate: Any = None
        self._t0 = 0.0
        self._mark, self._mark_t = 0.0, 0.0

    # ------------------------------------------------------------------ helpers
    def _make_world(self, terrain: Terrain) -> Any:
        if self.engine == "mujoco":  # MujocoWorld with the compiled gait ticks behind it (run_gait)
            from echinus.sim.plants import make_plant

            return make_plant("mujoco", self.spec_robot, terrain, dt=self.dt)
        return World(self.spec_robot, terrain, dt=self.dt)

    def _observe(self) -> NDArray[np.float32]:
        p, q = pose(self._world)
        obs = self.task.observe(self.np_random, p[None, :2], q[None, :])[0]
        self._obs = obs.astype(self.observation_space.dtype, copy=False)  # the space's dtype, always
        return self._obs

    # ------------------------------------------------------------------ gymnasium
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[
            NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        info: dict[str, Any] = {}
        if isinstance(self.terrain_spec, str):
            tseed = int(self.np_random.integers(0, 2**31 - 1))
            self._terrain = generate(self.terrain_spec, tseed).terrain
            self._world = None
            info["terrain_seed"] = tseed
        if self.random_heading:
            h = float(self.np_random.uniform(-math.pi, math.pi))
            self.task = dataclasses.replace(self.task, heading=h)
        if self.scenario is not None:
            self._world, self._terrain = self.scenario(self.np_random)
            self._fell = FallCheck(self._terrain)
        else:
            if self._world is None:
                self._world = self._make_world(self._terrain)
                self._fell = FallCheck(self._terrain)
            pos, q = start_pose(self.np_random, self.spec_robot, self._terrain, self.task.start,
                                self.random_attitude)
            self._world.reset(position=pos, orientation=q)
            if self.settle_steps:
                self._world.step(np.zeros(self.spec_robot.n_legs), self.settle_steps)
        self._best = float(np.clip(self.task.route_frame(pose(self._world)[0][None, :2])[0][0], 0.0, None))
        self._mark, self._mark_t = self._best, 0.0  # the stuck rule's (RouteTask.stuck)
        self._gstate = _core.GaitState()
        self._t0 = float(self._world.time)  # episode time counts from here (after the settling)
        return self._observe(), info

    def step(self, action: NDArray[Any]) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._world is None or self._gstate is None:
            raise not_reset("EchinusEnv")
        a = check_action(action, tuple(self.action_space.shape or ()))
        info: dict[str, Any] = {}
        diverged = False
        try:
            if self.action_mode == "legs":
                self._world.step(np.clip(a, -1.0, 1.0) * self.spec_robot.leg_speed, self.steps)
            else:
                self._run_law(law_params(a))
        except SimulationError as e:  # a diverged simulation ends the episode as a fall
            diverged, info["error"] = True, str(e)
        p, _ = pose(self._world)
        fell = diverged or bool(self._fell(p)[0])
        r, best, reached = self.task.reward(np.array([self._best]), p[None, :2], np.array([fell]), self.period)
        self._best = float(best[0])
        obs = self._obs if diverged else self._observe()
        t = float(self._world.time) - self._t0
        st, mark, mark_t = self.task.stuck(best, np.array([self._mark]), np.array([self._mark_t]), np.array([t]))
        self._mark, self._mark_t = float(mark[0]), float(mark_t[0])
        stuck = bool(st[0]) and not (reached[0] or fell)
        truncated = bool(t >= self.task.max_time - 1e-9) and not (reached[0] or fell or stuck)
        info.update(progress=self._best, fell=fell, reached=bool(reached[0]), stuck=stuck, time=t)
        return obs, float(r[0]), bool(reached[0] or fell or stuck), truncated, info

    def render(self) -> NDArray[np.uint8] | None:
        """``render_mode="rgb_array"``: an (H, W, 3) uint8 image of the robot (echinus.envs.render); None: None."""
        if self.render_mode is None:
            return None
        if self._world is None:
            raise RuntimeError("EchinusEnv.render() before reset(): call reset() first (Gymnasium's order)")
        return render_robot(self.spec_robot, self._terrain, self._world.state, self.task)

    def _run_law(self, params: GaitParams) -> None:
        heading = math.atan2(float(self._obs[7]), float(self._obs[6]))
        cp = core_gait_params(params, self.spec_robot)
        per_tick = int(round(LAW_TICK / self.dt))
        ticks = int(round(self.period / LAW_TICK))
        self._world.run_gait(self._gstate, cp, heading, per_tick, ticks)


__all__ = ["ALPHA_RANGE", "BETA_RANGE", "EchinusEnv", "law_params", "start_pose"]
