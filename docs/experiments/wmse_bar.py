"""Where does SOGMP++ lose WMSE to max(last frame, m)? (issue 11, session 21)

WMSE (eq. 15) weights each cell by the median frequency of its class in the target map: with ~5 % of the cells
occupied, an occupied cell weighs ~19x a free one. This script splits each predictor's WMSE into the part from
target-occupied cells (misses) and from target-free cells (false alarms), and scores two post-hoc forms of the
model's mean map: max(p, m) and the WMSE-optimal reading of a calibrated probability, p' = r p / (r p + 1 - p)
(r = w_occ / w_free; the minimiser of r p (1 - p')^2 + (1 - p) p'^2), for a sweep of r. The r cited in
docs/results.md (session 21) was chosen on the fine-tuning bag; the held-out bag only checks that choice.

    sogmp extract data/real/mines_exp2.bag --out /tmp/mines2
    python docs/experiments/wmse_bar.py /tmp/mines2 models/sogmp_pp_mines.pt
    sogmp extract data/real/mines_exp1.bag --out /tmp/mines1 && python docs/experiments/wmse_bar.py /tmp/mines1 models/sogmp_pp_mines.pt
"""
import sys
import numpy as np, torch
from sogmp_ros.core import metrics as M
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, seeded_generator, trivial_grid
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import WindowIndex, load_dataset


def scored_windows(path, model_path, H=6, n=48, batch=8):
    """n evenly spaced windows of a dataset, batch by batch -> (batch, observation, targets [B, H, X, Y], the model's
    mean map p, the last frame and m, each [B, H, X, Y]); 8 samples, seeded per batch."""
    d = load_dataset(path); model, _ = load_model(model_path)
    L = ScanLayout.from_meta(d.meta); win = WindowIndex(d, split=None, length=10 + H)
    idx = np.linspace(0, len(win) - 1, n).round().astype(int); pred = Predictor(model)
    for s in range(0, len(idx), batch):
        b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + batch]).items()}
        obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=H, with_map=True)
        T = pred.targets(b["scans"][:, 10:10 + H], L, b["poses"][:, 10:10 + H], obs.reference).float()
        P = pred.rollout_stats(obs, H, 8, generator=seeded_generator(0, s), return_steps=True)[0]
        LF = trivial_grid("last-frame", obs.grids[:, -1], None)[:, None].expand(-1, H, -1, -1)
        MP = trivial_grid("local-map", obs.grids[:, -1], obs.local_map)[:, None].expand(-1, H, -1, -1)
        yield b, obs, T, P, LF, MP


def print_scores(rows: dict, T: torch.Tensor, width: int = 13) -> None:
    """One line per predictor: its per-step mean WMSE and SSIM against targets T [N, H, X, Y]; ``rows`` maps a name
    to the list of its batches' maps [B, H, X, Y] (feed_publish.py, feed_unlean.py)."""
    for name, xs in rows.items():
        x = torch.cat(xs)
        w, ss = M.wmse(x, T).mean(0), M.ssim(x, T).mean(0)
        print(f"{name[-width:]:{width}s} WMSE " + " ".join(f"{v:.4f}" for v in w) + " | SSIM "
              + " ".join(f"{v:.4f}" for v in ss))


if __name__ == "__main__":
    torch.set_num_threads(1)
    H = 6
    T, P, LF, MP = (torch.cat(x) for x in zip(*(r[2:] for r in scored_windows(sys.argv[1], sys.argv[2], H))))
    occ = T >= 0.5
    n_occ = occ.sum((-2, -1), keepdim=True).float(); n = T.shape[-1] * T.shape[-2]
    ratio = ((n - n_occ) / n_occ.clamp_min(1)).clamp_max(1e3)          # w_occ / w_free per target map
    print(f"{len(T)} windows; occupied share {float(n_occ.mean() / n):.3f}; w_occ / w_free median {float(ratio.median()):.1f}")

    def show(name, p):
        w, ss = M.wmse(p, T).mean(0), M.ssim(p, T).mean(0)
        # the two parts of eq. 15: sum over occupied / free target cells of w * err, each over sum w
        wgt = torch.where(occ, ratio, torch.ones_like(T)); err = (p - T).square() * wgt
        den = wgt.sum((-2, -1))
        miss = ((err * occ).sum((-2, -1)) / den).mean(0); fa = ((err * ~occ).sum((-2, -1)) / den).mean(0)
        print(f"{name:26s} WMSE " + " ".join(f"{x:.4f}" for x in w) + " | misses " + " ".join(f"{x:.3f}" for x in miss)
              + " | false alarms " + " ".join(f"{x:.3f}" for x in fa) + " | SSIM " + " ".join(f"{x:.3f}" for x in ss[:3]))

    show("model mean p", P)
    show("last-frame", LF)
    show("local map m", MP)
    show("max(last, m)", torch.maximum(LF, MP))
    show("max(p, m)", torch.maximum(P, MP))
    for r in (1.5, 2.0, 2.5, 3.0, 10.0):
        show(f"p' = {r:g}p / ({r:g}p + 1 - p)", r * P / (r * P + 1 - P))
    show("p' at each map's own r", ratio * P / (ratio * P + 1 - P))
    on_m = MP >= 0.5                                                     # session 43: the lean on m's cells only
    for r in (2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 1e3):
        show(f"p' = {r:g}p/(..) on m only", torch.where(on_m, r * P / (r * P + 1 - P), P))
