add_library(lps_core SHARED
  src/cflog.cc
  src/config.cc
  src/csv.cc
  src/lh2_input.cc
  src/fixed_model.cc
  src/lh2_sim.cc
  src/lighthouse.cc
  src/alignment.cc
  src/angle_csv.cc
  src/body_pose_csv.cc
  src/body_tracker.cc
  src/model.cc
  src/motion_scenarios.cc
  src/p3p.cc
  src/pipeline.cc
  src/plugin_host.cc
  src/simulator.cc
  src/site.cc
  src/solver.cc
  src/solver_options.cc
  src/status.cc
  src/survey_monitor.cc
  src/timing.cc
  src/tracker.cc
  src/track_eval.cc
  src/wmps_seed.cc
)
add_library(lps::core ALIAS lps_core)
target_include_directories(lps_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(lps_core PUBLIC Eigen3::Eigen yaml-cpp PRIVATE lps::warnings ${CMAKE_DL_LIBS})
target_compile_definitions(lps_core PRIVATE LPS_SOURCE_CONFIG="${PROJECT_SOURCE_DIR}/config/lps.yaml")
# Installed and exported as lps::core (find_package(lps), cmake/LpsPackaging.cmake).
target_compile_features(lps_core PUBLIC cxx_std_20)
set_target_properties(lps_core PROPERTIES EXPORT_NAME core)
install(TARGETS lps_core EXPORT lpsTargets LIBRARY DESTINATION lib)
install(DIRECTORY include/lps DESTINATION include)

# Offline self-calibration (lps_calibrate, issue 17): Ceres bundle adjustment; not part of lps::core.
find_package(nlohmann_json 3 REQUIRED)
add_library(lps_calibration STATIC src/calibration_ba.cc src/calibration_report.cc src/calibration_sim.cc
            src/station_calibration.cc)
target_link_libraries(lps_calibration PUBLIC lps::core Ceres::ceres PRIVATE lps::warnings nlohmann_json::nlohmann_json yaml-cpp)

add_subdirectory(tools)
