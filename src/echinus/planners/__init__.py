"""The two baseline gaits of the paper's open-loop comparison (Sec. 1, 4.2, Fig. 10), as open-loop gait
generators that write the same gait files as the proposed method (``control.generate_gait``).

- ``discrete_gait``: the manual discrete gait of Wagenknecht & Apostolopoulos (2010). Planned on the
  support triangle: of its three edges the heading picks the one to tip over, the stance leg opposite
  that edge extends until the centre of mass passes the edge, the robot tips onto the neighbouring
  face, the leg retracts, the robot settles, and the step repeats.
- ``ik_gait``: the inverse-kinematics rolling gait of Nozaki et al. (2018). The base moves along the
  path at a set height and speed and rolls at omega = v / h_f; each stance leg's length is solved so
  that its foot stays on the ground (no slip assumed); a leg whose solution leaves the stroke lifts off
  and a new leg touches down ahead; the other legs retract.

Both planners are purely kinematic (rigid robot, no slip, no dynamics, no simulator): that is the
point of the comparison, the proposed method plans inside the contact-mechanics model. See
docs/baselines.md for the derivations, the parameters and what differs from the cited papers.

Frames: body -> world rotation matrices R (world z up); leg i points along w_i = R d_i; the foot
sphere's centre is at c + w_i (L_i - r_foot) and touches flat ground z = 0 when its height is r_foot.
"""

from __future__ import annotations

from typing import Any

from echinus.control.gaitfile import GaitFile
from echinus.control.routes import Route
from echinus.model.robot import RobotSpec
from echinus.planners.common import METHODS
from echinus.planners.discrete import discrete_gait
from echinus.planners.ik import ik_gait
from echinus.util import validation as v


def baseline_gait(method: str, spec: RobotSpec, path: Route, tick_period: float = 0.01, **kw: Any) -> GaitFile:
    """``discrete_gait`` or ``ik_gait`` by name."""
    if method == "discrete":
        return discrete_gait(spec, path, tick_period, **kw)
    if method == "ik":
        return ik_gait(spec, path, tick_period, **kw)
    raise v.ConfigError(f"method = {method!r} is unknown; allowed: {', '.join(METHODS)}")
