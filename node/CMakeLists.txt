# The DDS node (lps_node), its non-DDS core (validation, dispatch, health),
# and the live tools lps_sim_pub and lps_echo.
find_package(fastcdr REQUIRED)
find_package(fastrtps REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json REQUIRED)

# DDS wire types (idl/lps.idl -> fastddsgen at build time): lps::dds_types.
add_subdirectory(${PROJECT_SOURCE_DIR}/idl ${CMAKE_BINARY_DIR}/idl)

# Non-DDS logic, testable without a participant.
add_library(lps_node_core SHARED
  src/node_options.cc
  src/security_options.cc
  src/validator.cc
  src/health.cc
  src/dispatcher.cc
  src/dispatcher_queue.cc
  src/dispatcher_process.cc
  src/dispatcher_prewarm.cc
  src/node_core.cc
  src/sim_source.cc
  src/qos_watch.cc
  src/hub_clock.cc
  src/body_core.cc)
add_library(lps::node_core ALIAS lps_node_core)
target_include_directories(lps_node_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(lps_node_core PUBLIC lps::core spdlog::spdlog Threads::Threads PRIVATE lps::warnings)
install(TARGETS lps_node_core LIBRARY DESTINATION lib)

# DDS glue: participant, topics, QoS profiles, listeners, conversions.
add_library(lps_node_dds SHARED
  src/dds_common.cc
  src/dds_node.cc
  src/dds_qos.cc
  src/ros2_output.cc
  src/ros2_imu_input.cc
  src/body_node.cc
  src/ros2_body_output.cc)
add_library(lps::node_dds ALIAS lps_node_dds)
target_link_libraries(lps_node_dds PUBLIC lps::node_core lps::dds_types PRIVATE lps::warnings)
install(TARGETS lps_node_dds LIBRARY DESTINATION lib)

lps_add_tool(lps_node SOURCES lps_node.cc LIBS lps::node_dds CLI11::CLI11)
lps_add_tool(lps_sim_pub SOURCES lps_sim_pub.cc LIBS lps::node_dds CLI11::CLI11)
lps_add_tool(lps_echo SOURCES lps_echo.cc LIBS lps::node_dds CLI11::CLI11 nlohmann_json::nlohmann_json)
# The node loads solver plugins at run time: build them with it.
get_property(_lps_plugins GLOBAL PROPERTY LPS_PLUGIN_TARGETS)
if(_lps_plugins)
  add_dependencies(lps_node ${_lps_plugins})
endif()
