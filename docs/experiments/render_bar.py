"""What would the lidar see of the known static structure from where the robot will be? (issue 11, session 22)

max(last frame, m) calls every cell either source ever saw occupied, including walls that the lidar cannot see from
its future pose (behind a nearer wall, outside its field of view, beyond its range). This script renders a source map
M (m, or max(last frame, m)) from the constant-velocity sensor pose at t+h: every beam of the lidar's own layout
marches through M and keeps the cells from its first occupied cell up to ``depth`` metres behind it. The rendered
map is the future scan of a static world. Scored like wmse_bar.py (48 windows, 8 samples, horizon 6).

Measured on mines_exp2 (session 22, docs/results.md): rendering removes cells, so WMSE (almost all misses in the
mine) rises well above max(last frame, m)'s, and SSIM gains only 0.004-0.013 over its source: occlusion is not
what separates these predictors from the next scan.

    python docs/experiments/render_bar.py /work/data/mines2 models/sogmp_pp_mines.pt
"""
import math
import sys
import numpy as np, torch
from sogmp_ros.core import metrics as M
from sogmp_ros.core.grid import DEFAULT_GRID, GridSpec
from sogmp_ros.core.motion import predict_pose
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.core.transforms import se2_inverse_apply
from sogmp_ros.data.dataset import load_dataset
from wmse_bar import scored_windows          # the same 48 windows, samples and trivial grids as wmse_bar.py
torch.set_num_threads(2)


def render_scan(occupied: torch.Tensor, sensor: torch.Tensor, layout: ScanLayout, grid: GridSpec = DEFAULT_GRID,
                depth: float = 0.0, step: float | None = None, chunk: int = 32) -> torch.Tensor:
    """occupied [B, X, Y] (cells >= 0.5 are obstacles), sensor [B, 3] (x, y, yaw of the lidar in the grid's
    frame, which may lie outside the grid) -> [B, X, Y] float: 1 where some beam of ``layout`` from that pose
    would return from the cell."""
    if occupied.dim() != 3 or occupied.shape[1:] != grid.shape or sensor.shape != (occupied.shape[0], 3):
        raise ValueError(f"expected occupied [B, {grid.size_x}, {grid.size_y}] and sensor [B, 3]; got "
                         f"{tuple(occupied.shape)}, {tuple(sensor.shape)}")
    if depth < 0 or not math.isfinite(depth):
        raise ValueError(f"depth must be a finite value >= 0, got {depth}")
    if occupied.shape[0] > chunk:
        return torch.cat([render_scan(o, s, layout, grid, depth, step, chunk)
                          for o, s in zip(occupied.split(chunk), sensor.split(chunk))])
    dev, B = occupied.device, occupied.shape[0]
    step = step or grid.resolution / 4.0
    sensor = sensor.to(dev, torch.float32)
    # the farthest any grid corner is from any sensor bounds the march (and range_max, where finite)
    cx = torch.tensor([grid.x_min, grid.x_max], device=dev)
    cy = torch.tensor([grid.y_min, grid.y_max], device=dev)
    far = torch.hypot((cx[None, :, None] - sensor[:, 0, None, None]).abs().amax((1, 2)),
                      (cy[None, None, :] - sensor[:, 1, None, None]).abs().amax((1, 2))).max()
    r_max = min(float(far), float(layout.range_max))
    s = torch.arange(0.5 * step, r_max, step, device=dev)                                  # [S]
    ang = layout.bearings(device=dev) + sensor[:, 2:3]                                      # [B, N]
    px = sensor[:, 0, None, None] + torch.cos(ang)[..., None] * s                           # [B, N, S]
    py = sensor[:, 1, None, None] + torch.sin(ang)[..., None] * s
    i, j, inside = grid.cell_index(px, py)
    flat = (i.clamp(0, grid.size_x - 1) * grid.size_y + j.clamp(0, grid.size_y - 1)).reshape(B, -1)
    occ = torch.gather(occupied.reshape(B, -1) >= 0.5, 1, flat).reshape(px.shape) & inside  # [B, N, S]
    first = torch.where(occ.any(-1), occ.to(torch.uint8).argmax(-1), s.numel())          # [B, N]
    r_hit = torch.cat([s, s.new_full((1,), float("inf"))])[first]                          # [B, N]
    keep = occ & (s <= r_hit[..., None] + depth + 1e-6)
    out = torch.zeros(B, grid.num_cells, device=dev)
    out.scatter_add_(1, flat, keep.reshape(B, -1).float())
    return (out > 0).to(occupied.dtype if occupied.is_floating_point() else torch.float32).reshape(B, *grid.shape)


H = 6
L = ScanLayout.from_meta(load_dataset(sys.argv[1]).meta)
T, P, LF, MP, SP, SO = [], [], [], [], [], []
h = torch.arange(1, H + 1, dtype=torch.float32)
for b, obs, t, p, lf, mp in scored_windows(sys.argv[1], sys.argv[2], H):
    T.append(t); P.append(p); LF.append(lf); MP.append(mp)
    p9, v9 = b["poses"][:, 9].float(), b["velocities"][:, 9].float()
    cv = L.mount.apply(predict_pose(p9[:, None], v9[:, None], h[None], 0.1))          # [B, H, 3] sensor at t+h
    SP.append(se2_inverse_apply(obs.reference[:, None], cv))
    SO.append(se2_inverse_apply(obs.reference[:, None], L.mount.apply(b["poses"][:, 10:10 + H].float())))
T, P, LF, MP, SP, SO = (torch.cat(x) for x in (T, P, LF, MP, SP, SO))


def show(name, p):
    w, ss = M.wmse(p, T).mean(0), M.ssim(p, T).mean(0)
    o = M.ospa(p[:24, [0, 2, 5]].reshape(-1, 64, 64), T[:24, [0, 2, 5]].reshape(-1, 64, 64)).reshape(24, 3).mean(0)
    print(f"{name:34s} WMSE " + " ".join(f"{x:.4f}" for x in w) + " | SSIM " + " ".join(f"{x:.3f}" for x in ss[:6])
          + " | OSPA h1,3,6 " + " ".join(f"{x:.2f}" for x in o), flush=True)


show("model mean p", P)
show("last-frame", LF)
show("local map m", MP)
show("max(last, m)", torch.maximum(LF, MP))
for src_name, src in (("m", MP), ("max(last, m)", torch.maximum(LF, MP))):
    for depth in (0.0, 0.1, 0.2):
        r = render_scan(src.reshape(-1, 64, 64), SP.reshape(-1, 3), L, depth=depth).reshape(src.shape)
        show(f"render {src_name} d={depth:g}", r)
        if depth == 0.1:
            show(f"  max(p, render) d={depth:g}", torch.maximum(P, r))
            ro = render_scan(src.reshape(-1, 64, 64), SO.reshape(-1, 3), L, depth=depth).reshape(src.shape)
            show(f"  oracle pose render d={depth:g}", ro)
