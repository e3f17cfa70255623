"""Steps of the gait law, split from echinus.control.gait (the NumPy reference of
cpp/include/echinus/gait.hpp, operation for operation): the rolling odometry (omni step 1), the frame
the law evaluates Eq. 17 in, and the dead-leg re-plan (omni step 4)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.util.quat import quat_to_matrix


def law_frame(leg_directions: Any, q: NDArray[np.float64], fx: NDArray[np.float64],
              fy: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """What the law evaluates of Eq. 17, as gait.hpp does: R(q) (B, 3, 3) and each leg's i and k (B, N),
    i through the row fx R_0 + fy R_1 (fx, fy = cos, sin of the heading: the i row of H^T R) and k
    through the last row of R(q): 6 multiplies a leg."""
    d = np.asarray(leg_directions, dtype=np.float64)
    m = quat_to_matrix(q)
    e = fx[:, None] * m[:, 0, :] + fy[:, None] * m[:, 1, :]
    i = e[:, None, 0] * d[None, :, 0] + e[:, None, 1] * d[None, :, 1] + e[:, None, 2] * d[None, :, 2]
    k = m[:, None, 2, 0] * d[None, :, 0] + m[:, None, 2, 1] * d[None, :, 1] + m[:, None, 2, 2] * d[None, :, 2]
    return m, i, k


def arm_replan(leg_directions: Any, m: NDArray[np.float64], c: NDArray[np.float64], s: NDArray[np.float64],
               i: NDArray[np.float64], steep: NDArray[np.bool_], push: NDArray[np.bool_],
               turning: NDArray[np.bool_], st: Any, p: Any) -> None:
    """Omni step 4 (gait.hpp), armed when no re-plan runs: ``turn_ok`` where only legs held dead push;
    then ``next_turn`` = the frame whose rear is the most rear healthy steep leg (the pivot, (i, j) =
    (pi, pj) at the heading): x' = -(pi, pj) / rho as a world-horizontal vector times rho, and rho^2.
    A stall starts it (``GaitState.on_stall``)."""
    d = np.asarray(leg_directions, dtype=np.float64)
    nw = push.shape[1]
    dead = st.blame[:, :nw] >= p.dead_stalls
    st_w, i_w = steep[:, :nw], i[:, :nw]
    dead_push = np.any(dead & push, axis=1)
    live_push = np.any(~dead & push, axis=1)
    cand = ~dead & st_w
    any_cand = np.any(cand, axis=1)
    pivot = np.argmin(np.where(cand, i_w, np.inf), axis=1)
    st.turn_ok = ~turning & dead_push & ~live_push & any_cand
    b = np.arange(len(c))
    pi = i_w[b, pivot]
    dp = d[pivot]
    pj = ((-s * m[:, 0, 0] + c * m[:, 1, 0]) * dp[:, 0] + (-s * m[:, 0, 1] + c * m[:, 1, 1]) * dp[:, 1]
          + (-s * m[:, 0, 2] + c * m[:, 1, 2]) * dp[:, 2])
    new = np.stack([c * -pi + -s * -pj, s * -pi + c * -pj, pi * pi + pj * pj], axis=1)
    st.next_turn = np.where(st.turn_ok[:, None], new, st.next_turn)


def rolling_odometry(state: Any, q: NDArray[np.float64], c: NDArray[np.float64],
                     s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Omni step 1: the rotation between ``state.q_prev`` and ``q`` (B, 4) as a rolling move (heading
    cos, sin = c, s); updates drift (projected on the heading's left axis), moved, progress and q_prev.
    Returns the sideways drift [centre heights, left of the heading +] per robot."""
    w1, x1, y1, z1 = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    p = state.q_prev
    w0, x0, y0, z0 = p[:, 0], p[:, 1], p[:, 2], p[:, 3]
    # dq = q (x) conj(q_prev): the world-frame rotation since the previous call (w and x, y only)
    dw = w1 * w0 + x1 * x0 + y1 * y0 + z1 * z0
    dx = -w1 * x0 + x1 * w0 - y1 * z0 + z1 * y0
    dy = -w1 * y0 + x1 * z0 + y1 * w0 - z1 * x0
    t = np.where(dw < 0.0, -2.0, 2.0)
    ax = t * dx  # rotation angle about world x [rad]
    ay = t * dy  # about world y
    # rolling on the ground: the centre moves by h * (a_y, -a_x)
    lat = (-s * state.drift[:, 0] + c * state.drift[:, 1]) + -(c * ax + s * ay)
    state.drift = np.stack([-s * lat, c * lat], axis=1)
    state.moved = np.stack([state.moved[:, 0] + ay, state.moved[:, 1] - ax], axis=1)
    state.progress = state.progress + (-s * ax + c * ay)
    state.q_prev = q.copy()
    return lat
