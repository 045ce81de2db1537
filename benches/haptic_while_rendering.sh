#!/usr/bin/env bash
# The haptic path's round trip while the daemon renders (issue 12 §2, §3, §4): `endobridge run`
# on the 100k phantom answers the simulator at 1 kHz over a pseudo-terminal (a 20 s session
# in and out of the oesophagus, touching the wall), the rig's stand-in at real-time priority
# where allowed (it has a microcontroller to itself on a real rig), in four configurations:
#   auto             [service] render = "auto" (the default): no window, so no frame is drawn
#   headless, shared render = true, [rig] own_cpu = false: frames nobody sees, on every CPU
#   headless, own    render = true, own_cpu = true: the rig thread alone on the last CPU
#   headless, own+rt the same with the rig thread at SCHED_FIFO (where allowed)
# and prints a Markdown table: the simulator's round trip, the daemon's host latency, its
# stale events (the daemon stops before the scenario ends, so every one is spurious), frames
# rendered and their motion to photon (pose published → frame read back). Issue 23 §4: the
# two headless rows with and without the rig's own CPU are the two choices, in one run.
#   bash benches/haptic_while_rendering.sh [seconds] [triangles]
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-20}
tri=${2:-100000}
bin=target/release
. benches/common/session.sh
bench_build
bench_work hwr
bench_long_scenario "$secs"
bench_bake "$tri"
bench_sim_priority
echo "| daemon ($tri triangles) | frames rendered | motion to photon p50 / p99 (ms) | rig round trip p50 / p99 / max (µs) | host latency p50 / p99 / max (µs) | stale events | rig thread |"
echo "|---|---:|---|---|---|---:|---|"
for conf in "auto|\"auto\"|true|50" "headless, shared|true|false|0" "headless, own CPU|true|true|0" "headless, own CPU, SCHED_FIFO|true|true|50"; do
  IFS='|' read -r name render own prio <<< "$conf"
  bench_config "own_cpu = $own
realtime_priority = $prio" "render = $render"
  bench_session $((secs + 2))
  frames=$(bench_frames)
  m2p=$(grep "^metrics: frames" "$work/run" | grep -o "p50 [0-9]* µs, p99 [0-9]* µs" | sed -E 's/p50 ([0-9]+) µs, p99 ([0-9]+) µs/\1 \2/' | awk '{printf "%.1f / %.1f", $1/1000, $2/1000}' || true)
  rtt=$(bench_latency "$work/sim" "^latency")
  host=$(bench_latency "$work/run" "^metrics: host latency")
  thread=$( (grep -o "SCHED_FIFO [0-9]*\|on CPU [0-9]* of its own" "$work/run.err" || true) | sort -u | paste -sd, - | sed 's/,/, /g')
  stale=$(grep -o "[0-9]* stale events" "$work/run" | head -1 | cut -d' ' -f1)
  echo "| $name | ${frames:-?} | ${m2p:--} | ${rtt:-?} | ${host:-?} | ${stale:-?} | ${thread:-normal priority, any CPU} |"
done
