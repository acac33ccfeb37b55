#!/usr/bin/env bash
# Here, before deploy/gpu/session.sh: the 24,000 / 32,000-window SOGMP and SOGMP++ of commit 060cec9 (the models the
# baselines are compared with, docs/results.md) into gpu_carry/ (git-ignored; name it in the device call's carry).
set -e
. deploy/fig3_models.sh
fig3_lobby_models gpu_carry
ls -la gpu_carry
