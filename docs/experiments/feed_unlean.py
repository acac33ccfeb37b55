"""Models scored with the lean taken off their fed-back frames (ModelConfig.feed_unlean; issue 11, session 44).

Each MODEL argument is a model file, optionally with "@s": the same weights with feed_unlean = s, so the rollout feeds
back sigmoid(logits - s m) and publishes the model's own map. A model trained with the map term at weight W has the
minimiser logit(p) = logit(q) + log(1 + W) on m's cells, so s = log(1 + W) feeds back its calibrated estimate.
Scored on wmse_bar.py's evenly spaced windows (8 samples, horizon 6), with the last frame and max(last frame, m).

    sogmp extract data/real/mines_exp2.bag --out /work/data/mines2        # not held out: mines_exp1 is
    python docs/experiments/feed_unlean.py /work/data/mines2 48 models/candidates/session38_stage2/sogmp_pp.pt \\
        /work/ckpt/s46g/sogmp_pp.pt /work/ckpt/s46g/sogmp_pp.pt@2.1972 /work/ckpt/s45g/sogmp_pp.pt /work/ckpt/s45g/sogmp_pp.pt@1.3863
"""
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from wmse_bar import print_scores, scored_windows                                 # noqa: E402
from sogmp_ros.core.models import load_model                                       # noqa: E402
from sogmp_ros.core.pipeline import Predictor, seeded_generator                    # noqa: E402

if __name__ == "__main__":
    torch.set_num_threads(2)
    data, n, specs, H = sys.argv[1], int(sys.argv[2]), sys.argv[3:], 6
    preds = []
    for spec in specs:
        path, _, shift = spec.partition("@")
        model = load_model(path)[0]
        if shift:
            model.cfg = replace(model.cfg, feed_unlean=float(shift))
        preds.append((spec, Predictor(model)))
    rows, targets, t0 = {spec: [] for spec in specs} | {"last frame": [], "max(last, m)": []}, [], time.time()
    for s_i, (b, obs, T, P, LF, MP) in enumerate(scored_windows(data, specs[0].partition("@")[0], H, n)):
        for spec, pred in preds:
            rows[spec].append(pred.rollout_stats(obs, H, 8, generator=seeded_generator(0, s_i * 8), return_steps=True)[0])
        rows["last frame"].append(LF)
        rows["max(last, m)"].append(torch.maximum(LF, MP))
        targets.append(T)
    T = torch.cat(targets)
    print(f"{len(T)} windows, {time.time() - t0:.0f} s")
    print_scores(rows, T, 40)
