# The wMPS §III-B solver plugins (linear_lsq, penalty_lm, ipopt_so3).
lps_add_test(wmps_solvers_test SOURCES wmps_solvers_test.cpp TIMEOUT 120)
lps_add_test(solver_input_test SOURCES solver_input_test.cpp)
