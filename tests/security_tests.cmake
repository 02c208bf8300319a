# DDS Security (docs/security.md). security_options_test:
# the node.security section and the --security-* flags, without DDS.
# security_*: lps_node, lps_sim_pub and lps_echo over loopback with a demo
# PKI made at test time by scripts/make_demo_pki.sh (openssl), domains
# 190-194 (docs/ci.md).
if(NOT TARGET lps_node_core)
  return()
endif()
lps_add_test(security_options_test SOURCES security_options_test.cpp LIBS lps::node_core TIMEOUT 60)
if(NOT (TARGET lps_node AND TARGET lps_sim_pub AND TARGET lps_echo))
  return()
endif()
find_program(LPS_OPENSSL openssl)
if(NOT LPS_OPENSSL)
  message(STATUS "openssl not found: the DDS Security tests (security_*) are skipped (apt-get install openssl)")
  return()
endif()
set(_lps_sec ${CMAKE_CURRENT_SOURCE_DIR}/security/security_test.sh)
set(_lps_sec_domain 190)
foreach(mode e2e unauth_writer unauth_reader forbidden_writer bad_credentials)
  add_test(NAME security_${mode} COMMAND bash ${_lps_sec} ${mode} ${CMAKE_BINARY_DIR} ${_lps_sec_domain})
  set_tests_properties(security_${mode} PROPERTIES TIMEOUT 120 LABELS "dds;security")
  math(EXPR _lps_sec_domain "${_lps_sec_domain} + 1")
endforeach()
