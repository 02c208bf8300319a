# lps_bench_micro: solver micro-benchmarks (Google Benchmark). See bench/README.md.
add_executable(lps_bench_micro lps_bench_micro.cc)
target_link_libraries(lps_bench_micro PRIVATE lps::core lps::node_core lps::warnings benchmark::benchmark ${CMAKE_DL_LIBS})
# Export the counting operator new/delete so that dlopen'ed plugins resolve to it.
set_target_properties(lps_bench_micro PROPERTIES ENABLE_EXPORTS ON)
if(LPS_SANITIZE MATCHES address)
  # It interposes malloc to count each solve's allocations, which cannot
  # coexist with ASan's allocator, so no test runs it there
  # (tests/bench_tests.cmake): not built by default in a sanitizer build.
  set_target_properties(lps_bench_micro PROPERTIES EXCLUDE_FROM_ALL ON)
endif()
get_property(_lps_plugins GLOBAL PROPERTY LPS_PLUGIN_TARGETS)
if(_lps_plugins)
  add_dependencies(lps_bench_micro ${_lps_plugins})
endif()
