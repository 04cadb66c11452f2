#!/bin/bash
# One device call for a window too short for a campaign unit (under about 700 s of device time): the
# measurements that decide how to cut the `paper` plan (docs/campaign.md), in one call of <= 580 s.
#   1. the shipped env's control step at large batch (probe_physics.py, force:contact, alone on the GPU):
#      the cost model's affine env step (GPU_COST["env_floor_s"], ["env_s_per_ctrl"]) sets how many lanes
#      a new campaign's units hold (a folder keeps the split it recorded: campaign.frozen);
#   2. compile_flags.sh on UNIT: its cold compile with the shipped GPU options, then its train chunks
#      with them, with and without while loops in CUDA graphs (and, with DEFAULT_LIMIT_S, the cold
#      compile with XLA's defaults; with PAIR_CHUNKS, two chunks side by side);
#   3. beside 2, the GPU's kernels per env step and per gradient step (profile_iteration.py
#      --compile-only, autotuning off).
# Steps 1 and 3 are probe_beside_worker.sh's, which a campaign window runs beside its worker.
# Files come back under $OUT (7, of the 8 a call may return): probe_large.log (its rows as JSON),
# compile_flags' <name>.jsonl, their stderr tails in err_tails.log, kernels.json, kernels.log. The
# probe's LEP fit (its step 3) is left out: too long for this window; an LEP unit records it.
#
#   run(carry=[".whl"], timeout_s=600): bash experiments/device/measure_window.sh noise.0
#   run(timeout_s=60):                  bash experiments/device/campaign.sh cache experiments/results/paper
# (the second at once, on the warm machine: shipped compiled the unit's programs into .jax_cache with
# the worker's options; keep the parts in .gpu_cache/ for the next start)
#
# Environment: CALL_LIMIT_S (the whole call, default 580), BATCHES (step 1, default "6400 12800 25600";
# empty: step 1 left out, for a window too short for it),
# DEFAULT_LIMIT_S (the default-flags compile's seconds, default 1: left out, it is known to take about
# 6 min), RUN_CHUNKS, PAIR_CHUNKS (compile_flags.sh's).
UNIT=${1:-noise.0}; CALL_LIMIT_S=${CALL_LIMIT_S:-580}; BATCHES=${BATCHES-6400 12800 25600}
OUT=${OUT:?the folder whose files come back}
T0=$(date +%s)
left() { echo $(( CALL_LIMIT_S - ($(date +%s) - T0) - ${1:-0} )); }
source experiments/device/gpu_env.sh  # the carried wheels, the GPU's name
[ -n "$BATCHES" ] && { BATCHES="$BATCHES" CASES= LEP_FIT_STEPS= TAG=alone bash experiments/device/probe_beside_worker.sh \
  > "$OUT/probe_large.log" 2>&1; tail -4 "$OUT/probe_large.log"; }  # 1, alone on the GPU
(BATCHES= LEP_FIT_STEPS= KERNELS_JSON="$OUT/kernels.json" XLA_FLAGS=--xla_gpu_autotune_level=0 timeout "$(left 20)" \
  bash experiments/device/probe_beside_worker.sh > "$OUT/kernels.log" 2>&1) &  # 3
KEEP=${LEPJAX_CACHE_DIR:-$PWD/.jax_cache}  # shipped's programs are the worker's: keep them (cold: only if empty)
[ -z "$(ls -A "$KEEP" 2>/dev/null)" ] && mkdir -p "$KEEP" && export CACHE_shipped=$KEEP
LIMIT_S=$(left 10) bash experiments/device/compile_flags.sh "$UNIT"
wait
for f in "$OUT"/*.err.tail; do echo "== $(basename "$f")"; cat "$f"; done > "$OUT/err_tails.log" && rm -f "$OUT"/*.err.tail  # 8 files come back
echo "call $(( $(date +%s) - T0 )) s"
