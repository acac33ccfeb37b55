#!/usr/bin/env bash
# Here, before deploy/gpu/session.sh: the 24,000 / 32,000-window SOGMP and SOGMP++ of commit 060cec9 (the models the
# baselines are compared with, docs/results.md) into gpu_carry/ (git-ignored; name it in the device call's carry).
set -e
mkdir -p gpu_carry
git show 060cec9:models/sogmp.pt > gpu_carry/sogmp_1500.pt
git show 060cec9:models/sogmp_pp.pt > gpu_carry/sogmp_pp_2000.pt
ls -la gpu_carry
