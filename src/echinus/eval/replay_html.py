"""A self-contained interactive 3-D replay (``replay.html``) made with plotly.

The page embeds plotly.js, so it opens offline in any browser: the robot's body and legs (extending
and retracting), the centre's trail, the desired path and the terrain's boxes; play/pause buttons and
a time slider.
"""

from __future__ import annotations

from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.model.robot import RobotSpec
from echinus.model.terrain import Box, Terrain
from echinus.util.files import write_text
from echinus.util.quat import quat_to_matrix
from echinus.util.validation import ConfigError

MAX_FRAMES = 240


def _legs_xyz(spec: RobotSpec, pos: NDArray[np.float64], quat: NDArray[np.float64],
              legs: NDArray[np.float64]) -> tuple[list[float | None], list[float | None], list[float | None]]:
    """Line segments centre -> foot tip for every leg, separated by None (one plotly trace)."""
    tips = pos + (spec.leg_directions * legs[:, None]) @ quat_to_matrix(quat).T
    xs: list[float | None] = []
    ys: list[float | None] = []
    zs: list[float | None] = []
    for t in tips:
        xs += [float(pos[0]), float(t[0]), None]
        ys += [float(pos[1]), float(t[1]), None]
        zs += [float(pos[2]), float(t[2]), None]
    return xs, ys, zs


def _box_mesh(b: Box) -> dict[str, Any]:
    R = b.rotation()
    hx, hy, hz = b.half_extents
    c = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) @ R.T + b.center
    # The 12 triangles of a box over corners indexed (sx, sy, sz) -> 4 sx + 2 sy + sz.
    tri = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
           (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    i, j, k = zip(*tri, strict=True)
    return {"x": c[:, 0], "y": c[:, 1], "z": c[:, 2], "i": i, "j": j, "k": k}


def replay_html(
    spec: RobotSpec,
    time: NDArray[np.float64],
    position: NDArray[np.float64],
    orientation: NDArray[np.float64],
    leg_lengths: NDArray[np.float64],
    path_xy: NDArray[np.float64] | None = None,
    terrain: Terrain | None = None,
    title: str = "echinus replay",
) -> str:
    """The replay page as an HTML string (plotly.js embedded)."""
    import plotly.graph_objects as go

    n = len(time)
    if n == 0:
        raise ConfigError(f"{title}: no samples to replay (0 rows)")
    idx = np.unique(np.linspace(0, n - 1, min(n, MAX_FRAMES)).round().astype(int))
    body = go.Scatter3d(x=[position[0, 0]], y=[position[0, 1]], z=[position[0, 2]], mode="markers",
                        marker={"size": 10, "color": "#444"}, name="body")
    lx, ly, lz = _legs_xyz(spec, position[0], orientation[0], leg_lengths[0])
    legs = go.Scatter3d(x=lx, y=ly, z=lz, mode="lines", line={"width": 5, "color": "#d62728"}, name="legs")
    trail = go.Scatter3d(x=position[:1, 0], y=position[:1, 1], z=position[:1, 2], mode="lines",
                         line={"width": 3, "color": "#1f77b4"}, name="trail")
    static: list[Any] = []
    if path_xy is not None and len(path_xy):
        static.append(go.Scatter3d(x=path_xy[:, 0], y=path_xy[:, 1], z=np.zeros(len(path_xy)), mode="lines",
                                   line={"width": 4, "color": "#2ca02c", "dash": "dash"}, name="desired path"))
    for b in (p for p in (terrain.primitives if terrain else ()) if isinstance(p, Box)):
        static.append(go.Mesh3d(**_box_mesh(b), color="#a0785a", opacity=0.6, name="board", showlegend=False))
    frames = []
    for k in idx:
        lx, ly, lz = _legs_xyz(spec, position[k], orientation[k], leg_lengths[k])
        frames.append(go.Frame(
            name=f"{time[k]:.2f}",
            data=[go.Scatter3d(x=[position[k, 0]], y=[position[k, 1]], z=[position[k, 2]]),
                  go.Scatter3d(x=lx, y=ly, z=lz),
                  go.Scatter3d(x=position[: k + 1, 0], y=position[: k + 1, 1], z=position[: k + 1, 2])],
            traces=[0, 1, 2]))
    reach = spec.leg_length_max
    pts = position if path_xy is None else np.vstack([position, np.c_[path_xy, np.zeros(len(path_xy))]])
    lo, hi = pts.min(axis=0) - reach, pts.max(axis=0) + reach
    span = float(np.max(hi[:2] - lo[:2]))
    fig = go.Figure(data=[body, legs, trail, *static], frames=frames)
    slider = {
        "active": 0, "x": 0.05, "len": 0.9, "currentvalue": {"prefix": "t = ", "suffix": " s"},
        "steps": [{"label": f.name if n % max(1, len(frames) // 12) == 0 else "", "method": "animate",
                   "args": [[f.name], {"mode": "immediate", "frame": {"duration": 0, "redraw": True},
                                       "transition": {"duration": 0}}]} for n, f in enumerate(frames)],
    }
    play = {"type": "buttons", "showactive": False, "x": 0.05, "y": 0.0, "xanchor": "right", "buttons": [
        {"label": "play", "method": "animate",
         "args": [None, {"frame": {"duration": 40, "redraw": True}, "fromcurrent": True,
                         "transition": {"duration": 0}}]},
        {"label": "pause", "method": "animate",
         "args": [[None], {"mode": "immediate", "frame": {"duration": 0, "redraw": False}}]},
    ]}
    fig.update_layout(
        title=title, updatemenus=[play], sliders=[slider], margin={"l": 0, "r": 0, "t": 40, "b": 0},
        scene={"aspectmode": "manual", "aspectratio": {"x": 1, "y": 1, "z": max(0.15, 2 * reach / span)},
               "xaxis": {"title": "x [m]", "range": [float(lo[0]), float(lo[0] + span)]},
               "yaxis": {"title": "y [m]", "range": [float(lo[1]), float(lo[1] + span)]},
               "zaxis": {"title": "z [m]", "range": [0.0, 2 * reach]}},
    )
    html: str = fig.to_html(include_plotlyjs=True, full_html=True, auto_play=False,
                            div_id="echinus-replay")
    return html


def write_replay(path: str | FsPath, *args: Any, **kw: Any) -> None:
    """Write ``replay_html(...)`` atomically to ``path``."""
    write_text(path, replay_html(*args, **kw))
