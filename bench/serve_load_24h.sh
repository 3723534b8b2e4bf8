#!/usr/bin/env bash
# The full load run of docs/reliability.md: `moura serve` with 100 Hz frames for a simulated 24 h
# (8.64 M frames) and eight subscribers, the same test as ctest's `load` label but over the whole
# day. Usage: bench/serve_load_24h.sh [BUILD_DIR] (default build); MOURA_LOAD_SPEED sets the speed-up
# (default 100: 10 000 frames a wall second, 14.4 min).
set -euo pipefail
build=${1:-build}
cmake --build "$build" --target moura service_load_test -j"$(nproc)"
export MOURA_BINARY="$PWD/$build/moura" MOURA_LOAD_HOURS=24 MOURA_LOAD_SPEED=${MOURA_LOAD_SPEED:-100}
/usr/bin/time -v "$build/tests/service_load_test" --gtest_filter=Load.HundredHertzWithEightSubscribers 2>&1 |
  grep -E "^load:|OK|FAILED|Failure|Elapsed|Maximum resident|Expected|Which is|subscriber"
