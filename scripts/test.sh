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
# Sanitizer builds compile at -O1 without debug info: 30 % less build time than -O2 -g1, which is
# what lets CI run both of them (docs/reliability.md). Reports still name the functions; for file
# and line, rebuild with PR_SANITIZE_OPT="-O1 -g".
opt=${PR_SANITIZE_OPT:--O1 -g0}

# The concurrent tests TSan runs (ctest -R), and the targets they need.
TSAN_TESTS='^(CurationGraph|MixedCurationGraph|DagGraph|FanIn|Tee|ZmqLink|LiveSource|LiveGraph|Replay|Shards|SlurmCurate|SlurmCluster|DatasetWriterLive|CurveLink)\.'
TSAN_TARGETS=(primereach curation_graph_test dag_graph_test fan_in_test live_graph_test shards_test slurm_curate_test
  slurm_cluster_test tee_test zmq_link_test live_source_test replay_test dataset_writer_live_test curve_link_test
  mixed_reader_test
  example_custom_graph)

case $SANITIZE in
  "")
    ./scripts/build.sh
    dir=build
    filter=()
    ;;
  address,undefined | undefined,address)
    dir=build-asan
    flags="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
    cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="$opt -DNDEBUG" -DPR_BUILD_BENCHMARKS=OFF \
      -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" >/dev/null
    cmake --build "$dir" -j"$jobs"
    filter=()
    export ASAN_OPTIONS="abort_on_error=1:detect_leaks=1:detect_stack_use_after_return=0"
    export LSAN_OPTIONS="suppressions=$PWD/scripts/sanitizers/lsan.supp:print_suppressions=0"
    export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1:suppressions=$PWD/scripts/sanitizers/ubsan.supp"
    ;;
  thread)
    dir=build-tsan
    cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="$opt -DNDEBUG" -DPR_BUILD_BENCHMARKS=OFF \
      -DCMAKE_CXX_FLAGS="-fsanitize=thread" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" >/dev/null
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

echo "test.sh: $dir built in $SECONDS s (with the Debian packages' check)" >&2
cd "$dir"
# Tests that need Slurm start the single-node cluster themselves (scripts/slurm-cluster.sh);
# it is stopped here, whatever the result.
status=0
started=$SECONDS
ctest --output-on-failure -j"$jobs" --timeout 900 "${filter[@]}" || status=$?
echo "test.sh: $dir tests ran in $((SECONDS - started)) s" >&2
../scripts/slurm-cluster.sh stop >/dev/null 2>&1 || true
exit "$status"
