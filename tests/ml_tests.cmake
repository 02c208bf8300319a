# ml_refine (maximum-likelihood refinement, motion within a revolution) and
# the accuracy evaluation's smoke run (bench/accuracy).
lps_add_test(ml_refine_test SOURCES ml_refine_test.cpp TIMEOUT 120)
if(LPS_BUILD_BENCH)
  # A short run of the accuracy evaluation: every plugin loads, every section runs.
  add_test(NAME accuracy_smoke
           COMMAND lps_accuracy --trials 20 --repeats 20 --moving-revs 20
                   --config ${PROJECT_SOURCE_DIR}/config/lps.yaml --plugin-dir ${LPS_PLUGIN_OUTPUT_DIR}
                   --out-dir ${CMAKE_CURRENT_BINARY_DIR}/accuracy_smoke)
  set_tests_properties(accuracy_smoke PROPERTIES TIMEOUT 120)
endif()
