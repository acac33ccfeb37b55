"""Is the SSIM that a lean on m costs spent on m's cells the future scan cannot see? (issue 11, session 45)

max(last frame, m) and every lean of the mean map on m's cells (wmse_bar.py, sessions 21 and 43) raise all of m's
cells. A future scan sees only the first cell each of its beams meets: m's cells behind a wall, behind another of m's
cells, outside the field of view or beyond the maximum range are free in the target. This script renders m as the
future scan would see it: each beam of the dataset's layout, cast from the constant-velocity sensor pose at t + k
(eq. 10, the pose the prediction frame R(t + H) is built from), marks the first of m's cells it meets. It then scores,
on wmse_bar.py's 48 windows, the same predictors and leans on all of m and on the rendered m only.

    sogmp extract data/real/mines_exp1.bag --scan-topic /scan --odom-topic /odom --out /work/data/mines1
    python docs/experiments/visible_map.py /work/data/mines1 models/candidates/session38_stage2/sogmp_pp.pt [DEPTH [H]]
"""
import sys

import torch

from sogmp_ros.core import metrics as M
from sogmp_ros.core.grid import DEFAULT_GRID
from sogmp_ros.core.motion import predict_pose
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.core.transforms import se2_inverse_apply
from sogmp_ros.data.dataset import load_dataset

sys.path.insert(0, "docs/experiments")
from wmse_bar import print_scores, scored_windows  # noqa: E402


def render_map(m, origins, layout, grid=DEFAULT_GRID, step=0.05, depth=0.0):
    """m [B, X, Y] binary; origins [B, H, 3] sensor poses in the grid's frame -> [B, H, X, Y]: the cells of m where a
    beam of ``layout`` cast from each origin first meets m (within range_max), and m's cells up to ``depth`` (m)
    beyond that point along the beam."""
    B, H = origins.shape[:2]
    reach = min(layout.range_max, 2 * (grid.size_x + grid.size_y) * grid.resolution)
    r = torch.arange(step / 2, reach, step)                                       # [R]
    ang = origins[..., 2:3] + layout.bearings()                                   # [B, H, N]
    x = origins[..., 0, None, None] + r * torch.cos(ang)[..., None]               # [B, H, N, R]
    y = origins[..., 1, None, None] + r * torch.sin(ang)[..., None]
    i, j, inside = grid.cell_index(x, y)
    flat = (i.clamp(0, grid.size_x - 1) * grid.size_y + j.clamp(0, grid.size_y - 1)).reshape(B, -1)
    occ = (m.reshape(B, -1) >= 0.5).gather(1, flat).reshape(x.shape) & inside    # [B, H, N, R]
    first = occ.int().argmax(-1, keepdim=True)                                    # [B, H, N, 1]
    seen = occ & (r <= r[first] + depth + 1e-6)                                   # [B, H, N, R]
    out = torch.zeros(B, H, grid.num_cells)
    out.scatter_add_(-1, flat.reshape(B, H, -1), seen.reshape(B, H, -1).float())
    return (out > 0).float().reshape(B, H, grid.size_x, grid.size_y)


def future_origins(poses, velocities, layout, H, dt=0.1):
    """The constant-velocity sensor pose at t + 1 .. t + H in the frame R(t + H) of the prediction: [B, H, 3]."""
    k = torch.arange(1, H + 1, dtype=poses.dtype)
    p = predict_pose(poses[:, None, :].expand(-1, H, -1), velocities[:, None, :].expand(-1, H, -1), k, dt)
    p = layout.mount.apply(p)
    return se2_inverse_apply(p[:, -1:, :], p)


def ospa_line(name, x, T):
    o = M.ospa(x, T)                                                              # [N, H]
    print(f"{name[-16:]:16s} OSPA " + " ".join(f"{v:.3f}" for v in o.mean(0)))


if __name__ == "__main__":
    torch.set_num_threads(1)
    H = int(sys.argv[4]) if len(sys.argv) > 4 else 6
    DEPTH = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
    L = ScanLayout.from_meta(load_dataset(sys.argv[1]).meta)
    rows = {k: [] for k in ("last frame", "m", "max(last, m)", "rendered m", "max(last, rm)", "model mean p",
                            "max(p, m)", "max(p, rm)")}
    leans, cuts = (2.0, 4.0, 8.0, 13.0), (0.0, 0.5)
    for r in leans:
        rows[f"p'{r:g} on m"] = []
        rows[f"p'{r:g} on rm"] = []
    for f in cuts:
        rows[f"p x{f:g} on m-rm"] = []
        rows[f"p'4 rm, x{f:g} m-rm"] = []
    Ts, cover = [], []
    for b, obs, T, P, LF, MP in scored_windows(sys.argv[1], sys.argv[2], H):
        o = future_origins(b["poses"][:, 9].float(), b["velocities"][:, 9].float(), L, H)
        RM = render_map(obs.local_map, o, L, depth=DEPTH)
        Ts.append(T)
        occ = T >= 0.5
        cover.append(torch.stack([(occ & (MP >= 0.5)).sum((-2, -1)), (occ & (RM >= 0.5)).sum((-2, -1)),
                                  (MP >= 0.5).sum((-2, -1)), (RM >= 0.5).sum((-2, -1)), occ.sum((-2, -1))], -1))
        for name, x in (("last frame", LF), ("m", MP), ("max(last, m)", torch.maximum(LF, MP)), ("rendered m", RM),
                        ("max(last, rm)", torch.maximum(LF, RM)), ("model mean p", P),
                        ("max(p, m)", torch.maximum(P, MP)), ("max(p, rm)", torch.maximum(P, RM))):
            rows[name].append(x)
        hidden = (MP >= 0.5) & (RM < 0.5)                                          # m's cells no beam reaches
        for r in leans:
            lean = r * P / (r * P + 1 - P)
            rows[f"p'{r:g} on m"].append(torch.where(MP >= 0.5, lean, P))
            rows[f"p'{r:g} on rm"].append(torch.where(RM >= 0.5, lean, P))
        for f in cuts:
            rows[f"p x{f:g} on m-rm"].append(torch.where(hidden, P * f, P))
            rows[f"p'4 rm, x{f:g} m-rm"].append(torch.where(hidden, P * f, torch.where(RM >= 0.5, 4 * P / (3 * P + 1), P)))
    T = torch.cat(Ts)
    c = torch.cat(cover).float().mean(0)                                          # [H, 5]
    print(f"{len(T)} windows, rendered to depth {DEPTH:g} m. Per map, mean over windows, h1 .. h{H}:")
    for k, name in enumerate(("target-occupied cells in m", "target-occupied cells in rendered m", "cells in m",
                              "cells in rendered m", "target-occupied cells")):
        print(f"  {name:36s} " + " ".join(f"{v:6.1f}" for v in c[:, k]))
    print_scores(rows, T, width=16)
    for name in ("last frame", "max(last, m)", "max(last, rm)", "model mean p", "p x0 on m-rm", "p x0.5 on m-rm",
                 "p'4 on m", "p'4 rm, x0 m-rm"):
        ospa_line(name, torch.cat(rows[name]), T)
