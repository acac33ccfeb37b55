"""OccupancyGrid conversion: transpose, origin with yaw, value encoding (docs/interfaces.md)."""
import math

import numpy as np
import pytest
import torch

from sogmp_ros.core.conversion import points_to_grid
from sogmp_ros.core.grid import DEFAULT_GRID
from sogmp_ros.core.occgrid import (GridMessage, encode_probability, encode_std, from_grid_message, grid_origin,
                                    to_grid_message)
from sogmp_ros.core.transforms import se2_inverse_apply


def test_single_cell_transposes_to_row_major_data():
    g = np.zeros((64, 64))
    g[5, 10] = 1.0                      # i = 5 (x), j = 10 (y)
    msg = to_grid_message(g, (0.0, 0.0, 0.0))
    assert (msg.width, msg.height, msg.resolution) == (64, 64, 0.1)
    assert np.flatnonzero(msg.data).tolist() == [10 * 64 + 5]   # data[row * width + col], col = i, row = j
    assert msg.data[10 * 64 + 5] == 100
    assert np.array_equal(msg.as_grid(), (g * 100).astype(np.int16))


def test_origin_is_grid_corner_at_robot_pose():
    assert grid_origin((0.0, 0.0, 0.0)) == pytest.approx((0.0, -3.2, 0.0))
    # robot at (1, 2) facing +y: the corner (0, -3.2) in the robot frame is (1 + 3.2, 2) in odom
    assert grid_origin((1.0, 2.0, math.pi / 2)) == pytest.approx((4.2, 2.0, math.pi / 2))


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (1.3, -2.1, 0.7), (-4.0, 3.0, -2.9), (2.0, 2.0, math.pi)])
def test_round_trip_odom_point_to_cell_to_world(pose):
    rng = np.random.default_rng(1)
    pts = rng.uniform([-10, -10], [10, 10], size=(4000, 2))
    local = se2_inverse_apply(torch.tensor(pose, dtype=torch.float64),
                              torch.tensor(np.c_[pts, np.zeros(len(pts))], dtype=torch.float64))
    inside = ((local[:, 0] >= 0) & (local[:, 0] < 6.4) & (local[:, 1] >= -3.2) & (local[:, 1] < 3.2)).numpy()
    assert inside.sum() > 100
    local, pts = local[inside], pts[inside]
    grid = points_to_grid(local[None, :, 0], local[None, :, 1], torch.ones(1, len(pts), dtype=torch.bool))
    msg = to_grid_message(grid[0], pose)
    # each point's own cell, through the message: data index -> (col, row) -> world centre
    i = np.floor(local[:, 0].numpy() / 0.1).astype(int)
    j = np.floor((local[:, 1].numpy() + 3.2) / 0.1).astype(int)
    assert (msg.data[j * 64 + i] == 100).all()
    wx, wy = msg.cell_to_world(i, j)
    assert np.max(np.hypot(wx - pts[:, 0], wy - pts[:, 1])) <= 0.5 * 0.1 * math.sqrt(2) + 1e-9
    col, row, ok = msg.world_to_cell(pts[:, 0], pts[:, 1])
    assert ok.all() and np.array_equal(col, i) and np.array_equal(row, j)


def test_value_encoding():
    assert encode_probability([0.0, 0.004, 0.005001, 0.5, 1.0, 1.3, -0.2]).tolist() == [0, 0, 1, 50, 100, 100, 0]
    assert encode_std([0.0, 0.1, 0.25, 0.5, 0.7]).tolist() == [0, 20, 50, 100, 100]
    assert encode_probability([float("nan")]).tolist() == [-1]
    g = np.linspace(0, 1, 64 * 64).reshape(64, 64)
    back = from_grid_message(to_grid_message(g, (0.3, 0.1, 1.0)))
    assert np.max(np.abs(back - g)) <= 0.005 + 1e-12
    s = np.linspace(0, 0.5, 64 * 64).reshape(64, 64)
    assert np.max(np.abs(from_grid_message(to_grid_message(s, (0, 0, 0), encoding="std"), "std") - s)) <= 0.0025 + 1e-12


def test_shape_mismatch_rejected():
    with pytest.raises(ValueError, match="does not match"):
        to_grid_message(np.zeros((32, 64)), (0, 0, 0))


def test_grid_message_is_plain_fields():
    msg = to_grid_message(np.zeros(DEFAULT_GRID.shape), (0, 0, 0))
    assert isinstance(msg, GridMessage) and msg.data.dtype == np.int8 and msg.data.size == 64 * 64
