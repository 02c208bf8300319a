# Test suites: one *_test.cpp per unit, each a ctest entry (lps_add_test).
# Areas keep their registrations in their own fragment files.
include(${CMAKE_CURRENT_SOURCE_DIR}/core_tests.cmake)
foreach(fragment solvers_tests ml_tests bearing_tests node_tests bench_tests plugin_boundary_tests packaging_tests
                 ros2_tests interop_tests security_tests lighthouse_tests)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${fragment}.cmake)
    include(${CMAKE_CURRENT_SOURCE_DIR}/${fragment}.cmake)
  endif()
endforeach()
# Last: it sets properties on the tests registered above.
include(${CMAKE_CURRENT_SOURCE_DIR}/sanitizer_env.cmake)
