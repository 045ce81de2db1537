#!/usr/bin/env bash
# What the live Foxglove server costs (issue 24 §2): the daemon plays the simulator's `tour`
# over a pseudo-terminal (1 kHz) for 13 s, rendering the 100k phantom headless at 640×512 (the
# rig thread on its own CPU at SCHED_FIFO where allowed), recorded, the Foxglove channels at
# 30 Hz and the camera at 10 Hz, four ways in one run: without `[foxglove] listen`, listening
# with no client, with one client subscribed to every channel and reading
# (examples/foxglove_client.rs), and with that client and a second that subscribes to every
# channel and then never reads. Prints a Markdown table: the haptic path's host latency,
# stale events (every one spurious), frames presented, the CPU of the server's thread
# (endobridge-ws) and of the recorder's thread that feeds it, and what the reading client got.
#   bash benches/foxglove_live.sh [triangles]
set -euo pipefail
cd "$(dirname "$0")/.."
tri=${1:-100000}
. benches/common/session.sh
bench_build
[ -n "${NO_BUILD:-}" ] || cargo build --release -q --example foxglove_client
client=target/release/examples/foxglove_client
bench_work foxglove-live
bench_bake "$tri"
bench_sim_priority
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
# CPU seconds of the daemon's thread named $2 (its comm, 15 characters at most) in process $1
thread_cpu() {
  local t total=0
  for t in /proc/"$1"/task/*; do
    if [ "$(cat "$t/comm" 2>/dev/null)" = "$2" ]; then
      total=$((total + $(awk '{print $14 + $15}' "$t/stat")))
    fi
  done
  awk -v t="$total" -v hz="$(getconf CLK_TCK)" 'BEGIN {printf "%.2f", t / hz}'
}
echo "| live server | host latency p50 / p99 / max (µs) | stale events | frames presented | endobridge-ws CPU | recorder CPU | the reading client received |"
echo "|---|---|---:|---:|---:|---:|---|"
for mode in off none one stalled; do
  rm -rf "$work/rec"
  bench_config "realtime_priority = 50
own_cpu = true" "render = true
frame_hz = 60
record_dir = \"$work/rec\"
report = false
foxglove_hz = 30.0
foxglove_camera_hz = 10.0"
  [ "$mode" = off ] || printf '[foxglove]\nlisten = "%s"\n' "$port" >> "$work/endobridge.toml"
  $rt "$bin/endobridge-sim" play tour --pty --link "$work/rig" --start-delay-ms 4000 > "$work/sim" 2>&1 &
  sim=$!
  WGPU_BACKEND=${WGPU_BACKEND:-vulkan} "$bin/endobridge" run --config "$work/endobridge.toml" --seconds "$tour_s" > "$work/run" 2> "$work/run.err" &
  daemon=$!
  got="—"
  if [ "$mode" = one ] || [ "$mode" = stalled ]; then
    "$client" "$port" --seconds $((tour_s - 3)) > "$work/client" 2>&1 &
    reader=$!
  fi
  if [ "$mode" = stalled ]; then
    "$client" "$port" --seconds $((tour_s - 2)) --stall > "$work/stalled" 2>&1 &
  fi
  sleep $((tour_s - 1))
  ws=$(thread_cpu "$daemon" endobridge-ws)
  recorder=$(thread_cpu "$daemon" endobridge-reco)
  wait "$daemon" || true
  wait || true
  if [ -f "$work/client" ] && [ "$mode" != off ] && [ "$mode" != none ]; then
    got=$(grep -o "received [0-9]* messages, [0-9.]* MB" "$work/client" || echo "?")
  fi
  host=$(bench_latency "$work/run" "^metrics: host latency")
  stale=$(grep -o "[0-9]* stale events" "$work/run" | head -1 | cut -d' ' -f1)
  frames=$(grep "^metrics: frames" "$work/run" | sed -E 's/metrics: frames ([0-9]+) rendered \(([0-9.]+)\/s\).*/\2/' || true)
  echo "| $mode | ${host:-?} | ${stale:-?} | ${frames:-?}/s | ${ws} s | ${recorder} s | $got |"
  rm -f "$work/client" "$work/stalled"
done
