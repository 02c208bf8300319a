# Ipopt (coinor-libipopt-dev) through pkg-config; the plugin is skipped with a
# message when it is not installed.
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(IPOPT QUIET IMPORTED_TARGET ipopt)
endif()
if(NOT IPOPT_FOUND)
  message(STATUS "ipopt_so3: Ipopt not found (pkg-config ipopt); plugin not built")
  return()
endif()
lps_add_plugin(ipopt_so3 SOURCES ipopt_so3.cc LIBS PkgConfig::IPOPT)
# The shared initial value (wMPS §III-C) lives beside linear_lsq.
target_include_directories(lps_solver_ipopt_so3 PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../linear_lsq)
