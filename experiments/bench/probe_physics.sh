#!/bin/bash
# One device call: physics-variant probe of the env step on the GPU (experiments/bench/probe_physics.py),
# default XLA flags, then with CUDA-graph command buffers that also capture while loops / conditionals.
# run(carry=[".whl"], timeout_s=590): bash experiments/bench/probe_physics.sh
T0=$(date +%s)
source experiments/device/gpu_env.sh  # the carried wheels, the GPU's name
export LEPJAX_CACHE_DIR=/tmp/jc
left() { echo $(( ${1} - ($(date +%s) - T0) )); }
P="python3 experiments/bench/probe_physics.py --target-s 0.5 --repeats 3"
timeout $(left 250) $P --variants base gravcomp+it1 --tasks force:contact --batches 32 8192 65536 \
  --tag default --out $OUT/probe_default.json 2>&1 | grep -v "import warp\|mujoco_warp"
timeout $(left 330) $P --variants gravcomp it1 --tasks force:contact --batches 32 \
  --tag default --out $OUT/probe_default2.json 2>&1 | grep -v "import warp\|mujoco_warp"
CB="--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE"
XLA_FLAGS="$CB" LEPJAX_CACHE_DIR=/tmp/jc_cb timeout $(left 470) $P --variants base gravcomp+it1 --tasks force:contact \
  --batches 32 8192 --tag cmdbuf --out $OUT/probe_cmdbuf.json 2>&1 | grep -v "import warp\|mujoco_warp"
timeout $(left 560) $P --variants base gravcomp+it1 --tasks reach --batches 32 8192 \
  --tag default --out $OUT/probe_reach.json 2>&1 | grep -v "import warp\|mujoco_warp"
echo "total $(( $(date +%s) - T0 )) s"
