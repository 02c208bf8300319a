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

# And it solves. closed_form_3pt seeds, ml_refine refines, example_hold holds
# ml_refine's pose (its prior, across the boundary) and scores it: every pose
# must be exactly ml_refine's without example_hold, and every example_hold
# stage must have run with a pose (OK, or HIGH_RESIDUAL when its frozen or
# tracked-twist residual exceeds its max_residual_rad, e.g. the first
# revolution where ml_refine estimated a twist that is not passed on).
set(work ${SCRATCH}/solve)
lps_simulate(${prefix}/bin ${work})
lps_solve_chain(${prefix}/bin ${work} "closed_form_3pt>ml_refine" ${work}/ml.csv)
lps_solve_chain(${prefix}/bin ${work} "closed_form_3pt>ml_refine>example_hold" ${work}/hold.csv)
file(STRINGS ${work}/ml.csv ml)
file(STRINGS ${work}/hold.csv hold)
list(LENGTH ml n_ml)
list(LENGTH hold n_hold)
if(NOT n_ml EQUAL 21 OR NOT n_hold EQUAL 21)
  message(FATAL_ERROR "expected a header and 20 rows, got ${n_ml} and ${n_hold}")
endif()
set(held 0)
foreach(i RANGE 1 20)
  list(GET ml ${i} a)
  list(GET hold ${i} b)
  string(REPLACE "," ";" a "${a}")
  string(REPLACE "," ";" b "${b}")
  list(GET b 3 stages)
  if(NOT stages MATCHES "ml_refine>example_hold(!HIGH_RESIDUAL)?$")
    message(FATAL_ERROR "row ${i}: stages ${stages}: example_hold did not run or failed")
  endif()
  list(SUBLIST a 4 7 pose_a)  # x y z qw qx qy qz
  list(SUBLIST b 4 7 pose_b)
  if(NOT pose_a STREQUAL pose_b)
    message(FATAL_ERROR "row ${i}: example_hold gave ${pose_b}, ml_refine ${pose_a}")
  endif()
  if(NOT "${pose_b}" STREQUAL ";;;;;;")
    math(EXPR held "${held} + 1")
  endif()
endforeach()
if(held LESS 18)
  message(FATAL_ERROR "only ${held} of 20 revolutions with a pose")
endif()
message(STATUS "example_hold held ml_refine's pose in ${held} of 20 revolutions")
