#!/usr/bin/env bash
# End-to-end host latency of the daemon (`endobridge run`) on the 1M-triangle phantom over a
# pseudo-terminal, at 1 kHz and 4 kHz, with the other core kept busy: `endobridge-sim` plays
# the wall-push scenario (6 s: in contact most of the time), the daemon answers every sample
# through the whole haptic path. Prints a markdown table for docs/PERFORMANCE.md.
#   bash benches/daemon_latency.sh [triangles]
set -euo pipefail
cd "$(dirname "$0")/.."
tri=${1:-1000000}
cargo build --release -q -p endobridge -p endobridge-sim
bin=target/release
work=$(mktemp -d /tmp/endobridge-lat.XXXX)
trap 'rm -rf "$work"' EXIT
cat > "$work/endobridge.toml" <<TOML
[scene]
source = "phantom"
cache = "$work/phantom.ebscene"
triangles = $tri
[rig]
device = "$work/rig"
TOML
"$bin/endobridge" bake phantom --triangles "$tri" --out "$work/phantom.ebscene" > /dev/null
echo "| rate | samples answered | in contact | host latency p50 / p99 / max (µs) | simulator round trip p50 / p99 / max (µs) |"
echo "|---:|---:|---:|---|---|"
for rate in 1000 4000; do
  ( taskset -c 1 bash -c 'end=$((SECONDS+11)); while [ $SECONDS -lt $end ]; do :; done' ) &
  burner=$!
  "$bin/endobridge-sim" play wall-push --pty --link "$work/rig" --rate "$rate" --start-delay-ms 2500 > "$work/sim" 2>&1 &
  sim=$!
  "$bin/endobridge" run --config "$work/endobridge.toml" --seconds 9.5 > "$work/run" 2> "$work/run.err"
  wait "$sim" || true
  kill "$burner" 2>/dev/null || true
  wait "$burner" 2>/dev/null || true
  host=$(grep "^metrics: host latency" "$work/run" | sed -E 's/.*answers: p50 ([0-9]+) µs, p99 ([0-9]+) µs, max ([0-9]+) µs/\1 \/ \2 \/ \3/')
  answered=$(grep "^metrics: host latency" "$work/run" | sed -E 's/.*latency ([0-9]+) answers.*/\1/')
  contact=$(grep "^metrics: contacts" "$work/run" | sed -E 's/metrics: contacts ([0-9]+) samples.*/\1/')
  played=$(grep "^played" "$work/sim" | sed -E 's/.*\(([0-9]+) samples.*/\1/')
  rtt=$(grep "^latency" "$work/sim" | sed -E 's/.*answers: p50 ([0-9]+) µs, p99 ([0-9]+) µs, max ([0-9]+) µs/\1 \/ \2 \/ \3/')
  echo "| ${rate} Hz | ${answered} of ${played} | ${contact} | ${host} | ${rtt} |"
done
