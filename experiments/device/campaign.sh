#!/bin/bash
# One device call of a campaign (issue 14): run its ready units on the GPU and bring each finished unit
# back as $OUT/<unit>.tar.gz (at most 8 per call), to be unpacked into the results folder here and
# committed at once (experiments/device/unpack_units.sh).
#
#   run(carry=[".whl"], timeout_s=590): bash experiments/device/campaign.sh start experiments/results/paper paper 1500
#   run(timeout_s=590):                 bash experiments/device/campaign.sh collect experiments/results/paper
#   run(timeout_s=60):                  bash experiments/device/campaign.sh cache experiments/results/paper
#
# start: installs the carried mujoco / mujoco-mjx wheels, copies the committed results folder to runs/gpu/
# (ignored, so a later call's copy of the working tree leaves the worker's files alone), and starts
# `lepjax campaign run --keep-going` there as a detached process (setsid) with the budget BUDGET_S (a unit
# that fails does not stop the units that do not need it); collect: a later
# call on the same warm machine (within 30 s of the last) that waits for more units. Both poll for
# finished units until CALL_S seconds have passed or the worker has exited, then print its log's tail
# and the campaign status.
#
# The device machine's compilation cache does not outlive it, and a paper unit's DDPG program takes about
# 1-1.7 min to compile cold there with the shipped GPU options (BENCHMARKS.md "The campaign"; 6 min with
# XLA's defaults): `cache`, the last call on a warm machine, packs the
# cache as $OUT/gpu_cache.tgz.partNN (15 MiB each), to be kept here in .gpu_cache/ (ignored) and carried
# with the next session's start (carry=[".whl", ".gpu_cache"]; 64 MiB in all), which restores it.
#
# Environment: CALL_S (seconds a call polls, default 560), GPU_DIR (the worker's folder, default
# runs/gpu), GPU_CACHE (the carried cache parts, default .gpu_cache), SET (CampaignConfig overrides for
# --set, e.g. "figures=fig3"), ONLY (start: the units to run, in this order, e.g. "noise.0 noise.1
# lep1_ddpg": those whose programs the carried cache holds first, while the others compile ahead), PROBE
# (start: a shell command run detached beside the worker, e.g. a bench_compile.py timing; it sees
# WORKER_PID_FILE, to wait for the worker, and PROBE_OUT, a folder whose files come back as
# $OUT/probe_<name>: experiments/bench/profile_after_worker.sh), PROBE_WAIT (collect: 1 = also wait for
# the probe to exit), LEPJAX_CACHE_DIR (default .jax_cache). Every call brings back the probe's output
# so far as $OUT/probe.log and the worker's as $OUT/worker.log. tests/test_device_scripts.py runs
# start / collect / unpack on the CPU with the tiny preset.
MODE=${1:?start, collect or cache}; RESULTS=${2:?results folder}; PRESET=${3:-paper}; BUDGET=${4:-1500}
CALL_S=${CALL_S:-560}; GPU_DIR=${GPU_DIR:-runs/gpu}; GPU_CACHE=${GPU_CACHE:-.gpu_cache}; OUT=${OUT:?the folder whose files come back}
T0=$(date +%s)
WORK=$GPU_DIR/$(basename "$RESULTS"); LOG=$GPU_DIR/worker.log; SENT=$GPU_DIR/sent.txt; PID=$GPU_DIR/worker.pid
PROBE_LOG=$GPU_DIR/probe.log; PROBE_PID=$GPU_DIR/probe.pid; export WORKER_PID_FILE=$PID PROBE_OUT=$GPU_DIR/probe_out
SET_ARGS=(); [ -n "$SET" ] && SET_ARGS=(--set $SET)
ONLY_ARGS=(); [ -n "$ONLY" ] && ONLY_ARGS=(--only $ONLY)
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false LEPJAX_CACHE_DIR=${LEPJAX_CACHE_DIR:-$PWD/.jax_cache}
export PYTHONPATH=/tmp/site:$PWD  # as gpu_env.sh sets it (collect and cache install nothing)
if [ "$MODE" = start ]; then
  source experiments/device/gpu_env.sh  # the carried wheels, the GPU's name
  if ls "$GPU_CACHE"/gpu_cache.tgz.part* > /dev/null 2>&1; then  # programs compiled on an earlier machine
    mkdir -p "$LEPJAX_CACHE_DIR" && cat "$GPU_CACHE"/gpu_cache.tgz.part* | tar -xz -C "$LEPJAX_CACHE_DIR" \
      && echo "compilation cache restored: $(ls "$LEPJAX_CACHE_DIR" | wc -l) programs"
  fi
  mkdir -p "$RESULTS" "$WORK" && cp -rn "$RESULTS"/. "$WORK"/ && touch "$SENT"
  ls "$WORK/units" 2>/dev/null >> "$SENT"  # units that came with the results folder go back to nobody
  setsid nohup python3 -m lepjax.cli campaign run "$WORK" --preset "$PRESET" "${SET_ARGS[@]}" --budget-s "$BUDGET" "${ONLY_ARGS[@]}" --keep-going \
    > "$LOG" 2>&1 < /dev/null &
  echo $! > "$PID"
  echo "worker started: pid $(cat "$PID"), budget $BUDGET s"
  if [ -n "$PROBE" ]; then
    mkdir -p "$PROBE_OUT"
    setsid nohup bash -c "$PROBE" > "$PROBE_LOG" 2>&1 < /dev/null &
    echo $! > "$PROBE_PID"
    echo "probe started: pid $!"
  fi
