"""Social force crowd (paper eq. 14), hard bodies over a long run, robot and episodes."""
import math

import numpy as np
import pytest

from sogmp_ros.sim import Simulation
from sogmp_ros.sim.crowd import Crowd, SocialForceParams
from sogmp_ros.sim.world import TURTLEBOT2, Scenario, make_scenario, rectangle, segments_intersect


def open_square(size=100.0) -> Scenario:
    return Scenario("square", "empty square", rectangle(0, 0, size, size), [], TURTLEBOT2, num_peds=1,
                    node_spacing=size / 5, node_clearance=1.0, edge_clearance=0.5, max_edge=size)


def crowd_with(positions, velocities=None, scenario=None) -> Crowd:
    sc = scenario or open_square()
    c = Crowd(sc, len(positions), np.random.default_rng(0))
    c.pos = np.array(positions, dtype=np.float64)
    c.vel = np.zeros_like(c.pos) if velocities is None else np.array(velocities, dtype=np.float64)
    c._wall = None  # positions were replaced: drop the cached wall query
    return c


def test_desired_force_is_relaxation_to_desired_velocity():
    c = crowd_with([[50.0, 50.0]])  # 50 m from every wall: obstacle force ~ exp(-250) = 0
    c.route[0, c.route_idx[0]] = [53.0, 54.0]  # waypoint at distance 5, direction (0.6, 0.8)
    f = c.forces()
    v0 = c.speed0[0]
    np.testing.assert_allclose(f[0], v0 * np.array([0.6, 0.8]) / 0.5, rtol=1e-9)
    c.vel[0] = [1.0, 0.0]
    np.testing.assert_allclose(c.forces()[0], (v0 * np.array([0.6, 0.8]) - [1.0, 0.0]) / 0.5, rtol=1e-9)


def test_obstacle_force_pedsim_exponential():
    # standing (waiting) pedestrian 0.5 m from the south wall, at rest: only the wall pushes
    c = crowd_with([[50.0, 0.5]])
    c.wait_until[:] = np.inf
    f = c.forces()[0]
    expect = 10.0 * math.exp(-(0.5 - 0.3) / 0.2)  # k_obs exp(-(d - R) / sigma)
    np.testing.assert_allclose(f, [0.0, expect], atol=1e-9)


def test_social_force_moussaid_pedsim_values():
    # p at the origin-ish, q 2 m ahead in x, both at rest (both waiting -> no desired force)
    c = crowd_with([[50.0, 50.0], [52.0, 50.0]])
    c.wait_until[:] = np.inf
    f = c.forces()
    b = 0.35 * 1.0  # gamma |lambda (v_p - v_q) + d_pq| with v_p = v_q
    theta = 0.0 + b * 0.005  # + B epsilon
    f_vel = -math.exp(-2.0 / b - (3.0 * b * theta) ** 2)
    f_ang = -math.exp(-2.0 / b - (2.0 * b * theta) ** 2)
    # interaction direction t = (1, 0), its left normal n = (0, 1)
    np.testing.assert_allclose(f[0], 5.1 * np.array([f_vel, f_ang]), rtol=1e-9, atol=1e-15)
    # q sees p behind it: the mirror image
    np.testing.assert_allclose(f[1], 5.1 * np.array([-f_vel, -f_ang]), rtol=1e-9, atol=1e-15)
    assert f[0, 0] < 0 < f[1, 0]  # they repel along the line joining them


def test_robot_repels_twice_as_strongly_as_a_pedestrian():
    c = crowd_with([[50.0, 50.0]])
    c.wait_until[:] = np.inf
    f_rob = c.forces(robot_pos=np.array([52.0, 50.0]), robot_vel=np.zeros(2))[0]
    c2 = crowd_with([[50.0, 50.0], [52.0, 50.0]])
    c2.wait_until[:] = np.inf
    f_ped = c2.forces()[0]
    np.testing.assert_allclose(f_rob, 2.0 * f_ped, rtol=1e-9)
    assert SocialForceParams().force_robot == pytest.approx(2 * SocialForceParams().force_social)


