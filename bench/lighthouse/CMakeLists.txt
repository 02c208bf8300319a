# lps_mocap_score: scores estimated trajectories of the Lighthouse recordings
# (Crazyflie with a Lighthouse deck) against motion capture: clock, frame and
# lever-arm alignment, error statistics, NEES, jitter, a PNG of the error over
# time; and a reader for the recordings' .npy arrays.
add_library(lps_mocap_score STATIC mocap_score.cc npy.cc)
add_library(lps::mocap_score ALIAS lps_mocap_score)
target_include_directories(lps_mocap_score PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# The header uses Eigen types; the rest is an implementation detail.
target_link_libraries(lps_mocap_score PUBLIC Eigen3::Eigen PRIVATE lps::core Ceres::ceres lps::warnings)
target_compile_features(lps_mocap_score PUBLIC cxx_std_20)

# PlotError draws with Cairo when it is there; without it the library still
# scores and PlotError reports that it cannot draw.
find_package(PkgConfig)
if(PkgConfig_FOUND)
  pkg_check_modules(CAIRO IMPORTED_TARGET cairo>=1.16)
endif()
if(CAIRO_FOUND)
  target_link_libraries(lps_mocap_score PRIVATE PkgConfig::CAIRO)
  target_compile_definitions(lps_mocap_score PRIVATE LPS_MOCAP_SCORE_HAVE_CAIRO=1)
else()
  message(STATUS "bench/lighthouse: cairo not found (scripts/setup.sh installs libcairo2-dev), PlotError will not draw")
endif()

# lps_lh_bench: the body tracker on a folder of recordings against motion capture.
add_executable(lps_lh_bench lps_lh_bench.cc)
target_link_libraries(lps_lh_bench PRIVATE lps::mocap_score lps::core lps::warnings CLI11::CLI11)
