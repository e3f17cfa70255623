"""Gymnasium environments for learning gaits (needs the ``envs`` extra: ``pip install 'echinus[envs]'``).

``EchinusEnv`` (one robot; echinus or MuJoCo physics; leg-speed or gait-law actions) and
``EchinusVectorEnv`` (many robots on one ``BatchWorld``). docs/envs.md describes them.
"""

from echinus.envs.rolling import EchinusEnv
from echinus.envs.task import RouteTask
from echinus.envs.vector import EchinusVectorEnv

__all__ = ["EchinusEnv", "EchinusVectorEnv", "RouteTask"]
