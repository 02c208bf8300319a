# lps_calib_bench: the numbers of REPORT.md (issue 17, part 1).
lps_add_tool(lps_calib_bench SOURCES lps_calib_bench.cc LIBS CLI11::CLI11 lps_calibration)
target_compile_definitions(lps_calib_bench PRIVATE LPS_SOURCE_CONFIG="${PROJECT_SOURCE_DIR}/config/lps.yaml")
