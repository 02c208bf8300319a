# ROS 2 (docs/ros2.md): the ROS 2 output, the QoS bookkeeping and the
# node.ros2 configuration without DDS (ros2_output_test), and in-process
# interop with Fast DDS peers over loopback (node_interop_test, domains
# 183-189). The Cyclone DDS tests are in interop_tests.cmake.
if(TARGET lps_node_dds)
  lps_add_test(ros2_output_test SOURCES ros2_output_test.cpp LIBS lps::node_dds TIMEOUT 60)
  lps_add_test(node_interop_test SOURCES node_interop_test.cpp LIBS lps::node_dds TIMEOUT 120 LABELS dds)
endif()
