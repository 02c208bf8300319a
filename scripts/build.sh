#!/usr/bin/env bash
# Configures and builds LPS (Release) into ${LPS_BUILD_DIR:-build}.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
BUILD=${LPS_BUILD_DIR:-build}
# ccache, when the machine has it, makes rebuilds cheap; it is optional.
LAUNCHER=()
command -v ccache >/dev/null && LAUNCHER=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=Release "${LAUNCHER[@]}" >/dev/null
cmake --build "$BUILD" -j "$(nproc)"
