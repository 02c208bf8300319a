# packaging_out_of_tree_plugin (tests/packaging_tests.cmake): installs the
# already-built tree into a scratch prefix, builds examples/out_of_tree_plugin
# against it with find_package(lps), and has the installed lps_solve load it
# (from LPS_PLUGIN_DIR, then installed into the prefix without any flag) and
# solve with it.
#
# cmake -DLPS_BUILD_DIR=... -DLPS_SOURCE_DIR=... -DSCRATCH=... -DCXX=... [-DLAUNCHER=...] -P out_of_tree_test.cmake
include(${CMAKE_CURRENT_LIST_DIR}/common.cmake)

file(REMOVE_RECURSE ${SCRATCH})
set(prefix ${SCRATCH}/prefix)
lps_run(out ${CMAKE_COMMAND} --install ${LPS_BUILD_DIR} --prefix ${prefix})
lps_expect_files(${prefix}
  lib/cmake/lps/lpsConfig.cmake lib/cmake/lps/lpsConfigVersion.cmake lib/cmake/lps/lpsTargets.cmake
  lib/cmake/lps/lpsPluginHelpers.cmake include/lps/solver_plugin.h include/lps/solver.h lib/liblps_core.so
  bin/lps_solve lib/lps/plugins/liblps_solver_closed_form_3pt.so share/lps/config/lps.yaml)

set(launcher "")
if(LAUNCHER)
  set(launcher -DCMAKE_CXX_COMPILER_LAUNCHER=${LAUNCHER})
endif()
lps_run(out ${CMAKE_COMMAND} -S ${LPS_SOURCE_DIR}/examples/out_of_tree_plugin -B ${SCRATCH}/build
        -DCMAKE_PREFIX_PATH=${prefix} -DCMAKE_CXX_COMPILER=${CXX} -DCMAKE_BUILD_TYPE=Release ${launcher})
lps_expect_contains("${out}" "Configuring done" "configure the example against the installed package")
lps_run(out ${CMAKE_COMMAND} --build ${SCRATCH}/build)
lps_expect_files(${SCRATCH}/build liblps_solver_example_hold.so)

# From its build directory (LPS_PLUGIN_DIR): only the example.
lps_run(out ${CMAKE_COMMAND} -E env LPS_PLUGIN_DIR=${SCRATCH}/build ${prefix}/bin/lps_solve --list-solvers)
lps_expect_contains("${out}" "example_hold  [needs a prior, >= 3 receivers]" "lps_solve --list-solvers (LPS_PLUGIN_DIR)")
lps_expect_not_contains("${out}" "not loaded" "lps_solve --list-solvers (LPS_PLUGIN_DIR)")

# Installed next to the others: found without flags, with every shipped plugin.
lps_run(out ${CMAKE_COMMAND} --install ${SCRATCH}/build --prefix ${prefix})
lps_expect_files(${prefix} lib/lps/plugins/liblps_solver_example_hold.so)
lps_run(out ${CMAKE_COMMAND} -E env --unset=LPS_PLUGIN_DIR ${prefix}/bin/lps_solve --list-solvers)
message(STATUS "lps_solve --list-solvers from ${prefix}:\n${out}")
foreach(name example_hold closed_form_3pt ml_refine)
  lps_expect_contains("${out}" "${name}  [" "lps_solve --list-solvers (installed)")
endforeach()
lps_expect_contains("${out}" "${prefix}/lib/lps/plugins/liblps_solver_example_hold.so" "plugin path")
lps_expect_not_contains("${out}" "not loaded" "lps_solve --list-solvers (installed)")

# And it solves: closed_form_3pt seeds, example_hold scores the seed on the hits.
lps_solve_with(${prefix}/bin ${SCRATCH}/solve "closed_form_3pt>example_hold" 15)
