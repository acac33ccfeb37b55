"""Conversion c() (paper Algorithm 1): compensated lidar points -> binary occupancy grids.

    i = floor((x - x0) / s),  j = floor((y - y0) / s),  o(i, j) = 1 if (i, j) inside the grid
"""
from __future__ import annotations

import torch

from .grid import DEFAULT_GRID, GridSpec


def hit_cells(x: torch.Tensor, y: torch.Tensor, valid: torch.Tensor, grid: GridSpec = DEFAULT_GRID):
    """Flat cell index (i * size_y + j) of every point, and whether it counts (valid and inside)."""
    i, j, inside = grid.cell_index(x, y)
    keep = inside & valid
    flat = torch.where(keep, i * grid.size_y + j, torch.full_like(i, grid.num_cells))
    return flat, keep


def points_to_grid(x: torch.Tensor, y: torch.Tensor, valid: torch.Tensor,
                   grid: GridSpec = DEFAULT_GRID, dtype=torch.float32) -> torch.Tensor:
    """Points [..., N] -> binary grids [..., size_x, size_y] (1 = at least one hit in the cell)."""
    lead = x.shape[:-1]
    flat, _ = hit_cells(x, y, valid, grid)
    flat = flat.reshape(-1, x.shape[-1])
    out = torch.zeros(flat.shape[0], grid.num_cells + 1, dtype=dtype, device=x.device)  # +1: drop slot
    out.scatter_(1, flat, 1.0)
    return out[:, :-1].reshape(*lead, *grid.shape)
