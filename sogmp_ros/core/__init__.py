"""ROS-free core of sogmp_ros: geometry, grids, mapping, models, prediction, metrics.

Plain torch / numpy, batched over a leading batch dimension, device agnostic.
"""
from .grid import DEFAULT_GRID, GridSpec

__all__ = ["DEFAULT_GRID", "GridSpec"]
