#!/bin/sh
# run.sh: builds the libFuzzer target (ASan + UBSan) and fuzzes rsm_render for a bounded time.
#   tests/fuzz/run.sh [seconds] [extra libFuzzer flags or corpus dirs...]     (default 60 s)
# The seed corpus tests/fuzz/corpus is copied to a temporary directory, so the run never writes
# the repository. Each seed is first run on its own: the corpus keeps the inputs of past crashes
# (named crash-*), and one that still crashes is reported, left out of the fuzzing, and makes the
# script fail. A crash found while fuzzing is saved as crash-<sha1> in the current directory
# (libFuzzer's naming); the script then exits non-zero.
set -eu

repo=$(cd "$(dirname "$0")/../.." && pwd)
seconds=${1:-60}
[ $# -gt 0 ] && shift

work=$(mktemp -d "${TMPDIR:-/tmp}/rsm-fuzz.XXXXXX")
trap 'rm -rf "$work"' EXIT INT TERM

bin=$work/fuzz_render
# The binding is the one source left out: it needs Python.
srcs=$(ls "$repo"/csrc/*.c | grep -v '/rsm_binding\.c$')
# shellcheck disable=SC2086
${CC:-clang} -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
    -fno-omit-frame-pointer -I"$repo/csrc" $srcs "$repo/tests/fuzz/fuzz_render.c" \
    -lembree3 -lm -lpthread -o "$bin"

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}

status=0
mkdir -p "$work/corpus"
for seed in "$repo"/tests/fuzz/corpus/*; do
    [ -f "$seed" ] || continue
    name=$(basename "$seed")
    if "$bin" "$seed" >"$work/seed.log" 2>&1; then
        cp "$seed" "$work/corpus/$name"
    else
        echo "run.sh: seed $name crashes (left out of the fuzzing):" >&2
        grep -E "fuzz_render:|ERROR:|runtime error:|SUMMARY:|^    #[0-9]+ .* in rsm_" "$work/seed.log" \
            | head -n 12 >&2 || true
        status=1
    fi
done

"$bin" -max_total_time="$seconds" -timeout=20 -rss_limit_mb=2048 -max_len=4096 \
    -print_final_stats=1 "$@" "$work/corpus" || status=$?
if [ "$status" -ne 0 ]; then
    echo "run.sh: FAILED (a seed or a fuzzed input crashed)" >&2
    exit 1
fi
echo "run.sh: no crash in $seconds s"
