#!/usr/bin/env bash
# Coverage-guided fuzzing of every parser of outside input (docs/reliability.md):
#
#   scripts/fuzz.sh [SECONDS] [HARNESS...]      each harness for SECONDS (default 60)
#   FUZZ_RUNS=10000000 scripts/fuzz.sh 0 csv    a fixed number of executions instead of a time
#
# Builds the harnesses in the ASan+UBSan tree, build-asan/ (scripts/sanitizer-tree.sh: clang,
# libFuzzer + ASan + UBSan; the same tree scripts/test.sh --sanitize address,undefined runs the
# suite in), then runs each harness fuzz/<name>_fuzz.cpp from its committed seeds
# (fuzz/corpus/<name>) into a working corpus (build-asan/corpus/<name>, kept between runs), and
# prints one row per harness: executions, executions per second, coverage (edges, features),
# corpus size, findings. Inputs that crash, hang (-timeout), leak or run out of memory
# (-rss_limit_mb) are saved under build-asan/findings/; the script then exits 1. A finding
# becomes a regression test (tests/...) and its input a seed.
#
# Environment: FUZZ_SEED (libFuzzer's -seed; 0, the default, picks one; CI gives 1 with FUZZ_RUNS,
# so its runs are the same every time), FUZZ_JOBS (harnesses run side by side, default 1),
# FUZZ_FORK (processes per harness, default 1: with N > 1, libFuzzer's -fork=N runs N fuzzing
# processes on one corpus and FUZZ_RUNS counts the executions of all of them; unlike fork mode's
# default, a crash, hang or out-of-memory still stops the run), FUZZ_TIMEOUT (s per input, 10),
# FUZZ_RSS_MB (2048), FUZZ_MAX_LEN (bytes per input, 65536). The tree is -O1 (PR_SANITIZE_OPT).
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_EACH=${1:-60}
shift || true
JOBS=${FUZZ_JOBS:-1}
FORK=${FUZZ_FORK:-1}
log() { echo "fuzz: $*" >&2; }
[[ "$FORK" =~ ^[1-9][0-9]*$ ]] || { log "FUZZ_FORK must be a whole number of processes, 1 or more (got '$FORK')"; exit 2; }

BUILD=$(./scripts/sanitizer-tree.sh address,undefined)

HARNESSES=("$@")
if [ ${#HARNESSES[@]} -eq 0 ]; then
  for f in fuzz/*_fuzz.cpp; do
    n=$(basename "$f" .cpp)
    HARNESSES+=("${n%_fuzz}")
  done
fi

targets=()
for name in "${HARNESSES[@]}"; do
  [ -f "fuzz/${name}_fuzz.cpp" ] || { log "no harness $name (fuzz/${name}_fuzz.cpp)"; exit 2; }
  targets+=("${name}_fuzz")
done
build_started=$SECONDS
cmake --build "$BUILD" -j"$(nproc)" --target "${targets[@]}" >&2
build_s=$((SECONDS - build_started))
runs_started=$SECONDS

mkdir -p "$BUILD/findings" "$BUILD/logs"
run_one() {
  local name=$1 corpus="$BUILD/corpus/$1" logf="$BUILD/logs/$1.log"
  mkdir -p "$corpus"
  cp -n fuzz/corpus/"$name"/* "$corpus"/ 2>/dev/null || true
  local limit=(-max_total_time="$SECONDS_EACH")
  [ -n "${FUZZ_RUNS:-}" ] && limit=(-runs="$FUZZ_RUNS")
  local fork=()
  [ "$FORK" -gt 1 ] && fork=(-fork="$FORK" -ignore_crashes=0 -ignore_timeouts=0 -ignore_ooms=0)
  # Leaks are checked at exit of each input (detect_leaks); UBSan findings abort.
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
    "$BUILD/fuzz/${name}_fuzz" "${limit[@]}" "${fork[@]}" -timeout="${FUZZ_TIMEOUT:-10}" -rss_limit_mb="${FUZZ_RSS_MB:-2048}" \
    -max_len="${FUZZ_MAX_LEN:-65536}" -seed="${FUZZ_SEED:-0}" -print_final_stats=1 -artifact_prefix="$BUILD/findings/$name-" \
    "$corpus" >"$logf" 2>&1
}

pids=()
status=0
for name in "${HARNESSES[@]}"; do
  log "$name: $([ -n "${FUZZ_RUNS:-}" ] && echo "$FUZZ_RUNS runs" || echo "$SECONDS_EACH s")"
  run_one "$name" &
  pids+=($!)
  if [ ${#pids[@]} -ge "$JOBS" ]; then
    # The next harness starts when any one ends, not the oldest (their lengths differ tenfold).
    ended=""
    wait -n -p ended "${pids[@]}" || status=1
    remaining=()
    for p in "${pids[@]}"; do [ "$p" = "$ended" ] || remaining+=("$p"); done
    pids=("${remaining[@]}")
  fi
done
for p in "${pids[@]}"; do wait "$p" || status=1; done

printf '%-14s %12s %9s %7s %7s %7s %8s\n' harness executions exec/s edges features corpus findings
for name in "${HARNESSES[@]}"; do
  logf="$BUILD/logs/$name.log"
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$logf" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$logf" | tail -1)
  if [ "$FORK" -gt 1 ]; then  # fork mode prints no stat:: lines, a "#N: ... time: Ss" per job
    execs=$(grep -ao '^#[0-9]*:' "$logf" | tail -1 | tr -d '#:')
    secs=$(grep -a '^#[0-9]*:' "$logf" | tail -1 | sed -n 's/.* time: \([0-9]*\)s job.*/\1/p')
    [ -n "$execs" ] && [ "${secs:-0}" -gt 0 ] && rate=$((execs / secs))
  fi
  cov=$(grep -ao 'cov: [0-9]*' "$logf" | tail -1 | cut -d' ' -f2)
  ft=$(grep -ao 'ft: [0-9]*' "$logf" | tail -1 | cut -d' ' -f2)
  files=$(find "$BUILD/corpus/$name" -type f | wc -l)
  # slow-unit-* are inputs that once took over 10 s of wall time (a busy or niced machine): kept to
  # look at, not findings; a real hang is a timeout-* (-timeout).
  found=$(find "$BUILD/findings" -name "$name-*" ! -name "$name-slow-unit-*" -type f | wc -l)
  printf '%-14s %12s %9s %7s %7s %7s %8s\n' "$name" "${execs:-?}" "${rate:-?}" "${cov:-?}" "${ft:-?}" "$files" "$found"
  [ "$found" -eq 0 ] || status=1
done
# For .ci/run's stage table: "<tree> <install s> <build s> <run s>" (fuzz.sh installs nothing).
[ -n "${PR_STAGE_TIMES:-}" ] && echo "$BUILD 0 $build_s $((SECONDS - runs_started))" >>"$PR_STAGE_TIMES"
[ $status -eq 0 ] || log "findings (or a harness that failed): see $BUILD/findings and $BUILD/logs"
exit $status
