#!/usr/bin/env bash
# bench-view.sh — how fast a large viewer page opens. Generates recordings (primereach scenario),
# curates them into one dataset of at least MIN sequences (default 1000; more recordings are added
# until it has them), writes the page with the ground truth and one prediction folder (the
# ground-truth joints copied, so every sequence carries two methods), then loads it LOADS times
# (default 3) in headless Chromium (tests/viewer/check_page.mjs --bench) and prints the page size
# and the time from navigation start to window.primereach.ready and to the first frame painted
# after it (each load and the median; the first load of the browser session is the cold one).
#   scripts/bench-view.sh [--min 1000] [--loads 3] [--work DIR] [--binary build/primereach]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
min=1000 loads=3 work="" bin="$here/build/primereach"
while [ $# -gt 0 ]; do
  case "$1" in
    --min) min=$2; shift 2 ;;
    --loads) loads=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    --binary) bin=$2; shift 2 ;;
    *) echo "bench-view.sh: unknown option $1" >&2; exit 64 ;;
  esac
done
[ -x "$bin" ] || { echo "bench-view.sh: $bin is not built" >&2; exit 64; }
if [ -z "$work" ]; then work=$(mktemp -d /tmp/pr-bench-view.XXXXXX); trap 'rm -rf "$work"' EXIT; fi
mkdir -p "$work"

count() { grep -o '"n_frames": *[1-9]' "$work/ds/index.json" | wc -l; }
recs=()
n=0 seed=1
while :; do
  for _ in 1 2 3 4; do
    r="$work/rec$seed"
    [ -d "$r" ] || "$bin" scenario --out "$r" --duration 900 --objects 12 --seed "$seed" >/dev/null 2>&1
    recs+=("$r"); seed=$((seed + 1))
  done
  "$bin" curate --format adt "${recs[@]}" --out "$work/ds" >"$work/curate.log" 2>&1
  n=$(count)
  echo "bench-view: ${#recs[@]} recordings → $n sequences with motion" >&2
  [ "$n" -ge "$min" ] && break
done

# A second method: the ground truth under another name (the page then holds two motions a sequence).
rm -rf "$work/pred" && cp -r "$work/ds/joints" "$work/pred"
start=$(date +%s.%N)
"$bin" view "$work/ds" --pred "$work/pred" --method Copy --out "$work/view.html" 2>"$work/view.log"
end=$(date +%s.%N)
report=$(node "$here/tests/viewer/check_page.mjs" --page "$work/view.html" --node-modules "$here/viewer/web/node_modules" \
              --bench "$loads")
node -e '
const r = JSON.parse(process.argv[1]);
console.log(`page: ${r.sequences} sequences, ${(r.bytes / 1e6).toFixed(1)} MB (written in ${Number(process.argv[2]).toFixed(2)} s)`);
console.log(`navigation → window.primereach.ready: ${r.loads_ms.map((x) => x.toFixed(0)).join(", ")} ms; median ${r.median_ready_ms.toFixed(0)} ms`);
console.log(`navigation → first frame painted after ready: ${r.painted_ms.map((x) => x.toFixed(0)).join(", ")} ms; median ${r.median_painted_ms.toFixed(0)} ms`);
if (r.console_errors.length || r.page_errors.length) { console.log("errors:", r.console_errors, r.page_errors); process.exit(1); }
' "$report" "$(echo "$end - $start" | bc)"
