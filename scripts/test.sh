#!/usr/bin/env bash
# The test job on a fresh machine: install the Debian packages, build, run every test (ctest).
# Tests that need the bundled data read it from ../shared/data (or $PRIMEREACH_DATA) and skip
# themselves when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
./scripts/build.sh
cd build
# Tests that need Slurm start the single-node cluster themselves (scripts/slurm-cluster.sh);
# it is stopped here, whatever the result.
status=0
ctest --output-on-failure -j"$(nproc 2>/dev/null || echo 2)" --timeout 900 || status=$?
../scripts/slurm-cluster.sh stop >/dev/null 2>&1 || true
exit "$status"
