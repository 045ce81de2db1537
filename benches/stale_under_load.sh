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
[ -n "${NO_BUILD:-}" ] || [ "$bin" != target/release ] || cargo build --release -q -p endobridge -p endobridge-sim
work=$(mktemp -d /tmp/endobridge-stale.XXXX)
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$work"' EXIT
cat > "$work/endobridge.toml" <<TOML
[scene]
source = "phantom"
cache = "$work/phantom.ebscene"
triangles = 100000
[rig]
device = "$work/rig"
[service]
render = true
TOML
cat > "$work/long.toml" <<TOML
name = "long"
description = "in and out of the oesophagus for a minute, touching the wall"
rate_hz = 1000
[[key]]
t_s = 0.0
insertion_counts = 8000
[[key]]
t_s = $((secs / 2))
insertion_counts = 13500
knob_lr_counts = 1745
[[key]]
t_s = $secs
insertion_counts = 8000
TOML
"$bin/endobridge" bake phantom --triangles 100000 --out "$work/phantom.ebscene" > /dev/null
rt=""
# SIM_RT=0: the simulator at normal priority too (a starved rig stand-in: its own pauses
# then look like a silent device)
if [ "${SIM_RT:-1}" != 0 ] && chrt -f 60 true 2>/dev/null; then rt="chrt -f 60"; fi
for i in 1 2; do
  ( end=$((SECONDS + secs + 15)); while [ $SECONDS -lt $end ]; do :; done ) &
done
$rt "$bin/endobridge-sim" play "$work/long.toml" --pty --link "$work/rig" --start-delay-ms 4000 > "$work/sim" 2>&1 &
sim=$!
WGPU_BACKEND=${WGPU_BACKEND:-vulkan} "$bin/endobridge" run --config "$work/endobridge.toml" --seconds $((secs + 2)) > "$work/run" 2> "$work/run.err" || true
wait "$sim" || true
stale=$(grep -o "[0-9]* stale events" "$work/run" | head -1 | cut -d' ' -f1)
frames=$(grep "^metrics: frames" "$work/run" | sed -E 's/metrics: frames ([0-9]+) rendered \(([0-9.]+)\/s\).*/\1 (\2\/s)/')
rtt=$(grep "^latency" "$work/sim" | sed -E 's/.*answers: p50 ([0-9]+) µs, p99 ([0-9]+) µs, max ([0-9]+) µs/\1 \/ \2 \/ \3/')
host=$(grep "^metrics: host latency" "$work/run" | sed -E 's/.*answers: p50 ([0-9]+) µs, p99 ([0-9]+) µs, max ([0-9]+) µs/\1 \/ \2 \/ \3/')
rtprio=$(grep -o "SCHED_FIFO [0-9]*" "$work/run.err" | head -1 || true)
echo "| build | simulator | seconds | stale events | frames rendered | rig round trip p50 / p99 / max (µs) | host latency p50 / p99 / max (µs) | rig thread |"
echo "|---|---|---:|---:|---:|---|---|---|"
echo "| $bin | ${rt:-normal priority} | $secs | ${stale:-?} | ${frames:-?} | ${rtt:-?} | ${host:-?} | ${rtprio:-normal priority} |"
