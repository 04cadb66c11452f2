#!/bin/bash
# One device call: how long a paper DDPG unit's programs take to compile cold on the GPU with XLA's
# default flags and with GEMM autotuning off (--xla_gpu_autotune_level=0), and what autotuning off costs
# per train chunk. Both compile at once, each with a fresh compilation cache; the autotuning-off process
# then runs init and RUN_CHUNKS train chunks (while the default one may still be autotuning on the GPU:
# its first chunks can read slow). Rows (JSON lines, bench_compile.py) come back as $OUT/<flags>.jsonl.
#
#   run(carry=[".whl"], timeout_s=560): bash experiments/device/compile_flags.sh noise.0
#
# Environment: PRESET (default paper), RUN_CHUNKS (default 3), LIMIT_S (seconds each process may take, default 480).
UNIT=${1:-noise.0}; PRESET=${PRESET:-paper}; RUN_CHUNKS=${RUN_CHUNKS:-3}; LIMIT_S=${LIMIT_S:-480}; OUT=${OUT:?the folder whose files come back}
source experiments/device/gpu_env.sh  # the carried wheels, the GPU's name
bench() {  # name, XLA_FLAGS, extra arguments
  XLA_FLAGS=$2 LEPJAX_CACHE_DIR=$(mktemp -d) timeout "$LIMIT_S" \
    python3 experiments/bench/bench_compile.py --preset "$PRESET" --units "$UNIT" "${@:3}" 2> "$OUT/$1.err" \
    | tee "$OUT/$1.jsonl"
  grep -v -i warn "$OUT/$1.err" | tail -20 > "$OUT/$1.err.tail" && rm "$OUT/$1.err"
}
T0=$(date +%s)
bench autotune0 --xla_gpu_autotune_level=0 --run "$RUN_CHUNKS" &
bench default "" &
wait
echo "call $(( $(date +%s) - T0 )) s"
