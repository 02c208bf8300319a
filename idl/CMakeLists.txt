# LPS DDS wire types: lps.idl compiled at build time by fastddsgen (the
# generated sources are build outputs, never committed).
find_package(fastcdr REQUIRED)
find_package(fastrtps REQUIRED)
find_program(FASTDDSGEN fastddsgen REQUIRED)

set(LPS_IDL ${CMAKE_CURRENT_SOURCE_DIR}/lps.idl)
set(LPS_IDL_OUT ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(LPS_IDL_GEN
  ${LPS_IDL_OUT}/lps.h ${LPS_IDL_OUT}/lps.cxx
  ${LPS_IDL_OUT}/lpsPubSubTypes.h ${LPS_IDL_OUT}/lpsPubSubTypes.cxx)
add_custom_command(
  OUTPUT ${LPS_IDL_GEN}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${LPS_IDL_OUT}
  COMMAND ${FASTDDSGEN} -cs -replace -d ${LPS_IDL_OUT} ${LPS_IDL}
  DEPENDS ${LPS_IDL}
  COMMENT "fastddsgen lps.idl"
  VERBATIM)

add_library(lps_dds_types SHARED ${LPS_IDL_OUT}/lps.cxx ${LPS_IDL_OUT}/lpsPubSubTypes.cxx)
add_library(lps::dds_types ALIAS lps_dds_types)
# Generated code: include as a system directory so its warnings stay out of ours.
target_include_directories(lps_dds_types SYSTEM PUBLIC $<BUILD_INTERFACE:${LPS_IDL_OUT}>)
target_link_libraries(lps_dds_types PUBLIC fastrtps fastcdr)
install(TARGETS lps_dds_types LIBRARY DESTINATION lib)
