#!/usr/bin/env bash
# Installs every Debian package primereach needs to build, test and run.
# Nothing is downloaded at build or run time; this is the only install step.
set -euo pipefail

packages=(
  build-essential cmake pkg-config ninja-build
  libtbb-dev                       # oneTBB flow graph
  libzmq3-dev cppzmq-dev           # ZeroMQ + C++ binding
  libeigen3-dev                    # geometry
  libmsgpack-cxx-dev               # wire codec (header-only)
  libtorch-dev                     # diffusion model (CPU)
  libopenblas0-openmp              # fast BLAS for libtorch (reference BLAS is ~30x slower)
  libdnnl-dev                      # oneDNN's AVX-512 sgemm for the model's products (model/fast_ops.hpp)
  libgtest-dev libgmock-dev libbenchmark-dev
  nlohmann-json3-dev libcli11-dev libspdlog-dev libfmt-dev
  libpng-dev zlib1g-dev
  libzip-dev                       # checkpoints: each zip member's CRC-32 checked before libtorch reads it
  libssl-dev                       # SHA-256 (dataset checksums in evaluation results)
  python3-zmq python3-msgpack      # examples/live_client_mps.py, examples/aria_gen2_bridge.py
  slurm-wlm munge                  # single-node Slurm cluster for the job-array tests (scripts/slurm-cluster.sh)
  graphviz                         # dot: primereach graph --svg, docs/curation-graph.svg
  libcairo2-dev                    # primereach render: stick figures
  libavcodec-dev libavformat-dev libavutil-dev libswscale-dev  # primereach render: .mp4 / .gif
  chromium                         # headless browser for the viewer page's tests
  clang libclang-rt-14-dev         # libFuzzer + sanitizer runtimes: scripts/fuzz.sh (fuzz/)
)
# The viewer page's front-end comes from npm (viewer/web/package-lock.json); Node.js and npm are
# taken from the machine when it has them (nodesource's nodejs bundles npm), else from Debian.
command -v npm >/dev/null 2>&1 || packages+=(nodejs npm)

missing=()
for p in "${packages[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present" >&2
else
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  echo "install-deps: installing ${missing[*]}" >&2
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  echo "install-deps: done" >&2
fi

# three.js, esbuild and playwright-core, exactly as locked; again only when the lock changed.
web="$(dirname "$0")/../viewer/web"
stamp="$web/node_modules/.package-lock.json"
if [ ! -f "$stamp" ] || [ "$web/package-lock.json" -nt "$stamp" ]; then
  echo "install-deps: npm ci in viewer/web" >&2
  (cd "$web" && npm ci --no-audit --no-fund --loglevel=error >&2)
fi
