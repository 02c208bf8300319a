# lps_bearings_table: reproduction of Table I of the bearings paper (Shimshoni 2002).
find_package(nlohmann_json 3 REQUIRED)
add_executable(lps_bearings_table lps_bearings_table.cc)
target_link_libraries(lps_bearings_table PRIVATE lps::core lps::warnings lps_bearing_nonlinear CLI11::CLI11
                                                 nlohmann_json::nlohmann_json)
target_compile_definitions(lps_bearings_table PRIVATE LPS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
