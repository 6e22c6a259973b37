#!/bin/sh
# run_sanitized.sh: builds the C tests with AddressSanitizer and UndefinedBehaviorSanitizer and
# runs them; exits non-zero on a failing test or any sanitizer report.
#   tests/c/run_sanitized.sh [build-dir]      (default: build-asan in the repo root)
set -eu

repo=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$repo/build-asan}
mkdir -p "$build"
build=$(cd "$build" && pwd)

cmake -S "$repo" -B "$build" -DRSM_SANITIZE=ON -DRSM_PYTHON=OFF -DRSM_TESTS=ON \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo
cmake --build "$build" -j"$(nproc 2>/dev/null || echo 2)"

# abort_on_error / halt_on_error make any report a test failure (ctest sees the exit code);
# the logs are also searched, in case a report does not end the process.
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1

. "$repo/tests/c/ctest_checked.sh"
ctest_checked sanitized "$build" "ERROR: (AddressSanitizer|LeakSanitizer)|runtime error:"
echo "run_sanitized.sh: all tests passed under ASan and UBSan"
