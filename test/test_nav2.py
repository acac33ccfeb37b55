"""prediction/costmap against the contract nav2 relies on (planner/nav2.py), without nav2.

nav2's StaticLayer (nav2_costmap_2d/plugins/static_layer.cpp) is re-stated here from its source as the
oracle: the int8 value is read as unsigned char (-1 -> 255), ``interpretValue`` maps it to a cost, and
a world point is looked up with ``info.origin.position`` and the resolution only (the orientation is
ignored). The prediction is a hand-placed blob; its cells are computed by hand below.
"""
import math

import numpy as np
import pytest

from sogmp_ros.core.grid import DEFAULT_GRID
from sogmp_ros.core.occgrid import to_grid_message
from sogmp_ros.planner.costmap import CostmapConfig
from sogmp_ros.planner.nav2 import MAX_VALUE, covering_window, prediction_costmap

NO_INFORMATION, LETHAL, INSCRIBED, FREE = 255, 254, 253, 0


def nav2_interpret(value, trinary=False, lethal_threshold=100, inscribed_value=99, unknown_value=255,
                   track_unknown=True):
    """StaticLayer::interpretValue for an array of OccupancyGrid values (int8)."""
    v = np.asarray(value, dtype=np.int8).astype(np.uint8).astype(np.int64)   # unsigned char, as nav2 reads it
    graded = (v.astype(np.float64) / lethal_threshold * LETHAL).astype(np.int64)  # truncation to unsigned char
    out = np.where(trinary, FREE, graded)
    out = np.where(v >= lethal_threshold, LETHAL, out)
    out = np.where(v == inscribed_value, INSCRIBED, out)
    out = np.where(v == unknown_value, NO_INFORMATION if track_unknown else FREE, out)
    return out


def nav2_cost_at(msg, wx, wy, **kw):
    """Cost nav2 gives the world point (wx, wy): Costmap2D::worldToMap from origin.position + resolution."""
    mx = int(math.floor((wx - msg.origin_x) / msg.resolution))
    my = int(math.floor((wy - msg.origin_y) / msg.resolution))
    assert 0 <= mx < msg.width and 0 <= my < msg.height, (mx, my)
    return int(nav2_interpret(msg.data[my * msg.width + mx], **kw))


# robot at the predicted pose (2, -1) facing +y: a robot-frame point (lx, ly) is at world (2 - ly, -1 + lx)
POSE = np.array([2.0, -1.0, math.pi / 2])


def world(lx, ly):
    return 2.0 - ly, -1.0 + lx


@pytest.fixture
def grids():
    mean = np.zeros(DEFAULT_GRID.shape)
    mean[30:32, 40:42] = 0.9           # a person: robot-frame x in [3.0, 3.2], y in [0.8, 1.0]
    std = np.zeros(DEFAULT_GRID.shape)
    std[50, 10] = 0.3                  # an uncertain cell: x in [5.0, 5.1], y in [-2.2, -2.1]
    return to_grid_message(mean, POSE), to_grid_message(std, POSE, encoding="std")


def test_axis_aligned_snapped_window_covers_the_rotated_grid(grids):
    mean, std = grids
    cm = prediction_costmap(mean, std, CostmapConfig(resolution=0.05))
    # corners of the 6.4 x 6.4 m grid: world x = 2 - y in [-1.2, 5.2], y = -1 + x in [-1.0, 5.4]
    assert cm.origin_yaw == 0.0
    assert (cm.origin_x, cm.origin_y) == pytest.approx((-1.2, -1.0), abs=1e-9)
    assert (cm.width, cm.height, cm.resolution) == (128, 128, 0.05)
    assert cm.data.dtype == np.int8 and cm.data.size == 128 * 128
    # a rotation by 30 degrees: the bounding box grows, the origin stays on the 0.05 lattice
    cm30 = prediction_costmap(to_grid_message(np.zeros(DEFAULT_GRID.shape), [0.37, 0.11, math.radians(30)]), None,
                              CostmapConfig(resolution=0.05))
    for o in (cm30.origin_x, cm30.origin_y):
        assert abs(o / 0.05 - round(o / 0.05)) < 1e-6
    assert covering_window(cm30, 0.05)[2:] == (cm30.width, cm30.height)   # already axis-aligned: itself
    side = 6.4 * (math.cos(math.radians(30)) + math.sin(math.radians(30)))
    assert side <= cm30.width * 0.05 <= side + 2 * 0.05 + 1e-9      # snapped at both ends


