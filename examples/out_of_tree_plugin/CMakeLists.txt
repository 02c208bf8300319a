# An LPS solver plugin built out of tree, against an installed LPS:
#
#   cmake -S examples/out_of_tree_plugin -B build-example -DCMAKE_PREFIX_PATH=/opt/lps
#   cmake --build build-example
#   cmake --install build-example --prefix /opt/lps    # into <prefix>/lib/lps/plugins
#   /opt/lps/bin/lps_solve --list-solvers               # lists example_hold
#
# Build it with the compiler LPS was built with: the host compares the
# toolchain, the standard library, Eigen and the boundary types' layouts and
# refuses a plugin that differs (lps/solver_plugin.h).
cmake_minimum_required(VERSION 3.25)
project(lps_example_plugin LANGUAGES CXX)

find_package(lps 0.1 REQUIRED)

lps_add_solver_plugin(example_hold SOURCES example_hold.cc)
install(TARGETS lps_solver_example_hold LIBRARY DESTINATION ${LPS_PLUGIN_INSTALL_DIR})
