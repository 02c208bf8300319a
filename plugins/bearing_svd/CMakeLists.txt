# bearing_svd: the planar algebra and the solver class in a static library
# (reused by bench/bearings_table and the tests), the plugin module on top.
add_library(lps_bearing_svd_core STATIC bearing_svd_core.cc bearing_svd.cc)
target_include_directories(lps_bearing_svd_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(lps_bearing_svd_core PUBLIC lps::core PRIVATE lps::warnings)
set_target_properties(lps_bearing_svd_core PROPERTIES POSITION_INDEPENDENT_CODE ON
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)

# Nonlinear (Ceres) reference, for the bench and the tests only.
add_library(lps_bearing_nonlinear STATIC bearing_nonlinear.cc)
target_include_directories(lps_bearing_nonlinear PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(lps_bearing_nonlinear PUBLIC lps_bearing_svd_core Ceres::ceres PRIVATE lps::warnings)

lps_add_plugin(bearing_svd SOURCES plugin_entry.cc LIBS lps_bearing_svd_core)
