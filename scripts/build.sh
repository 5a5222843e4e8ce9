#!/usr/bin/env bash
# Configures and builds primereach (and its tests) into build/.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc 2>/dev/null || echo 2)
# Ninja for a new tree: it starts a target's compiles before the libraries it links are done (a
# clean build 11 % shorter than with Makefiles, docs/benchmarks.md); an existing tree keeps its generator.
generator=()
[ -f build/CMakeCache.txt ] || generator=(-G Ninja)
cmake "${generator[@]}" -S . -B build -DCMAKE_BUILD_TYPE="${CMAKE_BUILD_TYPE:-RelWithDebInfo}" >/dev/null
cmake --build build -j"$jobs"
