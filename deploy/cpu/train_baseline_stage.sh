#!/usr/bin/env bash
# A CPU training stage of one of the paper's deterministic baselines on SOGMP's budget (issue 14): 1,500 steps of
# 16 lobby-train windows (24,000 windows), lr 1e-3 held constant, batch 16, as ConvLSTM was trained (session 7)
# and as deploy/gpu/session.sh does in one go. DeepTracking takes 7-8 s per step on the AMX CPU (bf16, session 24)
# and 54 s on the AVX2 one (fp32, session 19), so the budget is spread over sessions: each stage warm-starts from
# the committed fp16 model (models/$MODEL.pt, --init) when there is one and trains the steps still missing. The
# lr is constant, so a stage differs from one long run only by a fresh Adam state and a new data order (SEED).
# When the previous stage's fp32 checkpoint survived (it is 11.3 MB for DeepTracking, over the 10 MB a committed
# file may have, so it lives outside the repository) put it at $OUT/$MODEL.ckpt: the stage then resumes it exactly
# (--resume: Adam's state and the data order carry on, as in one run; session 25 did this) instead of warm-starting.
# Bounded by --time-limit; the export's card adds up the steps (total_steps). Then the lobby evaluations: the
# 48-window protocol of docs/eval/lobby48_convlstm and the 1,000 windows of Fig. 3 (docs/eval/fig3_lobby1000),
# which `sogmp eval --merge docs/eval/fig3_lobby1000 $OUT/fig3 --out DIR` joins with per-window values.
# Nothing is copied into models/: compare first (docs/results.md).
#
#     D=/work/data OUT=/work/ckpt/s24 MODEL=deeptracking SEED=0 LIMIT=5700 bash deploy/cpu/train_baseline_stage.sh   (session 24: stage 1)
#     D=/work/data OUT=/work/ckpt/sNN MODEL=deeptracking SEED=1 LIMIT=... bash deploy/cpu/train_baseline_stage.sh    (a next stage)
#     mkdir -p /work/ckpt/s25; cp /work/ckpt/s24/deeptracking.ckpt /work/ckpt/s25/
#     D=/work/data OUT=/work/ckpt/s25 MODEL=deeptracking LIMIT=5900 bash deploy/cpu/train_baseline_stage.sh            (session 25: resumed)
set -u
D=${D:-/work/data}
OUT=${OUT:-/work/ckpt/baseline}
MODEL=${MODEL:-deeptracking}; SEED=${SEED:-0}; LIMIT=${LIMIT:-5700}; BUDGET=${BUDGET:-1500}
PREC=${PREC:-auto}; INIT=${INIT:-models/$MODEL.pt}
SOGMP=${SOGMP:-python -m sogmp_ros.cli.main}
export PYTHONUNBUFFERED=1
mkdir -p "$OUT"
log() { echo "[$(date +%T)] $*" | tee -a "$OUT/stage.log"; }
. deploy/datasets.sh
[ -d $D/lobby ] || sim_dataset lobby $D/lobby 2

DONE=0; INIT_ARG=""; CKPT=$OUT/$MODEL.ckpt
if [ -f "$CKPT" ]; then
    read -r DONE SEED < <(python -c "import sys, torch; c = torch.load(sys.argv[1], map_location='cpu', weights_only=False)
print(c['step'], c['config']['seed'])" "$CKPT") || { log "$CKPT is not a training checkpoint"; exit 1; }
    INIT_ARG="--resume"; STEPS=$BUDGET   # --steps is the run's total when resuming; its seed keeps the data order
elif [ -f "$INIT" ]; then
    DONE=$(python -c "import json, sys; print(json.load(open(sys.argv[1]))['total_steps'])" "${INIT%.pt}.json") || exit 1
    INIT_ARG="--init $INIT"; STEPS=$((BUDGET - DONE))
else
    STEPS=$BUDGET
fi
if [ "$DONE" -ge "$BUDGET" ]; then log "$MODEL has $DONE of $BUDGET steps: nothing to train"; exit 0; fi
log "$MODEL: $DONE of $BUDGET steps done, this stage trains up to $((BUDGET - DONE)) (limit $LIMIT s) ${INIT_ARG}"
$SOGMP train --model $MODEL $INIT_ARG --data $D/lobby --steps $STEPS --batch-size 16 --lr 1e-3 --seed $SEED --threads 2 \
    --ckpt-every 100 --val-every 100000 --precision $PREC --time-limit $LIMIT --no-progress \
    --out $CKPT --export $OUT/$MODEL.pt > $OUT/train_$MODEL.log 2>&1
log "train rc $?: $(tail -n 2 $OUT/train_$MODEL.log | tr '\n' ' ')"

$SOGMP eval --data $D/lobby --split test --model $OUT/$MODEL.pt last-frame --horizons 10 --samples 32 --max-windows 48 \
    --no-progress --out $OUT/lobby48_$MODEL > $OUT/eval48.log 2>&1
log "lobby48 rc $?"
$SOGMP eval --data $D/lobby --split test --model $OUT/$MODEL.pt last-frame --horizons 10 --samples 32 --max-windows 1000 \
    --precision bf16 --resume --no-progress --out $OUT/fig3 > $OUT/eval1000.log 2>&1
log "fig3 (1,000 windows) rc $?"
