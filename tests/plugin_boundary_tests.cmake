# The plugin boundary: exception guard, ABI check, declared needs.
# Test-only plugins go to lib/lps/test_plugins/, never into the plugin
# directory (the tools, the node and the other tests do not see them) and are
# never installed.
set(LPS_TEST_PLUGIN_DIR ${CMAKE_BINARY_DIR}/lib/lps/test_plugins)

# lps_add_test_plugin(<name> <source> [DIR <dir>] [DEFINES <d>...]): liblps_solver_<name>.so
# in <dir> (default LPS_TEST_PLUGIN_DIR).
function(lps_add_test_plugin name source)
  cmake_parse_arguments(P "" "DIR" "DEFINES" ${ARGN})
  if(NOT P_DIR)
    set(P_DIR ${LPS_TEST_PLUGIN_DIR})
  endif()
  set(target lps_test_solver_${name})
  add_library(${target} MODULE ${source})
  target_link_libraries(${target} PRIVATE lps::core lps::warnings)
  target_compile_definitions(${target} PRIVATE ${P_DEFINES})
  set_target_properties(${target} PROPERTIES
    PREFIX "lib"
    OUTPUT_NAME lps_solver_${name}
    LIBRARY_OUTPUT_DIRECTORY ${P_DIR}
    CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON)
  set_property(GLOBAL APPEND PROPERTY LPS_TEST_PLUGIN_TARGETS ${target})
endfunction()

# The throwing plugin alone in a directory, for a node whose plugin_dir it is.
set(LPS_THROWING_PLUGIN_DIR ${LPS_TEST_PLUGIN_DIR}/throwing)
lps_add_test_plugin(test_throwing plugins/throwing_plugin.cc DIR ${LPS_THROWING_PLUGIN_DIR})
# Really built against other types: std::string of the pre-C++11 ABI.
lps_add_test_plugin(test_skew_cxx11_abi0 plugins/skewed_plugin.cc
  DEFINES LPS_TEST_SKEW_CXX11_ABI0 _GLIBCXX_USE_CXX11_ABI=0)
# Eigen's static alignment of an AVX build (without the instructions).
lps_add_test_plugin(test_skew_eigen_align plugins/skewed_plugin.cc
  DEFINES LPS_TEST_SKEW_EIGEN_ALIGN EIGEN_MAX_STATIC_ALIGN_BYTES=32)
lps_add_test_plugin(test_skew_abi_version plugins/skewed_plugin.cc DEFINES LPS_TEST_SKEW_ABI_VERSION)
lps_add_test_plugin(test_skew_v1 plugins/skewed_plugin.cc DEFINES LPS_TEST_SKEW_V1)

lps_add_test(plugin_boundary_test SOURCES plugin_boundary_test.cpp)
target_compile_definitions(plugin_boundary_test PRIVATE LPS_TEST_PLUGIN_DIR="${LPS_TEST_PLUGIN_DIR}"
  LPS_THROWING_PLUGIN_DIR="${LPS_THROWING_PLUGIN_DIR}")
get_property(_lps_test_plugins GLOBAL PROPERTY LPS_TEST_PLUGIN_TARGETS)
add_dependencies(plugin_boundary_test ${_lps_test_plugins})

# At the node, both dispatch modes (no DDS: NodeCore with a collecting sink).
if(TARGET lps_node_core)
  lps_add_test(plugin_boundary_node_test SOURCES plugin_boundary_node_test.cpp LIBS lps::node_core TIMEOUT 60)
  target_compile_definitions(plugin_boundary_node_test PRIVATE LPS_THROWING_PLUGIN_DIR="${LPS_THROWING_PLUGIN_DIR}")
  add_dependencies(plugin_boundary_node_test lps_test_solver_test_throwing)
endif()
