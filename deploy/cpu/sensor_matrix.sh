#!/usr/bin/env bash
# Which lidars the shipped generic SOGMP++ serves (issue 11, "build for robots in general", session 29): every
# named sensor profile of the simulator, in the `indoor` world (never in any training mix), on robots drawn per
# episode from all robot profiles (skid-rover's slipping wheel odometry included), scored against the trivial
# predictors on 48 evenly spaced windows (16 samples, horizon 10) of a test-only set per sensor.
#
#     D=/work/data OUT=docs/eval/sensor_matrix bash deploy/cpu/sensor_matrix.sh
#     python docs/experiments/sensor_matrix_table.py docs/eval/sensor_matrix
#
# MODEL (default models/sogmp_pp.pt), SENSORS (default: all six), FRAMES per set (default 3000), WINDOWS (48),
# SAMPLES (16), PREC (fp32). A set already in D is reused; an evaluation already in OUT is kept (delete it to redo).
set -eu
D=${D:-/work/data}; OUT=${OUT:-docs/eval/sensor_matrix}
MODEL=${MODEL:-models/sogmp_pp.pt}; FRAMES=${FRAMES:-3000}; WINDOWS=${WINDOWS:-48}; SAMPLES=${SAMPLES:-16}
PREC=${PREC:-fp32}
SENSORS=${SENSORS:-hokuyo-urg-04lx hokuyo-utm-30lx velodyne-vlp16-2d rplidar-a2 sick-tim571 ydlidar-x4}
SOGMP=${SOGMP:-python -m sogmp_ros.cli.main}      # SOGMP=echo: print the commands
seed=2900
for s in $SENSORS; do
    seed=$((seed + 1))
    set_dir=$D/matrix_indoor_$s
    [ -d "$set_dir" ] || $SOGMP sim --scenario indoor --profile "$s" --robot random --episode-frames 500 \
        --seed $seed --split-fractions 0 0 1 --frames "$FRAMES" --out "$set_dir" --workers 2
    data=$set_dir; [ -f "$set_dir/collection.json" ] && data=$set_dir/$s    # --robot random writes a collection
    [ -f "$OUT/$s/metrics.json" ] || $SOGMP eval --data "$data" --split test --model "$MODEL" last-frame \
        local-map last-or-map --horizons 10 --samples "$SAMPLES" --max-windows "$WINDOWS" --precision "$PREC" \
        --no-progress --out "$OUT/$s"
done
