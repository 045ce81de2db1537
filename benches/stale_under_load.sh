#!/usr/bin/env bash
# Spurious stale events and the rig's round trip under load (issue 10): the daemon answers a
# clean 60 s session at 1 kHz over a pseudo-terminal with both cores busy (two busy loops at
# normal priority) and its renderer on (lavapipe without a GPU). The device never pauses (and
# the daemon stops 2 s before the scenario ends), so every stale event is spurious. The simulator stands in for the rig's firmware, which runs on
# its own microcontroller: it gets real-time priority too (chrt) where allowed.
#   bash benches/stale_under_load.sh [seconds] [BIN_DIR]
# BIN_DIR (default target/release) lets the same script measure another build (the "before").
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
bin=${2:-target/release}
. benches/common/session.sh
bench_build
bench_work stale
bench_config "" "render = true"
bench_long_scenario "$secs"
bench_bake 100000
# SIM_RT=0: the simulator at normal priority too (a starved rig stand-in: its own pauses
# then look like a silent device)
bench_sim_priority
for i in 1 2; do
  ( end=$((SECONDS + secs + 15)); while [ $SECONDS -lt $end ]; do :; done ) &
done
bench_session $((secs + 2))
stale=$(grep -o "[0-9]* stale events" "$work/run" | head -1 | cut -d' ' -f1)
frames=$(bench_frames)
rtt=$(bench_latency "$work/sim" "^latency")
host=$(bench_latency "$work/run" "^metrics: host latency")
rtprio=$(grep -o "SCHED_FIFO [0-9]*" "$work/run.err" | head -1 || true)
echo "| build | simulator | seconds | stale events | frames rendered | rig round trip p50 / p99 / max (µs) | host latency p50 / p99 / max (µs) | rig thread |"
echo "|---|---|---:|---:|---:|---|---|---|"
echo "| $bin | ${rt:-normal priority} | $secs | ${stale:-?} | ${frames:-?} | ${rtt:-?} | ${host:-?} | ${rtprio:-normal priority} |"
