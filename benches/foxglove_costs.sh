#!/usr/bin/env bash
# What the Foxglove channels cost (issue 24): the daemon plays the simulator's `tour` over a
# pseudo-terminal (1 kHz) for 13 s, rendering the 100k phantom headless at 640×512 (the rig
# thread on its own CPU at SCHED_FIFO where allowed), recorded, with `[service] foxglove_hz`
# 0 and 30 and with the camera (`foxglove_camera_hz` 10) as well, one after the other in one
# run. Prints a Markdown table: the recording's size per minute, its Foxglove messages, the
# haptic path's host latency, stale events (every one spurious) and the frames presented.
# With PY=1 each recording is also read by the official Python reader (benches/foxglove_read.py,
# `pip install mcap mcap-protobuf-support`).
#   bash benches/foxglove_costs.sh [triangles]
set -euo pipefail
cd "$(dirname "$0")/.."
tri=${1:-100000}
. benches/common/session.sh
bench_build
bench_work foxglove
bench_bake "$tri"
bench_sim_priority
echo "| [service] | recording MB/min | Foxglove messages | host latency p50 / p99 / max (µs) | stale events | frames presented |"
echo "|---|---:|---:|---|---:|---:|"
for conf in "foxglove_hz = 0.0" "foxglove_hz = 30.0" "foxglove_hz = 30.0|foxglove_camera_hz = 10.0"; do
  rm -rf "$work/rec"
  keys=${conf//|/$'\n'}
  bench_config "realtime_priority = 50
own_cpu = true" "render = true
frame_hz = 60
record_dir = \"$work/rec\"
report = false
$keys"
  $rt "$bin/endobridge-sim" play tour --pty --link "$work/rig" --start-delay-ms 4000 > "$work/sim" 2>&1 &
  WGPU_BACKEND=${WGPU_BACKEND:-vulkan} "$bin/endobridge" run --config "$work/endobridge.toml" --seconds "$tour_s" > "$work/run" 2> "$work/run.err" || true
  wait || true
  rec=$(ls "$work"/rec/*.mcap | head -1)
  bytes=$(stat -c %s "$rec")
  up=$(grep -o "uptime [0-9.]* s" "$work/run" | head -1 | awk '{print $2}')
  mb=$(awk -v b="$bytes" -v s="${up:-$tour_s}" 'BEGIN {printf "%.1f", b / 1e6 * 60 / s}')
  fox=$(python3 -c '
import sys
from mcap.reader import make_reader
n = 0
with open(sys.argv[1], "rb") as f:
    for s, c, m in make_reader(f).iter_messages():
        n += c.message_encoding == "protobuf"
print(n)' "$rec" 2> /dev/null || echo "?")
  [ -z "${PY:-}" ] || python3 benches/foxglove_read.py "$rec" >&2
  host=$(bench_latency "$work/run" "^metrics: host latency")
  stale=$(grep -o "[0-9]* stale events" "$work/run" | head -1 | cut -d' ' -f1)
  frames=$(grep "^metrics: frames" "$work/run" | sed -E 's/metrics: frames ([0-9]+) rendered \(([0-9.]+)\/s\).*/\2/' || true)
  echo "| ${conf//|/, } | $mb | $fox | ${host:-?} | ${stale:-?} | ${frames:-?}/s |"
done
