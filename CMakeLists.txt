cmake_minimum_required(VERSION 3.25)
project(lps VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(LPS_BUILD_NODE "Build the DDS node and tools (needs Fast DDS)" ON)
option(LPS_BUILD_TESTS "Build the test suites" ON)
option(LPS_BUILD_BENCH "Build the benchmarks" ON)
option(LPS_WERROR "Treat compiler warnings in LPS's own code as errors" ON)
# Sanitizers for everything LPS compiles (the Debian libraries it links are not
# instrumented): "" (off), "address,undefined" or "thread". .ci/run builds
# the whole suite with ASan + UBSan in build-asan/ (scripts/sanitize.sh, docs/ci.md).
set(LPS_SANITIZE "" CACHE STRING "Sanitizers: '', 'address,undefined' or 'thread'")
if(LPS_SANITIZE)
  add_compile_options(-fsanitize=${LPS_SANITIZE} -fno-omit-frame-pointer)
  if(NOT CMAKE_BUILD_TYPE MATCHES "^(Debug|RelWithDebInfo)$")
    # Line tables are all a sanitizer report needs for file:line stacks.
    # (scripts/sanitize.sh: RelWithDebInfo with -O1 -g1, docs/ci.md "Time".)
    add_compile_options(-g1)
  endif()
  add_link_options(-fsanitize=${LPS_SANITIZE})
  if(LPS_SANITIZE MATCHES undefined)
    # A UBSan finding fails the test that hits it instead of only printing.
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
  if(LPS_SANITIZE MATCHES address)
    # Under ASan, Eigen drops its "malloc is already 16-byte aligned"
    # shortcut (__SANITIZE_ADDRESS__) and switches to its own offset
    # allocator, while Debian's static libceres was built with the shortcut:
    # the linker then mixes the two kinds of inline Eigen allocation
    # functions and one frees the other's blocks (a bad free inside
    # ceres::internal::CovarianceImpl). Glibc's and ASan's malloc both
    # return 16-byte aligned blocks on x86-64, so state it: one allocator
    # everywhere again (docs/ci.md).
    add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
  endif()
endif()
# libFuzzer harnesses (bench/fuzz/README.md). Clang only; instruments all the
# project's code with ASan + UBSan + fuzzer coverage, so use a separate build
# directory (build-fuzz) for it.
option(LPS_FUZZ "Build the libFuzzer harnesses in bench/fuzz (clang; ASan+UBSan)" OFF)

# Build-tree layout mirrors the install layout so that tools find their plugins
# without flags: <prefix>/bin/<tool> and <prefix>/lib/lps/plugins/<plugin>.so
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(LPS_PLUGIN_OUTPUT_DIR ${CMAKE_BINARY_DIR}/lib/lps/plugins)
set(LPS_PLUGIN_INSTALL_DIR lib/lps/plugins)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(yaml-cpp 0.7 REQUIRED)
find_package(CLI11 2.1 REQUIRED)
find_package(Ceres 2.1 REQUIRED)
find_package(Threads REQUIRED)
set(CMAKE_INSTALL_RPATH "$ORIGIN/../lib")

# Math functions need not set errno (nothing here reads it): sqrt becomes one
# instruction instead of an instruction plus a branch to libm for negative
# arguments. Results are bit-identical (3000 offline poses compared).
# closed_form_3pt at 6 receivers: 2.00-2.04 -> 1.93-1.96 us in 3 of 4
# alternating runs; a few per cent, near this VM's noise (bench/README.md).
add_compile_options(-fno-math-errno)

if(LPS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "LPS_FUZZ needs clang (CC=clang CXX=clang++), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  # Every project target gets fuzzer coverage + ASan + UBSan (UB aborts, so the
  # fuzzer sees it); the harness executables add -fsanitize=fuzzer (libFuzzer's main).
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()

add_library(lps_warnings INTERFACE)
target_compile_options(lps_warnings INTERFACE -Wall -Wextra -Wpedantic $<$<BOOL:${LPS_WERROR}>:-Werror>)
add_library(lps::warnings ALIAS lps_warnings)

include(cmake/LpsHelpers.cmake)

enable_testing()

add_subdirectory(core)
add_subdirectory(plugins)
if(LPS_BUILD_NODE)
  add_subdirectory(node)
endif()
# bench before tests: the benchmark smoke tests check which bench targets exist.
if(LPS_BUILD_BENCH)
  find_package(benchmark 1.7 REQUIRED)
  add_subdirectory(bench)
endif()
if(LPS_FUZZ)
  add_subdirectory(bench/fuzz)
endif()
if(LPS_BUILD_TESTS)
  find_package(GTest 1.12 REQUIRED)
  add_subdirectory(tests)
endif()

install(DIRECTORY config/ DESTINATION share/lps/config)
# find_package(lps) and the Debian package (cpack -G DEB).
include(cmake/LpsPackaging.cmake)