def test_head_on_pedestrians_pass_without_contact():
    c = crowd_with([[40.0, 50.0], [60.0, 50.0]], [[1.2, 0.0], [-1.2, 0.0]])
    c.speed0[:] = 1.2
    c.route[0, :] = [70.0, 50.0]
    c.route[1, :] = [30.0, 50.0]
    c.wait_until[:] = -np.inf
    gap = []
    for _ in range(800):  # 20 s at 40 Hz
        c.step(0.025)
        gap.append(np.linalg.norm(c.pos[0] - c.pos[1]))
    assert c.pos[0, 0] > 60 and c.pos[1, 0] < 40  # they got past each other
    assert min(gap) > 2 * 0.25  # the social force alone kept the bodies apart


def test_no_pass_through_walls_or_each_other_over_a_long_run():
    sim = Simulation("lobby", seed=5, episode_frames=1500)
    sc = sim.scenario
    rb = sim.social.body_radius
    prev = None
    min_pp = min_pw = min_rw = min_rp = np.inf
    walked = 0.0
    for f in sim.frames(1500):  # 150 s, 6000 crowd steps, 34 pedestrians
        p = f.pedestrians
        d = np.linalg.norm(p[:, None] - p[None], axis=-1)
        np.fill_diagonal(d, np.inf)
        min_pp = min(min_pp, d.min())
        min_pw = min(min_pw, sc.wall_distance(p).min())
        min_rw = min(min_rw, sc.wall_distance(f.true_pose[None, :2])[0])
        min_rp = min(min_rp, np.linalg.norm(p - f.true_pose[:2], axis=1).min())
        assert sc.inside_free(p).all(), "a pedestrian is inside an obstacle or outside the hall"
        if prev is not None:
            assert not segments_intersect(prev, p, sc.segments).any(), "a pedestrian crossed a wall"
            walked += np.linalg.norm(p - prev, axis=1).sum()
        prev = p
    # bodies are 0.25 m discs: centres never closer than 0.4 m (<= 0.1 m squeeze), walls >= 0.2 m
    assert min_pp > 0.4
    assert min_pw > 0.2
    assert min_rw >= TURTLEBOT2.radius  # the robot never entered a wall
    assert min_rp > TURTLEBOT2.radius + rb - 0.06  # nor a pedestrian body (0.05 m tolerance + drift)
    # and the crowd really moved: mean speed over 34 pedestrians and 150 s well above 0.4 m/s
    assert walked / (34 * 149.9) > 0.4


def test_robot_drives_between_goals():
    sim = Simulation("lobby", seed=2, episode_frames=600)
    fr = list(sim.frames(600))
    v = np.array([f.velocity for f in fr])
    poses = np.array([f.true_pose for f in fr])
    assert 0.3 < np.median(v[:, 0]) <= 0.8 + 1e-9  # Turtlebot2 cruise, capped at 0.8 m/s
    assert np.abs(v[:, 1]).max() > 0.3  # it turns
    path = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1).sum()
    assert path > 20.0  # 60 s of driving
    # odometry without noise is the true pose; velocity is the one that moved the robot
    np.testing.assert_array_equal(np.array([f.pose for f in fr]), poses)
    step = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    np.testing.assert_allclose(step, np.abs(v[1:, 0]) * 0.1, atol=0.005)


