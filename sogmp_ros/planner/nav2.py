"""The prediction as a grid a nav2 costmap can take (ROS-free): ``prediction/costmap``.

nav2 reads an OccupancyGrid through its StaticLayer, which ignores ``info.origin.orientation``: a cell
(col, row) is looked up at ``origin.position + ((col, row) + 0.5) * resolution`` in the grid's frame.
The predictor's own grids are robot-centred and rotated by the predicted heading, so they would land
rotated and shifted in a nav2 costmap. :func:`prediction_costmap` resamples them into an axis-aligned
grid in the odometry frame:

Geometry
    yaw 0; the origin snapped down to a multiple of ``resolution`` (so consecutive grids share cell
    boundaries with a rolling costmap of that resolution); it covers the bounding box of the rotated
    64 x 64 prediction. A cell whose centre falls on the prediction takes the value of the prediction
    cell that contains it (nearest neighbour, as the project's planner resamples); every other cell
    is -1 (unknown). -1 appears nowhere else.

Values (0..98), the project's planner costs (planner/costmap.py, CostmapBuilder) in nav2's scale
    With d_p the distance to the nearest cell whose mean p > ``prediction_threshold`` and d_u the
    distance to the nearest cell whose std sigma > ``uncertainty_threshold``::

        cost = max(G(d_p), G(d_u))     G(d) = A exp(-d^2 / (2 s2)), 0 below ``gaussian_cutoff``
                                       (A = ``gaussian_amplitude`` <= 252, s2 = ``gaussian_covariance``)
        value = min(round(cost * 100 / 254), 98)

    (mode ``dwa_p``: the prediction term only). nav2's StaticLayer with ``trinary_costmap: false``
    turns a value v below ``lethal_cost_threshold`` (100) into cost ``v / 100 * 254``, so a value maps
    back to the planner's cost within one step of 254/100. Values stop at 98: 100 is lethal and 99 is
    nav2's ``inscribed_obstacle_cost_value`` (both would make a prediction a hard obstacle, which the
    paper avoids: "the predicted obstacles and uncertainty regions are not real obstacle spaces").
"""
from __future__ import annotations

import math

import numpy as np

from ..core.occgrid import GridMessage, from_grid_message
from .costmap import LETHAL, MODES, CostmapConfig, check_mode, gaussian_layer, resample_grid

#: largest value published: nav2 reads 99 as inscribed and >= 100 as lethal
MAX_VALUE = 98


def covering_window(msg: GridMessage, resolution: float) -> tuple[float, float, int, int]:
    """(origin_x, origin_y, cells_x, cells_y) of the axis-aligned grid at ``resolution``, origin
    snapped down to a multiple of it, that covers the (rotated) grid ``msg``."""
    lx = np.array([0.0, msg.width, 0.0, msg.width]) * msg.resolution
    ly = np.array([0.0, 0.0, msg.height, msg.height]) * msg.resolution
    c, s = math.cos(msg.origin_yaw), math.sin(msg.origin_yaw)
    wx, wy = msg.origin_x + c * lx - s * ly, msg.origin_y + s * lx + c * ly
    ox = math.floor(wx.min() / resolution + 1e-9) * resolution
    oy = math.floor(wy.min() / resolution + 1e-9) * resolution
    nx = int(math.ceil((wx.max() - ox) / resolution - 1e-9))
    ny = int(math.ceil((wy.max() - oy) / resolution - 1e-9))
    return ox, oy, max(nx, 1), max(ny, 1)


def cost_to_value(cost: np.ndarray) -> np.ndarray:
    """Planner costs 0..252 -> OccupancyGrid values 0..98 (module docstring)."""
    return np.minimum(np.rint(np.asarray(cost, dtype=np.float64) * 100.0 / LETHAL), MAX_VALUE).astype(np.int8)


def prediction_costmap(mean: GridMessage, std: GridMessage | None, cfg: CostmapConfig = CostmapConfig(),
                       mode: str = "dwa_pu", resolution: float | None = None) -> GridMessage:
    """The published mean (and std) grids -> the nav2-ready grid (module docstring). ``resolution``:
    of the output (default ``cfg.resolution``); ``mode``: dwa_p or dwa_pu (which terms count)."""
    layers = MODES[check_mode(mode)]
    if not layers:
        raise ValueError("a prediction costmap needs mode dwa_p or dwa_pu, not dwa (no prediction)")
    res = float(cfg.resolution if resolution is None else resolution)
    if not (math.isfinite(res) and res > 0):
        raise ValueError(f"costmap resolution must be > 0, got {res}")
    ox, oy, nx, ny = covering_window(mean, res)
    xs, ys = ox + (np.arange(nx) + 0.5) * res, oy + (np.arange(ny) + 0.5) * res
    cx, cy = np.meshgrid(xs, ys, indexing="ij")                      # [nx, ny], core [i, j] layout
    p = resample_grid(from_grid_message(mean, "probability"), mean, cx, cy)
    known = ~np.isnan(p)
    terms = [gaussian_layer(np.nan_to_num(p, nan=-1.0) > cfg.prediction_threshold, res, cfg)]
    if "uncertainty" in layers and std is not None:
        sigma = resample_grid(from_grid_message(std, "std"), std, cx, cy)
        terms.append(gaussian_layer(np.nan_to_num(sigma, nan=-1.0) > cfg.uncertainty_threshold, res, cfg))
    value = cost_to_value(np.maximum.reduce(terms))
    value[~known] = -1
    return GridMessage(width=nx, height=ny, resolution=res, origin_x=ox, origin_y=oy, origin_yaw=0.0,
                       data=np.ascontiguousarray(value.T).ravel())
