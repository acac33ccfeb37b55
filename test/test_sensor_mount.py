"""A lidar that is not at the robot's origin: offset, turned, upside down (core/scan.py SensorMount), from
parameters or a bag's /tf_static, through compensation, the local map, replay and extract."""
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from sogmp_ros.core.conversion import points_to_grid
from sogmp_ros.core.mapping import local_map
from sogmp_ros.core.motion import compensate
from sogmp_ros.core.scan import ROBOT_ORIGIN, ScanLayout, SensorMount


def _cells(grid):
    return sorted(map(tuple, torch.nonzero(grid).tolist()))


def test_a_wall_point_seen_by_a_lidar_ahead_of_the_axle_stays_in_one_cell_while_the_robot_turns():
    """Robot turning in place by 90 degrees; the lidar 0.5 m ahead of its origin. Hand geometry: frame 1's
    lidar is at (0, 0.5) heading +y; the world point P = (0.35, 3.05) is at (2.55, -0.35) in that frame,
    cell i = floor(2.55 / 0.1) = 25, j = floor((-0.35 + 3.2) / 0.1) = 28. From frame 0 the lidar at (0.5, 0)
    heading +x sees P at (-0.15, 3.05). Both scans must land in (25, 28) of the reference frame."""
    p0 = (-0.15, 3.05)                               # P from frame 0's lidar
    p1 = (2.55, -0.35)                               # P from frame 1's lidar
    b0, b1 = math.atan2(p0[1], p0[0]), math.atan2(p1[1], p1[0])
    mount = SensorMount(0.5, 0.0, 0.0)
    layout = ScanLayout(angle_min=b0, angle_increment=b1 - b0, num_beams=2, range_max=10.0, mount=mount)
    inf = float("inf")
    ranges = torch.tensor([[[math.hypot(*p0), inf], [inf, math.hypot(*p1)]]])
    poses = torch.tensor([[[0.0, 0.0, 0.0], [0.0, 0.0, math.pi / 2]]])
    ref = torch.tensor([[0.0, 0.5, math.pi / 2]])    # frame 1's lidar: what an observation returns
    comp = compensate(ranges, layout, poses, torch.zeros(1, 2, 2), reference=ref)
    grids = points_to_grid(comp.x, comp.y, comp.valid)
    assert _cells(grids[0, 0]) == [(25, 28)] and _cells(grids[0, 1]) == [(25, 28)]
    # the lidar's origins in the reference frame: frame 1 at 0; frame 0 at world (0.5, 0), i.e. (0.5, -0.5)
    # from (0, 0.5), turned by -90 degrees: (-0.5, -0.5)
    assert comp.sensor_poses[0, 1].tolist() == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)
    assert comp.sensor_poses[0, 0].tolist() == pytest.approx([-0.5, -0.5, -math.pi / 2], abs=1e-6)
    # ignoring the mount smears the point: frame 0's return lands elsewhere
    plain = ScanLayout(b0, b1 - b0, 2, range_max=10.0)
    comp = compensate(ranges, plain, poses, torch.zeros(1, 2, 2), reference=ref)
    assert _cells(points_to_grid(comp.x, comp.y, comp.valid)[0, 0]) != [(25, 28)]


def test_the_reference_is_the_lidars_predicted_pose():
    """Eq. 10 predicts the robot's pose; the reference frame is the lidar's at that pose."""
    mount = SensorMount(0.3, -0.1, math.pi)          # a rear-facing lidar
    layout = ScanLayout(-1.0, 0.5, 5, mount=mount)
    poses = torch.tensor([[[1.0, 2.0, 0.5]]])
    vel = torch.tensor([[[0.8, 0.2]]])                # v, w
    comp = compensate(torch.ones(1, 1, 5), layout, poses, vel, horizon=5, dt=0.1)
    th = 0.5 + 0.2 * 0.5                              # robot at t + 0.5 s (eq. 10)
    rx, ry = 1.0 + 0.8 * math.cos(0.5) * 0.5, 2.0 + 0.8 * math.sin(0.5) * 0.5
    want = [rx + math.cos(th) * 0.3 + math.sin(th) * 0.1, ry + math.sin(th) * 0.3 - math.cos(th) * 0.1, th + math.pi]
    want[2] = (want[2] + math.pi) % (2 * math.pi) - math.pi
    assert comp.reference[0].tolist() == pytest.approx(want, abs=1e-5)