def test_episodes_and_determinism():
    a = Simulation("indoor", seed=7, episode_frames=(30, 60), num_peds=6)
    b = Simulation("indoor", seed=7, episode_frames=(30, 60), num_peds=6)
    fa, fb = list(a.frames(150)), list(b.frames(150))
    ep = np.array([f.episode for f in fa])
    assert ep[0] == 0 and np.all(np.diff(ep) >= 0) and ep[-1] >= 2
    lengths = np.bincount(ep)
    assert np.all(lengths[:-1] >= 30) and np.all(lengths[:-1] <= 60)
    assert all(np.array_equal(x.scan, y.scan) and np.array_equal(x.pedestrians, y.pedestrians) for x, y in zip(fa, fb))
    stamps = np.array([f.stamp for f in fa])
    assert np.all(np.diff(stamps) > 0)
    # an episode simulated on its own gives the same frames (episode-parallel generation)
    ep1, n1, t1 = a.episode_plan(150)[1]
    alone = list(Simulation("indoor", seed=7, episode_frames=(30, 60), num_peds=6).episode_frames_iter(ep1, n1, t1))
    first = int(np.flatnonzero(ep == 1)[0])
    assert all(np.array_equal(x.scan, y.scan) for x, y in zip(alone, fa[first:first + n1]))
    c = list(Simulation("indoor", seed=8, episode_frames=(30, 60), num_peds=6).frames(5))
    assert not np.array_equal(c[0].scan, fa[0].scan)


@pytest.mark.parametrize("name", ["lobby", "outdoor", "indoor"])
def test_scenarios_are_consistent(name):
    sc = make_scenario(name)
    rm = sc.roadmap
    assert len(rm.nodes) > 50 and np.isfinite(rm.dist).all()  # one connected roadmap
    assert sc.is_free(rm.nodes, sc.node_clearance - 1e-9).all()
    i, j = 0, len(rm.nodes) - 1
    path = rm.nodes[rm.path(i, j)]
    assert sc.line_of_sight(path[:-1], path[1:], sc.edge_clearance - 1e-9).all()
    # segments are oriented with free space on their left (what the one-sided lidar relies on)
    seg = sc.segments
    mid = (seg[:, :2] + seg[:, 2:]) / 2
    e = seg[:, 2:] - seg[:, :2]
    left = mid + 0.01 * np.c_[-e[:, 1], e[:, 0]] / np.linalg.norm(e, axis=1, keepdims=True)
    right = mid - 0.01 * np.c_[-e[:, 1], e[:, 0]] / np.linalg.norm(e, axis=1, keepdims=True)
    free_left, free_right = sc.inside_free(left), sc.inside_free(right)
    assert not (free_right & ~free_left).any()  # never free only on the right
    assert free_left.mean() > 0.8  # (edges of furniture touching a wall are free on neither side)
    with pytest.raises(ValueError, match="unknown scenario"):
        make_scenario("moon")


