# libFuzzer harnesses (LPS_FUZZ=ON, clang): bench/fuzz/README.md.
# The project's code is instrumented by the top-level LPS_FUZZ flags
# (fuzzer-no-link, ASan, UBSan); the harnesses link libFuzzer's main.

set(LPS_FUZZ_CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus)

# lps_add_fuzzer(<name> SOURCES <src>... [LIBS <lib>...] MAX_LEN <n> [DICT <file>])
# Builds fuzz_<name> and registers the ctest smoke run fuzz_<name>_smoke:
# 2000 runs from the seeds in corpus/<name> (read only: new inputs go to the
# build tree).
function(lps_add_fuzzer name)
  cmake_parse_arguments(F "" "MAX_LEN;DICT" "SOURCES;LIBS" ${ARGN})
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
  set(args -runs=2000 -max_len=${F_MAX_LEN} -seed=1)
  if(F_DICT)
    list(APPEND args -dict=${CMAKE_CURRENT_SOURCE_DIR}/${F_DICT})
  endif()
  add_test(NAME ${target}_smoke COMMAND ${target} ${args} ${out} ${LPS_FUZZ_CORPUS}/${name})
  set_tests_properties(${target}_smoke PROPERTIES TIMEOUT 300 LABELS fuzz)
endfunction()

lps_add_fuzzer(timing_csv SOURCES fuzz_timing_csv.cc MAX_LEN 512)
if(TARGET lps::node_core)
  lps_add_fuzzer(config SOURCES fuzz_config.cc LIBS lps::node_core MAX_LEN 4096 DICT yaml.dict)
  lps_add_fuzzer(sample SOURCES fuzz_sample.cc LIBS lps::node_core MAX_LEN 2048)
  add_executable(fuzz_make_seeds fuzz_make_seeds.cc)
  target_link_libraries(fuzz_make_seeds PRIVATE lps::core lps::node_core lps::warnings)
  target_compile_definitions(fuzz_make_seeds PRIVATE LPS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
else()
  message(STATUS "LPS_FUZZ: LPS_BUILD_NODE is OFF: only fuzz_timing_csv (config and sample need lps_node_core)")
endif()
