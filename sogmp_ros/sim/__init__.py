"""Crowd simulator: the stand-in for the paper's Gazebo/PEDSIM lobby (issue 3).

- :mod:`.world`  scenarios (``lobby``, ``outdoor``, ``indoor``) as wall segments + obstacle polygons,
  robot profiles, a roadmap for routes, and the vectorised 2D geometry helpers.
- :mod:`.crowd`  vectorised social force model (paper eq. 14) with PEDSIM's parameters.
- :mod:`.lidar`  vectorised 2D ray casting against segments and circles (LaserScan semantics).
- :mod:`.robot`  unicycle robot and the :class:`~.robot.Controller` interface (reactive default).
- :mod:`.runner` :class:`~.runner.Simulation`, stepping at 10 Hz and producing :class:`~.runner.Frame` s.

Only numpy/scipy are needed here (no torch, no ROS).
"""
from .lidar import LidarConfig, cast_rays
from .robot import Controller, ReactiveController, UnicycleRobot
from .runner import Frame, Simulation
from .world import SCENARIOS, RobotProfile, Scenario, make_scenario

__all__ = [
    "Controller",
    "Frame",
    "LidarConfig",
    "ReactiveController",
    "RobotProfile",
    "SCENARIOS",
    "Scenario",
    "Simulation",
    "UnicycleRobot",
    "cast_rays",
    "make_scenario",
]
