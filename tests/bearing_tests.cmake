# bearing_svd: planar algebra, Ceres reference, plugin, pipeline chain.
lps_add_test(bearing_svd_test SOURCES bearing_svd_test.cpp LIBS lps_bearing_nonlinear TIMEOUT 120)
# GCC 12 with -fsanitize=address warns -Wmaybe-uninitialized inside libstdc++'s
# <regex> (std::function in std::__detail::_State, a known false positive):
# not an error for the files that use <regex>, in sanitizer builds only.
if(LPS_SANITIZE)
  set_source_files_properties(bearing_svd_test.cpp PROPERTIES COMPILE_OPTIONS -Wno-error=maybe-uninitialized)
endif()
# Smoke run of the Table I reproduction (few experiments, into the build tree).
if(LPS_BUILD_BENCH)
  add_test(NAME bearings_table_smoke
    COMMAND $<TARGET_FILE:lps_bearings_table> --experiments 40 --histogram-experiments 200
            --out-dir ${CMAKE_CURRENT_BINARY_DIR}/bearings_table_smoke)
  set_tests_properties(bearings_table_smoke PROPERTIES TIMEOUT 60)
endif()
