#!/usr/bin/env bash
# The next CPU training stage of the shipped generic SOGMP++ (issue 11, "train much longer", session 12), for a
# session with no GPU: warm start from models/sogmp_pp.pt (or INIT), the session-5 data mix plus the lobby train split, a
# bounded generic stage, the mines_exp2 fine-tune from it, then replays of the held-out mines_exp1.bag and the
# lobby / held-out-sensor evaluations of docs/results.md. Every stage is bounded by `sogmp train --time-limit`.
# Nothing is copied into models/: compare the numbers first (docs/results.md, session 12).
#
#     D=/work/data OUT=/work/ckpt/s12 bash deploy/cpu/train_sogmp_pp_stage.sh                  (session 12)
#     D=/work/data OUT=/work/ckpt/s13 STEPS=4500 LIMIT=5100 LR=1.5e-4 SEED=31 FT_SEED=32 \
#         bash deploy/cpu/train_sogmp_pp_stage.sh                                            (session 13)
#     D=/work/data OUT=/work/ckpt/s15 STEPS=1100 LIMIT=4300 LR=6e-5 SEED=51 FT_STEPS=0 \
#         bash deploy/cpu/train_sogmp_pp_stage.sh                                            (session 15)
#     D=/work/data OUT=/work/ckpt/s17 STEPS=1000 LIMIT=3500 LR=6e-5 SEED=71 FT_STEPS=0 WIDE=1 \
#         bash deploy/cpu/train_sogmp_pp_stage.sh                                            (session 17)
#     D=/work/data OUT=/work/ckpt/s18 STEPS=700 LIMIT=5600 LR=1e-4 SEED=81 FT_STEPS=0 ROLL=3 \
#         bash deploy/cpu/train_sogmp_pp_stage.sh                                            (session 18)
#     D=/work/data OUT=/work/ckpt/s20g STEPS=500 LIMIT=3600 LR=6e-5 SEED=203 FT_STEPS=0 SSIM=100 PREC=fp32 \
#         bash deploy/cpu/train_sogmp_pp_stage.sh                                            (session 20)
#     D=/work/data OUT=/work/ckpt/s21g STEPS=500 LIMIT=2700 LR=6e-5 SEED=213 FT_STEPS=0 SSIM=100 GAP=4 PREC=fp32 \
#         bash deploy/cpu/train_sogmp_pp_stage.sh                                            (session 21)
#     D=/work/data OUT=/work/ckpt/s22g STEPS=1200 LIMIT=3700 LR=1e-4 SEED=221 FT_STEPS=0 SSIM=100 SKID=1 PREC=fp32 \
#         bash deploy/cpu/train_sogmp_pp_stage.sh                                            (session 22)
#     D=/work/data OUT=/work/ckpt/s23g STEPS=600 LIMIT=2400 LR=6e-5 SEED=231 FT_STEPS=0 SSIM=100 SKID=2 PREC=fp32 \
#         bash deploy/cpu/train_sogmp_pp_stage.sh                                            (session 23)
#     D=/work/data OUT=/work/ckpt/s28 STEPS=500 LIMIT=3000 LR=6e-5 SEED=281 FT_STEPS=0 SSIM=100 SKID=2 GAP=4 \
#         GAP_NEAR=off-map PREC=fp32 bash deploy/cpu/train_sogmp_pp_stage.sh                    (session 28)
#     D=/work/data OUT=/work/ckpt/s28w2 STEPS=500 LIMIT=3000 LR=6e-5 SEED=282 FT_STEPS=0 SSIM=100 SKID=2 GAP=2 \
#         GAP_NEAR=off-map PREC=fp32 bash deploy/cpu/train_sogmp_pp_stage.sh                    (session 28, W = 2)
#     D=/work/data OUT=/work/ckpt/s28ft STEPS=0 FT_SEED=291 FT_LIMIT=2400 PREC=fp32 \
#         bash deploy/cpu/train_sogmp_pp_stage.sh                 (session 28: the fine-tune of the shipped generic)
#     D=/work/data OUT=/work/ckpt/s33g INIT=/work/ckpt/s31g/sogmp_pp.pt STEPS=500 LIMIT=2700 LR=6e-5 SEED=331 FT_STEPS=0 \
#         SSIM=300 SKID=2 GAP=4 GAP_NEAR=off-map PREC=fp32 REPLAY_POSES=auto bash deploy/cpu/train_sogmp_pp_stage.sh
#                                         (session 33: session 31's W = 4 stage continued; its export, regenerable by
#                                          session 31's command, docs/results.md)
# The fine-tune is session 20's recipe (mines_exp2 at twice the simulated set's weight, --ssim-weight 100); sessions
# 12-13 ran it with equal weights and no SSIM term.
# SSIM=W adds the SSIM term to the generic stage's loss (sogmp train --ssim-weight W; default 0: the paper's loss).
# GAP=W counts the BCE of the targets' gap cells 1 + W times in the generic stage (sogmp train --gap-weight W; default 0).
# GAP_NEAR=off-map counts only the gap cells next to a cell the local static map lacks (sogmp train --gap-near; default all).
# OBJ=W counts the BCE of the targets' small isolated objects (at most 3 occupied cells within 3 cells) 1 + W times
# (sogmp train --object-weight W; default 0);
# OBJ_NEAR=off-map only those the local static map does not explain; off-map-free only those of them on cells the inputs saw
#   free more often than hit (sogmp train --object-near; default all).
# SPARE=1 leaves the object term's cells out of the SSIM term (sogmp train --ssim-spare-objects; needs SSIM and OBJ;
#   default 0; session 42).
# MAP=W counts the BCE of the occupied target cells that the local static map holds 1 + W times (sogmp train
#   --map-weight W; default 0; session 43).
# CTX=R gives the skip head a dilated context branch of R channels (sogmp train --skip-context R; default 0: none).
# LEAN=R adds a lean head of R channels on the published map only (sogmp train --lean R; default 0: none; session 44;
#   with TRAIN_ONLY=lean. it learns on the frozen INIT).
# PUB=1 adds a second VAE whose map is published while the first's is fed back (sogmp train --publisher; default 0;
#   session 44; it trains with TRAIN_ONLY=pub. only, on the frozen INIT; the fine-tune then trains it alone too).
# TRAIN_ONLY=PREFIX trains only the parameters whose names start so, the rest frozen (sogmp train --train-only; e.g.
#   skip.context. for a new context branch on a trained network; default: everything).
# ROLL=K trains K-step rollouts (sogmp train --rollout-steps K; default 1, the paper's one-step training).
# SKID=1 adds the session-22 skid-rover sets (office_skid, lobby_skid: poor wheel odometry) to the mix; SKID=2 adds
# them with their poses corrected by scan matching (office_skid_sm, lobby_skid_sm, made by
# docs/experiments/rematch_dataset.py: for a model run with pose_source scan-match, session 23).
# WIDE=1 adds the session-17 sensors (sick-tim571, ydlidar-x4) in the office and lobby worlds to the mix.
# INIT (default models/sogmp_pp.pt, the shipped model) is the warm start of the generic stage, or with STEPS=0 of the
# fine-tune.
# FT_STEPS=0 skips the fine-tune and its replay. STEPS=0 skips the generic stage and its lobby / held-out evaluations:
# the fine-tune then starts from INIT, by default the shipped models/sogmp_pp.pt (README's "Adapt the predictor to
# your robot").
# PREC (default auto) is --precision of both stages: auto trains in bf16 only on a CPU that runs it natively
# (AMX / AVX-512 BF16), else fp32 (session 14: bf16 on an AVX2-only CPU is many times slower than fp32).
# D holds the datasets; a missing one is generated with its recipe in deploy/datasets.sh (docs/results.md, sessions 3-17).
set -u
D=${D:-/work/data}
OUT=${OUT:-/work/ckpt/s12}
STEPS=${STEPS:-5500}; LIMIT=${LIMIT:-6300}; FT_STEPS=${FT_STEPS:-500}; FT_LIMIT=${FT_LIMIT:-900}
# Peak learning rate and seeds of the generic stage and the fine-tune (session 12: 3e-4, 23, 24).
LR=${LR:-3e-4}; SEED=${SEED:-23}; FT_SEED=${FT_SEED:-24}; PREC=${PREC:-auto}; WIDE=${WIDE:-0}; ROLL=${ROLL:-1}
SSIM=${SSIM:-0}; SPARE=${SPARE:-0}; CTX=${CTX:-0}; TRAIN_ONLY=${TRAIN_ONLY:-}; GAP=${GAP:-0}; GAP_NEAR=${GAP_NEAR:-all}; SKID=${SKID:-0}; OBJ=${OBJ:-0}; OBJ_NEAR=${OBJ_NEAR:-all}; MAP=${MAP:-0}; LEAN=${LEAN:-0}; PUB=${PUB:-0}
# pose sources of the mines_exp1 replays (session 23: both, for a model meant to run with pose_source scan-match)
REPLAY_POSES=${REPLAY_POSES:-$([ "$SKID" = 2 ] && echo "odometry scan-match" || echo odometry)}
if [ "$STEPS" -le 0 ] && [ "$FT_STEPS" -le 0 ]; then echo "STEPS=0 and FT_STEPS=0: nothing to train" >&2; exit 2; fi
mkdir -p "$OUT"
SOGMP=${SOGMP:-python -m sogmp_ros.cli.main}      # SOGMP=echo: print the commands (test/test_deploy.py)
export PYTHONUNBUFFERED=1
log() { echo "[$(date +%T)] $*" | tee -a "$OUT/stage.log"; }
. deploy/datasets.sh          # the recipes shared with deploy/gpu/train_sogmp_pp.sh
NEEDED=$([ "$STEPS" -gt 0 ] && echo "office_legs lobby_dark outdoor_dark sim_urg lobby heldout_indoor_rplidar" || echo sim_urg)
for name in $NEEDED; do
    [ -d $D/$name ] || sim_dataset $name $D/$name 2
