# Installed with the lps CMake package (lpsConfig.cmake includes it): the
# out-of-tree twin of lps_add_plugin in LpsHelpers.cmake.
#
# lps_add_solver_plugin(<name> SOURCES <src>... [LIBS <lib>...])
# Builds target lps_solver_<name>, a loadable module liblps_solver_<name>.so
# (the name the host looks for), with hidden visibility so that only the entry
# point of LPS_REGISTER_SOLVER (lps/solver_plugin.h) is exported.
function(lps_add_solver_plugin name)
  cmake_parse_arguments(P "" "" "SOURCES;LIBS" ${ARGN})
  set(target lps_solver_${name})
  add_library(${target} MODULE ${P_SOURCES})
  target_link_libraries(${target} PRIVATE lps::core ${P_LIBS})
  set_target_properties(${target} PROPERTIES
    PREFIX "lib"
    CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON)
endfunction()
