"""Grid geometry in one place.

The local grid of the paper (section 2.1): x in [0, 6.4) m forward, y in [-3.2, 3.2) m left,
0.1 m cells -> 64 x 64. A grid tensor is indexed ``[..., i, j]`` with ``i`` along x and ``j``
along y (paper, Algorithm 1):

    i = floor((x - x_min) / resolution),   j = floor((y - y_min) / resolution)

Everything that needs grid limits, resolution or shape takes a :class:`GridSpec`.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class GridSpec:
    x_min: float = 0.0
    y_min: float = -3.2
    resolution: float = 0.1
    size_x: int = 64  # cells along x (index i)
    size_y: int = 64  # cells along y (index j)

    @property
    def x_max(self) -> float:
        return self.x_min + self.size_x * self.resolution

    @property
    def y_max(self) -> float:
        return self.y_min + self.size_y * self.resolution

    @property
    def shape(self) -> tuple[int, int]:
        return (self.size_x, self.size_y)

    @property
    def num_cells(self) -> int:
        return self.size_x * self.size_y

    def cell_index(self, x: torch.Tensor, y: torch.Tensor):
        """Metric (x, y) in the grid frame -> integer (i, j) and an inside-the-grid mask."""
        i = torch.floor((x - self.x_min) / self.resolution).long()
        j = torch.floor((y - self.y_min) / self.resolution).long()
        inside = (i >= 0) & (i < self.size_x) & (j >= 0) & (j < self.size_y)
        inside = inside & torch.isfinite(x) & torch.isfinite(y)
        return i, j, inside

    def cell_centers(self, device=None, dtype=torch.float32):
        """Centres of all cells, each [size_x, size_y]: (x, y) of cell (i, j)."""
        xs = self.x_min + (torch.arange(self.size_x, device=device, dtype=dtype) + 0.5) * self.resolution
        ys = self.y_min + (torch.arange(self.size_y, device=device, dtype=dtype) + 0.5) * self.resolution
        return torch.meshgrid(xs, ys, indexing="ij")


DEFAULT_GRID = GridSpec()
