#!/bin/bash
# One device call (~8 min): where a DDPG / PPO iteration spends its time (profile_iteration.py). How
# long a paper unit compiles with and without GEMM autotuning: experiments/device/compile_flags.sh.
# run(carry=[".whl"], timeout_s=590): bash experiments/bench/profile_iteration.sh [profile_iteration.py args]
# e.g. where the GPU waits, a paper3 unit's lanes: ... profile_iteration.sh --cases ddpg:364:16:1
#   ddpg:364:16:101 --cycles 1 --replay 200000 --trace
# LIMIT_S (default 540): the seconds the script may run, for a window's tail (its programs compiled
# ahead beside the campaign worker: PROBE="... profile_iteration.py --compile-only ..." with the same
# --cases and LEPJAX_CACHE_DIR=/tmp/jc, docs/campaign.md). NAME (default profile): the files it writes,
# $OUT/NAME.json and NAME.log, so one call can run it twice, e.g. the shipped env and --cholesky mjx.
T0=$(date +%s); LIMIT_S=${LIMIT_S:-540}
source experiments/device/gpu_env.sh  # the carried wheels, the GPU's name
LEPJAX_CACHE_DIR=/tmp/jc timeout "$LIMIT_S" python3 experiments/bench/profile_iteration.py --time-budget-s $((LIMIT_S - 40)) \
   --out $OUT/${NAME:-profile}.json "$@" 2>&1 | grep -v -i warp | tee $OUT/${NAME:-profile}.log | tail -40
echo "total $(( $(date +%s) - T0 )) s"
