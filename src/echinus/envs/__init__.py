"""Gymnasium environments for learning gaits (needs the ``envs`` extra: ``pip install 'echinus[envs]'``).

``EchinusEnv`` (one robot; echinus or MuJoCo physics; leg-speed or gait-law actions) and
``EchinusVectorEnv`` (many robots on one ``BatchWorld``). docs/envs.md describes them.

Importing this package registers them with Gymnasium as ``ROLLING_ID`` ("echinus/Rolling-v0"):
``gym.make(ROLLING_ID, **kwargs)`` builds an ``EchinusEnv``, ``gym.make_vec(ROLLING_ID, num_envs, **kwargs)``
an ``EchinusVectorEnv`` (its vector entry point; ``vectorization_mode="sync"`` gives Gymnasium's
``SyncVectorEnv`` of ``EchinusEnv`` instead). Gymnasium 1.x loads no plugin entry points, so without
importing echinus first the id is written ``"echinus.envs:echinus/Rolling-v0"`` (Gymnasium imports the module).
"""

import gymnasium as gym

from echinus.envs.rolling import EchinusEnv
from echinus.envs.task import RouteTask
from echinus.envs.vector import EchinusVectorEnv

ROLLING_ID = "echinus/Rolling-v0"

if ROLLING_ID not in gym.registry:  # no "overriding" warning when the module is reloaded
    # No max_episode_steps: the envs truncate themselves at RouteTask.max_time of simulated time.
    gym.register(id=ROLLING_ID, entry_point="echinus.envs.rolling:EchinusEnv",
                 vector_entry_point="echinus.envs.vector:EchinusVectorEnv")

__all__ = ["ROLLING_ID", "EchinusEnv", "EchinusVectorEnv", "RouteTask"]
