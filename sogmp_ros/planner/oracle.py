"""A perfect predictor for the navigation benchmark: the simulator's own future (issue 13).

``OraclePredictor`` answers the same ``predict`` call as a SOGMP model in the loop
(:class:`~sogmp_ros.planner.navigate.PredictionRunner`), but instead of a network it forks the simulator
at the moment of the call and plays it ``horizon`` periods ahead with the robot holding its current
velocity (the constant-velocity assumption the predicted frame is built on; the pedestrians react to that
robot as they would to the real one). Each future scan, with its odometry pose, goes into the frame of the
prediction exactly as the training targets do (``Predictor.targets``): the mean is what the lidar *will*
see, std 0. No learned predictor can do better on the data it is trained for, so a planner fed the oracle
tells whether the planner or the model limits what prediction buys in navigation.

It is a benchmark instrument only: it needs the simulator, so it exists in ``sogmp sim --navigate``
(``dwa_p:oracle``) and nowhere else. The fork shares the static world and copies what a period changes
(robot, crowd, random stream), so the real trial goes on exactly as without the oracle's look-ahead.
"""
from __future__ import annotations

import copy
import numpy as np

ORACLES = ("oracle",)
ORACLE_NOTE = "oracle (the simulator's future, robot at constant velocity; std 0)"


class OraclePredictor:
    """The simulator's future as a prediction, with the :class:`~sogmp_ros.core.pipeline.Predictor`
    API the loop uses (``predict``, ``grid``, ``dt``, ``model.cfg.history``)."""

    def __init__(self, sim, history: int = 10, device: str = "cpu"):
        from .navigate import settings_only_predictor

        self.sim = sim
        self.base = settings_only_predictor(history, device)
        self.model, self.grid, self.dt = self.base.model, self.base.grid, self.base.dt

    def future(self, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """Scans [F, N] and odometry poses [F, 3] of the next ``horizon`` periods, robot at constant
        velocity, from a fork of the simulator (the simulator itself is not advanced)."""
        sim = self.sim
        fork = copy.copy(sim)
        memo = {id(sim.scenario): sim.scenario}          # the static world is shared, not copied
        fork.robot, fork.crowd, fork.rng = copy.deepcopy((sim.robot, sim.crowd, sim.rng), memo)
        fork.odom_pose, fork.odom_bias = sim.odom_pose.copy(), np.array(sim.odom_bias, dtype=float)
        cmd = (float(sim.robot.vel[0]), float(sim.robot.vel[1]))
        scans, poses = [], []
        for _ in range(horizon):
            fork._advance(cmd)
            scans.append(fork.observe())
            poses.append(fork.odom_pose.copy())
        return np.stack(scans).astype(np.float32), np.stack(poses).astype(np.float32)

    def predict(self, ranges, layout, poses, velocities, horizon: int = 6, num_samples: int = 8, generator=None,
                return_steps: bool = False):
        import torch

        from ..core.motion import predict_pose
        from ..core.pipeline import Observation, Prediction

        if ranges.shape[0] != 1:
            raise ValueError("the oracle predicts for the one simulator it forks (batch 1)")
        # the frame of the prediction: the newest pose moved on at its velocity (what observe() computes,
        # without gridding the window, which the oracle does not read)
        poses, velocities = poses.to(torch.float32), velocities.to(torch.float32)
        reference = predict_pose(poses[:, -1], velocities[:, -1], horizon, self.dt)         # [1, 3]
        scans, fposes = self.future(horizon)
        truth = self.base.targets(torch.from_numpy(scans)[None], layout, torch.from_numpy(fposes)[None],
                                  reference).float()                                       # [1, F, X, Y]
        mean = truth[:, -1]
        obs = Observation(grids=truth[:, :0], local_map=None, reference=reference)  # no observed window
        return Prediction(samples=mean[:, None], mean=mean, std=torch.zeros_like(mean), observation=obs,
                          mean_steps=truth if return_steps else None,
                          std_steps=torch.zeros_like(truth) if return_steps else None)
