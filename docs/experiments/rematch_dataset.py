"""A dataset (or a collection of them) with its poses corrected by scan matching, as the pipeline's
``pose_source: scan-match`` corrects them (issue 11, session 23).

Simulated data recorded with slipping odometry (robot profile ``skid-rover``) hold the odometry's poses. A model
that will run with ``pose_source: scan-match`` should train on the poses it will see: this writes a copy whose
``poses.npy`` are corrected frame by frame in each episode (``core/scanmatch.py``), every other array hard-linked
from the source, and ``meta.json`` saying so (``pose_source``, ``scan_match``, ``rematched_from``).

    python docs/experiments/rematch_dataset.py /work/data/office_skid /work/data_sm/office_skid [--workers N]

Episodes are matched independently (the matcher restarts at each one), so ``--workers N`` processes share them out
and write the same poses as one process (session 32: the GPU run's 16 cores). The workers start from a fork server
(``sim.runner.worker_context``, session 35), not by forking this process.
"""
import argparse
import json
import os
import shutil
from collections import Counter
from contextlib import nullcontext
from functools import lru_cache
from pathlib import Path

import numpy as np
from tqdm import tqdm

from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.core.scanmatch import ScanOdometry
from sogmp_ros.data.dataset import load_dataset
from sogmp_ros.sim.runner import worker_context


@lru_cache(maxsize=1)
def _dataset(src: Path):
    """The dataset (memory-mapped arrays, meta) opened once per process, not once per episode."""
    return load_dataset(src)


def _match_episode(job) -> tuple[int, np.ndarray, Counter]:
    """(dataset dir, first frame, end frame) of one episode -> (first frame, corrected poses [n, 3], match counts)."""
    src, lo, hi = job
    d = _dataset(src)
    L, so = ScanLayout.from_meta(d.meta), ScanOdometry()
    P = np.array(d.poses[lo:hi], dtype=np.float64)
    for k in range(hi - lo):
        P[k] = so.update(d.scans[lo + k], L, P[k]).pose
    return lo, P, so.counts


def rematch(src: Path, out: Path, workers: int = 1) -> dict:
    d = _dataset(src)
    ep = np.asarray(d.episodes)
    cut = np.flatnonzero(np.r_[True, ep[1:] != ep[:-1], True])            # episode starts, then len(ep)
    jobs = [(src, int(a), int(b)) for a, b in zip(cut[:-1], cut[1:])]
    P, counts = np.array(d.poses, dtype=np.float64), Counter()
    with worker_context(("sogmp_ros.core.scanmatch",)).Pool(workers) if workers > 1 else nullcontext() as pool:
        done = pool.imap_unordered(_match_episode, jobs) if pool else map(_match_episode, jobs)
        for lo, p, c in tqdm(done, total=len(jobs), desc=src.name, unit="episode", mininterval=10):
            P[lo:lo + len(p)] = p
            counts.update(c)
    out.mkdir(parents=True, exist_ok=False)
    for f in src.iterdir():
        if f.name not in ("poses.npy", "meta.json"):
            os.link(f, out / f.name)
    np.save(out / "poses.npy", P.astype(np.load(src / "poses.npy", mmap_mode="r").dtype))
    meta = json.loads((src / "meta.json").read_text())
    meta.update({"pose_source": "scan-match", "scan_match": dict(sorted(counts.items())), "rematched_from": str(src)})
    (out / "meta.json").write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return dict(counts)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("src", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--workers", type=int, default=1, help="processes sharing the episodes (same output for any N)")
    a = ap.parse_args(argv)
    if (a.src / "meta.json").exists():
        print(a.src, rematch(a.src, a.out, a.workers))
        return
    a.out.mkdir(parents=True, exist_ok=False)
    for f in sorted(a.src.iterdir()):
        if f.is_dir() and (f / "meta.json").exists():
            print(f, rematch(f, a.out / f.name, a.workers))
        elif f.is_file():
            shutil.copy2(f, a.out / f.name)


if __name__ == "__main__":
    main()
