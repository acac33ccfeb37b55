"""Mapping g(): log-odds local map from compensated scans (paper Algorithm 2)."""
import math

import pytest
import torch

from sogmp_ros.core.mapping import (MapperConfig, binary_map, logit, map_logodds, map_logodds_reference,
                                    occupancy_probability)
from sogmp_ros.core.motion import compensate
from sogmp_ros.core.scan import ScanLayout

LAYOUT = ScanLayout(angle_min=-math.radians(135), angle_increment=math.radians(270) / 1080, num_beams=1080,
                    range_min=0.1, range_max=30.0)
L_OCC = logit(0.7)


def cast(pose, layout=LAYOUT, wall_x=None, circles=()):
    """Exact ranges [N] from ``pose`` to a wall x = wall_x (world) and circles (cx, cy, radius)."""
    ang = layout.angles(dtype=torch.float64) + pose[2]
    dx, dy = torch.cos(ang), torch.sin(ang)
    r = torch.full_like(ang, float("inf"))
    if wall_x is not None:
        t = (wall_x - pose[0]) / dx
        r = torch.where((dx > 1e-9) & (t > 0), torch.minimum(r, t), r)
    for cx, cy, rad in circles:
        ox, oy = pose[0] - cx, pose[1] - cy
        b = ox * dx + oy * dy
        disc = b * b - (ox * ox + oy * oy - rad * rad)
        t = -b - torch.sqrt(disc.clamp_min(0))
        r = torch.where((disc > 0) & (t > 0), torch.minimum(r, t), r)
    return r.float()


def window(poses, **scene):
    ranges = torch.stack([cast(p, **scene) for p in poses])[None]
    return ranges, torch.tensor(poses, dtype=torch.float32)[None]


def build(ranges, poses, horizon=0, vel=None, layout=LAYOUT):
    vel = torch.zeros(*poses.shape[:2], 2) if vel is None else vel
    comp = compensate(ranges, layout, poses, vel, horizon=horizon, dt=0.1)
    return comp, map_logodds(comp, layout)


def cell_of(x, y):
    return math.floor(x / 0.1), math.floor((y + 3.2) / 0.1)


def test_static_wall_seen_ten_times_is_occupied_and_behind_it_unknown():
    ranges, poses = window([(0.0, 0.0, 0.0)] * 10, wall_x=4.05)
    _, lo = build(ranges, poses)
    m = binary_map(lo)[0]
    i, _ = cell_of(4.05, 0.0)                      # wall cells: i = 40
    assert i == 40
    # every wall cell in the field of view (|y| < 3.2, bearing within 135 deg) is hit by all 10 scans
    assert torch.allclose(lo[0, 40], torch.full((64,), 10 * L_OCC))
    assert m[40].sum() == 64 and m.sum() == 64
    # in front of the wall: free; behind it: no information (prior 0.5, log-odds 0)
    assert (lo[0, 5:39] < 0).all()
    assert (lo[0, 41:] == 0).all()
    assert torch.allclose(occupancy_probability(lo[0, 41:]), torch.tensor(0.5))


def test_pedestrian_seen_once_then_seen_through_is_not_occupied():
    ped = (2.55, 0.35, 0.25)
    frames = [cast((0.0, 0.0, 0.0), wall_x=5.05, circles=[ped])] + [cast((0.0, 0.0, 0.0), wall_x=5.05)] * 9
    ranges = torch.stack(frames)[None]
    poses = torch.zeros(1, 10, 3)
    _, lo = build(ranges, poses)
    m = binary_map(lo)[0]
    near_ped = m[22:28, 33:40]
    assert near_ped.sum() == 0, "the pedestrian must not stay in the static map"
    # the cells the pedestrian was seen in were free in the 9 later scans: net free
    ci, cj = cell_of(2.32, 0.35)
    assert lo[0, ci, cj] < 0
    assert m[50].sum() == 64  # the wall still is


def test_wall_seen_once_is_not_yet_occupied_but_twice_is():
    cfg = MapperConfig()
    ranges, poses = window([(0.0, 0.0, 0.0)], wall_x=3.05)
    _, lo1 = build(ranges, poses)
    ranges2, poses2 = window([(0.0, 0.0, 0.0)] * 2, wall_x=3.05)
    _, lo2 = build(ranges2, poses2)
    assert binary_map(lo1, cfg)[0, 30].sum() == 0        # p = 0.7 < 0.8
    assert binary_map(lo2, cfg)[0, 30].sum() == 64       # p = 0.845 >= 0.8


