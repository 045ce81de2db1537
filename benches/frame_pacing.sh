#!/usr/bin/env bash
# Frame pacing on this machine (issue 23 §1, §2): the daemon plays the simulator's `tour` over a
# pseudo-terminal (1 kHz) and renders headless, as the shipped systemd/endobridge.toml does
# (the 1M phantom, 640×512 at 60 Hz, the rig thread on its own CPU at SCHED_FIFO where allowed),
# and at 1280×1024 and 120 Hz, each with dynamic resolution off and on (`[service]
# dynamic_resolution`, `min_render_scale`), one after the other in one run. Prints a Markdown
# table: frames presented a second, motion to photon p50 / p99 (the rig sample's arrival → its
# frame read back), the frame's own time, the internal size's range, the haptic path's host
# latency and its stale events (every one spurious: the daemon stops before the tour ends).
# Each session is recorded; the frames' trace (`/render/frame`) of the dynamic runs is drawn
# (`cargo run --release --example frame_trace`) as docs/frame_pacing_WxH_HZhz.png (PLOTS=DIR for
# another folder; KEEP_CSV=1 copies the trace's CSV there too): the internal size, the frame
# time and motion to photon over the tour.
#   bash benches/frame_pacing.sh [triangles] [min_render_scale]
set -euo pipefail
cd "$(dirname "$0")/.."
tri=${1:-1000000}
min_scale=${2:-0.25}
plots=${PLOTS:-docs}
. benches/common/session.sh
bench_build
[ -n "${NO_BUILD:-}" ] || cargo build --release -q --example frame_trace
bench_work pacing
trap 'kill $(jobs -p) 2>/dev/null || true; [ -n "${KEEP:-}" ] || rm -rf "$work"' EXIT
bench_bake "$tri"
bench_sim_priority
mkdir -p "$plots"
echo "| output ($tri triangles) | dynamic resolution | frames presented | motion to photon p50 / p99 (ms) | frame time p50 / p99 (ms) | internal size | host latency p50 / p99 / max (µs) | stale events |"
echo "|---|---|---:|---|---|---|---|---:|"
steps=()
# W|H|frame_hz|dynamic; the last row a rate this machine can hold at a smaller size, where the
# controller moves inside its range (CONFIGS="..." for others)
read -r -a configs <<< "${CONFIGS:-640|512|60|false 640|512|60|true 1280|1024|120|false 1280|1024|120|true 640|512|10|true}"
for conf in "${configs[@]}"; do
  IFS='|' read -r w h hz dynamic <<< "$conf"
  rm -rf "$work/rec"
  bench_config "realtime_priority = 50
own_cpu = true" "render = true
render_width = $w
render_height = $h
frame_hz = $hz
dynamic_resolution = $dynamic
min_render_scale = $min_scale
record_dir = \"$work/rec\"
report = false"
  $rt "$bin/endobridge-sim" play tour --pty --link "$work/rig" --start-delay-ms 4000 > "$work/sim" 2>&1 &
  WGPU_BACKEND=${WGPU_BACKEND:-vulkan} "$bin/endobridge" run --config "$work/endobridge.toml" --seconds "$tour_s" > "$work/run" 2> "$work/run.err" || true
  wait || true
  frames=$(grep "^metrics: frames" "$work/run" | sed -E 's/metrics: frames ([0-9]+) rendered \(([0-9.]+)\/s\).*/\2/' || true)
  m2p=$(grep "^metrics: frames" "$work/run" | grep -o "p50 [0-9]* µs, p99 [0-9]* µs" | sed -E 's/p50 ([0-9]+) µs, p99 ([0-9]+) µs/\1 \2/' | awk '{printf "%.1f / %.1f", $1/1000, $2/1000}' || true)
  ft=$(grep "^metrics: frame time" "$work/run" | grep -o "p50 [0-9]* µs, p99 [0-9]* µs" | sed -E 's/p50 ([0-9]+) µs, p99 ([0-9]+) µs/\1 \2/' | awk '{printf "%.1f / %.1f", $1/1000, $2/1000}' || true)
  host=$(bench_latency "$work/run" "^metrics: host latency")
  stale=$(grep -o "[0-9]* stale events" "$work/run" | head -1 | cut -d' ' -f1)
  size="$w×$h"
  if [ "$dynamic" = true ]; then
    rec=$(ls "$work"/rec/*.mcap 2> /dev/null | head -1 || true)
    if [ -n "$rec" ]; then
      size=$("$bin/examples/frame_trace" "$rec" "$work/frame_pacing_${w}x${h}_${hz}hz" "$w×$h output, $hz Hz, $tri triangles" 2> /dev/null | tail -1)
      cp "$work/frame_pacing_${w}x${h}_${hz}hz.png" "$plots/" 2> /dev/null || true
      [ -z "${KEEP_CSV:-}" ] || cp "$work/frame_pacing_${w}x${h}_${hz}hz.csv" "$plots/"
    fi
  fi
  steps+=("$w×$h, dynamic $dynamic: $(grep "^metrics: frame CPU" "$work/run" | sed 's/^metrics: //' || true)")
  echo "| $w×$h, $hz Hz | $dynamic | ${frames:-?}/s | ${m2p:--} | ${ft:--} | ${size:-?} | ${host:-?} | ${stale:-?} |"
done
echo
echo "The frame thread's CPU per frame, by step:"
for l in "${steps[@]}"; do echo "- $l"; done
