# libFuzzer harnesses (LPS_FUZZ=ON, clang): bench/fuzz/README.md.
# The project's code is instrumented by the top-level LPS_FUZZ flags
# (fuzzer-no-link, ASan, UBSan); the harnesses link libFuzzer's main.

find_package(spdlog REQUIRED)

# The solver plugins are Eigen loops: comparison tracing there (trace-cmp,
# part of -fsanitize=fuzzer-no-link) made a solve ~7 ms and fuzz_sample
# 22 exec/s, and guides nothing the harnesses' inputs decide. Edge coverage,
# ASan and UBSan stay on.
get_property(_plugins GLOBAL PROPERTY LPS_PLUGIN_TARGETS)
foreach(t IN LISTS _plugins)
  set_property(TARGET ${t} APPEND PROPERTY COMPILE_OPTIONS -fno-sanitize-coverage=trace-cmp)
endforeach()
if(TARGET lps_bearing_svd_core)
  set_property(TARGET lps_bearing_svd_core APPEND PROPERTY COMPILE_OPTIONS -fno-sanitize-coverage=trace-cmp)
endif()

set(LPS_FUZZ_CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus)

# lps_add_fuzzer(<name> SOURCES <src>... [LIBS <lib>...] MAX_LEN <n> [DICT <file>] [SMOKE_RUNS <n>])
# Builds fuzz_<name> and registers the ctest smoke run fuzz_<name>_smoke:
# SMOKE_RUNS (default 2000) inputs from the seeds in corpus/<name> (read
# only: new inputs go to the build tree).
function(lps_add_fuzzer name)
  cmake_parse_arguments(F "" "MAX_LEN;DICT;SMOKE_RUNS" "SOURCES;LIBS" ${ARGN})
  if(NOT F_SMOKE_RUNS)
    set(F_SMOKE_RUNS 2000)
  endif()
  set(target fuzz_${name})
  add_executable(${target} ${F_SOURCES})
  target_link_libraries(${target} PRIVATE lps::core lps::warnings ${F_LIBS})
  target_compile_definitions(${target} PRIVATE LPS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  get_property(plugins GLOBAL PROPERTY LPS_PLUGIN_TARGETS)
  if(plugins)
    add_dependencies(${target} ${plugins})
  endif()
  set(out ${CMAKE_CURRENT_BINARY_DIR}/smoke_corpus/${name})
  file(MAKE_DIRECTORY ${out})
  set(args -runs=${F_SMOKE_RUNS} -max_len=${F_MAX_LEN} -seed=1)
  if(F_DICT)
    list(APPEND args -dict=${CMAKE_CURRENT_SOURCE_DIR}/${F_DICT})
  endif()
  add_test(NAME ${target}_smoke COMMAND ${target} ${args} ${out} ${LPS_FUZZ_CORPUS}/${name})
  set_tests_properties(${target}_smoke PROPERTIES TIMEOUT 300 LABELS fuzz)
endfunction()

lps_add_fuzzer(timing_csv SOURCES fuzz_timing_csv.cc MAX_LEN 1024)
set(_fuzz_targets fuzz_timing_csv)
if(TARGET lps::node_core)
  set(_node_core lps::node_core)
  lps_add_fuzzer(config SOURCES fuzz_config.cc LIBS ${_node_core} MAX_LEN 4096 DICT yaml.dict)
  # ~7 ms of CPU per input (solves under ASan/UBSan): 300 inputs, not 2000.
  lps_add_fuzzer(sample SOURCES fuzz_sample.cc LIBS ${_node_core} MAX_LEN 2048 SMOKE_RUNS 300)
  add_executable(fuzz_make_seeds fuzz_make_seeds.cc)
  target_link_libraries(fuzz_make_seeds PRIVATE lps::core ${_node_core} lps::warnings)
  list(APPEND _fuzz_targets fuzz_config fuzz_sample fuzz_make_seeds)
  target_compile_definitions(fuzz_make_seeds PRIVATE LPS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
else()
  message(STATUS "LPS_FUZZ: LPS_BUILD_NODE is OFF: only fuzz_timing_csv (config and sample need lps_node_core)")
endif()

# Everything of the fuzz build: cmake --build build-fuzz --target lps_fuzz
add_custom_target(lps_fuzz DEPENDS ${_fuzz_targets})
