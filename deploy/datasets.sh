# The simulated datasets of the shipped SOGMP++ and its held-out check (docs/results.md, sessions 4-17), one
# recipe each, sourced by deploy/cpu/train_sogmp_pp_stage.sh and deploy/gpu/train_sogmp_pp.sh so that both make
# the same data (`sogmp sim` output is byte-identical for any worker count). test/test_deploy.py parses
# every recipe with the CLI.
#
#     . deploy/datasets.sh
#     sim_dataset NAME OUT_DIR WORKERS [SCALE [EXTRA SIM ARGS...]]      # SCALE: fraction of the frames (>= 300)
SOGMP=${SOGMP:-python -m sogmp_ros.cli.main}
MIX_PROFILES=hokuyo-urg-04lx,hokuyo-utm-30lx,velodyne-vlp16-2d     # session 5's mix
WIDE_PROFILES=sick-tim571,ydlidar-x4                               # session 17's wider lidars
MIX_ROBOTS=turtlebot2,jackal,spot           # what `--robot random` drew before skid-rover (session 22) existed
# The generic stage's training mix as NAME:WEIGHT (docs/results.md: session 5's sets with the lobby train split;
# session 17's wider lidars; session 22's skid-rover sets, scan-matched by docs/experiments/rematch_dataset.py into
# NAME_sm since session 23), shared by both training scripts; mix_args turns one into `sogmp train` arguments:
#     mix_args DIR SUFFIX NAME:WEIGHT...     ->  --data DIR/NAME$SUFFIX --weight WEIGHT ...
BASE_MIX="office_legs:2 lobby_dark:1 outdoor_dark:0.5 sim_urg:1 lobby:0.5"
WIDE_MIX="office_wide:1.5 lobby_wide:0.75"
SKID_MIX="office_skid:1.5 lobby_skid:0.5"
mix_args() {
    local dir=$1 sfx=$2 nw
    shift 2
    for nw in "$@"; do echo -n "--data $dir/${nw%%:*}$sfx --weight ${nw#*:} "; done
}
SIM_DATASETS="office_legs lobby_dark outdoor_dark sim_urg lobby office_wide lobby_wide office_skid lobby_skid heldout_indoor_rplidar outdoor indoor"

# dataset_recipe NAME -> "FRAMES SIM-ARGS..." (the full-size frame count first)
dataset_recipe() {
    case "$1" in
        office_legs)  echo "30000 --scenario office --profile $MIX_PROFILES --robot $MIX_ROBOTS --dark 0.45 --episode-frames 300,900 --seed 43" ;;
        lobby_dark)   echo "15000 --scenario lobby --profile $MIX_PROFILES --robot $MIX_ROBOTS --dark 0.3 --episode-frames 300,900 --seed 41" ;;
        outdoor_dark) echo "8000 --scenario outdoor --profile $MIX_PROFILES --robot $MIX_ROBOTS --dark 0.3 --episode-frames 300,900 --seed 42" ;;
        sim_urg)      echo "20000 --scenario office --profile hokuyo-urg-04lx --robot turtlebot2 --episode-frames 300,900 --seed 31" ;;
        lobby)        echo "94891 --scenario lobby --seed 0" ;;
        office_wide)  echo "12000 --scenario office --profile $WIDE_PROFILES --robot $MIX_ROBOTS --dark 0.45 --episode-frames 300,900 --seed 61" ;;
        lobby_wide)   echo "6000 --scenario lobby --profile $WIDE_PROFILES --robot $MIX_ROBOTS --dark 0.3 --episode-frames 300,900 --seed 62" ;;
        # session 22: the same lidars on a skid-steer base with wheel-only odometry (profile skid-rover)
        office_skid)  echo "20000 --scenario office --profile $MIX_PROFILES --robot skid-rover --dark 0.45 --episode-frames 300,900 --seed 221" ;;
        lobby_skid)   echo "8000 --scenario lobby --profile $MIX_PROFILES --robot skid-rover --dark 0.3 --episode-frames 300,900 --seed 222" ;;
        # the held-out sensor and world of issue 11 (never trained on): test split only
        heldout_indoor_rplidar) echo "3000 --scenario indoor --profile rplidar-a2 --robot spot --episode-frames 500 --seed 21 --split-fractions 0 0 1" ;;
        # Fig. 3's other two scenarios (issue 14; the session-2 sets of docs/eval/outdoor and docs/eval/indoor)
        outdoor)      echo "16000 --scenario outdoor --seed 0" ;;
        indoor)       echo "16000 --scenario indoor --seed 0" ;;
        *) echo "unknown dataset $1 (known: $SIM_DATASETS)" >&2; return 1 ;;
    esac
}

sim_dataset() {
    local name=$1 out=$2 workers=$3 scale=${4:-1}
    shift $(( $# < 4 ? $# : 4 ))
    local recipe frames
    recipe=$(dataset_recipe "$name") || return 1
    set -- $recipe "$@"
    frames=$(python -c "print(max(300, int($1 * $scale)))")
    shift
    # SIM_TIMEOUT=S (optional): stop the simulator, all its workers with it, after S seconds (rc 124; a cut dataset
    # has no meta.json, which the writer makes last, so the loader refuses it; remove the folder to make it again)
    ${SIM_TIMEOUT:+timeout -k 10 $SIM_TIMEOUT} $SOGMP sim "$@" --frames "$frames" --out "$out" --workers "$workers"
}

# wait_named NAME:PID ...  waits for each background job; sets WAITED (" NAME rc N; ..." for the log) and FAILED
# (" NAME NAME ", the jobs whose exit status was not 0), for the GPU scripts' data phase and checks
wait_named() {
    local np rc
    WAITED=""; FAILED=" "
    for np in "$@"; do
        wait ${np#*:}; rc=$?
        WAITED="$WAITED ${np%%:*} rc $rc;"; [ $rc = 0 ] || FAILED="$FAILED${np%%:*} "
    done
}
