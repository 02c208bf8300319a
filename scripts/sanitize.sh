#!/usr/bin/env bash
# Builds LPS with sanitizers into a build directory of its own and runs tests there.
#   scripts/sanitize.sh asan [ctest args...]   AddressSanitizer + UndefinedBehaviorSanitizer, whole suite (build-asan/)
#   scripts/sanitize.sh tsan [ctest args...]   ThreadSanitizer, the node's tests (build-tsan/)
# A finding fails the test that hits it. The run-time options and the
# suppressions are set per test by tests/sanitizer_env.cmake (so plain ctest
# in the build directory uses them too); third-party findings are suppressed
# only by name, in tests/sanitizers/*.supp and there, each with a comment
# naming it.
set -euo pipefail
cd "$(dirname "$0")/.."
kind=${1:?usage: scripts/sanitize.sh asan|tsan [ctest args...]}
shift
bash scripts/setup.sh
# -O1 and line tables only (-g1): what the reports need (file:line stacks),
# measured a third faster to compile than RelWithDebInfo's -O2 -g (docs/ci.md).
OPT="-O1 -g1 -DNDEBUG"
LAUNCHER=()
command -v ccache >/dev/null && LAUNCHER=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
case "$kind" in
  asan)
    dir=${LPS_ASAN_BUILD_DIR:-build-asan}
    cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=$OPT" \
          -DLPS_SANITIZE=address,undefined "${LAUNCHER[@]}" >/dev/null
    cmake --build "$dir" -j "$(nproc)"
    ctest --test-dir "$dir" --output-on-failure -j "$(nproc)" --timeout 900 "$@"
    ;;
  tsan)
    dir=${LPS_TSAN_BUILD_DIR:-build-tsan}
    cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=$OPT" \
          -DLPS_SANITIZE=thread -DLPS_BUILD_BENCH=OFF "${LAUNCHER[@]}" >/dev/null
    cmake --build "$dir" -j "$(nproc)" --target node_core_test node_dds_test
    ctest --test-dir "$dir" --output-on-failure -j "$(nproc)" --timeout 900 -R '^node_(core|dds)_test$' "$@"
    ;;
  *) echo "unknown sanitizer set '$kind' (asan or tsan)" >&2; exit 2 ;;
esac