def test_nav2_finds_the_obstacle_in_the_right_odom_cells(grids):
    mean, std = grids
    cm = prediction_costmap(mean, std, CostmapConfig(resolution=0.05), mode="dwa_pu")
    wx, wy = world(3.08, 0.88)                       # inside the blob: world (1.12, 2.08)
    assert (wx, wy) == pytest.approx((1.12, 2.08))
    # nav2 cell (floor(2.32 / 0.05), floor(3.08 / 0.05)) = (46, 61) holds the full Gaussian: value
    # round(200 * 100 / 254) = 79 -> cost int(0.79 * 254) = 200, graded, not lethal
    assert cm.data[61 * cm.width + 46] == 79
    assert nav2_cost_at(cm, wx, wy) == 200
    # 0.5 m beside the blob (world -x is robot-frame +y): A exp(-0.25 / 0.5) = 121 -> value 48 (+-2 for
    # the resampled cell centres)
    assert abs(nav2_cost_at(cm, wx - 0.5 - 0.1, wy) - 121) <= 6
    # 1.5 m away: below the cutoff (10), free
    assert nav2_cost_at(cm, wx, wy - 1.5) == FREE
    # the uncertain cell: robot frame (5.05, -2.15) -> world (4.15, 4.05); counts in dwa_pu only
    ux, uy = world(5.05, -2.15)
    assert nav2_cost_at(cm, ux, uy) == 200
    cm_p = prediction_costmap(mean, std, CostmapConfig(resolution=0.05), mode="dwa_p")
    assert nav2_cost_at(cm_p, ux, uy) == FREE and nav2_cost_at(cm_p, wx, wy) == 200
    # never a hard obstacle: no 99 (inscribed) or 100 (lethal) anywhere
    v = cm.data.astype(np.int16)
    assert v.max() <= MAX_VALUE and set(np.unique(v[v < 0]).tolist()) <= {-1}
    costs = nav2_interpret(cm.data)
    assert not np.isin(costs, [LETHAL, INSCRIBED]).any()


def test_unknown_only_outside_the_prediction_and_the_rotated_grid_would_miss(grids):
    mean, std = grids
    cm = prediction_costmap(mean, std, CostmapConfig(resolution=0.05))
    # the robot-frame grid corner region x < 0 is outside the prediction: world (2 - 0, -1 - 0.3)
    assert nav2_cost_at(cm, 2.0, -0.9) != NO_INFORMATION        # robot-frame (0.1, 0): on the grid
    rot = prediction_costmap(to_grid_message(np.zeros(DEFAULT_GRID.shape), [2.0, -1.0, math.radians(45)]), None,
                             CostmapConfig(resolution=0.05))
    corner = nav2_interpret(rot.data).reshape(rot.height, rot.width)
    assert corner[0, 0] == NO_INFORMATION and corner[rot.height // 2, rot.width // 2] == FREE
    assert nav2_interpret(rot.data, track_unknown=False)[0] == FREE   # track_unknown_space: false
    # what nav2 would do with the robot-frame prediction/mean itself (yaw ignored): the obstacle's
    # world point falls on a cell of that grid that is empty
    wx, wy = world(3.08, 0.88)
    col = math.floor((wx - mean.origin_x) / mean.resolution)
    row = math.floor((wy - mean.origin_y) / mean.resolution)
    # (origin (5.2, -1.0), yaw pi/2 ignored): column floor((1.12 - 5.2) / 0.1) = -41, off the grid
    assert (col, row) == (-41, 30) and not 0 <= col < mean.width
    assert mean.origin_yaw == pytest.approx(math.pi / 2)


def test_bad_settings_are_errors(grids):
    mean, std = grids
    with pytest.raises(ValueError, match="dwa_p or dwa_pu"):
        prediction_costmap(mean, std, mode="dwa")
    with pytest.raises(ValueError, match="planner mode"):
        prediction_costmap(mean, std, mode="fast")
    with pytest.raises(ValueError, match="resolution"):
        prediction_costmap(mean, std, resolution=0.0)


def test_nav2_yaml_loads_as_ros2_parameters():
    """rcl's own YAML parser (what nav2's costmap node uses) reads the file for /local_costmap/local_costmap."""
    import rclpy
    from rclpy.context import Context

    from sogmp_ros.paths import config_file
    ctx = Context()
    rclpy.init(context=ctx, args=["--ros-args", "--params-file", str(config_file("nav2_local_costmap.yaml"))])
    try:
        node = rclpy.create_node("local_costmap", namespace="/local_costmap", context=ctx,
                                 automatically_declare_parameters_from_overrides=True)
        get = lambda k: node.get_parameter(k).value  # noqa: E731
        assert get("global_frame") == "odom" and get("rolling_window") is True
        assert get("plugins") == ["obstacle_layer", "sogmp_prediction_layer", "inflation_layer"]
        assert get("trinary_costmap") is False and get("use_maximum") is True
        assert get("track_unknown_space") is False
        assert get("sogmp_prediction_layer.plugin") == "nav2_costmap_2d::StaticLayer"
        assert get("sogmp_prediction_layer.map_topic") == "/prediction/costmap"
        assert get("sogmp_prediction_layer.map_subscribe_transient_local") is True
        assert get("resolution") == pytest.approx(0.05)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx, uninstall_handlers=True)   # as the default context does: the next init installs afresh
