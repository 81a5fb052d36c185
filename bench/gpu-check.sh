#!/usr/bin/env bash
# The GPU backend checked on a machine with a GPU but no Rust toolchain: build on this machine,
# copy target/gpu-check/ (about 16 MB) beside a checkout there, and run.
#   bench/gpu-check.sh build                  # here: the release binary and the GPU test suite
#   bench/gpu-check.sh run [STEPS] [WARMUP]   # there: the GPU tests on that GPU, then bench/gpu.sh
# `run` runs the benches even where a test fails, and exits with the tests' status; the logs
# go to $ICETANK_CHECK_LOGS (default target/gpu-check/logs): tests.log, then bench.log with
# bench/gpu.sh's table and profiles.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=target/gpu-check
case "${1:-}" in
  build)
    cargo build --release -p icetank
    # The GPU suite's one test binary, as cargo names it.
    tests=$(cargo test --release -p icetank-gpu --no-run --message-format=json 2>/dev/null |
      python3 -c "
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get('reason') == 'compiler-artifact' and m['target']['name'] == 'gpu' and m.get('executable'):
        print(m['executable'])
")
    [ -n "$tests" ] || { echo "cargo built no GPU test binary" >&2; exit 1; }
    mkdir -p "$dir"
    strip -o "$dir/icetank" target/release/icetank
    strip -o "$dir/gpu-tests" "$tests"
    ls -l "$dir"
    ;;
  run)
    [ -x "$dir/icetank" ] && [ -x "$dir/gpu-tests" ] || {
      echo "no binaries in $dir: run 'bench/gpu-check.sh build' on a machine with the Rust toolchain" >&2
      exit 2
    }
    logs=${ICETANK_CHECK_LOGS:-$dir/logs}
    mkdir -p "$logs"
    # Every test needs the GPU; a missing adapter fails them rather than skipping their GPU half.
    # With the suite's ignored test: the bond pass in rows of workgroups at paper scale (3 min
    # on lavapipe, seconds on a GPU).
    # A failing test does not stop the benches: a device is lent for minutes, and its figures
    # are wanted either way; the exit status says whether the tests passed.
    tests=0
    ICETANK_REQUIRE_GPU=1 "$dir/gpu-tests" --include-ignored --test-threads 2 2>&1 | tee "$logs/tests.log" || tests=$?
    ICETANK_BIN="$dir/icetank" bench/gpu.sh "${@:2}" 2>&1 | tee "$logs/bench.log"
    if [ "$tests" -ne 0 ]; then
      echo "the GPU tests failed (exit $tests): $logs/tests.log" >&2
      exit "$tests"
    fi
    ;;
  *)
    echo "usage: bench/gpu-check.sh build | run [STEPS] [WARMUP]" >&2
    exit 2
    ;;
esac
