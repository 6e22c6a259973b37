#!/bin/sh
# run_binding_fuzz.sh: builds the CPython extension with AddressSanitizer and
# UndefinedBehaviorSanitizer (beside the addon's own, which it leaves alone) and runs the
# property-based fuzz of rsm_render.core.render (tests/test_core_binding.py) against it.
#   tests/run_binding_fuzz.sh [examples] [build-dir]     (default 1500 examples, build-pyasan)
# Python itself is not instrumented, so the sanitizer runtime is preloaded; leak checking is
# off (the interpreter keeps much alive at exit). Any report aborts the run.
set -eu

repo=$(cd "$(dirname "$0")/.." && pwd)
examples=${1:-1500}
build=${2:-$repo/build-pyasan}
mkdir -p "$build"
build=$(cd "$build" && pwd)
pkg=$build/pkg/rsm_render

python=${PYTHON:-$repo/.venv/bin/python}
cmake -S "$repo" -B "$build" -DRSM_SANITIZE=ON -DRSM_PYTHON=ON -DRSM_TESTS=OFF \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPython3_EXECUTABLE=/usr/bin/python3 \
    -DRSM_EXTENSION_DIR="$pkg" -DCMAKE_C_FLAGS="-fsanitize=float-cast-overflow" >/dev/null
cmake --build "$build" -j"$(nproc 2>/dev/null || echo 2)" --target _core
cp "$repo"/addon/rsm_render/*.py "$pkg/"

asan=$(${CC:-cc} -print-file-name=libasan.so)
ubsan=$(${CC:-cc} -print-file-name=libubsan.so)
log=$build/binding-fuzz.log
status=0
# The ini's pythonpath would put the addon's own extension first: this build's goes first.
(LD_PRELOAD="$asan $ubsan" ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 \
    UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 RSM_FUZZ_EXAMPLES="$examples" \
    "$python" -m pytest -q -p no:cacheprovider -o pythonpath="$build/pkg $repo/tests" \
    "$repo/tests/test_core_binding.py"; echo $? >"$build/pytest-status") 2>&1 | tee "$log"
[ "$(cat "$build/pytest-status")" = 0 ] || status=1
if grep -E -q "ERROR: AddressSanitizer|runtime error:" "$log"; then
    echo "run_binding_fuzz.sh: sanitizer report" >&2
    status=1
fi
if [ "$status" -ne 0 ]; then
    echo "run_binding_fuzz.sh: FAILED" >&2
    exit 1
fi
echo "run_binding_fuzz.sh: $examples inputs per fuzz test, no crash and no sanitizer report"
