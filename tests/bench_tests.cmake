# Benchmark smoke tests (issue 6): each benchmark binary runs briefly and must
# exit cleanly. No wall-clock thresholds: the numbers are not checked here.
if(LPS_BUILD_BENCH)
  add_test(NAME bench_micro_smoke
           COMMAND $<TARGET_FILE:lps_bench_micro> --benchmark_min_time=0.01
                   "--benchmark_filter=^(HitAngles|TimingToAngles|FinalizeResult)/6$|^Solve/.*/6$|^Pipeline/.*/frozen/6$")
  set_tests_properties(bench_micro_smoke PROPERTIES TIMEOUT 120 LABELS bench)
  if(LPS_BUILD_NODE)
    # Driver against the echo baseline and against lps_node, ~2 s of 30 Hz each
    # (own DDS domains so that concurrent tests do not cross-talk: ctest uses
    # 150-159 here and in node_tests.cmake, 160-169 in node_dds_test, all below
    # scripts/live_demo.sh's default 170 + PID % 60).
    add_test(NAME bench_e2e_echo_smoke
             COMMAND $<TARGET_FILE:lps_bench_e2e> --case echo:1:30:2 --warmup 0.5 --domain 150
                     --logdir ${CMAKE_CURRENT_BINARY_DIR} --out ${CMAKE_CURRENT_BINARY_DIR}/e2e_echo_smoke.json)
    add_test(NAME bench_e2e_node_smoke
             COMMAND $<TARGET_FILE:lps_bench_e2e> --case node:1:30:2 --warmup 0.5 --domain 151
                     --logdir ${CMAKE_CURRENT_BINARY_DIR})
    set_tests_properties(bench_e2e_echo_smoke bench_e2e_node_smoke PROPERTIES TIMEOUT 120 LABELS bench)
    set_tests_properties(bench_e2e_echo_smoke PROPERTIES FIXTURES_SETUP e2e_json)
    # The paired runner (echo and node driven at the same time), one 2 s round.
    add_test(NAME bench_e2e_paired_smoke
             COMMAND ${PROJECT_SOURCE_DIR}/bench/e2e/run_paired.sh ${CMAKE_BINARY_DIR}
                     ${CMAKE_CURRENT_BINARY_DIR}/e2e_paired_smoke 2 1 1)
    set_tests_properties(bench_e2e_paired_smoke PROPERTIES TIMEOUT 120 LABELS bench
                         ENVIRONMENT "LPS_BENCH_DOMAIN=153" PASS_REGULAR_EXPRESSION "\\| 1 \\| [0-9]+ \\| [0-9]+ \\|")
    if(TARGET lps_bench_pingpong)
      # Data-sharing ping-pong (bench/e2e/pingpong): pong in the background,
      # 1 s of ping with the unkeyed type over data-sharing ON (creation fails
      # if data-sharing cannot be used).
      add_test(NAME bench_pingpong_smoke
               COMMAND bash -c "\"$0\" --role pong --type unkeyed --profile ds_on_rel --domain 152 --pong-timeout 30 & p=$!; \"$0\" --role ping --type unkeyed --profile ds_on_rel --domain 152 --seconds 1 --rate 100; r=$?; kill $p 2>/dev/null; wait $p; exit $r"
                       $<TARGET_FILE:lps_bench_pingpong>)
      set_tests_properties(bench_pingpong_smoke PROPERTIES TIMEOUT 60 LABELS bench)
    endif()
    if(TARGET lps_bench_plot)
      # The plot of that run: a PNG is written (its content is not checked).
      add_test(NAME bench_plot_smoke
               COMMAND $<TARGET_FILE:lps_bench_plot> --out ${CMAKE_CURRENT_BINARY_DIR}/e2e_echo_smoke.png
                       ${CMAKE_CURRENT_BINARY_DIR}/e2e_echo_smoke.json)
      set_tests_properties(bench_plot_smoke PROPERTIES TIMEOUT 60 LABELS bench FIXTURES_REQUIRED e2e_json)
    endif()
  endif()
endif()
