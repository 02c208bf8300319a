# Packaging. Both tests use the already-built tree: they install
# it (cmake --install, cpack) into scratch directories under the build tree and
# never rebuild the project, so they need a complete build (as the README's
# test command does). They share the build tree's install step: one at a time.
set(_lps_pkg ${CMAKE_CURRENT_BINARY_DIR}/packaging)
add_test(NAME packaging_out_of_tree_plugin
  COMMAND ${CMAKE_COMMAND}
    -DLPS_BUILD_DIR=${CMAKE_BINARY_DIR} -DLPS_SOURCE_DIR=${PROJECT_SOURCE_DIR} -DSCRATCH=${_lps_pkg}/out_of_tree
    -DCXX=${CMAKE_CXX_COMPILER} -DLAUNCHER=${CMAKE_CXX_COMPILER_LAUNCHER}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/packaging/out_of_tree_test.cmake)
if(LPS_BUILD_NODE)
  set(_lps_with_node ON)
else()
  set(_lps_with_node OFF)
endif()
add_test(NAME packaging_deb
  COMMAND ${CMAKE_COMMAND}
    -DLPS_BUILD_DIR=${CMAKE_BINARY_DIR} -DSCRATCH=${_lps_pkg}/deb -DCPACK=${CMAKE_CPACK_COMMAND}
    -DLPS_VERSION=${PROJECT_VERSION}
    -DLPS_WITH_NODE=${_lps_with_node}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/packaging/deb_test.cmake)
set_tests_properties(packaging_out_of_tree_plugin packaging_deb PROPERTIES
  TIMEOUT 600 LABELS packaging RESOURCE_LOCK lps_build_tree_install)
