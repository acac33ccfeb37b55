#!/usr/bin/env bash
# Fig. 3's outdoor and indoor scenarios on 1,000 test windows (issue 14), on the CPU, one shard at a time so that
# the work spreads over sessions: shard K of N evaluates chunks K, K+N, ... of the same 1,000 windows, and its
# output (metrics.*, calibration.csv, per_window.npz: ~0.5 MB for 125 windows; not eval_state.npz, the resume state)
# is committed under docs/eval/. With all N there,
#     sogmp eval --merge docs/eval/fig3_${SCEN}1000_shard*of$N --out docs/eval/fig3_${SCEN}1000
# gives the table the unsharded run gives (merge_shards checks each shard is there once, with the same protocol).
# The models are Fig. 3's lobby ones (docs/eval/fig3_lobby1000): SOGMP and SOGMP++ of commit 060cec9 (24,000 and
# 32,000 training windows), SOGMP_NEMC and DeepTracking from models/, and the trivial predictors; never trained on
# these worlds. MODELS= picks a subset (e.g. MODELS=models/deeptracking.pt: a model evaluated later joins the
# merged table per window with `sogmp eval --merge FIG3_DIR NEW_DIR --out DIR`). ConvLSTM (25 MB fp16) and PhyDNet
# (76 MB) cannot be committed, so they are GPU work (deploy/gpu/session.sh).
#
#     SCEN=outdoor SHARD=0/8 OUT=/work/ckpt/sNN bash deploy/cpu/fig3_scenarios.sh
set -u
D=${D:-/work/data}
OUT=${OUT:-/work/ckpt/fig3}
SCEN=${SCEN:-outdoor}; SHARD=${SHARD:-0/8}; PREC=${PREC:-bf16}
SOGMP=${SOGMP:-python -m sogmp_ros.cli.main}
export PYTHONUNBUFFERED=1
case "$SCEN" in outdoor|indoor) ;; *) echo "SCEN must be outdoor or indoor, got $SCEN" >&2; exit 2 ;; esac
K=${SHARD%/*}; N=${SHARD#*/}
mkdir -p "$OUT"
. deploy/datasets.sh
[ -d $D/$SCEN ] || sim_dataset $SCEN $D/$SCEN 2 || exit 1
if [ -z "${MODELS:-}" ]; then
    . deploy/fig3_models.sh; fig3_lobby_models "$OUT" || exit 1
    MODELS="$OUT/sogmp_1500.pt $OUT/sogmp_pp_2000.pt models/sogmp_nemc.pt models/deeptracking.pt last-frame local-map last-or-map"
fi
$SOGMP eval --data $D/$SCEN --split test --model $MODELS --horizons 10 --samples 32 --max-windows 1000 \
    --precision $PREC --shard $SHARD --resume --no-progress --out $OUT/fig3_${SCEN}1000_shard${K}of${N}
