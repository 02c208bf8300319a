# DDS node tests (issue 5). Unit tests of the non-DDS classes, and in-process
# DDS tests over loopback (a unique domain id per test case).
if(TARGET lps_node_dds)
  lps_add_test(node_core_test SOURCES node_core_test.cpp LIBS lps::node_core TIMEOUT 60)
  lps_add_test(node_dds_test SOURCES node_dds_test.cpp LIBS lps::node_dds TIMEOUT 120)
  target_compile_definitions(node_dds_test PRIVATE LPS_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
  add_dependencies(node_dds_test lps_node lps_sim_pub lps_echo)
endif()
