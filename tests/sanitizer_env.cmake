# Sanitizer run-time options of every test in a sanitizer build
# (-DLPS_SANITIZE=..., scripts/sanitize.sh), so that plain `ctest` in the
# build directory runs with them too. A finding fails the test that hits it.
# Suppressions: third-party code only, each named (tests/sanitizers/*.supp
# and below).
get_property(_lps_tests DIRECTORY PROPERTY TESTS)
set(_lps_supp ${CMAKE_CURRENT_SOURCE_DIR}/sanitizers)
if(LPS_SANITIZE)
  # Instrumented code runs several times slower (measured under ASan at -O1:
  # ml_refine_test 2.4 s -> 53 s alone and over 120 s on a loaded 2-core
  # machine, wmps_solvers_test 6 s -> 120 s loaded). A timeout is not what a test asserts, so it is
  # scaled (x5) in sanitizer builds only; every assertion stays as it is.
  foreach(t ${_lps_tests})
    get_test_property(${t} TIMEOUT _lps_to)
    if(_lps_to)
      math(EXPR _lps_to "${_lps_to} * 5")
      set_tests_properties(${t} PROPERTIES TIMEOUT ${_lps_to})
    endif()
  endforeach()
endif()
if(LPS_SANITIZE MATCHES address)
  set(_lps_asan "detect_leaks=1:strict_string_checks=1:check_initialization_order=1:detect_stack_use_after_return=1")
  set(_lps_env "LSAN_OPTIONS=suppressions=${_lps_supp}/lsan.supp:print_suppressions=0"
               "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:suppressions=${_lps_supp}/ubsan.supp")
  # Fast DDS 2.9 (Debian's libfastrtps, not instrumented) deletes its
  # RTPSReader through a base pointer of another size (new-delete-type-mismatch
  # in eprosima::fastrtps::rtps::RTPSReader::~RTPSReader, reached from every
  # DataReader's deletion). ASan cannot suppress that check by function, so it
  # is turned off for the tests that create DDS readers, and only for them.
  set(_lps_dds_readers node_dds_test body_node_test node_live_demo bench_e2e_echo_smoke bench_e2e_node_smoke bench_e2e_paired_smoke
                       bench_pingpong_smoke interop_cyclone_drive interop_cyclone_xcdr2
                       node_interop_test security_e2e security_unauth_writer security_unauth_reader
                       security_forbidden_writer node_shard node_failover)
  foreach(t ${_lps_tests})
    if(t IN_LIST _lps_dds_readers)
      set_property(TEST ${t} APPEND PROPERTY ENVIRONMENT "ASAN_OPTIONS=${_lps_asan}:new_delete_type_mismatch=0" ${_lps_env})
    else()
      set_property(TEST ${t} APPEND PROPERTY ENVIRONMENT "ASAN_OPTIONS=${_lps_asan}" ${_lps_env})
    endif()
  endforeach()
elseif(LPS_SANITIZE MATCHES thread)
  foreach(t ${_lps_tests})
    set_property(TEST ${t} APPEND PROPERTY ENVIRONMENT
                 "TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1:suppressions=${_lps_supp}/tsan.supp")
  endforeach()
endif()
