#!/usr/bin/env bash
# Host-side added latency of the rig link over a pseudo-terminal, at 1 kHz and 4 kHz, with
# the other core kept busy: `endobridge-sim` plays the wall-push scenario (6 s) on a pty,
# `endobridge rig` serves it. Prints a markdown table for docs/PERFORMANCE.md.
#   bash benches/rig_latency.sh [BIN_DIR]
# BIN_DIR (default target/release, built first) lets the same script measure another build.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-target/release}
[ "$bin" != target/release ] || cargo build --release -q -p endobridge -p endobridge-sim
link=$(mktemp -u /tmp/endobridge-rig.XXXX)
echo "| rate | samples answered | lost frames | host added latency p50 / p99 / max (µs) | simulator round trip p50 / p99 / max (µs) |"
echo "|---:|---:|---:|---|---|"
for rate in 1000 4000; do
  # a busy loop on the other core (the link itself is left to the scheduler)
  ( taskset -c 1 bash -c 'end=$((SECONDS+9)); while [ $SECONDS -lt $end ]; do :; done' ) &
  burner=$!
  "$bin/endobridge-sim" play wall-push --pty --link "$link" --rate "$rate" --start-delay-ms 800 > /tmp/sim.$$ 2>&1 &
  sim=$!
  sleep 0.3
  "$bin/endobridge" rig --serial "$link" --seconds 7.8 > /tmp/rig.$$ 2>/dev/null
  wait "$sim" || true
  kill "$burner" 2>/dev/null || true
  wait "$burner" 2>/dev/null || true
  host=$(grep "^host latency" /tmp/rig.$$ | sed -E 's/.*answers: p50 ([0-9]+) µs, p99 ([0-9]+) µs, max ([0-9]+) µs/\1 \/ \2 \/ \3/')
  answered=$(grep "^host latency" /tmp/rig.$$ | sed -E 's/host latency ([0-9]+) answers.*/\1/')
  played=$(grep "^played" /tmp/sim.$$ | sed -E 's/.*\(([0-9]+) samples.*/\1/')
  rtt=$(grep "^latency" /tmp/sim.$$ | sed -E 's/.*answers: p50 ([0-9]+) µs, p99 ([0-9]+) µs, max ([0-9]+) µs/\1 \/ \2 \/ \3/')
  echo "| ${rate} Hz | ${answered} of ${played} | $((played - answered)) | ${host} | ${rtt} |"
done
rm -f /tmp/sim.$$ /tmp/rig.$$
# the physical floor: a RigSample is 42 bytes on the wire (16 header + 20 payload + 4 CRC,
# +1 COBS, +1 delimiter), 10 bits per byte at 8N1
for baud in 115200 921600; do
  awk -v b=$baud 'BEGIN { printf "wire time of one RigSample at %d baud: %.0f µs\n", b, 42 * 10 / b * 1e6 }'
done
