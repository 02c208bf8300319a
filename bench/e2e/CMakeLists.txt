# End-to-end latency benchmark (bench/README.md): driver lps_bench_e2e and the
# pass-through baseline lps_bench_echo. Needs the DDS wire types (idl/).
if(NOT TARGET lps::dds_types)
  message(STATUS "bench/e2e: lps::dds_types not available (LPS_BUILD_NODE=OFF?), skipping")
  return()
endif()
find_package(nlohmann_json REQUIRED)

add_executable(lps_bench_echo lps_bench_echo.cc)
target_link_libraries(lps_bench_echo PRIVATE lps::dds_types lps::warnings CLI11::CLI11)

add_executable(lps_bench_e2e lps_bench_e2e.cc)
# GCC 12 + ASan: a -Wmaybe-uninitialized false positive inside libstdc++'s <regex>
# (see tests/bearing_tests.cmake); not an error in sanitizer builds.
if(LPS_SANITIZE)
  set_source_files_properties(lps_bench_e2e.cc PROPERTIES COMPILE_OPTIONS -Wno-error=maybe-uninitialized)
endif()
target_link_libraries(lps_bench_e2e PRIVATE lps::core lps::dds_types lps::warnings CLI11::CLI11
                      nlohmann_json::nlohmann_json)
add_dependencies(lps_bench_e2e lps_bench_echo)
if(TARGET lps_node)
  add_dependencies(lps_bench_e2e lps_node)
endif()
# Shards and hot standby (issue 18, bench/e2e/SCALE.md): lps_sim_pub, two
# lps_node processes and a reader; also the ctest functional tests
# (tests/node_tests.cmake).
add_executable(lps_bench_failover lps_bench_failover.cc)
target_link_libraries(lps_bench_failover PRIVATE lps::core lps::dds_types lps::warnings CLI11::CLI11
                      nlohmann_json::nlohmann_json)
if(TARGET lps_node)
  add_dependencies(lps_bench_failover lps_node lps_sim_pub)
endif()
# Shard filtering cost, content filter vs partitions (bench/e2e/SCALE.md).
add_executable(lps_bench_filter lps_bench_filter.cc)
target_link_libraries(lps_bench_filter PRIVATE lps::core lps::dds_types lps::warnings CLI11::CLI11)
add_subdirectory(pingpong)
