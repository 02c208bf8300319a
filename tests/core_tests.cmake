lps_add_test(model_test SOURCES model_test.cpp)
lps_add_test(closed_form_3pt_test SOURCES closed_form_3pt_test.cpp)
lps_add_test(config_test SOURCES config_test.cpp)