def test_an_upside_down_lidar_mirrors_its_beams():
    """Bearing +30 degrees at 2.1 m from an upside-down lidar is at -30 degrees seen from above:
    (1.819, -1.05) -> cell (18, 21); upright it is (1.819, +1.05) -> cell (18, 42)."""
    b = math.radians(30.0)
    r = torch.tensor([[[2.1]]])
    poses, vel = torch.zeros(1, 1, 3), torch.zeros(1, 1, 2)
    up = compensate(r, ScanLayout(b, 0.01, 1), poses, vel)
    down = compensate(r, ScanLayout(b, 0.01, 1, mount=SensorMount(upside_down=True)), poses, vel)
    assert _cells(points_to_grid(up.x, up.y, up.valid)[0, 0]) == [(18, 42)]
    assert _cells(points_to_grid(down.x, down.y, down.valid)[0, 0]) == [(18, 21)]


def _window(seed=0, T=10, N=361):
    g = torch.Generator().manual_seed(seed)
    k = torch.arange(T, dtype=torch.float32)
    poses = torch.stack([0.08 * k, 0.02 * k, 0.06 * k], -1)[None]          # an arc
    vel = torch.tensor([0.8, 0.6]).expand(1, T, 2).clone()
    ranges = 1.0 + 4.0 * torch.rand(1, T, N, generator=g)
    ranges[torch.rand(1, T, N, generator=g) < 0.2] = float("inf")
    return ranges, poses, vel


def test_mirrored_scans_of_an_upside_down_lidar_give_the_upright_lidars_grids_and_map():
    """An upside-down lidar with a symmetric field of view reports beam k's range where the upright one
    reports beam N-1-k: with the mount, points, grids and the local map m are the upright lidar's."""
    ranges, poses, vel = _window()
    N = ranges.shape[-1]
    a = math.radians(120.0)
    upright = ScanLayout(-a, 2 * a / (N - 1), N, range_max=5.6)
    flipped = ScanLayout(-a, 2 * a / (N - 1), N, range_max=5.6, mount=SensorMount(upside_down=True))
    c1 = compensate(ranges, upright, poses, vel, horizon=6)
    c2 = compensate(ranges.flip(-1), flipped, poses, vel, horizon=6)
    torch.testing.assert_close(c2.x.flip(-1), c1.x, atol=1e-5, rtol=0)
    torch.testing.assert_close(c2.y.flip(-1), c1.y, atol=1e-5, rtol=0)
    assert torch.equal(points_to_grid(c1.x, c1.y, c1.valid), points_to_grid(c2.x, c2.y, c2.valid))
    m1, m2 = local_map(c1, upright), local_map(c2, flipped)
    assert m1.sum() > 20 and torch.equal(m1, m2)
    # without the mount the mirrored scans give another world
    c3 = compensate(ranges.flip(-1), upright, poses, vel, horizon=6)
    assert not torch.equal(points_to_grid(c1.x, c1.y, c1.valid), points_to_grid(c3.x, c3.y, c3.valid))


