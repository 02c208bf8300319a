# lps_bench_pingpong: data-sharing vs shared-memory transport round trip
# (run_pingpong.sh). Its own wire types, pingpong.idl, compiled at build time
# by fastddsgen as idl/CMakeLists.txt does for lps.idl. Configured from
# bench/e2e, so fastddsgen, fastrtps and nlohmann_json are already found.
set(PP_IDL ${CMAKE_CURRENT_SOURCE_DIR}/pingpong.idl)
set(PP_IDL_OUT ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(PP_IDL_GEN
  ${PP_IDL_OUT}/pingpong.h ${PP_IDL_OUT}/pingpong.cxx
  ${PP_IDL_OUT}/pingpongPubSubTypes.h ${PP_IDL_OUT}/pingpongPubSubTypes.cxx)
add_custom_command(
  OUTPUT ${PP_IDL_GEN}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${PP_IDL_OUT}
  COMMAND ${FASTDDSGEN} -cs -replace -d ${PP_IDL_OUT} ${PP_IDL}
  DEPENDS ${PP_IDL}
  COMMENT "fastddsgen pingpong.idl"
  VERBATIM)

add_executable(lps_bench_pingpong lps_bench_pingpong.cc
               ${PP_IDL_OUT}/pingpong.cxx ${PP_IDL_OUT}/pingpongPubSubTypes.cxx)
# Generated code: a system include directory so its warnings stay out of ours.
target_include_directories(lps_bench_pingpong SYSTEM PRIVATE ${PP_IDL_OUT})
target_compile_definitions(lps_bench_pingpong PRIVATE
  LPS_PINGPONG_DEFAULT_QOS="${CMAKE_CURRENT_SOURCE_DIR}/profiles.xml")
target_link_libraries(lps_bench_pingpong PRIVATE fastrtps fastcdr lps::warnings CLI11::CLI11
                      nlohmann_json::nlohmann_json)
