"""A dataset (or a collection of them) with its poses corrected by scan matching, as the pipeline's
``pose_source: scan-match`` corrects them (issue 11, session 23).

Simulated data recorded with slipping odometry (robot profile ``skid-rover``) hold the odometry's poses. A model
that will run with ``pose_source: scan-match`` should train on the poses it will see: this writes a copy whose
``poses.npy`` are corrected frame by frame in each episode (``core/scanmatch.py``), every other array hard-linked
from the source, and ``meta.json`` saying so (``pose_source``, ``scan_match``, ``rematched_from``).

    python docs/experiments/rematch_dataset.py /work/data/office_skid /work/data_sm/office_skid
"""
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.core.scanmatch import ScanOdometry
from sogmp_ros.data.dataset import load_dataset


def rematch(src: Path, out: Path) -> dict:
    d = load_dataset(src)
    L, so = ScanLayout.from_meta(d.meta), ScanOdometry()
    P = np.array(d.poses, dtype=np.float64)
    for k in tqdm(range(len(P)), desc=src.name, unit="frame", mininterval=10):
        if k == 0 or d.episodes[k] != d.episodes[k - 1]:
            so.reset()
        P[k] = so.update(d.scans[k], L, P[k]).pose
    out.mkdir(parents=True, exist_ok=False)
    for f in src.iterdir():
        if f.name not in ("poses.npy", "meta.json"):
            os.link(f, out / f.name)
    np.save(out / "poses.npy", P.astype(np.load(src / "poses.npy", mmap_mode="r").dtype))
    meta = json.loads((src / "meta.json").read_text())
    meta.update({"pose_source": "scan-match", "scan_match": dict(so.counts), "rematched_from": str(src)})
    (out / "meta.json").write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return dict(so.counts)


def main(src, out):
    src, out = Path(src), Path(out)
    if (src / "meta.json").exists():
        print(src, rematch(src, out))
        return
    out.mkdir(parents=True, exist_ok=False)
    for f in sorted(src.iterdir()):
        if f.is_dir() and (f / "meta.json").exists():
            print(f, rematch(f, out / f.name))
        elif f.is_file():
            shutil.copy2(f, out / f.name)


if __name__ == "__main__":
    main(*sys.argv[1:3])
