#!/bin/sh
# run_tsan.sh: builds the C tests with ThreadSanitizer and runs them; exits non-zero on a
# failing test or any data-race report.
#   tests/c/run_tsan.sh [build-dir]      (default: build-tsan in the repo root)
# TSan's runtime needs a fixed memory layout; on kernels with more address randomisation than
# it knows (mmap_rnd_bits 28 and up) it crashes at start, so the tests run with randomisation
# off for the process (setarch -R) whenever that is possible.
set -eu

repo=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$repo/build-tsan}
mkdir -p "$build"
build=$(cd "$build" && pwd)

CC=${CC:-clang} cmake -S "$repo" -B "$build" -DRSM_PYTHON=OFF -DRSM_TESTS=ON \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_FLAGS="-fsanitize=thread -fno-omit-frame-pointer" \
    -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread"
cmake --build "$build" -j"$(nproc 2>/dev/null || echo 2)"

# halt_on_error makes a report end the test with TSan's exit code (66), which ctest counts as
# a failure; the log is searched as well.
export TSAN_OPTIONS="halt_on_error=1 exitcode=66 second_deadlock_stack=1 suppressions=$repo/tests/c/tsan.supp"
. "$repo/tests/c/ctest_checked.sh"
if setarch "$(uname -m)" -R true 2>/dev/null; then
    ctest_checked tsan "$build" "WARNING: ThreadSanitizer|ERROR: ThreadSanitizer" setarch "$(uname -m)" -R
else
    ctest_checked tsan "$build" "WARNING: ThreadSanitizer|ERROR: ThreadSanitizer"
fi
echo "run_tsan.sh: all tests passed under ThreadSanitizer"