def test_nan_and_inf_beams_change_nothing():
    ranges, poses = window([(0.0, 0.0, 0.0)] * 10, wall_x=4.05)
    _, lo = build(ranges, poses)
    bad = torch.full((1, 1, 1080), float("nan"))
    bad[..., ::2] = float("inf")
    bad[..., 1::4] = -float("inf")
    _, lo_bad = build(torch.cat([ranges, bad], 1), torch.zeros(1, 11, 3))
    assert torch.equal(lo, lo_bad)
    # a sector of NaN beams in a single scan leaves the cells it covers untouched
    r1 = ranges[:, :1].clone()
    ang = LAYOUT.angles()
    sector = (ang > 0.2) & (ang < 0.6)
    r1[..., sector] = float("nan")
    _, lo1 = build(r1, torch.zeros(1, 1, 3))
    x, y = 3.0 * math.cos(0.4), 3.0 * math.sin(0.4)
    assert lo1[0, cell_of(x, y)[0], cell_of(x, y)[1]] == 0
    x, y = 3.0 * math.cos(-0.4), 3.0 * math.sin(-0.4)
    assert lo1[0, cell_of(x, y)[0], cell_of(x, y)[1]] < 0


def test_moving_robot_wall_stays_in_one_row_after_compensation():
    poses = [(0.05 * k, 0.0, 0.0) for k in range(10)]
    ranges, pt = window(poses, wall_x=5.0)
    vel = torch.tensor([[[0.5, 0.0]] * 10])
    _, lo = build(ranges, pt, horizon=6, vel=vel)
    # future pose x = 0.45 + 0.5 * 0.6 = 0.75: the wall is at 4.25 in frame R -> row i = 42
    m = binary_map(lo)[0]
    assert m[42].sum() == 64 and m.sum() == 64


def test_full_circle_scan_wraps_and_negative_increment_matches():
    full = ScanLayout(angle_min=0.0, angle_increment=2 * math.pi / 1440, num_beams=1440, range_max=30.0)
    r = cast((0.0, 0.0, 0.0), layout=full, wall_x=3.05)[None, None]
    _, lo = build(r, torch.zeros(1, 1, 3), layout=full)
    # the cell just right of the robot's heading (bearing < 0) wraps onto the last beams
    assert lo[0, 10, 31] < 0 and lo[0, 10, 32] < 0 and lo[0, 30, 31] > 0
    pos = ScanLayout(angle_min=-2.0, angle_increment=4.0 / 499, num_beams=500, range_max=30.0)
    neg = ScanLayout(angle_min=2.0, angle_increment=-4.0 / 499, num_beams=500, range_max=30.0)
    rp = cast((0.0, 0.0, 0.0), layout=pos, wall_x=4.05, circles=[(2.0, 1.0, 0.3)])[None, None]
    rn = torch.flip(rp, dims=[-1])
    _, lp = build(rp, torch.zeros(1, 1, 3), layout=pos)
    _, ln = build(rn, torch.zeros(1, 1, 3), layout=neg)
    assert torch.equal(lp, ln)


def scene_window(seed):
    g = torch.Generator().manual_seed(seed)
    poses = [(0.06 * k, 0.02 * k, 0.02 * k) for k in range(10)]
    peds = [(1.5 + 3 * float(torch.rand(1, generator=g)), -2 + 4 * float(torch.rand(1, generator=g)), 0.25) for _ in range(4)]
    frames = []
    for k, p in enumerate(poses):
        moved = [(cx + 0.1 * k, cy - 0.05 * k, rad) for cx, cy, rad in peds]
        frames.append(cast(p, wall_x=5.5, circles=moved))
    return torch.stack(frames), torch.tensor(poses)


def test_batch_of_four_equals_four_single_windows():
    wins = [scene_window(s) for s in range(4)]
    ranges = torch.stack([w[0] for w in wins])
    poses = torch.stack([w[1] for w in wins])
    vel = torch.tensor([0.6, 0.2]).expand(4, 10, 2)
    _, lo = build(ranges, poses, horizon=6, vel=vel)
    for b in range(4):
        _, lo1 = build(ranges[b:b + 1], poses[b:b + 1], horizon=6, vel=vel[b:b + 1])
        assert torch.equal(lo1[0], lo[b])


def test_vectorised_mapping_agrees_with_traced_reference():
    ranges, poses = scene_window(7)
    comp, lo = build(ranges[None], poses[None], horizon=6, vel=torch.tensor([0.6, 0.2]).expand(1, 10, 2))
    ref = map_logodds_reference(comp, LAYOUT)
    assert (binary_map(lo) != binary_map(ref)).float().mean() < 0.005
    # free / unknown / occupied classification of the log-odds agrees on >= 98 % of the cells
    agree = (torch.sign(lo) == torch.sign(ref)).float().mean()
    assert agree >= 0.98, float(agree)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_mapping_dtype(dtype):
    ranges, poses = window([(0.0, 0.0, 0.0)] * 3, wall_x=2.05)
    comp = compensate(ranges.to(dtype), LAYOUT, poses.to(dtype), torch.zeros(1, 3, 2, dtype=dtype))
    assert map_logodds(comp, LAYOUT).dtype == dtype
