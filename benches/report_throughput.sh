#!/usr/bin/env bash
# Assessment throughput (issue 14 §3): N simulated sessions (examples/sessions.rs: the
# simulator's scenarios, varied, written through the daemon's recorder), reported one
# stateless `endobridge report` process per recording by a batch runner (xargs -P, and GNU
# parallel where installed), then the summary table from the reports they wrote; and the
# same sessions in one process for comparison. Sessions per minute, measured.
#
#   benches/report_throughput.sh [N=100] [JOBS=2]
set -euo pipefail
n=${1:-100}
jobs=${2:-2}
cd "$(dirname "$0")/.."
cargo build --release --quiet --bin endobridge --example sessions
bin=$PWD/target/release/endobridge
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cat > "$work/report.toml" <<TOML
[scene]
source = "phantom"
cache = "$work/phantom.ebscene"
TOML
./target/release/examples/sessions "$n" "$work/sessions"
# the scene's cache, made once (every report process loads it)
"$bin" report --config "$work/report.toml" --out "$work/warm" "$work/sessions/session-0000-tour.mcap" > /dev/null
now() { date +%s.%N; }
rate() { python3 -c "import sys; n,t=int(sys.argv[1]),float(sys.argv[2]); print(f'{t:.1f} s, {n/t*60:.0f} sessions/min')" "$1" "$2"; }
cpus=$(nproc)
echo "$n sessions, $cpus CPUs, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
run() {
  local label=$1; shift
  rm -rf "$work/reports"
  local t0; t0=$(now)
  "$@"
  local t1; t1=$(now)
  local made; made=$(ls "$work/reports"/*.json 2>/dev/null | wc -l)
  [ "$made" -eq "$n" ] || { echo "$label: $made of $n reports" >&2; exit 1; }
  echo "| $label | $(rate "$n" "$(echo "$t1 - $t0" | bc -l)") |"
}
echo
echo "| runner | time, sessions per minute |"
echo "|---|---|"
for p in 1 "$jobs"; do
  run "xargs -P $p (one process a recording)" sh -c "ls '$work'/sessions/*.mcap | xargs -P $p -n 1 '$bin' report --config '$work/report.toml' --out '$work/reports' > /dev/null"
done
if command -v parallel > /dev/null; then
  run "GNU parallel -j $jobs" sh -c "ls '$work'/sessions/*.mcap | parallel -j $jobs '$bin' report --config '$work/report.toml' --out '$work/reports' {} > /dev/null"
else
  echo "| GNU parallel | not installed (apt-get install parallel) |"
fi
run "one process, every recording in turn" sh -c "'$bin' report --config '$work/report.toml' --out '$work/reports' '$work/sessions' --csv '$work/once.csv' > /dev/null"
# the summary of what the batch wrote: every report reused
t0=$(now)
"$bin" report --config "$work/report.toml" --out "$work/reports" "$work/sessions" --csv "$work/summary.csv" | tail -1
t1=$(now)
echo "summary of $n reports (reused, none assessed again): $(echo "$t1 - $t0" | bc -l | xargs printf '%.2f') s; $(($(wc -l < "$work/summary.csv") - 1)) rows"
