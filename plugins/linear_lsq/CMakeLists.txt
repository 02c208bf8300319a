lps_add_plugin(linear_lsq SOURCES linear_lsq.cc)
