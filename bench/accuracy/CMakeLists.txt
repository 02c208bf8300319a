# lps_accuracy: the accuracy evaluation of issue 3 (see README.md / REPORT.md here).
find_package(nlohmann_json 3 REQUIRED)
add_executable(lps_accuracy lps_accuracy.cc)
target_link_libraries(lps_accuracy PRIVATE lps::core lps::warnings CLI11::CLI11 nlohmann_json::nlohmann_json)
get_property(_lps_plugins GLOBAL PROPERTY LPS_PLUGIN_TARGETS)
if(_lps_plugins)
  add_dependencies(lps_accuracy ${_lps_plugins})
endif()
