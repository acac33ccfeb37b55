"""Publish one model's map while feeding back another's (issue 11, session 44).

Session 43's map-term models lean towards calling mapped structure occupied, and their rollouts feed that lean back
as the next step's input. This script separates the two: the FEEDER model's samples are fed back (its own rollout,
8 samples), and at each step k the PUBLISHER model makes one step on the window the feeder built (the observed frames
and the feeder's p_1 .. p_{k-1}, with the same local map m), and its sample mean is what is scored. Rows: the feeder's
own rollout, the publisher's own rollout, the hybrid, the last frame and max(last frame, m), on wmse_bar.py's 48
evenly spaced windows (WMSE h1-h6, SSIM h1-h6).

    sogmp extract data/real/mines_exp1.bag --out /work/data/mines1
    python docs/experiments/feed_publish.py /work/data/mines1 models/candidates/session38_stage2/sogmp_pp.pt /work/ckpt/s46g/sogmp_pp.pt
"""
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from wmse_bar import print_scores, scored_windows                                 # noqa: E402
from sogmp_ros.core.models import load_model                                       # noqa: E402
from sogmp_ros.core.pipeline import Predictor, seeded_generator                    # noqa: E402

if __name__ == "__main__":
    torch.set_num_threads(2)
    data, feeder_path, pub_path = sys.argv[1:4]
    H, S, n = 6, 8, int(sys.argv[4]) if len(sys.argv) > 4 else 48
    pub = load_model(pub_path)[0]
    feeder, publisher = Predictor(load_model(feeder_path)[0]), Predictor(pub)
    rows, targets, t0 = {"feeder": [], "publisher": [], "hybrid": [], "last frame": [], "max(last, m)": []}, [], time.time()
    for s_i, (b, obs, T, P, LF, MP) in enumerate(scored_windows(data, feeder_path, H, n)):
        B = T.shape[0]
        fed = feeder.rollout(obs, H, S, generator=seeded_generator(0, s_i * 8), return_steps=True)   # [B, n, S, X, Y]
        fed = fed.permute(0, 2, 1, 3, 4).reshape(B * S, H, *T.shape[-2:])                      # [B*S, n, X, Y]
        grids, m_s = obs.grids.repeat_interleave(S, 0), obs.local_map.repeat_interleave(S, 0)
        g, out = torch.Generator().manual_seed(1000 + s_i), []
        with torch.no_grad():
            for k in range(H):                        # the publisher's one step on the feeder's window
                window = torch.cat([grids, fed[:, :k]], 1)[:, -grids.shape[1]:]
                p = pub(window, m_s, torch.randn((B * S, 2, 16, 16), generator=g))[0]
                out.append(p.view(B, S, *p.shape[-2:]).mean(1))
        own = publisher.rollout_stats(obs, H, S, generator=seeded_generator(0, s_i * 8), return_steps=True)[0]
        for name, x in zip(rows, (P, own, torch.stack(out, 1), LF, torch.maximum(LF, MP))):
            rows[name].append(x)
        targets.append(T)
    T = torch.cat(targets)
    print(f"{len(T)} windows, {time.time() - t0:.0f} s; feeder {feeder_path}, publisher {pub_path}")
    print_scores(rows, T, 13)