done
# mines2 with extract's default pose source: auto since session 29 (it chooses scan matching on this bag), odometry
# in sessions 12-28 (those runs: --pose-source odometry)
[ "$FT_STEPS" -gt 0 ] && { [ -d $D/mines2 ] || $SOGMP extract data/real/mines_exp2.bag --out $D/mines2; }
MIX=""
if [ "$STEPS" -gt 0 ] && [ "$WIDE" = 1 ]; then
    for name in office_wide lobby_wide; do [ -d $D/$name ] || sim_dataset $name $D/$name 2; done
    MIX=$(mix_args $D "" $WIDE_MIX)
fi
if [ "$STEPS" -gt 0 ] && { [ "$SKID" = 1 ] || [ "$SKID" = 2 ]; }; then
    for name in office_skid lobby_skid; do [ -d $D/$name ] || sim_dataset $name $D/$name 2; done
    SFX=""
    if [ "$SKID" = 2 ]; then
        SFX=_sm
        for name in office_skid lobby_skid; do
            [ -d $D/${name}_sm ] || python docs/experiments/rematch_dataset.py $D/$name $D/${name}_sm --workers 2
        done
    fi
    MIX="$MIX $(mix_args $D "$SFX" $SKID_MIX)"
fi

GENERIC=${INIT:-models/sogmp_pp.pt}   # the generic stage's warm start, or with STEPS=0 the fine-tune's
MODELS=""
if [ "$STEPS" -gt 0 ]; then
log "generic stage: $STEPS steps from $GENERIC, limit $LIMIT s"
$SOGMP train --model sogmp++ --skip --init $GENERIC $(mix_args $D "" $BASE_MIX)$MIX --val $D/office_legs \
    --steps $STEPS --batch-size 16 --lr $LR --lr-final 1e-5 --seed $SEED --val-every 1000 --val-windows 256 --ckpt-every 250 \
    --rollout-steps $ROLL --skip-context $CTX --lean $LEAN$([ "$PUB" = 1 ] && echo " --publisher")${TRAIN_ONLY:+ --train-only $TRAIN_ONLY} --ssim-weight $SSIM --gap-weight $GAP --gap-near $GAP_NEAR --object-weight $OBJ --object-near $OBJ_NEAR --map-weight $MAP$([ "$SPARE" = 1 ] && echo " --ssim-spare-objects") --time-limit $LIMIT --precision $PREC --threads 2 --no-progress --out $OUT/generic.ckpt --export $OUT/sogmp_pp.pt > $OUT/train.log 2>&1
