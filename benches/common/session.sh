# Shared set-up of the daemon benches (sourced, not run): the build, a work directory removed
# at exit, the phantom baked once, the scenario "long" (in and out of the oesophagus, touching
# the wall), the simulator's priority, one daemon session against the simulator over a
# pseudo-terminal, and the figures read from their outputs. Each function says what it needs.

# Where the binaries are (the release build unless a script names another) and the length of the
# simulator's `tour` scenario, s.
bin=${bin:-target/release}
tour_s=${tour_s:-13}

# Build the daemon and the simulator unless NO_BUILD is set or BIN is another build's.
bench_build() {
  [ -n "${NO_BUILD:-}" ] || [ "$bin" != target/release ] || cargo build --release -q -p endobridge -p endobridge-sim
}

# A fresh work directory in $work (prefix $1), removed with every background job at exit.
bench_work() {
  work=$(mktemp -d "/tmp/endobridge-$1.XXXX")
  trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$work"' EXIT
}

# The phantom of $1 triangles baked to $work/phantom.ebscene.
bench_bake() {
  "$bin/endobridge" bake phantom --triangles "$1" --out "$work/phantom.ebscene" > /dev/null
}

# The daemon's configuration $work/endobridge.toml: the baked phantom, the rig at $work/rig, and
# the [rig] and [service] keys given as $1 and $2 (each a TOML line or lines; "" for none); the
# phantom of $tri triangles (100000 unless set), as baked by bench_bake.
bench_config() {
  cat > "$work/endobridge.toml" <<TOML
[scene]
source = "phantom"
cache = "$work/phantom.ebscene"
triangles = ${tri:-100000}
[rig]
device = "$work/rig"
$1
[service]
$2
TOML
}

# The scenario $work/long.toml: $1 seconds at 1 kHz, in to the stomach and back, the knob
# turned against the wall half-way.
bench_long_scenario() {
  cat > "$work/long.toml" <<TOML
name = "long"
description = "in and out of the oesophagus, touching the wall"
rate_hz = 1000
[[key]]
t_s = 0.0
insertion_counts = 8000
[[key]]
t_s = $(($1 / 2))
insertion_counts = 13500
knob_lr_counts = 1745
[[key]]
t_s = $1
insertion_counts = 8000
TOML
}

# $rt: how the simulator is started: at real-time priority (chrt) where allowed, as the rig's
# firmware has a microcontroller to itself; SIM_RT=0 keeps it at normal priority.
bench_sim_priority() {
  rt=""
  if [ "${SIM_RT:-1}" != 0 ] && chrt -f 60 true 2>/dev/null; then rt="chrt -f 60"; fi
}

# One session: the simulator plays $work/long.toml into $work/rig, the daemon runs
# $work/endobridge.toml for $1 seconds; outputs in $work/{sim,run,run.err}.
bench_session() {
  $rt "$bin/endobridge-sim" play "$work/long.toml" --pty --link "$work/rig" --start-delay-ms 4000 > "$work/sim" 2>&1 &
  local sim=$!
  WGPU_BACKEND=${WGPU_BACKEND:-vulkan} "$bin/endobridge" run --config "$work/endobridge.toml" --seconds "$1" > "$work/run" 2> "$work/run.err" || true
  wait "$sim" || true
}

# "p50 / p99 / max" of the answers' latency a line of $2 (the simulator's `^latency`, the
# daemon's `^metrics: host latency`) gives in file $1.
bench_latency() {
  grep "$2" "$1" | sed -E 's/.*answers: p50 ([0-9]+) µs, p99 ([0-9]+) µs, max ([0-9]+) µs/\1 \/ \2 \/ \3/' || true
}

# "N (R/s)", the frames the daemon rendered.
bench_frames() {
  grep "^metrics: frames" "$work/run" | sed -E 's/metrics: frames ([0-9]+) rendered \(([0-9.]+)\/s\).*/\1 (\2\/s)/' || true
}
