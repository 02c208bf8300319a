#!/usr/bin/env bash
# Builds LPS with sanitizers into a build directory of its own and runs tests there.
#   scripts/sanitize.sh asan [ctest args...]   AddressSanitizer + UndefinedBehaviorSanitizer, whole suite (build-asan/)
#   scripts/sanitize.sh tsan [ctest args...]   ThreadSanitizer, the node's tests (build-tsan/)
# A finding fails the test that hits it. Third-party findings are suppressed
# only by name, in tests/sanitizers/*.supp and tests/sanitizer_env.cmake, each
# with a comment naming it.
set -euo pipefail
cd "$(dirname "$0")/.."
kind=${1:?usage: scripts/sanitize.sh asan|tsan [ctest args...]}
shift
bash scripts/setup.sh
supp="$PWD/tests/sanitizers"
LAUNCHER=()
command -v ccache >/dev/null && LAUNCHER=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
case "$kind" in
  asan)
    dir=${LPS_ASAN_BUILD_DIR:-build-asan}
    cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DLPS_SANITIZE=address,undefined "${LAUNCHER[@]}" >/dev/null
    cmake --build "$dir" -j "$(nproc)"
    export ASAN_OPTIONS="detect_leaks=1:strict_string_checks=1:check_initialization_order=1:detect_stack_use_after_return=1"
    export LSAN_OPTIONS="suppressions=$supp/lsan.supp:print_suppressions=0"
    export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$supp/ubsan.supp"
    ctest --test-dir "$dir" --output-on-failure -j "$(nproc)" --timeout 900 "$@"
    ;;
  tsan)
    dir=${LPS_TSAN_BUILD_DIR:-build-tsan}
    cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DLPS_SANITIZE=thread -DLPS_BUILD_BENCH=OFF "${LAUNCHER[@]}" >/dev/null
    cmake --build "$dir" -j "$(nproc)" --target node_core_test node_dds_test
    export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$supp/tsan.supp"
    ctest --test-dir "$dir" --output-on-failure -j "$(nproc)" --timeout 900 -R '^node_(core|dds)_test$' "$@"
    ;;
  *) echo "unknown sanitizer set '$kind' (asan or tsan)" >&2; exit 2 ;;
esac
