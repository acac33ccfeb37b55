"""Ego-motion compensation k() and conversion c(): single beams against hand-computed cells."""
import math

import pytest
import torch

from sogmp_ros.core.conversion import points_to_grid
from sogmp_ros.core.motion import compensate, predict_pose
from sogmp_ros.core.scan import ScanLayout


def one_beam(pose, point):
    """LaserScan layout + range of a single beam from ``pose`` hitting world ``point``."""
    dx, dy = point[0] - pose[0], point[1] - pose[1]
    bearing = math.atan2(dy, dx) - pose[2]
    return ScanLayout(angle_min=bearing, angle_increment=0.01, num_beams=1, range_min=0.05, range_max=30.0), math.hypot(dx, dy)


def hit_cell(pose, vel, point, horizon):
    layout, r = one_beam(pose, point)
    ranges = torch.tensor([[[r]]])
    comp = compensate(ranges, layout, torch.tensor([[pose]]), torch.tensor([[vel]]), horizon=horizon, dt=0.1)
    grid = points_to_grid(comp.x, comp.y, comp.valid)[0, 0]
    cells = torch.nonzero(grid).tolist()
    assert len(cells) == 1
    return tuple(cells[0])


# Hand computation (dt = 0.1 s, grid x0 = 0, y0 = -3.2, s = 0.1):
# straight: robot (1, 2, 0), v = 0.5, w = 0; world point (4.03, 2.55) -> relative (3.03 - 0.05 n, 0.55)
#   n=0: (3.03, 0.55) -> i=30, j=floor(3.75/0.1)=37;  n=1: x=2.98 -> i=29;  n=6: x=2.73 -> i=27
# rotating in place: robot (0, 0, 0), v = 0, w = 0.5; point (3.04, 1.03); theta_{t+n} = 0.05 n
#   n=0: (3.04, 1.03) -> (30, 42)
#   n=1: R(-0.05)(3.04, 1.03) = (3.0877, 0.8768) -> (30, 40)
#   n=6: R(-0.30)(3.04, 1.03) = (3.2086, 0.0856) -> (32, 32)
# driving and turning: robot (1, 2, pi/2), v = 0.4, w = 0.2; point (0.45, 5.16)
#   n=0: pose (1, 2, 1.5708)      -> local (3.16, 0.55)    -> (31, 37)
#   n=1: pose (1, 2.04, 1.5908)   -> local (3.1304, 0.4875) -> (31, 36)
#   n=6: pose (1, 2.24, 1.6908)   -> local (2.9648, 0.1965) -> (29, 33)
CASES = [
    ((1.0, 2.0, 0.0), (0.5, 0.0), (4.03, 2.55), {0: (30, 37), 1: (29, 37), 6: (27, 37)}),
    ((0.0, 0.0, 0.0), (0.0, 0.5), (3.04, 1.03), {0: (30, 42), 1: (30, 40), 6: (32, 32)}),
    ((1.0, 2.0, math.pi / 2), (0.4, 0.2), (0.45, 5.16), {0: (31, 37), 1: (31, 36), 6: (29, 33)}),
]


@pytest.mark.parametrize("pose,vel,point,expected", CASES)
def test_single_beam_lands_in_hand_computed_cell(pose, vel, point, expected):
    for n, cell in expected.items():
        assert hit_cell(pose, vel, point, n) == cell, f"horizon {n}"


def test_predict_pose_constant_velocity():
    p = predict_pose(torch.tensor([1.0, 2.0, math.pi / 2]), torch.tensor([0.4, 0.2]), 6, 0.1)
    assert p.tolist() == pytest.approx([1.0, 2.24, math.pi / 2 + 0.12], abs=1e-6)


def test_predict_pose_noise_is_seeded():
    g1, g2 = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    a = predict_pose(torch.zeros(5, 3), torch.zeros(5, 2), 6, 0.1, (0.1, 0.1, 0.05), g1)
    b = predict_pose(torch.zeros(5, 3), torch.zeros(5, 2), 6, 0.1, (0.1, 0.1, 0.05), g2)
    assert torch.equal(a, b) and a.abs().sum() > 0


