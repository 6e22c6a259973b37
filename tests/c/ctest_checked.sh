# ctest_checked.sh: sourced by the sanitizer scripts. ctest_checked NAME BUILD PATTERN [PREFIX...]
# runs the C tests of BUILD (under PREFIX, a command such as setarch, when given), keeps their
# output in BUILD/NAME-ctest.log, and exits non-zero when a test failed or the log holds a
# line matching PATTERN (a sanitizer's report that did not end its process).
ctest_checked() {
    name=$1 build=$2 pattern=$3
    shift 3
    log=$build/$name-ctest.log
    status=0
    rm -f "$build/Testing/Temporary/LastTestsFailed.log"
    "$@" ctest --test-dir "$build" --output-on-failure 2>&1 | tee "$log" || status=$?
    # tee hides ctest's status in a plain sh pipeline: ask ctest's own record of failures.
    if [ -s "$build/Testing/Temporary/LastTestsFailed.log" ]; then
        status=1
    fi
    if grep -E -q "$pattern" "$log"; then
        echo "$name: sanitizer report in the test output" >&2
        status=1
    fi
    if [ "$status" -ne 0 ]; then
        echo "$name: FAILED" >&2
        exit 1
    fi
}
