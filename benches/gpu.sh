#!/usr/bin/env bash
# Issue 23 §5: the GPU path in one run, for a machine with a GPU (its figures belong in
# docs/PERFORMANCE.md with the card's name). Under 5 minutes there; on lavapipe it takes far
# longer (GPU_QUICK=1: 100k, 640×512 only).
#
#   bash benches/gpu.sh             build here (needs the crates), then run everything
#   bash benches/gpu.sh pack DIR    build the release binaries here and pack them into DIR,
#                                   stripped and compressed, for a machine that cannot build
#                                   (offline, no Rust): carry DIR there
#   bash benches/gpu.sh run DIR     run from such a pack (no build)
#
# What it runs, each with every effect on, headless with read-back as the daemon draws:
#   - the adapter wgpu picks (WGPU_BACKEND, default vulkan) and the driver's name;
#   - `render` (benches/render.rs): each effect alone, none and all, 100k and 1M triangles,
#     at 640×512, 1280×1024 and 1920×1080 (ENDOBRIDGE_BENCH_SIZES);
#   - `frame_steps` and `frame_cpu` at the same sizes: the frame step by step, and the CPU
#     budget of a frame (what the thread spends outside the rasteriser);
#   - the daemon's tour (`endobridge-sim play tour` over a pty, 1 kHz) on the 100k phantom at
#     1280×1024 and 240 Hz: frames presented, motion to photon, host latency.
# Everything goes to OUT (default target/gpu, or $OUT where it is set) as one log a part,
# and a summary at the end of the output.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-all}
out=${OUT:-target/gpu}
mkdir -p "$out"
export WGPU_BACKEND=${WGPU_BACKEND:-vulkan} ENDOBRIDGE_REQUIRE_GPU=1
if [ -n "${GPU_QUICK:-}" ]; then
  sizes=640x512 tris=quick
else
  sizes=640x512,1280x1024,1920x1080 tris=
fi
export ENDOBRIDGE_BENCH_SIZES=$sizes
tour_s=13 # the tour scenario's length

# the bench executables cargo builds, by name (harness = false: each takes the bench's args)
bench_paths() {
  cargo bench --no-run -p endobridge --bench render \
    --bench frame_steps --bench frame_cpu --message-format=json 2>/dev/null |
    python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and "bench" in m["target"]["kind"]:
        print(m["target"]["name"], m["executable"])'
}

case "$mode" in
  pack)
    dir=${2:?pack DIR}
    mkdir -p "$dir"
    cargo build --release -q -p endobridge -p endobridge-sim
    cp target/release/endobridge target/release/endobridge-sim "$dir/"
    bench_paths | while read -r name path; do cp "$path" "$dir/$name"; done
    for f in "$dir"/endobridge "$dir"/endobridge-sim "$dir"/render "$dir"/frame_steps "$dir"/frame_cpu; do
      strip "$f" && xz -T0 -6 -f "$f"
    done
    du -sh "$dir"
    exit 0
    ;;
  run)
    dir=${2:?run DIR}
    bin=$(mktemp -d /tmp/endobridge-gpu-bin.XXXX)
    for f in "$dir"/*.xz; do xz -dc "$f" > "$bin/$(basename "$f" .xz)"; done
    chmod +x "$bin"/*
    ;;
  all)
    cargo build --release -q -p endobridge -p endobridge-sim
    bin=$(mktemp -d /tmp/endobridge-gpu-bin.XXXX)
    cp target/release/endobridge target/release/endobridge-sim "$bin/"
    bench_paths | while read -r name path; do cp "$path" "$bin/$name"; done
    ;;
  *)
    echo "usage: bash benches/gpu.sh [pack DIR | run DIR]" >&2
    exit 2
    ;;
esac

start=$SECONDS
{
  echo "machine: $(nproc) CPUs, $(uname -r)"
  command -v nvidia-smi > /dev/null && nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader
  (command -v vulkaninfo > /dev/null && vulkaninfo --summary 2> /dev/null | grep -E 'deviceName|driverName') || true
} | tee "$out/machine.txt"

# the benches write their plots under docs/: keep this checkout's
(cd docs && tar cf "$out/../docs-plots.tar" ./*.png 2> /dev/null) || true
for b in render frame_steps frame_cpu; do
  echo "== $b ($sizes${tris:+, $tris})"
  # shellcheck disable=SC2086
  (timeout 600 "$bin/$b" $tris 2>&1 || echo "$b failed: exit $?") | tee "$out/$b.md"
done
(cd docs && tar xf "$out/../docs-plots.tar" 2> /dev/null && rm -f "$out/../docs-plots.tar") || true

# the daemon's tour, over a pseudo-terminal, as a cabinet runs it
echo "== the daemon's tour (100k, 1280×1024, 240 Hz, ${tour_s} s)"
work=$(mktemp -d /tmp/endobridge-gpu.XXXX)
trap 'kill $(jobs -p) 2> /dev/null || true; rm -rf "$work" "$bin"' EXIT
"$bin/endobridge" bake phantom --triangles 100000 --out "$work/phantom.ebscene" > /dev/null
cat > "$work/endobridge.toml" << TOML
[scene]
source = "phantom"
cache = "$work/phantom.ebscene"
triangles = 100000
[rig]
device = "$work/rig"
[service]
render = true
render_width = 1280
render_height = 1024
frame_hz = 240.0
TOML
"$bin/endobridge-sim" play tour --pty --link "$work/rig" --start-delay-ms 4000 > "$work/sim" 2>&1 &
"$bin/endobridge" run --config "$work/endobridge.toml" --seconds $((tour_s + 5)) > "$work/run" 2> "$work/run.err" || true
wait || true
cp "$work/run" "$out/tour-daemon.txt"
cp "$work/sim" "$out/tour-sim.txt"
grep -E '^metrics: (frames|host latency)|^frames|motion to photon' "$work/run" | tee "$out/tour.md" || echo "the daemon printed no metrics: see $out/tour-daemon.txt"

echo
echo "== summary ($((SECONDS - start)) s after the build; logs in $out)"
cat "$out/machine.txt"
grep -h -E '^\| (all|none) ' "$out/render.md" 2> /dev/null | head -12 || true
grep -h -E 'CPU total|^\| [0-9]' "$out/frame_cpu.md" 2> /dev/null || true
cat "$out/tour.md" 2> /dev/null || true
