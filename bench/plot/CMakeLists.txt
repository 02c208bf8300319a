# lps_bench_plot: PNG of lps_bench_e2e latency distributions (Cairo).
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO IMPORTED_TARGET cairo>=1.16)
if(NOT CAIRO_FOUND)
  message(STATUS "bench/plot: cairo not found (scripts/setup.sh installs libcairo2-dev), skipping lps_bench_plot")
  return()
endif()
find_package(nlohmann_json REQUIRED)
add_executable(lps_bench_plot lps_bench_plot.cc)
target_link_libraries(lps_bench_plot PRIVATE lps::warnings CLI11::CLI11 nlohmann_json::nlohmann_json PkgConfig::CAIRO)
# lps_track_plot: position error against time with the reported +-3 sigma
# envelope for a motion scenario (issue 13; track_error_circle_0.5.png here).
add_executable(lps_track_plot lps_track_plot.cc)
target_link_libraries(lps_track_plot PRIVATE lps::core lps::warnings CLI11::CLI11 PkgConfig::CAIRO)
get_property(_lps_plugins GLOBAL PROPERTY LPS_PLUGIN_TARGETS)
if(_lps_plugins)
  add_dependencies(lps_track_plot ${_lps_plugins})
endif()
# lps_calib_plot: per-landmark calibration error before/after with the
# reported sigma (issue 17; bench/calibration/landmarks.png).
add_executable(lps_calib_plot lps_calib_plot.cc)
target_link_libraries(lps_calib_plot PRIVATE lps::warnings CLI11::CLI11 PkgConfig::CAIRO)
