# Installation as a CMake package and as a Debian package.
# Included from the top CMakeLists.txt after every target is defined.
#
#   cmake --install build --prefix /opt/lps    # also <prefix>/lib/cmake/lps: find_package(lps)
#   (cd build && cpack -G DEB)                 # lps_<version>_<arch>.deb, prefix /usr (build first)
#
# Layout under the prefix (the binaries find their plugins and configuration
# relative to their own location, so any prefix works, also a dpkg-deb -x root):
#   bin/                         tools and the node
#   lib/                         liblps_core.so and the node's libraries
#   lib/lps/plugins/             solver plugins
#   lib/cmake/lps/               lpsConfig.cmake, lpsConfigVersion.cmake, lpsTargets.cmake
#   include/lps/                 headers (solver.h, solver_plugin.h, ...)
#   share/lps/config/            the reference configuration and QoS profiles
#   lib/systemd/system/          lps-node.service (when the node is built)
include(CMakePackageConfigHelpers)

# Installing and packaging never build: `cpack` (and `make install` /
# `make package`) take the tree as it was built by `cmake --build`, as
# `cmake --install` always does. Otherwise cpack's preinstall step rebuilds
# whatever is out of date, which in the packaging test (tests/packaging_tests.cmake)
# would relink libraries that concurrently running tests are loading.
set(CMAKE_SKIP_INSTALL_ALL_DEPENDENCY ON)

set(LPS_CMAKE_INSTALL_DIR lib/cmake/lps)
file(STRINGS ${PROJECT_SOURCE_DIR}/core/include/lps/solver_plugin.h _abi
     REGEX "^inline constexpr uint32_t kSolverAbiVersion = [0-9]+;")
string(REGEX MATCH "[0-9]+" LPS_SOLVER_ABI_VERSION "${_abi}")

install(EXPORT lpsTargets NAMESPACE lps:: DESTINATION ${LPS_CMAKE_INSTALL_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/lpsConfig.cmake.in
  ${PROJECT_BINARY_DIR}/cmake/lpsConfig.cmake
  INSTALL_DESTINATION ${LPS_CMAKE_INSTALL_DIR}
  PATH_VARS LPS_PLUGIN_INSTALL_DIR)
# Plugins are built against one minor version's types (0.1.x with 0.1.y).
write_basic_package_version_file(${PROJECT_BINARY_DIR}/cmake/lpsConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES
  ${PROJECT_BINARY_DIR}/cmake/lpsConfig.cmake
  ${PROJECT_BINARY_DIR}/cmake/lpsConfigVersion.cmake
  ${PROJECT_SOURCE_DIR}/cmake/lpsPluginHelpers.cmake
  DESTINATION ${LPS_CMAKE_INSTALL_DIR})

# The node's systemd unit, with the paths of the prefix it is installed to
# (substituted at install time: /usr in the Debian package, the --prefix of
# cmake --install otherwise).
if(TARGET lps_node)
  install(CODE "
    set(LPS_PREFIX \"\${CMAKE_INSTALL_PREFIX}\")
    configure_file(\"${PROJECT_SOURCE_DIR}/packaging/lps-node.service.in\"
                   \"${PROJECT_BINARY_DIR}/packaging/lps-node.service\" @ONLY)
    file(INSTALL DESTINATION \"\${CMAKE_INSTALL_PREFIX}/lib/systemd/system\" TYPE FILE
         FILES \"${PROJECT_BINARY_DIR}/packaging/lps-node.service\")
  ")
endif()

# Debian package: everything above, installed under /usr.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME lps)
set(CPACK_PACKAGE_VENDOR "LPS")
set(CPACK_PACKAGE_CONTACT "LPS maintainers <lps@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "real-time pose service for rotary-laser scanning positioning (wMPS/iGPS)")
set(CPACK_PACKAGE_DESCRIPTION
    "LPS computes the 6-DoF pose and covariance of rotary-laser transmitters from receiver timings and serves it over Fast DDS. Tools lps_sim, lps_solve; node lps_node (systemd unit lps-node.service); solver plugins; the lps CMake package for out-of-tree plugins.")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
# Building a plugin out of tree against /usr/lib/cmake/lps also needs these headers.
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "cmake, g++, libeigen3-dev (>= 3.4), libyaml-cpp-dev")
# Depends from the binaries' shared libraries (dpkg-shlibdeps); our own
# libraries are found in the package itself.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS_PRIVATE_DIRS
    ${PROJECT_BINARY_DIR}/lib ${PROJECT_BINARY_DIR}/idl ${PROJECT_BINARY_DIR}/node ${LPS_PLUGIN_OUTPUT_DIR})
include(CPack)
