# Sanitizer environment of particular tests (scripts/sanitize.sh sets the
# defaults for the rest). Third-party findings only, each named.
if(LPS_SANITIZE MATCHES address)
  # Fast DDS 2.9 (Debian's libfastrtps, not instrumented) deletes its
  # RTPSReader through a base pointer of another size (new-delete-type-mismatch
  # in eprosima::fastrtps::rtps::RTPSReader::~RTPSReader, reached from every
  # DataReader's deletion). ASan cannot suppress that check by function, so it
  # is turned off for the tests that create DDS readers, and only for them.
  set(_lps_dds_asan "ASAN_OPTIONS=detect_leaks=1:new_delete_type_mismatch=0")
  foreach(t node_dds_test node_live_demo bench_e2e_echo_smoke bench_e2e_node_smoke bench_e2e_paired_smoke
            bench_pingpong_smoke)
    if(TEST ${t})
      set_property(TEST ${t} APPEND PROPERTY ENVIRONMENT "${_lps_dds_asan}")
    endif()
  endforeach()
endif()
