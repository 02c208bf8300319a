# DDS node tests. Unit tests of the non-DDS classes, and in-process
# DDS tests over loopback (a unique domain id per test case).
if(TARGET lps_node_dds)
  lps_add_test(node_core_test SOURCES node_core_test.cpp LIBS lps::node_core TIMEOUT 60)
  lps_add_test(node_dds_test SOURCES node_dds_test.cpp LIBS lps::node_dds TIMEOUT 120)
  target_compile_definitions(node_dds_test PRIVATE LPS_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
  add_dependencies(node_dds_test lps_node lps_sim_pub lps_echo)
  # Body mode (fixed transmitters, docs/bodies.md): BodyCore, and BodyNode
  # over loopback against the offline tracker (domains 195-199).
  lps_add_test(body_node_test SOURCES body_node_test.cpp LIBS lps::node_dds TIMEOUT 120)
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
# Shards and hot standby (docs/node.md): lps_sim_pub, two lps_node
# processes and lps_bench_failover's reader, each pose identified by
# (transmitter_id, sweep) and attributed to its node by the writer's GUID.
# node_shard: config/two_transmitters.yaml split into two shards; every
# transmitter served, each by its own shard's node only, no duplicate.
# node_failover: a primary (strength 20) and a hot standby (10); the primary
# is killed with SIGKILL; the reader must see the standby's poses for every
# transmitter, no standby pose before the kill, no duplicate. The lease is
# 0.5 s here (not the 50 ms default) so that a loaded machine (ctest -j2,
# ASan) does not expire a live primary: this checks function, not speed
# (the failover times are bench/e2e/SCALE.md's). Domains 200-201.
if(TARGET lps_bench_failover AND TARGET lps_node AND TARGET lps_sim_pub)
  add_test(NAME node_shard
           COMMAND $<TARGET_FILE:lps_bench_failover> --mode shard --config ${PROJECT_SOURCE_DIR}/config/two_transmitters.yaml
                   --domain 200 --duration 2 --timeout 30 --logdir ${CMAKE_BINARY_DIR}/test_logs/node_shard)
  add_test(NAME node_failover
           COMMAND $<TARGET_FILE:lps_bench_failover> --mode failover --rounds 1 --warm 1.5 --lease 0.5
                   --config ${PROJECT_SOURCE_DIR}/config/two_transmitters.yaml --domain 201 --timeout 30
                   --logdir ${CMAKE_BINARY_DIR}/test_logs/node_failover)
  set_tests_properties(node_shard node_failover PROPERTIES TIMEOUT 120)
endif()
