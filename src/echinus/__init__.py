"""echinus: simulation, gait generation and control for radial-skeleton (sea-urchin) robots.

After Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
Radial-skeleton Robots". See docs/ for the model equations and file formats, docs/architecture.md
for the layers: util -> model -> sim -> control -> planners | hw -> calibration -> eval | envs -> cli.
"""

from echinus.control.gait import GaitParams
from echinus.control.routes import Route
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim.world import DEFAULT_DT, BatchWorld, SimulationError, State, World
from echinus.util.meta import __version__
from echinus.util.validation import ConfigError

__all__ = [
    "DEFAULT_DT",
    "BatchWorld",
    "ConfigError",
    "ContactParams",
    "GaitParams",
    "RobotSpec",
    "Route",
    "SimulationError",
    "State",
    "Terrain",
    "World",
    "__version__",
]
