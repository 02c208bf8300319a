# One helper per repeated target kind.

# lps_add_plugin(<name> SOURCES <src>... [LIBS <lib>...])
# Builds plugins/<name> as a loadable module liblps_solver_<name>.so in the
# plugin directory. The plugin must export the entry point declared in
# lps/solver_plugin.h (LPS_REGISTER_SOLVER).
function(lps_add_plugin name)
  cmake_parse_arguments(P "" "" "SOURCES;LIBS" ${ARGN})
  set(target lps_solver_${name})
  add_library(${target} MODULE ${P_SOURCES})
  target_link_libraries(${target} PRIVATE lps::core lps::warnings ${P_LIBS})
  set_target_properties(${target} PROPERTIES
    PREFIX "lib"
    LIBRARY_OUTPUT_DIRECTORY ${LPS_PLUGIN_OUTPUT_DIR}
    CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON
    INSTALL_RPATH "$ORIGIN/../..")  # <prefix>/lib/lps/plugins -> <prefix>/lib
  install(TARGETS ${target} LIBRARY DESTINATION ${LPS_PLUGIN_INSTALL_DIR})
  set_property(GLOBAL APPEND PROPERTY LPS_PLUGIN_TARGETS ${target})
endfunction()

# lps_add_test(<name> SOURCES <src>... [LIBS <lib>...] [LABELS <l>...] [TIMEOUT s])
# A GoogleTest executable registered with ctest (one ctest entry per test
# executable; gtest_discover_tests would multiply process start-ups).
function(lps_add_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE lps::core lps::warnings GTest::gtest GTest::gmock GTest::gtest_main ${T_LIBS})
  target_compile_definitions(${name} PRIVATE
    LPS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    LPS_VECTORS_DIR="${PROJECT_SOURCE_DIR}/tests/data/vectors"
    LPS_PLUGIN_DIR="${LPS_PLUGIN_OUTPUT_DIR}")
  get_property(plugins GLOBAL PROPERTY LPS_PLUGIN_TARGETS)
  if(plugins)
    add_dependencies(${name} ${plugins})
  endif()
  add_test(NAME ${name} COMMAND ${name})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  set_tests_properties(${name} PROPERTIES TIMEOUT ${T_TIMEOUT} LABELS "${T_LABELS}")
endfunction()

# lps_add_tool(<name> SOURCES <src>... [LIBS <lib>...])
function(lps_add_tool name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE lps::core lps::warnings ${T_LIBS})
  install(TARGETS ${name} RUNTIME DESTINATION bin)
endfunction()

# lps_fastddsgen(<out_var> <idl>)
# C++ type support generated from <idl> by fastddsgen at build time into
# ${CMAKE_CURRENT_BINARY_DIR}/generated (build outputs, never committed).
# Sets <out_var> to the two generated .cxx sources; the headers sit beside
# them (add the directory as a SYSTEM include so their warnings stay out of
# ours). Needs FASTDDSGEN (find_program) in the caller's scope.
function(lps_fastddsgen out_var idl)
  get_filename_component(stem ${idl} NAME_WE)
  set(out ${CMAKE_CURRENT_BINARY_DIR}/generated)
  set(gen ${out}/${stem}.h ${out}/${stem}.cxx ${out}/${stem}PubSubTypes.h ${out}/${stem}PubSubTypes.cxx)
  add_custom_command(
    OUTPUT ${gen}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${out}
    COMMAND ${FASTDDSGEN} -cs -replace -d ${out} ${idl}
    DEPENDS ${idl}
    COMMENT "fastddsgen ${stem}.idl"
    VERBATIM)
  set(${out_var} ${out}/${stem}.cxx ${out}/${stem}PubSubTypes.cxx PARENT_SCOPE)
endfunction()
