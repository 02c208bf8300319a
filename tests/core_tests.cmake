lps_add_test(model_test SOURCES model_test.cpp)
lps_add_test(p3p_test SOURCES p3p_test.cpp)
lps_add_test(tiny_lm_test SOURCES tiny_lm_test.cpp)
lps_add_test(closed_form_3pt_test SOURCES closed_form_3pt_test.cpp)
lps_add_test(config_test SOURCES config_test.cpp)
lps_add_test(timing_test SOURCES timing_test.cpp)
lps_add_test(simulator_test SOURCES simulator_test.cpp)
lps_add_test(pipeline_test SOURCES pipeline_test.cpp)
lps_add_test(tools_test SOURCES tools_test.cpp)
target_compile_definitions(tools_test PRIVATE LPS_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
add_dependencies(tools_test lps_sim lps_solve)
lps_add_test(tracker_test SOURCES tracker_test.cpp)
lps_add_test(motion_scenarios_test SOURCES motion_scenarios_test.cpp)
# Tracking evaluation. The harness tests run in track_eval_test;
# the tracking acceptance tests (TrackingAcceptance.*, one per motion
# class plus fixed-seed repeats of the hardest classes, against the default
# tracker) run as tracking_acceptance.
option(LPS_TRACKING_ACCEPTANCE "Register the tracking acceptance tests with ctest" ON)
lps_add_test(track_eval_test SOURCES track_eval_test.cpp TIMEOUT 120)
set_tests_properties(track_eval_test PROPERTIES ENVIRONMENT "GTEST_FILTER=-TrackingAcceptance.*")
if(LPS_TRACKING_ACCEPTANCE)
  add_test(NAME tracking_acceptance COMMAND track_eval_test --gtest_filter=TrackingAcceptance.*)
  set_tests_properties(tracking_acceptance PROPERTIES TIMEOUT 300 LABELS tracking_acceptance)
endif()
if(TARGET lps_track_plot)
  # The error/envelope plot of a short run: a PNG is written (its content is not checked).
  add_test(NAME track_plot_smoke
           COMMAND $<TARGET_FILE:lps_track_plot> --scenario circle_0.5 -n 60 --plugin-dir ${LPS_PLUGIN_OUTPUT_DIR}
                   --config ${PROJECT_SOURCE_DIR}/config/lps.yaml --out ${CMAKE_CURRENT_BINARY_DIR}/track_plot_smoke.png)
  set_tests_properties(track_plot_smoke PROPERTIES TIMEOUT 60 LABELS bench)
endif()
# lps_sim --scenario: a gap scenario's CSV (200 revolutions, 60 of them in the gap).
add_test(NAME lps_sim_scenario_smoke
         COMMAND lps_sim --scenario gap_circle_0.5 -n 200 --config ${PROJECT_SOURCE_DIR}/config/lps.yaml
                 --timing ${CMAKE_CURRENT_BINARY_DIR}/sim_scenario_smoke.csv)
set_tests_properties(lps_sim_scenario_smoke PROPERTIES TIMEOUT 60
                     PASS_REGULAR_EXPRESSION "lps_sim: 140 revolutions, .* scenario gap_circle_0.5")
lps_add_test(fuzz_regressions_test SOURCES fuzz_regressions_test.cpp)
lps_add_test(calibrate_test SOURCES calibrate_test.cpp LIBS lps_calibration)
lps_add_test(survey_monitor_test SOURCES survey_monitor_test.cpp LIBS lps_calibration TIMEOUT 120)
# lps_calibrate on a short lps_sim drive: 2 held landmarks is a gauge error naming what is missing (exit status 1).
add_test(NAME lps_calibrate_gauge_error
         COMMAND sh -c "$<TARGET_FILE:lps_sim> --config ${PROJECT_SOURCE_DIR}/config/lps.yaml -n 120 --timing ${CMAKE_CURRENT_BINARY_DIR}/calib_gauge.csv >/dev/null && $<TARGET_FILE:lps_calibrate> --config ${PROJECT_SOURCE_DIR}/config/lps.yaml -i ${CMAKE_CURRENT_BINARY_DIR}/calib_gauge.csv --motion moving --hold 1,6 -q; echo exit=$?")
set_tests_properties(lps_calibrate_gauge_error PROPERTIES TIMEOUT 60
                     PASS_REGULAR_EXPRESSION "GAUGE_NOT_FIXED: gauge not fixed: 2 landmark.*held as surveyed \\(1, 6\\).*exit=1")
