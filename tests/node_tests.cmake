# DDS node tests (issue 5). Unit tests of the non-DDS classes, and in-process
# DDS tests over loopback (a unique domain id per test case).
if(TARGET lps_node_dds)
  lps_add_test(node_core_test SOURCES node_core_test.cpp LIBS lps::node_core TIMEOUT 60)
  lps_add_test(node_dds_test SOURCES node_dds_test.cpp LIBS lps::node_dds TIMEOUT 120)
  target_compile_definitions(node_dds_test PRIVATE LPS_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
  add_dependencies(node_dds_test lps_node lps_sim_pub lps_echo)
endif()
if(TARGET lps_node AND TARGET lps_sim_pub AND TARGET lps_echo)
  # The tools and the demo script together, briefly: lps_node + lps_sim_pub +
  # lps_echo --json for 3 s on domain 156 (ctest's domains are 150-169, below
  # the script's own default 170 + PID % 60 for interactive runs); passes when
  # poses matched to the simulated truth come back.
  add_test(NAME node_live_demo COMMAND ${PROJECT_SOURCE_DIR}/scripts/live_demo.sh ${CMAKE_BINARY_DIR})
  set_tests_properties(node_live_demo PROPERTIES
    ENVIRONMENT "LPS_DEMO_SECONDS=3;LPS_DEMO_JSON=1;LPS_DEMO_DOMAIN=156"
    PASS_REGULAR_EXPRESSION "\"matched_truth\": [1-9][0-9]+"
    TIMEOUT 60)
endif()