fi
if [ "$MODE" = cache ]; then
  [ -d "$LEPJAX_CACHE_DIR" ] || { echo "no compilation cache at $LEPJAX_CACHE_DIR"; exit 1; }
  tar -cz -C "$LEPJAX_CACHE_DIR" . | split -b 15M -d - "$OUT/gpu_cache.tgz.part"
  echo "compilation cache: $(ls "$LEPJAX_CACHE_DIR" | wc -l) programs, $(du -ch "$OUT"/gpu_cache.tgz.part* | tail -1 | cut -f1)"
  exit 0
fi
pack() {  # every finished unit not sent yet -> $OUT/<unit>.tar.gz (8 files at most per call)
  rm -f "$OUT"/probe_*  # copied again below, after the units, which come first
  [ -e "$PROBE_LOG" ] && cp "$PROBE_LOG" "$OUT/probe.log"  # the probe's and the worker's output so far,
  [ -e "$LOG" ] && grep -v -i warn "$LOG" | tail -c 4M > "$OUT/worker.log"  # with every call
  local n=$(ls "$OUT" 2>/dev/null | wc -l)
  if [ -e "$WORK/campaign.json" ] && ! cmp -s "$WORK/campaign.json" "$GPU_DIR/campaign.sent.json" && [ "$n" -lt 8 ]; then
    # the configs it ran, again whenever the worker records another one (a new preset's, after the start)
    cp "$WORK/campaign.json" "$OUT/" && cp "$WORK/campaign.json" "$GPU_DIR/campaign.sent.json" && n=$((n + 1))
  fi
  for d in "$WORK"/units/*/; do
    u=$(basename "$d")
    [ -e "$d/record.json" ] || continue
    grep -qx "$u" "$SENT" && continue
    [ "$n" -ge 8 ] && return
    tar -czf "$OUT/$u.tar.gz" -C "$WORK/units" "$u" && echo "$u" >> "$SENT" && n=$((n + 1))
    echo "packed $u ($(du -h "$OUT/$u.tar.gz" | cut -f1))"
  done
  for f in "$PROBE_OUT"/*; do  # the probe's files as they are now, after the units (small: a profile's JSON)
    [ -f "$f" ] && [ "$n" -lt 8 ] && cp "$f" "$OUT/probe_$(basename "$f")" && n=$((n + 1))
  done
}
alive() { [ -e "$PID" ] && kill -0 "$(cat "$PID")" 2>/dev/null; }
probing() { [ -e "$PROBE_PID" ] && kill -0 "$(cat "$PROBE_PID")" 2>/dev/null; }
while [ $(( $(date +%s) - T0 )) -lt "$CALL_S" ]; do
  pack
  alive || { [ "$PROBE_WAIT" = 1 ] && probing; } || break
  sleep 10
done
pack
grep -v -i "warp" "$LOG" | tail -25
alive && echo "worker still running (pid $(cat "$PID")): call collect at once" || echo "worker finished"
[ -e "$PROBE_PID" ] && { probing && echo "probe still running (PROBE_WAIT=1 collect waits for it)" || echo "probe finished"; }
python3 -m lepjax.cli campaign status "$WORK" --preset "$PRESET" "${SET_ARGS[@]}" 2>&1 | grep -v -i warp | tail -30
echo "call $(( $(date +%s) - T0 )) s"
