# ml_refine (maximum-likelihood refinement, motion within a revolution) and
# the accuracy evaluation's smoke run (bench/accuracy).
lps_add_test(ml_refine_test SOURCES ml_refine_test.cpp TIMEOUT 120)
