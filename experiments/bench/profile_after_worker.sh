#!/bin/bash
# A PROBE for `campaign.sh start` (docs/campaign.md): where a DDPG iteration spends its time on the GPU,
# measured on the machine that trains the window's units, once they are done. It compiles the
# profile's programs beside the worker (profile_iteration.py --compile-only), waits for the worker to
# exit, then times and traces them on the idle GPU, finding them in its compilation cache. Its files
# come back with every call as $OUT/probe_kernels.json and $OUT/probe_profile.json; collect with
# PROBE_WAIT=1 waits for it. LIMIT_S (default 300): the seconds the timed profile may run.
#   PROBE="bash experiments/bench/profile_after_worker.sh --cases ddpg:364:16:1 ddpg:364:16:101 --cycles 1 --replay 200000"
: "${WORKER_PID_FILE:?set by campaign.sh start}" "${PROBE_OUT:?set by campaign.sh start}"
export LEPJAX_CACHE_DIR=${PROFILE_CACHE_DIR:-/tmp/jc}
LIMIT_S=${LIMIT_S:-300}
python3 experiments/bench/profile_iteration.py --compile-only --out "$PROBE_OUT/kernels.json" "$@" 2>&1 | grep -v -i warp
while kill -0 "$(cat "$WORKER_PID_FILE")" 2>/dev/null; do sleep 5; done
echo "worker exited: timing and tracing"
timeout "$LIMIT_S" python3 experiments/bench/profile_iteration.py --time-budget-s $((LIMIT_S - 40)) --trace \
  --out "$PROBE_OUT/profile.json" "$@" 2>&1 | grep -v -i warp | tail -40