def test_a_rear_facing_360_lidar_with_rolled_beams_gives_the_forward_lidars_grids_and_map():
    """A 360-degree lidar turned by pi reports beam k's range where the forward one reports beam k + N/2."""
    ranges, poses, vel = _window(seed=1, N=360)
    fwd = ScanLayout(-math.pi, 2 * math.pi / 360, 360, range_max=12.0)
    rear = ScanLayout(-math.pi, 2 * math.pi / 360, 360, range_max=12.0, mount=SensorMount(yaw=math.pi))
    c1 = compensate(ranges, fwd, poses, vel, horizon=6)
    c2 = compensate(ranges.roll(180, -1), rear, poses, vel, horizon=6)
    # the reference frames differ by the lidar's yaw; put c2's points into c1's frame
    x2, y2 = -c2.x, -c2.y
    torch.testing.assert_close(x2.roll(-180, -1), c1.x, atol=1e-4, rtol=0)
    torch.testing.assert_close(y2.roll(-180, -1), c1.y, atol=1e-4, rtol=0)
    assert abs(math.remainder(c2.reference[0, 2].item() - c1.reference[0, 2].item() - math.pi, 2 * math.pi)) < 1e-5
    # grids and map look backward: they are the forward lidar's of a robot turned by pi that drives in
    # reverse (eq. 10 gives it the same path), which the mount must reproduce cell for cell
    turned = poses + torch.tensor([0.0, 0.0, math.pi])
    c3 = compensate(ranges.roll(180, -1), fwd, turned, vel * torch.tensor([-1.0, 1.0]), horizon=6)
    g2, g3 = points_to_grid(c2.x, c2.y, c2.valid), points_to_grid(c3.x, c3.y, c3.valid)
    assert g2.sum() > 100 and torch.equal(g2, g3)
    m2 = local_map(c2, rear)
    assert m2.sum() > 5 and torch.equal(m2, local_map(c3, fwd))


@pytest.mark.parametrize("q, want", [
    ((0, 0, 0, 1), (0.0, False)),
    ((0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)), (math.pi / 2, False)),
    ((1, 0, 0, 0), (0.0, True)),                      # roll pi: upside down, facing forward
    ((0, 1, 0, 0), (math.pi, True)),                  # pitch pi: upside down, facing backward
    ((0, 0, 0, 2), (0.0, False)),                     # not normalised
])
def test_mount_from_a_static_transform(q, want):
    m = SensorMount.from_transform((0.2, -0.1, 0.4), q)
    assert (m.x, m.y) == pytest.approx((0.2, -0.1))
    assert abs(math.remainder(m.yaw - want[0], 2 * math.pi)) < 1e-9 and m.upside_down == want[1]


def test_a_tilted_or_invalid_mount_is_refused_in_one_line():
    t = math.radians(10.0)
    with pytest.raises(ValueError, match="tilted by 10.0 deg"):
        SensorMount.from_transform((0, 0, 0), (math.sin(t / 2), 0, 0, math.cos(t / 2)))
    with pytest.raises(ValueError, match="not a quaternion"):
        SensorMount.from_transform((0, 0, 0), (0, 0, 0, 0))
    with pytest.raises(ValueError, match="finite"):
        SensorMount(float("nan"), 0.0, 0.0)


def test_layouts_keep_their_mount_through_dataset_meta():
    m = SensorMount(0.1, 0.2, -0.3, True)
    meta = {"angle_min": -1.0, "angle_increment": 0.01, "num_beams": 201, "range_max": 5.0, "mount": m.to_meta()}
    L = ScanLayout.from_meta(json.loads(json.dumps(meta)))
    assert L.mount == m and L != ScanLayout.from_meta({k: v for k, v in meta.items() if k != "mount"})
    assert ScanLayout.from_meta({k: v for k, v in meta.items() if k != "mount"}).mount == ROBOT_ORIGIN


