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
# Per element: the device memory its allocator holds at the end, and the bytes that crossed
# between host and device per step (up, down) over the timed steps; the largest buffer, which
# must fit what one buffer may bind; list builds are all of them, on the device or the host.
printf '%-28s %12s %16s %14s %9s %9s %11s %7s %10s\n' problem elements particle-steps/s device-B/elem \
  up-B/el down-B/el largest-MB builds wall-s
out=
err=$(mktemp)
for n in 50000 200000 530000 2000000; do
  # A size whose largest buffer this device cannot bind is refused (exit 2): say so and go on.
  code=0
  got=$("$bin" bench --backend gpu --particles "$n" --steps "$steps" --warmup "$warmup" --json 2>"$err") || code=$?
  if [ "$code" -eq 2 ]; then
    printf '%-28s %12s refused: %s\n' "standard ($steps steps)" "$n" "$(tail -1 "$err")"
    continue
  elif [ "$code" -ne 0 ]; then
    cat "$err" >&2
    exit "$code"
  fi
  out=$got
  echo "$out" | python3 -c "
import json, sys
d = json.load(sys.stdin)
n = d['n_particles']
print(f\"{'standard ($steps steps)':<28} {n:>12} {d['particle_steps_per_s']:>16.4e} \"
      f\"{d['device_bytes_per_element']:>14.0f} {d['uploaded_bytes_per_step'] / n:>9.3f} \"
      f\"{d['downloaded_bytes_per_step'] / n:>9.3f} {d['largest_buffer_bytes'] / 1e6:>11.1f} \"
      f\"{d['list_builds']:>7} {d['wall_s']:>10.2f}\")
"
done
[ -n "$out" ] || { echo "no size ran on this device" >&2; exit 2; }
device=$(echo "$out" | field "['device']")
dir=$(mktemp -d)/paper-202
start=$(date +%s.%N)
code=0
"$bin" run cases/cssrc/202.toml --preset paper --backend gpu --stop-after-steps 10000 --quiet --out "$dir" \
  >/dev/null 2>"$err" || code=$?
end=$(date +%s.%N)
if [ "$code" -eq 2 ]; then
  printf '%-28s %12s refused: %s\n' "#202 paper, 10,000 steps" "" "$(tail -1 "$err")"
elif [ "$code" -ne 0 ]; then
  cat "$err" >&2
  exit "$code"
else
  elements=$(python3 -c "import tomllib; print(tomllib.load(open('$dir/case.toml','rb'))['derived']['n_particles'])")
  python3 - "$elements" "$start" "$end" <<'PY'
import sys
n, start, end = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
wall = end - start
print(f"{'#202 paper, 10,000 steps':<28} {n:>12} {n * 10000 / wall:>16.4e} {'':>14} {'':>9} {'':>9} {'':>11} {'':>7} "
      f"{wall:>10.2f}")
PY
fi
echo "device: $device"
