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
# with the plots (render.png, frame_steps.png), and a summary at the end of the output.
set -euo pipefail
mode=${1:-all}
# (the folders given are the caller's, before the script moves to the checkout's root)
dir=${2:+$(realpath -m "$2")}
out=$(realpath -m "${OUT:-$(dirname "$0")/../target/gpu}")
cd "$(dirname "$0")/.."
mkdir -p "$out"
# the benches' plots go with the logs, not over this checkout's docs/
export ENDOBRIDGE_PLOTS_DIR=$out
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
    --bench frame_steps --bench frame_cpu --message-format=json |
    python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and "bench" in m["target"]["kind"]:
        print(m["target"]["name"], m["executable"])'
}

case "$mode" in
  pack)
    [ -n "$dir" ] || { echo "usage: bash benches/gpu.sh pack DIR" >&2; exit 2; }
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
    [ -n "$dir" ] || { echo "usage: bash benches/gpu.sh run DIR" >&2; exit 2; }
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
trap 'rm -rf "$bin"' EXIT

start=$SECONDS
{
  echo "machine: $(nproc) CPUs, $(uname -r)"
  (command -v nvidia-smi > /dev/null && nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader) || true
  (command -v vulkaninfo > /dev/null && vulkaninfo --summary 2> /dev/null | grep -E 'deviceName|driverName') || true
} | tee "$out/machine.txt"

for b in render frame_steps frame_cpu; do
  echo "== $b ($sizes${tris:+, $tris})"
  # shellcheck disable=SC2086
  (timeout 600 "$bin/$b" $tris 2>&1 || echo "$b failed: exit $?") | tee "$out/$b.md"
done

# the daemon's tour, over a pseudo-terminal, as a cabinet runs it
echo "== the daemon's tour (100k, 1280×1024, 240 Hz, ${tour_s} s)"
. benches/common/session.sh
bench_work gpu
trap 'kill $(jobs -p) 2> /dev/null || true; rm -rf "$work" "$bin"' EXIT
bench_bake 100000
bench_config "" "render = true
render_width = 1280
render_height = 1024
frame_hz = 240.0"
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
