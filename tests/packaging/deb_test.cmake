# packaging_deb (tests/packaging_tests.cmake): cpack -G DEB on the
# already-built tree, dpkg-deb -x into a scratch root, and the extracted
# binaries run from there (their plugins and configuration found relative to
# their own location).
#
# cmake -DLPS_BUILD_DIR=... -DSCRATCH=... -DCPACK=... -DLPS_VERSION=... -P deb_test.cmake
include(${CMAKE_CURRENT_LIST_DIR}/common.cmake)

file(REMOVE_RECURSE ${SCRATCH})
lps_run(out ${CPACK} -G DEB -B ${SCRATCH}/pkg --config ${LPS_BUILD_DIR}/CPackConfig.cmake)
# The exact name (CPACK_DEBIAN_FILE_NAME DEB-DEFAULT, cmake/LpsPackaging.cmake):
# <name>_<version>_<Debian architecture>.deb, no Debian revision.
lps_run(arch dpkg --print-architecture)
string(STRIP "${arch}" arch)
set(debs ${SCRATCH}/pkg/lps_${LPS_VERSION}_${arch}.deb)
if(NOT EXISTS ${debs})
  message(FATAL_ERROR "cpack did not write ${debs}\n${out}")
endif()
lps_run(info dpkg-deb --info ${debs})
message(STATUS "${debs}:\n${info}")
lps_expect_contains("${info}" "Package: lps" "dpkg-deb --info")
lps_expect_contains("${info}" "Depends:" "dpkg-deb --info")

set(root ${SCRATCH}/root)
lps_run(out dpkg-deb -x ${debs} ${root})
lps_expect_files(${root}
  usr/bin/lps_solve usr/bin/lps_sim
  usr/lib/liblps_core.so
  usr/lib/lps/plugins/liblps_solver_closed_form_3pt.so usr/lib/lps/plugins/liblps_solver_ml_refine.so
  usr/share/lps/config/lps.yaml
  usr/include/lps/solver_plugin.h usr/lib/cmake/lps/lpsConfig.cmake)
if(LPS_WITH_NODE)
  lps_expect_files(${root} usr/bin/lps_node usr/lib/systemd/system/lps-node.service)
  file(READ ${root}/usr/lib/systemd/system/lps-node.service unit)
  lps_expect_contains("${unit}" "ExecStart=/usr/bin/lps_node --config \${LPS_CONFIG}" "lps-node.service")
  lps_expect_contains("${unit}" "Environment=LPS_CONFIG=/usr/share/lps/config/lps.yaml" "lps-node.service")
  # The unit parses (systemd-analyze verify, when there is one), with its
  # executable pointed at the extracted root (it is not installed in /usr).
  find_program(SYSTEMD_ANALYZE systemd-analyze)
  if(SYSTEMD_ANALYZE)
    string(REPLACE "/usr/bin/lps_node" "${root}/usr/bin/lps_node" unit_here "${unit}")
    file(WRITE ${SCRATCH}/unit/lps-node.service "${unit_here}")
    lps_run(out ${SYSTEMD_ANALYZE} verify ${SCRATCH}/unit/lps-node.service)
  endif()
endif()
# Nothing of the build tree or the tests in the package.
lps_run(contents dpkg-deb --contents ${debs})
lps_expect_not_contains("${contents}" "test_plugins" "package contents")
lps_expect_not_contains("${contents}" "_test" "package contents")

lps_run(out ${CMAKE_COMMAND} -E env --unset=LPS_PLUGIN_DIR --unset=LPS_CONFIG ${root}/usr/bin/lps_solve --list-solvers)
message(STATUS "lps_solve --list-solvers from ${root}:\n${out}")
foreach(name closed_form_3pt linear_lsq penalty_lm ipopt_so3 ml_refine bearing_svd)
  lps_expect_contains("${out}" "${name}  [" "lps_solve --list-solvers (extracted package)")
endforeach()
lps_expect_contains("${out}" "${root}/usr/lib/lps/plugins/liblps_solver_closed_form_3pt.so" "plugin path")
lps_expect_not_contains("${out}" "${LPS_BUILD_DIR}/lib/lps/plugins" "plugin path")

# And it solves with the packaged configuration (the default chain).
lps_simulate(${root}/usr/bin ${SCRATCH}/solve)
lps_solve_chain(${root}/usr/bin ${SCRATCH}/solve "closed_form_3pt>ml_refine" ${SCRATCH}/solve/poses.csv)
lps_expect_ok_rows(${SCRATCH}/solve/poses.csv "closed_form_3pt>ml_refine" 18)