def test_reactive_controller_free_distances_and_no_deadlock():
    from sogmp_ros.sim.lidar import LidarConfig, scan
    from sogmp_ros.sim.robot import ReactiveController

    cfg = LidarConfig(noise_std=0.0)
    ctl = ReactiveController(TURTLEBOT2)  # inflated radius 0.18 + 0.12 = 0.3 m
    wall = np.array([[1.0, -10.0, 1.0, 10.0]])  # 1 m ahead
    r = scan(cfg, np.zeros(3), wall)
    free = ctl.free_distances(r, cfg.angles)
    phi = ctl.phi
    assert free[len(phi) // 2] == pytest.approx(1.0 - 0.3, abs=0.01)  # straight ahead
    k45 = int(np.argmin(np.abs(phi - np.pi / 4)))
    assert free[k45] == pytest.approx((1.0 - 0.3) / np.cos(phi[k45]), abs=0.02)  # disc touches the wall
    assert free[0] == pytest.approx(ctl.lookahead) and free[-1] == pytest.approx(ctl.lookahead)  # along it
    v, w = ctl.compute(np.zeros(3), np.zeros(2), r, cfg.angles, np.array([0.6, 0.0]))
    assert 0 < v < TURTLEBOT2.max_v and abs(w) < 0.2  # goal before the wall: straight on, slower
    v, w = ctl.compute(np.zeros(3), np.zeros(2), r, cfg.angles, np.array([5.0, 0.0]))
    assert v == 0.0 and abs(w) > 1.0  # goal behind the wall: turn to drive along it
    # boxed in on three sides, 0.25 m away: no heading in front is free -> turn in place to the goal side
    box = np.array([[0.25, -0.25, 0.25, 0.25], [-1, 0.25, 0.25, 0.25], [-1, -0.25, 0.25, -0.25]])
    r = scan(cfg, np.zeros(3), box)
    assert ctl.free_distances(r, cfg.angles).max() < ctl.stop_dist
    assert ctl.compute(np.zeros(3), np.zeros(2), r, cfg.angles, np.array([5.0, 1.0])) == (0.0, TURTLEBOT2.max_w)
    assert ctl.compute(np.zeros(3), np.zeros(2), r, cfg.angles, np.array([5.0, -1.0])) == (0.0, -TURTLEBOT2.max_w)


def test_a_refused_move_says_what_it_hit():
    sim = Simulation("lobby", seed=0, num_peds=1)
    sim.reset(episode=0)
    r, body = sim.robot.profile.radius, sim.social.body_radius
    # a pedestrian touching the front of the disc: moving closer is refused, and it was the pedestrian
    x, y, th = sim.robot.pose
    sim.crowd.pos[0] = [x + (r + body - 0.01) * np.cos(th), y + (r + body - 0.01) * np.sin(th)]   # touching
    sim.crowd.vel[0] = 0.0
    assert not sim.robot.hits_wall(np.array([x + 0.05 * np.cos(th), y + 0.05 * np.sin(th), th]), sim.scenario)
    sim.step((0.5, 0.0))
    assert sim.collided and sim.collided_with == "pedestrian"
    # facing a wall from 3 cm outside the disc: a wall, then no contact once the robot turns and leaves
    seg = np.asarray(sim.scenario.lidar_segments[0], float)
    mid, d = (seg[:2] + seg[2:]) / 2, seg[2:] - seg[:2]
    n = np.array([-d[1], d[0]]) / np.hypot(*d)
    for side in (n, -n):
        p = mid + side * (r + 0.03)
        pose = np.array([p[0], p[1], np.arctan2(-side[1], -side[0])])
        if not sim.robot.hits_wall(pose, sim.scenario):
            break
    sim.robot.pose = pose
    sim.crowd.pos[0] = pose[:2] + 5.0 * side          # out of the way
    hits = [(sim.step((0.5, 0.0)), sim.collided_with)[1] for _ in range(3)]
    assert "wall" in hits and "pedestrian" not in hits
    sim.robot.pose = np.array([*(mid + side * 1.0), np.arctan2(side[1], side[0])])   # 1 m off, facing away
    sim.step((0.3, 0.0))
    assert not sim.collided and sim.collided_with == ""


def test_simulation_pool_workers_do_not_inherit_the_callers_memory():
    """``generate(workers=2)`` must not fork the caller: a fork copies whatever the caller's threads hold
    (a lock mid-use hangs the child; this hung the test suite twice in session 33). Poison the per-process simulation
    cache of this process: a forked worker would find the poisoned entry and raise; a worker
    started from a fresh interpreter (forkserver / spawn) builds its own simulation and matches workers=1."""
    from sogmp_ros.sim import runner

    kwargs = dict(scenario="indoor", seed=3, episode_frames=20, num_peds=2)
    want = [b["scans"] for b in runner.generate(kwargs, 40, workers=1)]
    assert len(want) == 2

    class Poisoned:
        def episode_frames_iter(self, episode, length, start_time):
            raise AssertionError("unreachable in a fresh worker")

    runner._WORKER_SIM.clear()
    runner._WORKER_SIM[repr(sorted(kwargs.items()))] = Poisoned()
    try:
        got = [b["scans"] for b in runner.generate(kwargs, 40, workers=2)]
    finally:
        runner._WORKER_SIM.clear()
    assert len(got) == 2
    for a, b in zip(want, got):
        np.testing.assert_array_equal(a, b)
