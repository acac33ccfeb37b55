"""How large a success-rate gain N paired navigation trials can detect (issue 13, session 10).

    python docs/experiments/nav_power.py docs/nav/table2_sogmp_35.json docs/nav/table2_sogmp_45_pu.json

1. From the per-trial records of the given benchmark JSONs: for every pair of methods at one density,
   how many of the paired trials have different outcomes (the discordant pairs McNemar's test uses).
2. Simulated power of the exact McNemar test (two-sided, alpha 0.05) for a true gain `delta` when a
   fraction `disc` of the trials is discordant: the discordant count ~ Binomial(N, disc), of which
   ~ Binomial(., (disc + delta) / (2 disc)) favour the better method; 4,000 draws per cell, seeded.
"""
from __future__ import annotations

import itertools
import json
import sys

import numpy as np
from scipy.stats import binomtest


def discordance(files: list[str]) -> None:
    outcomes: dict = {}
    for f in files:
        for r in json.load(open(f))["per_trial"]:
            outcomes.setdefault((r["density"], r["method"]), {})[r["trial"]] = r["success"]
    for (d, a), (d2, b) in itertools.combinations(sorted(outcomes), 2):
        if d != d2:
            continue
        keys = sorted(set(outcomes[(d, a)]) & set(outcomes[(d, b)]))
        disc = sum(outcomes[(d, a)][k] != outcomes[(d, b)][k] for k in keys)
        print(f"{d} peds: {a} vs {b}: {disc} of {len(keys)} paired trials differ")


def power(n: int, disc: float, delta: float, draws: int = 4000, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    k = rng.binomial(n, disc, draws)
    wins = rng.binomial(k, (disc + delta) / (2 * disc))
    p = np.array([binomtest(int(w), int(m), 0.5).pvalue if m else 1.0 for w, m in zip(wins, k)])
    return float(np.mean(p < 0.05))


def main(files: list[str]) -> None:
    discordance(files)
    print("\n| discordant | gain | N = 100 | 200 | 400 | 800 |\n|---:|---:|---:|---:|---:|---:|")
    for disc in (0.12, 0.20, 0.27):
        for delta in (0.07, 0.05):
            print(f"| {disc:.2f} | +{delta:.2f} | " + " | ".join(f"{power(n, disc, delta):.2f}" for n in (100, 200, 400, 800))
                  + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
