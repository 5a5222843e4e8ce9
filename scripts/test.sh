#!/usr/bin/env bash
# The test job on a fresh machine: install the Debian packages, build, run every test (ctest).
# Tests that need the bundled data read it from ../shared/data (or $PRIMEREACH_DATA) and skip
# themselves when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
./scripts/build.sh
cd build
ctest --output-on-failure -j"$(nproc 2>/dev/null || echo 2)" --timeout 900