log "generic stage rc $?: $(tail -n 2 $OUT/train.log | tr '\n' ' ')"
GENERIC=$OUT/sogmp_pp.pt
MODELS=$GENERIC
fi

if [ "$FT_STEPS" -gt 0 ]; then
$SOGMP train --model sogmp++ --skip --init $GENERIC --data $D/mines2 --weight 2 --data $D/sim_urg --weight 1 --ssim-weight 100 \
    --val $D/sim_urg --steps $FT_STEPS --batch-size 16 --lr 2e-4 --lr-final 1e-5 --seed $FT_SEED --val-every 250 --val-windows 256 \
    --time-limit $FT_LIMIT --precision $PREC --threads 2 --no-progress --out $OUT/mines.ckpt --export $OUT/sogmp_pp_mines.pt$([ "$PUB" = 1 ] && echo " --train-only pub.") > $OUT/ft.log 2>&1
log "fine-tune rc $?: $(tail -n 2 $OUT/ft.log | tr '\n' ' ')"
MODELS="$MODELS $OUT/sogmp_pp_mines.pt"
fi

for m in $MODELS; do
    for ps in $REPLAY_POSES; do
        SUF=$(case $ps in odometry) ;; scan-match) echo _sm ;; *) echo "_$ps" ;; esac)
        $SOGMP replay data/real/mines_exp1.bag --scan-topic /scan --odom-topic /odom --model $m --samples 8 --horizon 6 \
            --every 10 --seed 0 --pose-source $ps --no-progress --out $OUT/replay_mines1_$(basename $m .pt)$SUF > $OUT/replay.log 2>&1
        log "replay $m ($ps) rc $?"
    done
done
[ "$STEPS" -gt 0 ] || exit 0
$SOGMP eval --data $D/lobby --split test --model $OUT/sogmp_pp.pt last-frame --horizons 10 --samples 32 --max-windows 48 \
    --out $OUT/lobby48 > $OUT/eval_lobby.log 2>&1
log "lobby48 rc $?"
$SOGMP eval --data $D/heldout_indoor_rplidar --split test --model $OUT/sogmp_pp.pt last-frame --horizons 10 --samples 16 \
    --max-windows 48 --out $OUT/heldout48 > $OUT/eval_heldout.log 2>&1
log "heldout48 rc $?"
