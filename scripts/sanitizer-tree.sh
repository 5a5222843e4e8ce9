#!/usr/bin/env bash
# Configures a sanitizer build tree and prints its folder (scripts/test.sh --sanitize, scripts/fuzz.sh):
#
#   scripts/sanitizer-tree.sh address,undefined   build-asan/: ASan+UBSan, and the fuzz harnesses
#   scripts/sanitizer-tree.sh thread              build-tsan/: TSan
#
# One ASan+UBSan tree serves both the suite and the libFuzzer harnesses (PR_FUZZ); clang builds it,
# ~1.8x faster than gcc would (docs/benchmarks.md, "Build and CI"). The TSan tree stays with gcc:
# under clang's TSan a race inside TBB's hand-over is reported with the runtime's memcpy on top,
# which the suppressions (scripts/sanitizers/tsan.supp, race_top:^tbb::detail::) cannot tell from
# a copy of our own. Both are -O1 without debug info: reports still name the functions; for file
# and line, configure with PR_SANITIZE_OPT="-O1 -g". A tree configured otherwise (another compiler
# or generator) is made anew.
set -euo pipefail
cd "$(dirname "$0")/.."
kind=${1:-}
case $kind in
  address,undefined | undefined,address) kind=address,undefined; dir=build-asan; fuzz=ON; cc=clang; cxx=clang++ ;;
  thread) dir=build-tsan; fuzz=OFF; cc=gcc; cxx=g++ ;;
  *) echo "sanitizer-tree.sh: address,undefined or thread, not '$kind'" >&2; exit 64 ;;
esac
command -v $cxx >/dev/null || { echo "sanitizer-tree.sh: $cxx is missing (scripts/install-deps.sh)" >&2; exit 69; }
opt=${PR_SANITIZE_OPT:--O1 -g0}
cache=$dir/CMakeCache.txt
if [ -f "$cache" ] && ! { grep -q '^CMAKE_GENERATOR:INTERNAL=Ninja$' "$cache" && grep -q "^CMAKE_CXX_COMPILER:.*/$cxx\$" "$cache"; }; then
  echo "sanitizer-tree.sh: $dir was configured with another compiler or generator; making it anew" >&2
  rm -rf "$dir"
fi
generator=()
[ -f "$cache" ] || generator=(-G Ninja)
CC=$cc CXX=$cxx cmake "${generator[@]}" -S . -B "$dir" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_CXX_FLAGS_RELEASE="$opt -DNDEBUG" -DPR_SANITIZE="$kind" -DPR_FUZZ="$fuzz" -DPR_BUILD_BENCHMARKS=OFF >/dev/null
echo "$dir"