def test_static_point_seen_from_past_poses_lands_in_one_cell():
    """A static point seen from 10 poses along a driven arc maps to the same compensated cell."""
    T = 10
    point = (3.33, 1.27)
    layout = ScanLayout(angle_min=-math.pi, angle_increment=2 * math.pi / 3600, num_beams=3600, range_max=30.0)
    ang = layout.angles(dtype=torch.float64)
    poses, ranges = [], []
    for k in range(T):
        th = 0.03 * k
        pose = (0.04 * k, 0.01 * k, th)
        poses.append(pose)
        b = math.atan2(point[1] - pose[1], point[0] - pose[0]) - th
        r = torch.full((3600,), float("inf"), dtype=torch.float64)
        r[int(torch.argmin((torch.remainder(ang - b + math.pi, 2 * math.pi) - math.pi).abs()))] = math.hypot(point[0] - pose[0], point[1] - pose[1])
        ranges.append(r)
    ranges = torch.stack(ranges)[None]
    poses_t = torch.tensor(poses, dtype=torch.float64)[None]
    vel = torch.tensor([[0.4, 0.3]] * T, dtype=torch.float64)[None]
    comp = compensate(ranges, layout, poses_t, vel, horizon=0, dt=0.1)
    grid = points_to_grid(comp.x, comp.y, comp.valid)
    # the beam nearest in bearing is off by at most half of 0.1 degree: < 3 mm at 3.6 m
    assert grid.sum() == T
    cells = {tuple(c) for c in torch.nonzero(grid[0].sum(0)).tolist()}
    rel_x = (point[0] - poses[-1][0]) * math.cos(poses[-1][2]) + (point[1] - poses[-1][1]) * math.sin(poses[-1][2])
    rel_y = -(point[0] - poses[-1][0]) * math.sin(poses[-1][2]) + (point[1] - poses[-1][1]) * math.cos(poses[-1][2])
    assert cells == {(math.floor(rel_x / 0.1), math.floor((rel_y + 3.2) / 0.1))}


def test_invalid_returns_are_no_hits():
    layout = ScanLayout(angle_min=-0.1, angle_increment=0.05, num_beams=5, range_min=0.1, range_max=10.0)
    ranges = torch.tensor([[[float("nan"), float("inf"), -1.0, 0.05, 12.0]]])
    comp = compensate(ranges, layout, torch.zeros(1, 1, 3), torch.zeros(1, 1, 2), horizon=6)
    assert not comp.valid.any()
    assert points_to_grid(comp.x, comp.y, comp.valid).sum() == 0


def test_points_outside_grid_are_dropped_and_grid_is_i_x_j_y():
    layout = ScanLayout(angle_min=0.3, angle_increment=math.pi / 2, num_beams=4, range_max=30.0)
    # beam 0 (0.3 rad, 2 m)  -> (1.9107, 0.5910)  -> (19, 37)
    # beams 1, 2 point backwards (x < 0)          -> dropped
    # beam 3 (0.3 - pi/2, 3 m) -> (0.8866, -2.8660) -> (8, 3)
    ranges = torch.tensor([[[2.0, 1.0, 1.0, 3.0]]])
    comp = compensate(ranges, layout, torch.zeros(1, 1, 3), torch.zeros(1, 1, 2), horizon=0)
    grid = points_to_grid(comp.x, comp.y, comp.valid)[0, 0]
    assert sorted(map(tuple, torch.nonzero(grid).tolist())) == [(8, 3), (19, 37)]


def test_nemc_keeps_each_scan_in_its_own_frame():
    layout, r = one_beam((0.0, 0.0, 0.0), (2.05, 0.05))
    ranges = torch.tensor([[[r], [r]]])
    poses = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.5]]])
    comp = compensate(ranges, layout, poses, torch.zeros(1, 2, 2), horizon=6, compensate=False)
    g = points_to_grid(comp.x, comp.y, comp.valid)[0]
    assert torch.nonzero(g[0]).tolist() == torch.nonzero(g[1]).tolist() == [[20, 32]]


def test_batch_equals_single_windows():
    torch.manual_seed(0)
    layout = ScanLayout(angle_min=-2.0, angle_increment=4.0 / 500, num_beams=500, range_min=0.1, range_max=8.0)
    ranges = torch.rand(4, 10, 500) * 9.0
    ranges[ranges > 8.5] = float("nan")
    poses = torch.randn(4, 10, 3)
    vel = torch.randn(4, 10, 2)
    comp = compensate(ranges, layout, poses, vel, horizon=torch.tensor([0, 1, 6, 3]), dt=0.1)
    batch = points_to_grid(comp.x, comp.y, comp.valid)
    for b, n in enumerate([0, 1, 6, 3]):
        c1 = compensate(ranges[b:b + 1], layout, poses[b:b + 1], vel[b:b + 1], horizon=n, dt=0.1)
        assert torch.equal(points_to_grid(c1.x, c1.y, c1.valid)[0], batch[b])


def test_layout_mismatch_is_rejected():
    layout = ScanLayout(angle_min=0.0, angle_increment=0.1, num_beams=3)
    with pytest.raises(ValueError, match="3 beams"):
        compensate(torch.ones(1, 1, 4), layout, torch.zeros(1, 1, 3), torch.zeros(1, 1, 2))
