#!/usr/bin/env bash
# The GPU figures of docs/performance.md, on whatever GPU this machine has: the standard problem
# at 50k, 200k, 530k and 2M elements, then a 10,000-step slice of the `paper` preset of #202.
# Builds nothing: give the binary as ICETANK_BIN (default target/release/icetank).
#   bench/gpu.sh [STEPS=2000] [WARMUP=500]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${ICETANK_BIN:-target/release/icetank}
steps=${1:-2000}
warmup=${2:-500}
[ -x "$bin" ] || { echo "no binary at $bin: build it (cargo build --release) or set ICETANK_BIN" >&2; exit 2; }
"$bin" --version
field() { python3 -c "import json,sys; d=json.load(sys.stdin); print(d$1)"; }
# Per element: device memory, and the bytes that crossed between host and device per step
# (up, down) over the timed steps; list builds are all of them, on the device or the host.
printf '%-28s %12s %16s %14s %9s %9s %7s %10s\n' problem elements particle-steps/s device-B/elem \
  up-B/el down-B/el builds wall-s
for n in 50000 200000 530000 2000000; do
  out=$("$bin" bench --backend gpu --particles "$n" --steps "$steps" --warmup "$warmup" --json)
  echo "$out" | python3 -c "
import json, sys
d = json.load(sys.stdin)
n = d['n_particles']
print(f\"{'standard ($steps steps)':<28} {n:>12} {d['particle_steps_per_s']:>16.4e} \"
      f\"{d['device_memory_bytes'] / n:>14.0f} {d['uploaded_bytes_per_step'] / n:>9.3f} \"
      f\"{d['downloaded_bytes_per_step'] / n:>9.3f} {d['list_builds']:>7} {d['wall_s']:>10.2f}\")
"
done
device=$(echo "$out" | field "['device']")
dir=$(mktemp -d)/paper-202
start=$(date +%s.%N)
"$bin" run cases/cssrc/202.toml --preset paper --backend gpu --stop-after-steps 10000 --quiet --out "$dir" >/dev/null
end=$(date +%s.%N)
elements=$(python3 -c "import tomllib; print(tomllib.load(open('$dir/case.toml','rb'))['derived']['n_particles'])")
python3 - "$elements" "$start" "$end" <<'PY'
import sys
n, start, end = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
wall = end - start
print(f"{'#202 paper, 10,000 steps':<28} {n:>12} {n * 10000 / wall:>16.4e} {'':>14} {'':>9} {'':>9} {'':>7} {wall:>10.2f}")
PY
echo "device: $device"
