# Interoperability with another DDS vendor: clients written with
# Cyclone DDS's C API against the IDL only (idl/lps.idl and
# idl/ros2/ros2_msgs.idl compiled by Cyclone's idlc), run against lps_node.
# Optional at configure time: without Cyclone DDS (cyclonedds-dev and
# cyclonedds-tools, which scripts/setup.sh installs) they are skipped.
# Domains 180-189 are these tests' (docs/ci.md).
if(NOT TARGET lps_node)
  return()
endif()
find_package(CycloneDDS QUIET CONFIG)
if(NOT CycloneDDS_FOUND OR NOT COMMAND idlc_generate)
  message(STATUS "Cyclone DDS not found: the Cyclone interop tests are skipped "
                 "(apt-get install cyclonedds-dev cyclonedds-tools)")
  return()
endif()
message(STATUS "Cyclone DDS ${CycloneDDS_VERSION}: interop tests interop_cyclone_* enabled")
enable_language(C)
idlc_generate(TARGET lps_cyclone_types
  FILES ${PROJECT_SOURCE_DIR}/idl/lps.idl ${PROJECT_SOURCE_DIR}/idl/ros2/ros2_msgs.idl
  DEFAULT_EXTENSIBILITY final)
add_executable(lps_cyclone_client ${CMAKE_CURRENT_SOURCE_DIR}/interop/lps_cyclone_client.c)
target_link_libraries(lps_cyclone_client PRIVATE lps_cyclone_types CycloneDDS::ddsc)
set_target_properties(lps_cyclone_client PROPERTIES C_STANDARD 11 RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
target_compile_options(lps_cyclone_client PRIVATE -Wall -Wextra -Werror)

set(_lps_interop ${CMAKE_CURRENT_SOURCE_DIR}/interop/cyclone_interop.sh)
# (a) + (b): a default-QoS Cyclone writer drives lps_node; lps/pose agrees with
# lps_solve on the same timings; a ROS 2-named Cyclone reader gets correct
# PoseWithCovarianceStamped (and twist, /tf) samples.
add_test(NAME interop_cyclone_drive COMMAND bash ${_lps_interop} drive ${CMAKE_BINARY_DIR} 181)
# (c): Fast DDS 2.9 cannot read XCDR2: an XCDR2 writer is refused and the
# refusal is in the node's log and health, no timing gets through.
add_test(NAME interop_cyclone_xcdr2 COMMAND bash ${_lps_interop} xcdr2 ${CMAKE_BINARY_DIR} 182)
set_tests_properties(interop_cyclone_drive interop_cyclone_xcdr2 PROPERTIES TIMEOUT 120 LABELS "dds;interop")
add_custom_target(lps_interop_deps ALL DEPENDS lps_cyclone_client)
add_dependencies(lps_interop_deps lps_node lps_sim lps_solve)
