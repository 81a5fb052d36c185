#!/usr/bin/env bash
# The GPU figures of docs/performance.md, on whatever GPU this machine has: the standard problem
# at 50k, 200k, 530k and 2M elements, then a 10,000-step slice of the `paper` preset of #202,
# then where the time goes: each kernel on the device's clock at the largest size that ran, and
# the host's parts of the paper slice.
# Builds nothing: give the binary as ICETANK_BIN (default target/release/icetank).
#   bench/gpu.sh [STEPS=2000] [WARMUP=500]
#   ICETANK_SLICE_PRESET=smoke ICETANK_SLICE_STEPS=300 bench/gpu.sh 40 20   # a rehearsal
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${ICETANK_BIN:-target/release/icetank}
steps=${1:-2000}
warmup=${2:-500}
# The slice of #202: the paper preset by default (another preset rehearses the script on a
# small device).
slice_preset=${ICETANK_SLICE_PRESET:-paper}
slice_steps=${ICETANK_SLICE_STEPS:-10000}
[ -x "$bin" ] || { echo "no binary at $bin: build it (cargo build --release) or set ICETANK_BIN" >&2; exit 2; }
"$bin" --version
field() { python3 -c "import json,sys; d=json.load(sys.stdin); print(d$1)"; }
# Per element: the device memory its allocator holds at the end, and the bytes that crossed
# between host and device per step (up, down) over the timed steps; the largest buffer, which
# must fit what one buffer may bind; list builds are all of them, on the device or the host;
# the host's time recording the batches, per step, and the share of the wall time it spent
# waiting for them (the rest is recording and the events).
printf '%-28s %12s %16s %14s %9s %9s %11s %7s %9s %7s %10s\n' problem elements particle-steps/s device-B/elem \
  up-B/el down-B/el largest-MB builds rec-us/st wait-% wall-s
out=
largest=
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
  largest=$n
  echo "$out" | python3 -c "
import json, sys
d = json.load(sys.stdin)
n = d['n_particles']
host = {h['name']: h['seconds'] for h in d['profile']['host']}
record = host.get('recording batches', 0) * 1e6 / d['steps']
wait = 100 * host.get('waiting for batches', 0) / d['wall_s']
print(f\"{'standard ($steps steps)':<28} {n:>12} {d['particle_steps_per_s']:>16.4e} \"
      f\"{d['device_bytes_per_element']:>14.0f} {d['uploaded_bytes_per_step'] / n:>9.3f} \"
      f\"{d['downloaded_bytes_per_step'] / n:>9.3f} {d['largest_buffer_bytes'] / 1e6:>11.1f} \"
      f\"{d['list_builds']:>7} {record:>9.1f} {wait:>7.1f} {d['wall_s']:>10.2f}\")
"
done
[ -n "$out" ] || { echo "no size ran on this device" >&2; exit 2; }
device=$(echo "$out" | field "['device']")
dir=$(mktemp -d)/slice-202
paper_profile=$(mktemp)
label="#202 $slice_preset, $slice_steps steps"
start=$(date +%s.%N)
code=0
# The host's parts only: timing each kernel would slow the slice a little. A run stopped after
# its steps exits 1 and says so in its status file.
"$bin" run cases/cssrc/202.toml --preset "$slice_preset" --backend gpu --stop-after-steps "$slice_steps" --quiet \
  --out "$dir" --profile=host >"$paper_profile" 2>"$err" || code=$?
end=$(date +%s.%N)
if [ "$code" -eq 2 ]; then
  printf '%-28s %12s refused: %s\n' "$label" "" "$(tail -1 "$err")"
  : >"$paper_profile"
elif [ "$code" -ne 0 ] && ! { [ "$code" -eq 1 ] && grep -q '^interrupted' "$dir/status" 2>/dev/null; }; then
  cat "$err" >&2
  exit "$code"
else
  # The rate of the time loop (profile.json), and the wall time from the start, building the
  # sheet included.
  python3 - "$dir" "$start" "$end" "$label" <<'PY'
import json, sys, tomllib
d, start, end, label = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
n = tomllib.load(open(f"{d}/case.toml", "rb"))["derived"]["n_particles"]
p = json.load(open(f"{d}/profile.json"))
host = {h["name"]: h["seconds"] for h in p["stepper"]["host"]}
record = host.get("recording batches", 0) * 1e6 / p["steps"]
wait = 100 * host.get("waiting for batches", 0) / p["wall_s"]
print(f"{label:<28} {n:>12} {n * p['steps'] / p['wall_s']:>16.4e} {'':>14} {'':>9} {'':>9} {'':>11} {'':>7} "
      f"{record:>9.1f} {wait:>7.1f} {end - start:>10.2f}")
PY
fi
echo "device: $device"
echo
echo "== each kernel of the standard problem at $largest elements ($((steps / 4)) steps after $warmup), on the device's clock"
"$bin" bench --backend gpu --particles "$largest" --steps $((steps / 4)) --warmup "$warmup" --profile | sed -n '/^kernels on/,$p'
if [ -s "$paper_profile" ]; then
  echo
  echo "== the host's parts of the $label"
  sed -n '/^host wall time/,/^outside the stepper/p' "$paper_profile"
fi
