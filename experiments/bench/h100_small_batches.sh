#!/bin/bash
# Issue 2's last missing rows: env (reach: no table; force: table), bare MJX and plain MuJoCo C at
# B = 1 ... 8192 on one H100 (B = 16384 / 65536 are in BENCHMARKS.md). 14 programs: lowering took
# ~3 s each and compiling ~9 s each (4 threads) on the H100 in session 5, so give it >= 280 s.
# run(carry=[".whl"], kind="nvidia-h100-x1", timeout_s=LIMIT+20): bash experiments/bench/h100_small_batches.sh [300]
LIMIT=${1:-300}
source experiments/device/gpu_env.sh  # the carried wheels, the GPU's name
export LEPJAX_CACHE_DIR=/tmp/jc
timeout $((LIMIT - 5)) python3 experiments/bench/bench_env.py --tasks reach force --batches 1 64 1024 8192 \
  --bare-batches 1 1024 8192 --largest-first --compile-workers 4 --compile-budget-s $((LIMIT / 2)) \
  --target-s 0.3 --min-steps 10 --steps 200 --repeats 3 --time-budget-s $((LIMIT - 20)) \
  --out $OUT/bench_env_h100_small.json 2>&1 | grep -v warp | tail -30
