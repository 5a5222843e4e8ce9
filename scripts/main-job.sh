#!/usr/bin/env bash
# The main job on a fresh machine: install the Debian packages, build, and run `primereach demo`
# (generate recordings, curate them and — when the data path exists — the bundled real samples
# and mocap, then print the statistics table). Output: runs/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
./scripts/build.sh
./build/primereach demo --out "${1:-runs/demo}" --data "${PRIMEREACH_DATA:-../shared/data}"
