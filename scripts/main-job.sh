#!/usr/bin/env bash
# The main job on a fresh machine: install the Debian packages, build, and run `primereach demo`
# (generate recordings, curate them and — when the data path exists — the bundled real samples
# and mocap, print the statistics table; then pretrain, fine-tune, generate with every method and
# print the evaluation table; about 15 minutes on 2 cores). Output: runs/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
./scripts/build.sh
./build/primereach demo --out "${1:-runs/demo}" --data "${PRIMEREACH_DATA:-../shared/data}"
