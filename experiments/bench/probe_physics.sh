#!/bin/bash
# One device call: physics variants of the env step on the GPU (experiments/bench/probe_physics.py),
# alone on the GPU, each against the shipped env in the same process; rows in $OUT/probe_physics.json.
#   run(carry=[".whl"], timeout_s=LIMIT_S + 40): LIMIT_S=250 bash experiments/bench/probe_physics.sh
# VARIANTS (default "base cusolver": the written-out Cholesky factor against MJX's cuSOLVER calls), TASKS
# (default force:contact, the tip on the table), BATCHES (default 5824 23296: a 364-lane unit's envs at
# 16 and at 64 envs per lane). Every (variant, batch) compiles cold, about 25 s on an H100.
T0=$(date +%s)
source experiments/device/gpu_env.sh  # the carried wheels, the GPU's name
export LEPJAX_CACHE_DIR=$(mktemp -d)
timeout $(( ${LIMIT_S:-250} - ($(date +%s) - T0) )) python3 experiments/bench/probe_physics.py \
  --variants ${VARIANTS:-base cusolver} --tasks ${TASKS:-force:contact} --batches ${BATCHES:-5824 23296} \
  --target-s 0.5 --repeats 3 --out $OUT/probe_physics.json 2>&1 | grep -v "import warp\|mujoco_warp"
echo "total $(( $(date +%s) - T0 )) s"
