#!/usr/bin/env bash
# The test job on a fresh machine: install the Debian packages, build, run every test (ctest).
# Tests that need the bundled data read it from ../shared/data (or $PRIMEREACH_DATA) and skip
# themselves when it is absent.
#
#   scripts/test.sh                              build/ and the whole suite
#   scripts/test.sh --sanitize address,undefined build-asan/ (ASan + UBSan) and the whole suite
#   scripts/test.sh --sanitize thread            build-tsan/ (TSan) and the concurrent tests: the
#                                                flow graphs, ZeroMQ links, live receiver, Slurm
#
# Sanitizer findings fail the run (halt_on_error / abort); the suppressions that remain are in
# scripts/sanitizers/, each explained there and in docs/reliability.md.
set -euo pipefail
cd "$(dirname "$0")/.."
SANITIZE=""
while [ $# -gt 0 ]; do
  case $1 in
    --sanitize) SANITIZE=$2; shift 2 ;;
    --sanitize=*) SANITIZE=${1#*=}; shift ;;
    *) echo "test.sh: unknown argument $1 (--sanitize address,undefined | thread)" >&2; exit 64 ;;
  esac
done
jobs=$(nproc 2>/dev/null || echo 2)
./scripts/install-deps.sh

# The concurrent tests TSan runs (ctest -R), and the targets they need.
TSAN_TESTS='^(CurationGraph|MixedCurationGraph|DagGraph|FanIn|Tee|ZmqLink|LiveSource|LiveGraph|Replay|Shards|SlurmCurate|SlurmCluster|DatasetWriterLive|CurveLink)\.'
TSAN_TARGETS=(primereach graphs_tests nodes_tests example_custom_graph)

build_started=$SECONDS
case $SANITIZE in
  "")
    ./scripts/build.sh
    dir=build
    filter=()
    ;;
  address,undefined | undefined,address)
    dir=$(./scripts/sanitizer-tree.sh address,undefined)
    cmake --build "$dir" -j"$jobs"
    filter=()
    export ASAN_OPTIONS="abort_on_error=1:detect_leaks=1:detect_stack_use_after_return=0"
    export LSAN_OPTIONS="suppressions=$PWD/scripts/sanitizers/lsan.supp:print_suppressions=0"
    export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1:suppressions=$PWD/scripts/sanitizers/ubsan.supp"
    ;;
  thread)
    dir=$(./scripts/sanitizer-tree.sh thread)
    cmake --build "$dir" -j"$jobs" --target "${TSAN_TARGETS[@]}"
    filter=(-R "$TSAN_TESTS")
    # history_size=7: the older access of a report keeps its stack, so that the suppressions that
    # match TBB's own frames (tsan.supp) can see them.
    export TSAN_OPTIONS="halt_on_error=1:history_size=7:second_deadlock_stack=1:suppressions=$PWD/scripts/sanitizers/tsan.supp"
    ;;
  *)
    echo "test.sh: --sanitize takes address,undefined or thread, not '$SANITIZE'" >&2
    exit 64
    ;;
esac
build_s=$((SECONDS - build_started))

echo "test.sh: $dir built in $build_s s (the Debian packages' check before it: $((build_started)) s)" >&2
cd "$dir"
# Tests that need Slurm start the single-node cluster themselves (scripts/slurm-cluster.sh);
# it is stopped here, whatever the result.
status=0
started=$SECONDS
# A CPU slot per core for the tests that work; the tests that wait take none (tests/waiting_tests.cmake)
# and run beside them, up to -j of all kinds at once.
printf '{"version": {"major": 1, "minor": 0}, "local": [{"cpus": [{"id": "0", "slots": %d}]}]}\n' "$jobs" >cpu-slots.json
ctest --output-on-failure -j"$((jobs * 3))" --resource-spec-file cpu-slots.json --timeout 900 "${filter[@]}" || status=$?
tests_s=$((SECONDS - started))
echo "test.sh: $dir tests ran in $tests_s s" >&2
# For .ci/run's stage table: the build's and the tests' seconds, on one line.
[ -n "${PR_STAGE_TIMES:-}" ] && echo "$dir $build_started $build_s $tests_s" >>"$PR_STAGE_TIMES"
../scripts/slurm-cluster.sh stop >/dev/null 2>&1 || true
exit "$status"