# ---------------------------------------------------------------- bags: /tf_static, replay, extract
FAST = ["--samples", "2", "--horizon", "2", "--seed", "3", "--no-progress"]
ROLL_PI = (1.0, 0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def model():
    """The shipped SOGMP++: its predictions follow its inputs (an untrained network's barely do)."""
    return str(Path(__file__).resolve().parents[1] / "models" / "sogmp_pp.pt")


@pytest.fixture(scope="module")
def frames():
    from sogmp_ros.sim.runner import Simulation, stack_frames
    sim = Simulation("lobby", seed=4)
    sim.reset(episode=0, length=13)
    return stack_frames(list(sim.frames(13))), sim.lidar


def write_bag(path, fmt, frames, *, flip=False, scan_frame="base_link", tf=None):
    """The simulated run as a bag; ``flip``: every scan's ranges reversed, i.e. what the same lidar reports
    mounted upside down (its field of view is symmetric); ``tf``: /tf_static transforms to write first."""
    from sogmp_ros.data.bags import BagWriter
    a, lidar = frames
    assert 2 * lidar.angle_min + (lidar.num_beams - 1) * lidar.angle_increment == pytest.approx(0.0, abs=1e-9)
    with BagWriter(path, fmt, lidar=lidar, scan_frame=scan_frame, pedestrians=False) as w:
        if tf:
            w.write_static_transforms(float(a["stamps"][0]) - 0.05, tf)
        for k in range(len(a["stamps"])):
            scan = a["scans"][k][::-1] if flip else a["scans"][k]
            w.write(a["stamps"][k], np.ascontiguousarray(scan), a["poses"][k], a["velocities"][k])
    return path


@pytest.mark.parametrize("fmt", ["ros1", "mcap"])
def test_the_lidar_mount_is_read_from_a_chain_of_static_transforms(fmt, tmp_path, frames):
    from sogmp_ros.data.bags import find_sensor_mount
    q90 = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
    tf = [("base_link", "mast", (0.2, 0.0, 0.3), q90), ("mast", "laser", (0.1, 0.0, 0.05), ROLL_PI)]
    bag = write_bag(tmp_path / ("b.bag" if fmt == "ros1" else "b"), fmt, frames, scan_frame="laser", tf=tf)
    found = find_sensor_mount(bag)
    # mast turned by 90 degrees: its x axis is the robot's y, so the laser is at (0.2, 0.1)
    assert (found.scan_frame, found.base_frame) == ("laser", "base_link")
    m = found.mount
    assert (m.x, m.y, m.yaw, m.upside_down) == pytest.approx((0.2, 0.1, math.pi / 2, True), abs=1e-9)
    # no transform to the scan's frame: None (the caller warns); same frame: the robot's origin
    assert find_sensor_mount(write_bag(tmp_path / "n", "mcap", frames, scan_frame="laser")).mount is None
    assert find_sensor_mount(write_bag(tmp_path / "s", "mcap", frames)).mount == ROBOT_ORIGIN


def test_replay_of_an_upside_down_lidar_predicts_what_the_upright_one_does(tmp_path, frames, model, capsys):
    """The same run, its scans mirrored as an upside-down lidar reports them, with the roll in /tf_static,
    or given as --upside-down: the same predictions, grid for grid. Without either: a warning, other grids."""
    from sogmp_ros.cli.main import main as sogmp
    from test_replay import metrics, read_grids
    up = write_bag(tmp_path / "up", "mcap", frames)
    down_tf = write_bag(tmp_path / "down_tf", "mcap", frames, flip=True, scan_frame="laser",
                        tf=[("base_link", "laser", (0.0, 0.0, 0.2), ROLL_PI)])
    down = write_bag(tmp_path / "down", "mcap", frames, flip=True, scan_frame="laser")
    runs = {}
    for name, bag, extra in [("up", up, []), ("tf", down_tf, []), ("flag", down, ["--upside-down"]),
                             ("none", down, [])]:
        assert sogmp(["replay", str(bag), "--out", str(tmp_path / name), "--model", model, "--debug-topics",
                      "--engine", "torch", *FAST, *extra]) == 0
        runs[name] = ([np.asarray(g.data) for topic in ("prediction/mean", "prediction/input", "prediction/local_map")
                       for g in read_grids(tmp_path / name / "predictions", topic)], metrics(tmp_path / name))
    ref, m_up = runs["up"]
    assert len(ref) == 12 and m_up["sensor_mount"]["source"] == "bag transforms" and not m_up["warnings"]
    assert len({g.tobytes() for g in ref[:4]}) == 4              # the means differ from window to window
    for name in ("tf", "flag"):
        grids, m = runs[name]
        assert len(grids) == len(ref) and all(np.array_equal(g, r) for g, r in zip(grids, ref)), name
        assert m["sensor_mount"]["mount"]["upside_down"] and not m["warnings"]
        assert m["per_horizon"]["model"]["wmse"]["mean"] == m_up["per_horizon"]["model"]["wmse"]["mean"]
    assert runs["tf"][1]["sensor_mount"]["source"] == "bag transforms"
    assert runs["flag"][1]["sensor_mount"]["source"] == "given"
    grids, m = runs["none"]
    assert m["warnings"] == {"mount_unknown": 1} and m["sensor_mount"]["source"] == "assumed (no transform)"
    assert not any(np.array_equal(g, r) for g, r in zip(grids[:8], ref[:8]))   # means and inputs all differ
    assert "mount_unknown x1" in capsys.readouterr().err


def test_extract_keeps_the_mount_so_training_windows_are_the_upright_lidars(tmp_path, frames):
    from sogmp_ros.cli.main import main as sogmp
    from sogmp_ros.data.dataset import load_dataset
    up = write_bag(tmp_path / "up", "mcap", frames)
    down = write_bag(tmp_path / "down", "mcap", frames, flip=True, scan_frame="laser",
                     tf=[("base_link", "laser", (0.0, 0.0, 0.2), ROLL_PI)])
    assert sogmp(["extract", str(up), "--out", str(tmp_path / "d_up"), "--no-progress"]) == 0
    assert sogmp(["extract", str(down), "--out", str(tmp_path / "d_down"), "--no-progress"]) == 0
    a, b = load_dataset(tmp_path / "d_up"), load_dataset(tmp_path / "d_down")
    La, Lb = ScanLayout.from_meta(a.meta), ScanLayout.from_meta(b.meta)
    assert La.mount == ROBOT_ORIGIN and Lb.mount == SensorMount(upside_down=True)

    def grids(d, L):
        c = compensate(torch.from_numpy(np.array(d.scans[:10]))[None], L, torch.from_numpy(np.array(d.poses[:10]))[None],
                       torch.from_numpy(np.array(d.velocities[:10]))[None], horizon=1)
        return points_to_grid(c.x, c.y, c.valid), local_map(c, L)
    (ga, ma), (gb, mb) = grids(a, La), grids(b, Lb)
    assert ga.sum() > 100 and torch.equal(ga, gb) and torch.equal(ma, mb)
    # a mount given on the command line wins over the bag's; mixing two mounts in one dataset is refused
    assert sogmp(["extract", str(down), "--out", str(tmp_path / "d_x"), "--no-progress",
                  "--sensor-mount", "0.1", "0", "0"]) == 0
    assert load_dataset(tmp_path / "d_x").meta["mount"] == {"x": 0.1, "y": 0.0, "yaw": 0.0, "upside_down": False}
    assert sogmp(["extract", str(up), str(down), "--out", str(tmp_path / "d_mix"), "--no-progress"]) == 2


def test_one_pose_and_a_batch_are_moved_alike():
    m = SensorMount(0.3, -0.2, 2.5)
    poses = torch.tensor([[1.0, -2.0, 0.7], [0.0, 0.5, -3.0]], dtype=torch.float64)
    for p, q in zip(poses.tolist(), m.apply(poses).tolist()):
        x, y, th = m.place(*p)
        assert (x, y) == pytest.approx(q[:2]) and abs(math.remainder(th - q[2], 2 * math.pi)) < 1e-12
