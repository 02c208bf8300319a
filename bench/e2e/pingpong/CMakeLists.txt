# lps_bench_pingpong: data-sharing vs shared-memory transport round trip
# (run_pingpong.sh). Its own wire types, pingpong.idl, compiled at build time
# by fastddsgen (lps_fastddsgen, cmake/LpsHelpers.cmake). Configured from
# bench/e2e, so fastddsgen, fastrtps and nlohmann_json are already found.
lps_fastddsgen(PP_IDL_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/pingpong.idl)

add_executable(lps_bench_pingpong lps_bench_pingpong.cc ${PP_IDL_SOURCES})
# Generated code: a system include directory so its warnings stay out of ours.
target_include_directories(lps_bench_pingpong SYSTEM PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_compile_definitions(lps_bench_pingpong PRIVATE
  LPS_PINGPONG_DEFAULT_QOS="${CMAKE_CURRENT_SOURCE_DIR}/profiles.xml")
target_link_libraries(lps_bench_pingpong PRIVATE fastrtps fastcdr lps::warnings CLI11::CLI11
                      nlohmann_json::nlohmann_json)
