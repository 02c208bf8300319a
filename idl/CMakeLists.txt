# LPS DDS wire types: lps.idl compiled at build time by fastddsgen (the
# generated sources are build outputs, never committed).
find_package(fastcdr REQUIRED)
find_package(fastrtps REQUIRED)
find_program(FASTDDSGEN fastddsgen REQUIRED)

lps_fastddsgen(LPS_IDL_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/lps.idl)
# ROS 2 wire types (issue 16, docs/ros2.md): ROS 2's DDS names and layouts, no ROS needed.
lps_fastddsgen(LPS_ROS2_IDL_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/ros2/ros2_msgs.idl)

add_library(lps_dds_types SHARED ${LPS_IDL_SOURCES} ${LPS_ROS2_IDL_SOURCES})
add_library(lps::dds_types ALIAS lps_dds_types)
# Generated code: include as a system directory so its warnings stay out of ours.
target_include_directories(lps_dds_types SYSTEM PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/generated>)
target_link_libraries(lps_dds_types PUBLIC fastrtps fastcdr)
install(TARGETS lps_dds_types LIBRARY DESTINATION lib)
