#!/bin/bash
# One device call: what XLA:GPU flags do to a campaign DDPG unit's train chunks. Processes, each with
# its own fresh compilation cache, compile the unit's programs at once (16 CPU cores):
#   default    XLA's default flags: compile only (how long the cold compile takes: about 6 min on the
#              H200, GEMM autotuning the cause); left out unless DEFAULT_LIMIT_S > 1;
#   shipped    the options every campaign program compiles with on a GPU
#              (lepjax.runtime.programs.GPU_COMPILER_OPTIONS: GEMM autotuning and Triton GEMMs off):
#              compile, then init and RUN_CHUNKS train chunks, then PAIR_CHUNKS chunks in each of two
#              threads at once (two units side by side; 0, the default: measured, a pair gains nothing);
#   whilecmd   shipped plus while loops and conditionals in CUDA graphs (XLA's default command
#              buffers leave them out; with them in, the env step alone gained 12 % at B = 32 on the
#              H200, docs/design-notes.md; on the Lillicrap unit's chunk 2 %: this times a 64-64 one).
# The chunk runs take turns (bench_compile.py --wait-for): shipped's after default has finished,
# whilecmd's after shipped's, so no chunk shares the GPU with another process's work. Rows (JSON
# lines) come back as $OUT/<name>.jsonl, each process's stderr tail as $OUT/<name>.err.tail.
#
#   run(carry=[".whl"], timeout_s=600): PRESET=paper3 bash experiments/device/compile_flags.sh more_noise.3
#
# Environment: PRESET (default paper), RUN_CHUNKS (default 3), PAIR_CHUNKS (default 0), LIMIT_S (seconds
# each process may take, default 540), DEFAULT_LIMIT_S (the default-flags compile's seconds, default 1:
# left out; past it the answer is "longer", and the chunk runs may start), CACHE_shipped (an empty
# folder for shipped's compilation cache, to be packed by `campaign.sh cache` for the next machine:
# its options are the worker's).
UNIT=${1:-noise.0}; PRESET=${PRESET:-paper}; RUN_CHUNKS=${RUN_CHUNKS:-3}; PAIR_CHUNKS=${PAIR_CHUNKS:-0}; LIMIT_S=${LIMIT_S:-540}
DEFAULT_LIMIT_S=${DEFAULT_LIMIT_S:-1}; OUT=${OUT:?the folder whose files come back}
source experiments/device/gpu_env.sh  # the carried wheels, the GPU's name
CMD_TYPES=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,DYNAMIC_SLICE_FUSION  # XLA's default command buffers
TURN=$(mktemp -d)  # <name>.done once a process has finished
bench() {  # name, seconds, XLA_FLAGS, extra arguments; CACHE_<name> a cache folder to use instead of a fresh one
  local cache=CACHE_$1; cache=${!cache:-$(mktemp -d)}
  XLA_FLAGS=$3 LEPJAX_CACHE_DIR=$cache timeout "$2" \
    python3 experiments/bench/bench_compile.py --preset "$PRESET" --units "$UNIT" "${@:4}" 2> "$OUT/$1.err" \
    | tee "$OUT/$1.jsonl"
  touch "$TURN/$1.done"
  grep -v -i warn "$OUT/$1.err" | tail -20 > "$OUT/$1.err.tail" && rm "$OUT/$1.err"
}
T0=$(date +%s)
if [ "$DEFAULT_LIMIT_S" -gt 1 ]; then bench default "$DEFAULT_LIMIT_S" "" --xla-defaults & else touch "$TURN/default.done"; fi
bench shipped "$LIMIT_S" "" --run "$RUN_CHUNKS" --pair "$PAIR_CHUNKS" --wait-for "$TURN/default.done" &
bench whilecmd "$LIMIT_S" "--xla_gpu_enable_command_buffer=$CMD_TYPES,WHILE,CONDITIONAL" \
  --run "$RUN_CHUNKS" --wait-for "$TURN/default.done" "$TURN/shipped.done" &
wait
echo "call $(( $(date +%s) - T0 )) s"
