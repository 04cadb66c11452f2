#!/bin/bash
# The measurements a campaign window runs beside its worker (campaign.sh start's PROBE), while the
# worker is still compiling its first unit and the GPU is idle or nearly so; everything goes to stdout,
# which campaign.sh brings back as $OUT/probe.log with every call:
#   1. the shipped env's control step at large batch (probe_physics.py, force:contact; BATCHES), beside
#      the worker: the cost model's affine env step (GPU_COST["env_floor_s"], ["env_s_per_ctrl"], fitted
#      alone on an H200) sets how many lanes a new campaign's unit may hold;
#   2. the GPU's kernels per env step and per gradient step of a noise and an LEP unit's train chunk
#      (profile_iteration.py --compile-only; compiling only, on the host);
#   3. an LEP unit's four LEPs (paper sizes) trained one program per h against all in one program
#      (bench_lep_fit.py, LEP_FIT_STEPS Adam steps each): the ratio the cost model assumes (about the
#      longest h's time for all four) before an LEP unit measures it.
# XLA_FLAGS come from the caller (the worker's). With --xla_gpu_autotune_level=0 the worker's compile
# should leave the GPU idle (no candidate kernels timed on it); with the default flags step 1 may share
# the GPU with autotuning, and its rows say which flags were set.
#
#   PROBE='bash experiments/device/probe_beside_worker.sh' bash experiments/device/campaign.sh start ...
#
# Environment: BATCHES (step 1, default "6400 12800 25600"; set empty to leave it out), CASES (step 2,
# default "ddpg:400:16:101 lep:320:16:1"; empty: left out), KERNELS_JSON (where step 2's JSON goes
# too), TAG (step 1's rows, default beside-worker), LEP_FIT_STEPS (step 3, default 2000; empty: left out).
BATCHES=${BATCHES-6400 12800 25600}; CASES=${CASES-ddpg:400:16:101 lep:320:16:1}; LEP_FIT_STEPS=${LEP_FIT_STEPS-2000}
T0=$(date +%s)
J=$(mktemp -d)
[ -n "$BATCHES" ] && { LEPJAX_CACHE_DIR=$(mktemp -d) timeout 200 python3 experiments/bench/probe_physics.py --variants base \
  --tasks force:contact --batches $BATCHES --target-s 0.5 --repeats 3 --tag "${TAG:-beside-worker}" --out "$J/env.json" 2>&1 \
  | grep -v -i "warn\|import warp\|mujoco_warp"
cat "$J/env.json"
echo "env probe done at $(( $(date +%s) - T0 )) s"; }
[ -n "$CASES" ] && { LEPJAX_CACHE_DIR=$(mktemp -d) python3 experiments/bench/profile_iteration.py --compile-only --cases $CASES \
  --out "$J/kernels.json" 2>&1 | grep -v -i warn
cat "$J/kernels.json"; [ -n "$KERNELS_JSON" ] && cp "$J/kernels.json" "$KERNELS_JSON"
echo "kernel counts done at $(( $(date +%s) - T0 )) s"; }
[ -n "$LEP_FIT_STEPS" ] && { timeout 300 python3 experiments/bench/bench_lep_fit.py --steps "$LEP_FIT_STEPS" \
  --eval-every 500 2>&1 | grep -v -i warn
echo "LEP fit done at $(( $(date +%s) - T0 )) s"; }
