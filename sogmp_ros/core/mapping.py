"""Mapping g() (paper Algorithm 2): the SOGMP++ local static map by log-odds occupancy mapping.

Inverse sensor model (Thrun, Burgard, Fox, *Probabilistic Robotics*, table 9.2) with the authors'
constants: prior 0.5, p_occ 0.7, p_free 0.3, occupied threshold 0.8. For every scan n of the
window, already compensated into the reference frame R, and every grid cell i::

    l_i += log(p(m_i | y_n) / (1 - p(m_i | y_n))) - log(p(m_i) / (1 - p(m_i)))

where p(m_i | y_n) = p_occ if a valid return of scan n ends in cell i (Algorithm 1), p_free if a valid
beam of scan n passes through cell i before its end cell, and the cell is left alone otherwise
(outside the field of view, behind the hit, or on an invalid beam).

Vectorised over batch, time and cells: instead of tracing every beam, each cell centre is put in
polar coordinates around the scan's (compensated) sensor origin, matched to the beam with the nearest
bearing, and is free when it lies more than half a cell before that beam's return. For the beam
densities used here (0.25-1 degree) this equals tracing the beams, up to cells that a beam only
grazes at a corner (see ``map_logodds_reference`` and its test). Since the updates of a window are
additive, the sum over time needs no loop. A hit in a cell wins over free space in the same scan.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .conversion import points_to_grid
from .grid import DEFAULT_GRID, GridSpec
from .motion import Compensated
from .scan import ScanLayout


def logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@dataclass(frozen=True)
class MapperConfig:
    prior: float = 0.5
    p_occ: float = 0.7
    p_free: float = 0.3
    threshold: float = 0.8   # occupancy probability at or above which m = 1


def scan_updates(comp: Compensated, layout: ScanLayout, grid: GridSpec = DEFAULT_GRID):
    """Per-scan hit and free masks, each bool [B, T, size_x, size_y]."""
    B, T, N = comp.x.shape
    hits = points_to_grid(comp.x, comp.y, comp.valid, grid, dtype=torch.bool)        # [B,T,X,Y]
    cx, cy = grid.cell_centers(device=comp.x.device, dtype=comp.x.dtype)              # [X, Y]
    sp = comp.sensor_poses[..., None, None]                                           # [B,T,3,1,1]
    dx, dy = cx - sp[:, :, 0], cy - sp[:, :, 1]                                       # [B,T,X,Y]
    rc = torch.hypot(dx, dy)
    a0, inc_s = layout.seen_from_above          # the beams seen from above (mirrored if upside down)
    inc = abs(inc_s)
    sign = 1.0 if inc_s > 0 else -1.0
    # bearing of the cell in the sensor frame, measured from the first beam in the beam direction,
    # in [-inc/2, 2 pi - inc/2) so that round() gives the nearest beam index
    rel = sign * (torch.atan2(dy, dx) - sp[:, :, 2] - a0)
    rel = torch.remainder(rel + 0.5 * inc, 2.0 * math.pi) - 0.5 * inc
    k = torch.round(rel / inc).long()
    if layout.full_circle:
        k = torch.remainder(k, N)
        in_fov = torch.ones_like(k, dtype=torch.bool)
    else:
        in_fov = k < N
        k = torch.clamp(k, max=N - 1)
    kf = k.reshape(B, T, -1)
    zk = torch.gather(comp.ranges, 2, kf).reshape(k.shape)
    vk = torch.gather(comp.valid, 2, kf).reshape(k.shape)
    free = in_fov & vk & (rc < zk - 0.5 * grid.resolution) & ~hits
    return hits, free


def map_logodds(comp: Compensated, layout: ScanLayout, grid: GridSpec = DEFAULT_GRID,
                cfg: MapperConfig = MapperConfig()) -> torch.Tensor:
    """Log-odds local map [B, size_x, size_y] from the T compensated scans of each window."""
    hits, free = scan_updates(comp, layout, grid)
    l0 = logit(cfg.prior)
    upd = hits.sum(1, dtype=comp.x.dtype) * (logit(cfg.p_occ) - l0) \
        + free.sum(1, dtype=comp.x.dtype) * (logit(cfg.p_free) - l0)
    return upd + l0


def occupancy_probability(logodds: torch.Tensor) -> torch.Tensor:
    return torch.sigmoid(logodds)


def binary_map(logodds: torch.Tensor, cfg: MapperConfig = MapperConfig(), dtype=torch.float32) -> torch.Tensor:
    """m: 1 where p(occupied) >= threshold, else 0 (free and unknown alike)."""
    return (logodds >= logit(cfg.threshold) - 1e-6).to(dtype)


def local_map(comp: Compensated, layout: ScanLayout, grid: GridSpec = DEFAULT_GRID,
              cfg: MapperConfig = MapperConfig()) -> torch.Tensor:
    """The SOGMP++ input m [B, size_x, size_y] (binary float)."""
    return binary_map(map_logodds(comp, layout, grid, cfg), cfg, dtype=comp.x.dtype)


def map_logodds_reference(comp: Compensated, layout: ScanLayout, grid: GridSpec = DEFAULT_GRID,
                          cfg: MapperConfig = MapperConfig(), step: float | None = None) -> torch.Tensor:
    """Straightforward reference: loop over windows and scans, trace every beam by dense sampling.

    This is the per-window algorithm the authors run (a loop over batch x time with a traced scan
    per iteration); it exists to check ``map_logodds`` and to measure the speed-up (``sogmp bench``).
    """
    step = step or grid.resolution / 4.0
    B, T, N = comp.x.shape
    l0 = logit(cfg.prior)
    lo, lf = logit(cfg.p_occ) - l0, logit(cfg.p_free) - l0
    out = torch.full((B, grid.num_cells), l0, dtype=comp.x.dtype)
    for b in range(B):
        for t in range(T):
            ox, oy, _ = comp.sensor_poses[b, t].tolist()
            v = comp.valid[b, t]
            r = comp.ranges[b, t][v]
            ux = (comp.x[b, t][v] - ox) / r.clamp_min(1e-9)
            uy = (comp.y[b, t][v] - oy) / r.clamp_min(1e-9)
            s = torch.arange(0.0, float(r.max()) if r.numel() else 0.0, step, dtype=comp.x.dtype)
            px = ox + ux[:, None] * s[None, :]
            py = oy + uy[:, None] * s[None, :]
            before = s[None, :] < r[:, None]
            i, j, inside = grid.cell_index(px, py)
            hi, hj, hin = grid.cell_index(comp.x[b, t][v], comp.y[b, t][v])
            hit_cells = torch.unique(hi[hin] * grid.size_y + hj[hin])
            free_cells = torch.unique((i * grid.size_y + j)[inside & before])
            free_cells = free_cells[~torch.isin(free_cells, hit_cells)]
            out[b, free_cells] += lf
            out[b, hit_cells] += lo
    return out.reshape(B, *grid.shape)
