"""Planner core (ROS-free): costmap layers, DWA pieces, behaviour in small kinematic loops."""
import functools
import math

import numpy as np
import pytest
from scipy import ndimage

from sogmp_ros.core.occgrid import GridMessage, to_grid_message
from sogmp_ros.planner import INSCRIBED, LETHAL, CostmapBuilder, CostmapConfig, DWAConfig, DWAPlanner
from sogmp_ros.planner.costmap import inflate, window_origin
from sogmp_ros.planner.dwa import dynamic_window, rollout, sample_window
from sogmp_ros.sim.lidar import cast_rays
from sogmp_ros.sim.robot import unicycle_step

ANGLES = np.linspace(-np.pi, np.pi, 720, endpoint=False)


def scan_of(pose, segments):
    return cast_rays(np.asarray(pose)[None, :2], np.asarray(pose)[None, 2], ANGLES, segments)[0]


def wall(x0, y0, x1, y1):
    """A thin two-sided wall (both orientations so the ray cast sees it from either side)."""
    return np.array([[x0, y0, x1, y1], [x1, y1, x0, y0]], dtype=np.float64)


def blob_grids(center, radius, ring=None, pose=(0.0, 0.0, 0.0), p=0.9, sigma=0.3):
    """Mean grid with p inside a disc (world frame) and a std grid with sigma on a ring around it,
    both for the robot at ``pose`` (docs/interfaces.md geometry)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    gx, gy = np.meshgrid((np.arange(64) + 0.5) * 0.1, -3.2 + (np.arange(64) + 0.5) * 0.1, indexing="ij")
    wx, wy = pose[0] + c * gx - s * gy, pose[1] + s * gx + c * gy
    d = np.hypot(wx - center[0], wy - center[1])
    mean = np.where(d <= radius, p, 0.0)
    std = np.where((d > radius) & (d <= (ring or radius)), sigma, 0.0)
    return to_grid_message(mean, pose), to_grid_message(std, pose, encoding="std")


def drive(mode, steps, goal, segments=None, grids=(None, None), v0=0.0, planner_cfg=DWAConfig(),
          costmap_cfg=CostmapConfig()):
    """Kinematic closed loop at 10 Hz: returns poses [steps+1, 3] and the final status."""
    b, p = CostmapBuilder(costmap_cfg, mode), DWAPlanner(planner_cfg)
    pose, vel = np.zeros(3), np.array([v0, 0.0])
    poses, status = [pose], None
    for k in range(steps):
        r = scan_of(pose, segments) if segments is not None else None
        cm = b.build(pose, r, ANGLES if r is not None else None, *grids)
        res = p.plan(pose, vel, cm, goal, 0.1 * k)
        status = res.status
        if status == "goal_reached":
            break
        if res.best >= 0:   # the command's own trajectory is admissible on this costmap
            assert (cm.lookup(res.trajectory[1:, 0], res.trajectory[1:, 1]) < INSCRIBED).all()
        vel = np.array([res.v, res.w])
        pose = unicycle_step(pose, res.v, res.w, 0.1)
        poses.append(pose)
    return np.array(poses), status


# ------------------------------------------------------------------------------------------ pieces
def test_dynamic_window_and_samples():
    cfg = DWAConfig(max_vel_x=0.5, acc_lim_x=1.0, acc_lim_theta=2.0, control_period=0.1, max_vel_theta=1.0,
                    vx_samples=3, vtheta_samples=5)
    assert dynamic_window(0.3, 0.0, cfg) == pytest.approx((0.2, 0.4, -0.2, 0.2))
    assert dynamic_window(0.45, 0.95, cfg) == pytest.approx((0.35, 0.5, 0.75, 1.0))
    assert dynamic_window(0.0, 0.0, cfg)[:2] == pytest.approx((0.0, 0.1))       # no reversing
    s = sample_window(0.3, 0.0, cfg)
    assert sorted(set(np.round(s[:, 0], 6))) == [0.2, 0.3, 0.4]
    assert sorted(set(np.round(s[:, 1], 6))) == [-0.2, -0.1, 0.0, 0.1, 0.2]
    assert len(s) == 15


def test_rollout_is_the_exact_arc():
    tr = rollout([1.0, 2.0, 0.5], np.array([[0.5, 0.5], [0.4, 0.0], [0.0, 1.0]]), 1.5, 0.1)
    assert tr.shape == (3, 16, 3)
    th = 0.5 + 0.75   # radius v/w = 1 m
    assert tr[0, -1] == pytest.approx([1.0 + math.sin(th) - math.sin(0.5), 2.0 - math.cos(th) + math.cos(0.5), th])
    assert tr[1, -1] == pytest.approx([1.0 + 0.6 * math.cos(0.5), 2.0 + 0.6 * math.sin(0.5), 0.5])
    assert tr[2, -1] == pytest.approx([1.0, 2.0, 2.0])
    assert tr[:, 0] == pytest.approx(np.tile([1.0, 2.0, 0.5], (3, 1)))


def test_inflation_values_by_hand():
    cfg = CostmapConfig(resolution=0.05, robot_radius=0.2, inflation_radius=0.55, cost_scaling_factor=10.0)
    lethal = np.zeros((41, 41), bool)
    lethal[20, 20] = True
    c = inflate(lethal, 0.05, cfg)
    assert c[20, 20] == LETHAL
    assert c[20, 24] == INSCRIBED                                   # 0.20 m: inscribed
    assert c[20, 25] == round(252 * math.exp(-10 * 0.05))           # 0.25 m: 153
    assert c[20, 30] == round(252 * math.exp(-10 * 0.30))           # 0.50 m: 13
    assert c[20, 32] == 0                                           # 0.60 m > inflation radius


def test_rolling_window_snaps_to_the_resolution():
    cfg = CostmapConfig(size=8.0, resolution=0.05)
    ox, oy = window_origin(1.23, -0.51, cfg)
    assert (ox, oy) == pytest.approx((-2.8, -4.55))
    cm = CostmapBuilder(cfg, "dwa").build([1.23, -0.51, 0.3], np.array([1.0]), np.array([0.0]))
    assert cm.cost.shape == (160, 160)
    # the hit at 1 m straight ahead of the robot (heading 0.3) is lethal in the odometry frame
    assert cm.lookup(1.23 + math.cos(0.3), -0.51 + math.sin(0.3)) == LETHAL



def test_a_mounted_lidars_hit_is_placed_where_the_lidar_saw_it():
    """Robot at (1, 2) heading +y; lidar 0.3 m ahead, upside down: its beam at +0.5 rad points at -0.5 rad
    seen from above, so a 1 m hit lies at (1, 2.3) + (cos(pi/2 - 0.5), sin(pi/2 - 0.5)) = (1.479, 3.178)."""
    from sogmp_ros.core.scan import SensorMount
    pose, r, a = [1.0, 2.0, math.pi / 2], np.array([1.0]), np.array([0.5])
    want = (1.0 + math.cos(math.pi / 2 - 0.5), 2.3 + math.sin(math.pi / 2 - 0.5))
    b = CostmapBuilder(CostmapConfig(inflation_radius=0.0, robot_radius=0.0), "dwa")
    cm = b.build(pose, r, a, mount=SensorMount(0.3, 0.0, 0.0, upside_down=True))
    lethal = np.argwhere(cm.layers["observed"] == LETHAL)
    i, j, inside = cm.world_to_index(np.array([want[0]]), np.array([want[1]]))
    assert inside[0] and lethal.tolist() == [[int(i[0]), int(j[0])]]
    plain = np.argwhere(b.build(pose, r, a).layers["observed"] == LETHAL)      # at the robot's origin: elsewhere
    assert plain.tolist() != lethal.tolist()


# ------------------------------------------------------------------------------------------ layers
def test_gaussian_prediction_layer_values_and_never_lethal():
    mean, std = blob_grids((2.0, 0.0), 0.2)
    cm = CostmapBuilder(CostmapConfig(), "dwa_p").build([0.0, 0.0, 0.0], None, None, mean, std)
    pred = cm.layers["prediction"]
    assert pred.max() == 200 and cm.cost.max() == 200                 # amplitude, below inscribed
    assert cm.lookup(2.0, 0.0) == 200
    # 0.5 m beyond the outermost occupied cell centre (x = 2.15 m): 200 exp(-0.5^2 / (2 * 0.25)) = 121
    assert cm.lookup(2.15 + 0.5 + 0.025, 0.0) == pytest.approx(200 * math.exp(-0.5), abs=4)
    # cutoff 10: 200 exp(-d^2 / 0.5) < 10 for d > 1.224 m
    assert cm.lookup(2.15 + 1.30, 0.0) == 0 and cm.lookup(2.15 + 1.15, 0.0) > 10


def test_rotated_grid_origin_lands_where_the_world_geometry_says():
    yaw, ox, oy = 2.3, 1.0, -0.5
    data = np.zeros((64, 64), np.int8)          # [i, j]
    data[12, 40] = 100
    msg = GridMessage(width=64, height=64, resolution=0.1, origin_x=ox, origin_y=oy, origin_yaw=yaw,
                      data=np.ascontiguousarray(data.T).ravel())
    # cell (col 12, row 40): local (1.25, 4.05) rotated by 2.3 rad about the origin
    wx = ox + math.cos(yaw) * 1.25 - math.sin(yaw) * 4.05
    wy = oy + math.sin(yaw) * 1.25 + math.cos(yaw) * 4.05
    assert msg.cell_to_world(12, 40) == pytest.approx((wx, wy))
    cm = CostmapBuilder(CostmapConfig(), "dwa_p").build([0.0, 0.0, 0.0], None, None, msg, None)
    layer = cm.layers["prediction"]
    assert cm.lookup(wx, wy, "prediction") == 200
    cx, cy = cm.cell_centers()
    hot = layer == 200
    # the peak cells are exactly the costmap cells whose centres fall into that rotated 0.1 m cell
    col, row, inside = msg.world_to_cell(cx, cy)
    assert np.array_equal(hot, inside & (col == 12) & (row == 40))
    assert np.hypot(cx[hot] - wx, cy[hot] - wy).max() < 0.0708
    # 1 m away the Gaussian reads 200 exp(-1 / 0.5) = 27 (+- the cell extent)
    assert 20 <= cm.lookup(wx + 1.0, wy, "prediction") <= 36
    # the same through to_grid_message: a robot-frame point lands at the world point of the pose
    pose = (3.0, 1.0, -0.8)
    g = np.zeros((64, 64))
    g[30, 10] = 1.0                              # robot frame (3.05, -2.15)
    m2 = to_grid_message(g, pose)
    px = pose[0] + math.cos(pose[2]) * 3.05 - math.sin(pose[2]) * -2.15
    py = pose[1] + math.sin(pose[2]) * 3.05 + math.cos(pose[2]) * -2.15
    cm2 = CostmapBuilder(CostmapConfig(), "dwa_p").build(pose, None, None, m2, None)
    assert cm2.lookup(px, py, "prediction") == 200


def test_unknown_and_low_cells_add_nothing_and_thresholds_apply():
    vals = np.full((64, 64), 0.49)
    vals[20:30, 20:30] = np.nan                   # unknown (-1 on the wire): robot frame x 2..3, y -1.2..-0.2
    msg = to_grid_message(vals, (0, 0, 0))
    assert msg.data.min() == -1
    cm = CostmapBuilder(CostmapConfig(prediction_threshold=0.5), "dwa_p").build([0, 0, 0], None, None, msg, None)
    assert cm.cost.max() == 0
    cm = CostmapBuilder(CostmapConfig(prediction_threshold=0.48), "dwa_p").build([0, 0, 0], None, None, msg, None)
    assert cm.lookup(1.0, 1.0) == 200
    # the unknown block is not occupied: its centre cell (2.525, -0.675) is 0.5 m from the nearest
    # occupied costmap cell centre -> 200 exp(-0.5^2 / 0.5) = 121
    assert cm.lookup(2.52, -0.68) == round(200 * math.exp(-0.5))


def test_modes_differ_only_by_layers():
    pose = [0.3, -0.2, 0.4]
    mean, std = blob_grids((2.0, 0.5), 0.3, ring=0.8, pose=pose)
    r = scan_of(pose, wall(1.0, -2.0, 1.0, -0.5))
    out = {m: CostmapBuilder(CostmapConfig(), m).build(pose, r, ANGLES, mean, std) for m in ("dwa", "dwa_p", "dwa_pu")}
    obs = out["dwa"].layers["observed"]
    assert obs.max() == LETHAL
    for m, cm in out.items():
        assert np.array_equal(cm.layers["observed"], obs)
    assert set(out["dwa"].layers) == {"observed"} and np.array_equal(out["dwa"].cost, obs)
    assert np.array_equal(out["dwa_p"].cost, np.maximum(obs, out["dwa_p"].layers["prediction"]))
    assert np.array_equal(out["dwa_pu"].layers["prediction"], out["dwa_p"].layers["prediction"])
    assert np.array_equal(out["dwa_pu"].cost, np.maximum.reduce([obs, out["dwa_pu"].layers["prediction"],
                                                                 out["dwa_pu"].layers["uncertainty"]]))
    assert (out["dwa_pu"].cost >= out["dwa_p"].cost).all() and (out["dwa_pu"].cost > out["dwa_p"].cost).any()
    with pytest.raises(ValueError, match="mode"):
        CostmapBuilder(CostmapConfig(), "dwa_x")


def test_prediction_clearance_drops_predicted_cells_at_observed_obstacles_only():
    # a wall at x = 1.0 m (y -2..-0.5) that the scan sees and the prediction repeats, and a predicted
    # person at (2.5, 1.0) that the scan does not see
    pose = [0.0, 0.0, 0.0]
    r = scan_of(pose, wall(1.0, -2.0, 1.0, -0.5))
    gx, gy = np.meshgrid((np.arange(64) + 0.5) * 0.1, -3.2 + (np.arange(64) + 0.5) * 0.1, indexing="ij")
    wall_cells = (np.abs(gx - 1.0) < 0.1) & (gy > -2.0) & (gy < -0.5)        # robot-frame cells x 0.95 / 1.05
    person = np.hypot(gx - 2.5, gy - 1.0) <= 0.2
    mean = to_grid_message(np.where(wall_cells | person, 0.9, 0.0), pose)
    std = to_grid_message(np.where(wall_cells, 0.3, 0.0), pose, encoding="std")
    off = CostmapBuilder(CostmapConfig(), "dwa_pu").build(pose, r, ANGLES, mean, std)
    on = CostmapBuilder(CostmapConfig(prediction_clearance=0.15), "dwa_pu").build(pose, r, ANGLES, mean, std)
    assert np.array_equal(on.layers["observed"], off.layers["observed"])
    # without clearance the wall's predicted cells carry the full amplitude; with it, none of them do
    assert off.lookup(1.0, -1.2, "prediction") == 200 and off.lookup(1.0, -1.2, "uncertainty") == 200
    near = ndimage.distance_transform_edt(on.layers["observed"] < LETHAL) * 0.05 <= 0.15 + 1e-9
    assert not (on.layers["prediction"][near] == 200).any() and not (on.layers["uncertainty"] == 200).any()
    # the Gaussian of the dropped wall cells is gone: 0.5 m behind the wall only the (tiny) inflation is left
    assert off.lookup(1.6, -1.2, "prediction") > 100 and on.lookup(1.6, -1.2, "prediction") == 0
    # the person, 2.7 m from every observed return, is untouched
    assert on.lookup(2.5, 1.0, "prediction") == off.lookup(2.5, 1.0, "prediction") == 200
    assert np.array_equal(on.layers["prediction"][:, 110:], off.layers["prediction"][:, 110:])   # y > 1.5 m
    # off by default and in config/planner.yaml; negative clearance is a one-line error
    assert CostmapConfig().prediction_clearance == 0.0
    with pytest.raises(ValueError, match="prediction_clearance"):
        CostmapConfig(prediction_clearance=-0.1)


def crossing_person(stamp=10.0):
    """A person predicted to cross in front of a robot at the origin: a 0.2 m disc at (2.0, -1.2 + 0.3 k) at
    stamp + 0.1 k, k = 1..6 -> (their y [6], mean grids, std grids, step times [6])."""
    ys = -1.2 + 0.3 * np.arange(1, 7)
    steps = [blob_grids((2.0, y), 0.2) for y in ys]
    return ys, [m for m, _ in steps], [s for _, s in steps], stamp + 0.1 * np.arange(1, 7)


def test_matched_timing_costs_each_pose_by_the_prediction_step_of_its_time():
    pose, stamp = [0.0, 0.0, 0.0], 10.0
    ys, means, stds, times = crossing_person(stamp)
    hor = CostmapBuilder(CostmapConfig(), "dwa_p").build(pose, None, None, means[-1], stds[-1],
                                                          steps=(means, stds, times))
    mat = CostmapBuilder(CostmapConfig(prediction_timing="matched"), "dwa_p").build(pose, None, None, means[-1],
                                                                                    stds[-1], steps=(means, stds, times))
    assert hor.timed is None and mat.timed.shape == (6, 160, 160)
    assert np.array_equal(mat.cost, hor.cost)                 # the combined map (goal field, RViz) is the horizon's
    for k in range(6):                                        # layer k is the step-k grid's Gaussian layer
        one = CostmapBuilder(CostmapConfig(), "dwa_p").build(pose, None, None, means[k], stds[k])
        assert np.array_equal(mat.timed[k], one.layers["prediction"])
    x, y = np.full((1, 3), 2.0), np.array([[ys[0], ys[0], ys[-1]]])
    # the step-1 position is costed at t + 0.1 s; at t + 0.6 s the person is 1.5 m further on:
    # 200 exp(-1.5^2 / 0.5) = 2.2 < the cutoff 10; beyond the horizon the last step holds
    assert mat.trajectory_cost(x, y, [stamp + 0.1, stamp + 0.6, stamp + 1.5]).tolist() == [[200, 0, 200]]
    assert mat.trajectory_cost(x, y, [stamp + 0.14, stamp + 0.56, stamp - 3.0]).tolist() == [[200, 0, 0]]
    # the paper's timing costs every pose by the horizon's grid, whatever its time
    assert hor.trajectory_cost(x, y, [stamp + 0.1, stamp + 0.6, stamp + 1.5]).tolist() == [[0, 0, 200]]
    with pytest.raises(ValueError, match="prediction_timing"):
        CostmapConfig(prediction_timing="later")
    with pytest.raises(ValueError, match="prediction steps"):
        CostmapBuilder(CostmapConfig(prediction_timing="matched"), "dwa_p").build(pose, None, None, means[-1],
                                                                                 stds[-1], steps=(means, stds[:2], times))
    assert CostmapConfig.from_dict({"prediction_timing": "matched"}).prediction_timing == "matched"


def test_dwa_scores_each_pose_at_the_time_it_is_reached():
    # only the step-1 layer (stamp + 0.1 s) holds an obstacle, on the pose the straight 0.5 m/s sample
    # reaches at t + 0.1 s (0.05 m ahead): it costs that sample when planned at the stamp, not 5 s later
    cfg = DWAConfig(max_vel_x=0.5, min_vel_x=0.5, vx_samples=1)          # v stays 0.5 m/s
    empty, _ = blob_grids((9.0, 9.0), 0.1)
    block, _ = blob_grids((0.05, 0.0), 0.1)
    zero = to_grid_message(np.zeros((64, 64)), [0.0, 0.0, 0.0], encoding="std")
    cm = CostmapBuilder(CostmapConfig(prediction_timing="matched"), "dwa_p").build(
        [0.0, 0.0, 0.0], None, None, empty, zero, steps=([block] + [empty] * 5, [zero] * 6, 0.1 * np.arange(1, 7)))
    straight = lambda res: int(np.flatnonzero((res.samples[:, 1] == 0.0))[0])   # noqa: E731
    now = DWAPlanner(cfg).plan([0, 0, 0], [0.5, 0.0], cm, [4.0, 0.0], 0.0)
    later = DWAPlanner(cfg).plan([0, 0, 0], [0.5, 0.0], cm, [4.0, 0.0], 5.0)
    assert now.terms["obstacle"][straight(now)] > 0 and later.terms["obstacle"][straight(later)] == 0


def test_reject_time_makes_poses_inadmissible_only_inside_the_footprint_predicted_for_their_time():
    pose, stamp = [0.0, 0.0, 0.0], 10.0
    ys, means, stds, times = crossing_person(stamp)
    cfg = CostmapConfig(prediction_timing="matched", prediction_reject_time=0.3)        # steps 1..3 reject
    cm = CostmapBuilder(cfg, "dwa_p").build(pose, None, None, means[-1], stds[-1], steps=(means, stds, times))
    assert cm.timed_block.shape == (3, 160, 160)
    # the mask of step k: cells within robot_radius 0.3 of the disc's cells, i.e. within ~0.5 m of its centre
    for k in range(3):
        assert cm.timed_block[k][cm.world_to_index(2.0, ys[k] + 0.45)[:2]]
        assert not cm.timed_block[k][cm.world_to_index(2.0, ys[k] + 0.6)[:2]]
    # a pose 0.45 m behind the step-1 centre at t + 0.1 s is rejected; the same place 0.2 s later is not
    # (the person has moved on by 0.6 m); step 2's position rejects at t + 0.24 s, within half a step of its stamp
    x = np.full((1, 4), 2.0)
    y = np.array([[ys[0] - 0.45, ys[0] - 0.45, ys[1] - 0.45, ys[1] - 0.45]])
    got = cm.trajectory_cost(x, y, [stamp + 0.1, stamp + 0.3, stamp + 0.24, stamp + 0.26])
    assert got[0, 0] == INSCRIBED and got[0, 1] < INSCRIBED
    assert got[0, 2] == INSCRIBED and got[0, 3] < INSCRIBED          # 0.26 s is nearer step 3 (stamp + 0.3)
    # steps beyond the reject time (4..6) and poses beyond the horizon never reject: only the Gaussian costs
    far = cm.trajectory_cost(np.full((1, 2), 2.0), np.array([[ys[4], ys[5]]]), [stamp + 0.5, stamp + 1.5])
    assert far.tolist() == [[200, 200]]
    # the planner: a 0.5 m/s robot whose straight trajectory meets the step-2 person at t + 0.2 s loses it
    pcfg = DWAConfig(max_vel_x=0.5, min_vel_x=0.5, vx_samples=1, vtheta_samples=5)
    block = [blob_grids((0.1, 0.0), 0.1)[0] if k == 1 else blob_grids((9.0, 9.0), 0.1)[0] for k in range(6)]
    zero = to_grid_message(np.zeros((64, 64)), [0.0, 0.0, 0.0], encoding="std")
    rej = CostmapBuilder(CostmapConfig(prediction_timing="matched", prediction_reject_time=0.6), "dwa_p").build(
        [0.0, 0.0, 0.0], None, None, block[-1], zero, steps=(block, [zero] * 6, 0.1 * np.arange(1, 7)))
    soft = CostmapBuilder(CostmapConfig(prediction_timing="matched"), "dwa_p").build(
        [0.0, 0.0, 0.0], None, None, block[-1], zero, steps=(block, [zero] * 6, 0.1 * np.arange(1, 7)))
    assert soft.timed_block is None and DWAPlanner(pcfg).plan([0, 0, 0], [0.5, 0.0], soft, [4.0, 0.0], 0.0).admissible.all()
    res = DWAPlanner(pcfg).plan([0, 0, 0], [0.5, 0.0], rej, [4.0, 0.0], 0.0)
    assert not res.admissible.all()
    assert not res.admissible[np.flatnonzero(res.samples[:, 1] == 0.0)[0]]      # straight ahead: rejected
    # 5 s later the same costmap's steps lie in the past: nothing is rejected
    assert DWAPlanner(pcfg).plan([0, 0, 0], [0.5, 0.0], rej, [4.0, 0.0], 5.0).admissible.all()
    # off by default; needs matched timing; negative is an error
    assert CostmapConfig().prediction_reject_time == 0.0
    with pytest.raises(ValueError, match="needs prediction_timing: matched"):
        CostmapConfig(prediction_reject_time=0.6)
    with pytest.raises(ValueError, match="prediction_reject_time"):
        CostmapConfig(prediction_timing="matched", prediction_reject_time=-1.0)


# ------------------------------------------------------------------------------------------ DWA behaviour
def test_reaches_a_goal_around_a_static_wall():
    seg = wall(2.0, -1.5, 2.0, 1.5)                 # 3 m wall across the straight line to the goal
    poses, status = drive("dwa", 250, np.array([4.0, 0.0]), seg)
    assert status == "goal_reached"
    assert np.hypot(*(poses[-1, :2] - [4.0, 0.0])) < 0.3
    assert np.abs(poses[:, 1]).max() > 1.5          # it went around an end of the wall
    # the disc never touched the wall: distance of the centre to the segment
    x, y = poses[:, 0], poses[:, 1]
    d = np.where(np.abs(y) <= 1.5, np.abs(x - 2.0), np.hypot(x - 2.0, np.abs(y) - 1.5))
    assert d.min() > CostmapConfig().robot_radius - 0.05   # robot radius less the 0.05 m cell discretisation


def test_never_picks_a_trajectory_through_a_lethal_cell():
    seg = wall(0.9, -1.0, 0.9, 1.0)                 # wall 0.9 m ahead while driving at 0.5 m/s
    pose = np.zeros(3)
    cm = CostmapBuilder(CostmapConfig(robot_radius=0.2), "dwa").build(pose, scan_of(pose, seg), ANGLES)
    res = DWAPlanner(DWAConfig()).plan(pose, [0.5, 0.0], cm, [3.0, 0.0], 0.0)
    hits = (cm.lookup(res.trajectories[:, 1:, 0], res.trajectories[:, 1:, 1]) >= INSCRIBED).any(axis=1)
    assert hits.any() and (~hits).any()            # some samples run into the wall, some do not
    assert np.array_equal(res.admissible, ~hits)
    assert np.isinf(res.costs[hits]).all() and np.isfinite(res.costs[~hits]).all()
    assert res.status == "ok" and not hits[res.best]
    assert (res.v, res.w) == tuple(res.samples[res.best])


def test_boxed_in_rotates_for_a_bounded_time_then_stops():
    seg = np.concatenate([wall(0.3, -1, 0.3, 1), wall(-0.3, -1, -0.3, 1), wall(-1, 0.3, 1, 0.3), wall(-1, -0.3, 1, -0.3)])
    pose = np.zeros(3)
    cm = CostmapBuilder(CostmapConfig(robot_radius=0.2), "dwa").build(pose, scan_of(pose, seg), ANGLES)
    p = DWAPlanner(DWAConfig(recovery_time=0.3, recovery_vel_theta=0.6))
    goal = [0.0, 3.0]                                # to the left: rotate counter-clockwise
    out = [p.plan(pose, [0.2, 0.0], cm, goal, t) for t in (10.0, 10.1, 10.2, 10.35, 11.0)]
    assert [r.status for r in out] == ["recovery"] * 3 + ["blocked"] * 2
    assert all(not r.admissible.any() for r in out)
    assert [(r.v, r.w) for r in out] == [(0.0, 0.6)] * 3 + [(0.0, 0.0)] * 2
    # an open costmap ends the recovery state
    free = CostmapBuilder(CostmapConfig(), "dwa").build(pose, None, None)
    assert p.plan(pose, [0.0, 0.0], free, goal, 11.1).status == "ok"
    assert p.plan(pose, [0.2, 0.0], cm, goal, 11.2).status == "recovery"   # the timer started again


def test_goal_reached_stops():
    cm = CostmapBuilder(CostmapConfig(), "dwa").build([1.0, 1.0, 0.0], None, None)
    r = DWAPlanner(DWAConfig(xy_goal_tolerance=0.3)).plan([1.0, 1.0, 0.0], [0.4, 0.3], cm, [1.2, 1.1], 0.0)
    assert (r.status, r.v, r.w) == ("goal_reached", 0.0, 0.0)


BLOB = np.array([1.8, 0.1])        # a predicted pedestrian just left of the straight line to the goal
BLOB_GRIDS = blob_grids(BLOB, 0.25, ring=0.6)   # mean: p 0.9 inside 0.25 m; std: sigma 0.3 out to 0.6 m


@functools.lru_cache(maxsize=None)
def blob_run(mode):
    """The same drive past the blob in each mode -> (min distance to the blob centre, status)."""
    poses, status = drive(mode, 150, np.array([4.0, 0.0]), grids=BLOB_GRIDS, v0=0.3)
    return float(np.hypot(poses[:, 0] - BLOB[0], poses[:, 1] - BLOB[1]).min()), status


def test_predicted_obstacle_shifts_the_trajectory_away():
    # without the prediction layer DWA drives through the predicted (non-lethal) cells; with it the
    # robot keeps away and still reaches the goal
    (d0, s0), (dp, sp) = blob_run("dwa"), blob_run("dwa_p")
    assert s0 == sp == "goal_reached"
    assert d0 < 0.25                             # straight through the predicted cells
    assert dp > 0.25 + 0.3                       # around them, with room to spare
    # the first command already turns away from the blob (to the right, w < 0), at the window's edge
    goal = np.array([4.0, 0.0])
    cm = CostmapBuilder(CostmapConfig(), "dwa_p").build([0.0, 0.0, 0.0], None, None, *BLOB_GRIDS)
    plain = CostmapBuilder(CostmapConfig(), "dwa").build([0.0, 0.0, 0.0], None, None, *BLOB_GRIDS)
    w_p = DWAPlanner(DWAConfig()).plan([0.0, 0.0, 0.0], [0.3, 0.0], cm, goal, 0.0).w
    w_0 = DWAPlanner(DWAConfig()).plan([0.0, 0.0, 0.0], [0.3, 0.0], plain, goal, 0.0).w
    assert w_p == pytest.approx(-0.2) and abs(w_0) < 0.06


def test_predicted_obstacle_never_blocks():
    # corridor 1 m wide, fully covered by a predicted obstacle: the robot still drives through it
    seg = np.concatenate([wall(-1, 0.5, 6, 0.5), wall(-1, -0.5, 6, -0.5)])
    grids = blob_grids((2.0, 0.0), 0.6)
    poses, status = drive("dwa_p", 120, np.array([4.0, 0.0]), seg, grids=grids, v0=0.3)
    assert status == "goal_reached"
    assert ((poses[:, 0] > 1.5) & (poses[:, 0] < 2.5)).any()   # it crossed the predicted region


def test_uncertainty_layer_adds_clearance():
    (dp, sp), (du, su) = blob_run("dwa_p"), blob_run("dwa_pu")
    assert sp == su == "goal_reached"
    assert du > dp + 0.1
    # the std ring alone (no mean grid) also pushes the robot off the line
    poses, _ = drive("dwa_pu", 60, np.array([4.0, 0.0]), grids=(None, BLOB_GRIDS[1]), v0=0.3)
    assert poses[-1, 0] > BLOB[0] + 0.3          # it is past the blob ...
    assert np.hypot(poses[:, 0] - BLOB[0], poses[:, 1] - BLOB[1]).min() > 0.6   # ... with clearance


def test_bad_config_and_input_are_one_line_errors():
    with pytest.raises(ValueError, match="gaussian_amplitude"):
        CostmapConfig(gaussian_amplitude=253)
    with pytest.raises(ValueError, match="max_vel_x"):
        DWAConfig(max_vel_x=0.0)
    with pytest.raises(ValueError, match="obstacle_score"):
        DWAConfig(obstacle_score="sum")
    cm = CostmapBuilder(CostmapConfig(), "dwa").build([0, 0, 0], None, None)
    with pytest.raises(ValueError, match="non-finite"):
        DWAPlanner().plan([0, 0, math.nan], [0, 0], cm, [1, 0], 0.0)
    with pytest.raises(ValueError, match="ranges"):
        CostmapBuilder(CostmapConfig(), "dwa").build([0, 0, 0], np.ones(5), np.ones(4))


def test_config_file_equals_the_defaults_so_partial_planner_files_change_only_what_they_name(tmp_path):
    from sogmp_ros.planner.navigate import load_planner_config

    dwa, cmap, params = load_planner_config()
    assert (dwa, cmap) == (DWAConfig(), CostmapConfig())
    assert set(params) >= {f for f in DWAConfig.__dataclass_fields__} | {f for f in CostmapConfig.__dataclass_fields__}
    part = tmp_path / "p.yaml"
    part.write_text("sogmp_planner:\n  ros__parameters:\n    prediction_timing: matched\n    robot_radius: 0.25\n")
    dwa2, cmap2, _ = load_planner_config(part)
    assert dwa2 == DWAConfig() and cmap2 == CostmapConfig(prediction_timing="matched", robot_radius=0.25)
    part.write_text("sogmp_planner:\n  ros__parameters:\n    prediction_timing: soon\n")
    with pytest.raises(ValueError, match="prediction_timing"):
        load_planner_config(part)
