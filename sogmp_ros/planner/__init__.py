"""The predictive uncertainty-aware DWA planner (paper section 3.3, appendix B.3), ROS-free.

- :mod:`.costmap`  rolling local costmap in the odometry frame: observed obstacles (lethal +
  inflation), prediction and uncertainty layers (Gaussian costs from the SOGMP mean / std grids).
- :mod:`.dwa`      the Dynamic Window Approach (Fox, Burgard, Thrun 1997) over that costmap.
- :mod:`.navigate` closed loop in the crowd simulator (``sogmp sim --navigate``).
- :mod:`.benchmark` several methods x crowd densities on paired trials (paper Table 2).
- :mod:`.render`   one trial recorded and drawn as an animated GIF (``sogmp sim --navigate --gif``).

Modes: ``dwa`` (observed obstacles only), ``dwa_p`` (+ prediction), ``dwa_pu`` (+ prediction and
uncertainty); they differ only in the costmap layers.
"""
from .costmap import INSCRIBED, LETHAL, MAX_NON_OBSTACLE, MODES, Costmap, CostmapBuilder, CostmapConfig
from .dwa import DWAConfig, DWAPlanner, DWAResult

__all__ = ["INSCRIBED", "LETHAL", "MAX_NON_OBSTACLE", "MODES", "Costmap", "CostmapBuilder", "CostmapConfig",
           "DWAConfig", "DWAPlanner", "DWAResult"]
