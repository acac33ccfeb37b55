"""docs/experiments/visible_map.py, whose numbers docs/results.md quotes (session 45): m rendered as a future scan
would see it, against hand-computed cells."""
import math
import sys
from pathlib import Path

import torch

from sogmp_ros.core.grid import DEFAULT_GRID
from sogmp_ros.core.scan import ScanLayout

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "experiments"))
from visible_map import future_origins, render_map  # noqa: E402

G = DEFAULT_GRID                     # cell (i, j) spans x in [0.1 i, 0.1 i + 0.1), y in [0.1 j - 3.2, ...)


def two_walls():
    m = torch.zeros(1, 64, 64)
    m[0, 20, 28:36] = 1              # a wall across x = 2.0-2.1 m, y = -0.4 .. 0.4 m
    m[0, 40, 20:44] = 1              # a wider one behind it at x = 4.0-4.1 m, y = -1.2 .. 1.2 m
    return m


def test_the_first_wall_hides_the_part_of_the_second_behind_it():
    L = ScanLayout.from_fields(-math.pi / 2, math.pi / 720, 721, range_max=12.0)     # 0.25 deg beams, 180 deg
    rm = render_map(two_walls(), torch.zeros(1, 1, 3), L)[0, 0]
    assert torch.equal(rm[20, 28:36], torch.ones(8))                  # the near wall: every cell seen
    # from (0, 0) the near wall's shadow on the far one is |y| < 0.4 * 4.0 / 2.0 = 0.8 m (0.82 m at x = 4.1): the far
    # wall's cells with |y| < 0.7 m (j = 25 .. 38) are hidden, those with |y| >= 0.9 m (j = 20 .. 22, 41 .. 43) seen
    assert rm[40, 25:39].sum() == 0 and torch.equal(rm[40, 20:23], torch.ones(3)) and torch.equal(rm[40, 41:44], torch.ones(3))
    assert (rm * (1 - two_walls()[0])).sum() == 0                    # nothing outside m


def test_depth_adds_the_cells_just_behind_the_first_hit_and_range_and_view_limit_it():
    m = two_walls()
    m[0, 21, 28:36] = 1                                              # the near wall two cells thick
    L = ScanLayout.from_fields(-math.pi / 2, math.pi / 720, 721, range_max=12.0)
    assert render_map(m, torch.zeros(1, 1, 3), L)[0, 0, 21, 30:34].sum() == 0
    assert render_map(m, torch.zeros(1, 1, 3), L, depth=0.1)[0, 0, 21, 30:34].sum() == 4
    short = ScanLayout.from_fields(-math.pi / 2, math.pi / 720, 721, range_max=3.0)     # the far wall out of reach
    assert render_map(m, torch.zeros(1, 1, 3), short)[0, 0, 40].sum() == 0
    left = ScanLayout.from_fields(math.radians(15), math.pi / 720, 200, range_max=12.0)  # beams at 15-65 deg only
    rm = render_map(m, torch.zeros(1, 1, 3), left)[0, 0]             # 2 tan 15 deg = 0.54 m: past the near wall
    assert rm[20].sum() == 0 and rm[:, :32].sum() == 0 and torch.equal(rm[40, 42:44], torch.ones(2))


def test_the_origins_are_the_constant_velocity_poses_in_the_frame_of_the_last_step():
    # 1 m/s straight ahead, dt 0.1: the sensor at t + k is (0.1 (k - H), 0) in the frame of t + H
    o = future_origins(torch.tensor([[5.0, 2.0, math.pi / 2]]), torch.tensor([[1.0, 0.0]]),
                       ScanLayout.from_fields(-1.0, 0.01, 201), H=4)
    assert torch.allclose(o[0], torch.tensor([[-0.3, 0, 0], [-0.2, 0, 0], [-0.1, 0, 0], [0.0, 0, 0]]), atol=1e-5)
